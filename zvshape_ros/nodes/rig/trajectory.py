"""The rig simulator as an axis under a trajectory controller (``input: joint_trajectory``).

Takes ``trajectory_msgs/JointTrajectory`` on ``trajectory_topic`` (as a ros2_control
``JointTrajectoryController`` listens on ``<controller>/joint_trajectory``), samples it at
the rig's own 1 kHz tick the way that controller's spline interpolator does
(:class:`zvshape_ros.rig.trajectory_axis.TrajectoryAxis`), and publishes the carriage
state as ``sensor_msgs/JointState`` on ``joint_state_topic`` under every name of
``joint_names``, as a ``joint_state_broadcaster`` would (the suite's own
``carriage/joint_states`` goes on as well, for the evaluator and the recorder).
"""

import numpy as np
from sensor_msgs.msg import JointState
from trajectory_msgs.msg import JointTrajectory

from zvshape_interfaces.msg import Setpoint
from zvshape_ros import names
from zvshape_ros.errors import InputError
from zvshape_ros.nodes import common, qos
from zvshape_ros.rig.trajectory_axis import JointPath, TrajectoryAxis


def path_from_msg(msg, joint):
    """The points of joint ``joint`` of a ``JointTrajectory`` as a :class:`JointPath`.

    Raises
    ------
    InputError
        Joint not in ``joint_names``, no points, a point without its position, mismatched
        lengths, non-finite values or times not increasing.
    """
    joints = list(msg.joint_names)
    if joint not in joints:
        raise InputError("joint_names", joints, f"must contain {joint!r}")
    j, n = joints.index(joint), len(joints)
    if not msg.points:
        raise InputError("points", 0, "at least one point")
    t = np.empty(len(msg.points))
    cols = {"positions": [], "velocities": [], "accelerations": []}
    for k, pt in enumerate(msg.points):
        t[k] = pt.time_from_start.sec + pt.time_from_start.nanosec * 1e-9
        for field, col in cols.items():
            values = getattr(pt, field)
            if len(values) not in ((0, n) if field != "positions" else (n,)):
                raise InputError(f"points[{k}].{field}", len(values), f"{n} values (one per joint)")
            col.append(values[j] if len(values) else None)
    has = {f: all(v is not None for v in col) for f, col in cols.items()}
    return JointPath(
        common.stamp_ns(msg.header.stamp), t, np.asarray(cols["positions"], float),
        np.asarray(cols["velocities"], float) if has["velocities"] else None,
        np.asarray(cols["accelerations"], float) if has["accelerations"] and has["velocities"]
        else None)


class TrajectoryInput:
    """Feeds the rig's realtime loop from trajectories instead of setpoints.

    :meth:`take` has the signature of :class:`zvshape_ros.rig.StampHold`'s (a setpoint
    item, or None to hold), with ``delay_ns`` 0: the trajectory is there ahead of time.
    """

    delay_ns = 0

    def __init__(self, node, position):
        p = node.params
        self.node = node
        self.joints = list(p["joint_names"])
        self.axis = TrajectoryAxis(position)
        self.refused = 0
        self._js = JointState(name=self.joints)
        self.topic = p["trajectory_topic"]
        self.state_topic = p["joint_state_topic"]
        self.state_pub = None
        if node.resolve_topic_name(self.state_topic) != node.resolve_topic_name(names.CARRIAGE_TOPIC):
            self.state_pub = node.create_publisher(JointState, self.state_topic, qos.STREAM_QOS)
        node.create_subscription(JointTrajectory, self.topic, self._on_trajectory,
                                 qos.COMMAND_QOS)

    def _on_trajectory(self, msg):
        try:
            path = path_from_msg(msg, self.joints[0])
        except InputError as err:
            self.refused += 1
            self.node.get_logger().error(f"trajectory on {self.topic} refused: {err}")
            return
        self.axis.command(path)

    def take(self, tick_ns):
        """The command for the tick at ``tick_ns``: ((p, v, a), move_id, phase, last)."""
        if self.axis.path is None and self.axis._pending is None:
            return None
        setpoint = self.axis.sample(tick_ns)
        phase = Setpoint.PHASE_MOVE if self.axis.active(tick_ns) else Setpoint.PHASE_HOLD
        return setpoint, 0, phase, False

    def publish(self, sample, stamp_ns):
        """The carriage state as the broadcaster publishes it (one entry per joint name)."""
        if self.state_pub is None:
            return
        js = self._js
        js.header.stamp.sec, js.header.stamp.nanosec = divmod(stamp_ns, 1_000_000_000)
        js.position = [sample.carriage_position] * len(self.joints)
        js.velocity = [sample.carriage_velocity] * len(self.joints)
        self.state_pub.publish(js)
