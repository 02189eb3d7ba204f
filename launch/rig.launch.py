"""Start the zvshape_ros node suite on a ROS 2 install: ``ros2 launch zvshape_ros rig.launch.py``.

Arguments: ``rig:=measured|table4|ideal|<yaml>``, ``clock:=lockstep|realtime``,
``bag_root:=<folder>``, ``respawn:=true|false`` (default true: a node that exits is
started again after 1 s), ``view:=true|false`` (default false: the live view, a Foxglove
WebSocket server on 127.0.0.1:``view_port``, default 8765). The per-node parameters come
from the same function as ``zvshape launch`` uses (:func:`zvshape_ros.nodes.launcher.run_parameters`), on top of
the installed ``config/zvshape.yaml``. Ctrl-C: each node stops in a controlled way
within 3 s (a move in progress is brought to rest and its goal answered), below the
5 s after which ``ros2 launch`` escalates to SIGTERM. DDS confinement: each node applies
zvshape_ros.rosenv (loopback unless ZVSHAPE_NETWORK=rig is set on purpose).
"""

import os

from ament_index_python.packages import get_package_share_directory
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, OpaqueFunction
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node

from zvshape_ros.nodes.launcher import NODES, run_parameters


def _true(context, name):
    return LaunchConfiguration(name).perform(context).lower() in ("true", "1", "yes")


def _nodes(context):
    share = get_package_share_directory("zvshape_ros")
    params = os.path.join(share, "config", "zvshape.yaml")
    profile = os.path.join(share, "config", "fastdds_profiles.xml")
    overrides = run_parameters(LaunchConfiguration("rig").perform(context),
                               LaunchConfiguration("clock").perform(context),
                               LaunchConfiguration("bag_root").perform(context))
    respawn = _true(context, "respawn")
    nodes = list(NODES)
    if _true(context, "view"):
        nodes.append("viewer")
        overrides["viewer"] = {"port": int(LaunchConfiguration("view_port").perform(context))}
    env = {} if os.environ.get("FASTRTPS_DEFAULT_PROFILES_FILE") else \
        {"FASTRTPS_DEFAULT_PROFILES_FILE": profile}
    return [Node(package="zvshape_ros", executable=name, output="screen", respawn=respawn,
                 respawn_delay=1.0, additional_env=env,
                 parameters=[params] + ([overrides[name]] if name in overrides else []))
            for name in nodes]


def generate_launch_description():
    return LaunchDescription([
        DeclareLaunchArgument("rig", default_value="measured"),
        DeclareLaunchArgument("clock", default_value="lockstep"),
        DeclareLaunchArgument("bag_root", default_value="bags/runs"),
        DeclareLaunchArgument("respawn", default_value="true"),
        DeclareLaunchArgument("view", default_value="false"),
        DeclareLaunchArgument("view_port", default_value="8765"),
        OpaqueFunction(function=_nodes),
    ])
