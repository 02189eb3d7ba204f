"""Which output the player sends its moves through, chosen by name from :data:`OUTPUTS`
(as rosbags chooses a storage plugin), each a
:class:`~zvshape_ros.nodes.player.output.SetpointOutput`.

The name follows from the player's parameters (:func:`output_kind`): ``output:
joint_trajectory`` is the trajectory controller's; ``output: stream`` is the stream
process with ``stream_process: true``, and the stream thread with ``stream_process:
false`` or on ``use_sim_time`` (only a thread follows a simulated clock).
"""

from zvshape_ros.nodes.player.trajectory import TrajectoryOutput
from zvshape_ros.nodes.player.stream import SetpointStream
from zvshape_ros.nodes.player.stream_proc import StreamProcess

#: The player's outputs by name.
OUTPUTS = {"thread": SetpointStream, "process": StreamProcess,
           "joint_trajectory": TrajectoryOutput}


def output_kind(params, sim_time):
    """The name in :data:`OUTPUTS` of the output the player's ``params`` ask for, on
    ``use_sim_time`` = ``sim_time``.

    >>> output_kind({"output": "stream", "stream_process": True}, False)
    'process'
    >>> output_kind({"output": "stream", "stream_process": True}, True)
    'thread'
    """
    if params["output"] == "joint_trajectory":
        return "joint_trajectory"
    if params["stream_process"] and not sim_time:
        return "process"
    return "thread"


def open_output(node, params, sim_time, kind=None):
    """The player's output (not started): ``OUTPUTS[kind]`` built for the player node
    ``node`` from its ``params`` (:class:`~zvshape_ros.nodes.parameters.Parameters`);
    ``kind`` None: the one :func:`output_kind` names."""
    if kind is None:
        kind = output_kind(params, sim_time)
    return OUTPUTS[kind].for_player(node, params, sim_time)
