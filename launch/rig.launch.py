"""Start the zvshape_ros node suite on a ROS 2 install: ``ros2 launch zvshape_ros rig.launch.py``.

Arguments: ``rig:=measured|table4|ideal|<yaml>``, ``clock:=lockstep|realtime``,
``bag_root:=<folder>``, ``respawn:=true|false`` (default true: a node that exits is
started after 1 s), ``namespace:=<ns>`` (default zvshape: every topic, service and
the action under /zvshape/...; ``namespace:=crane_a`` moves the whole suite to
/crane_a/..., so several suites, one per rig, share a graph), ``view:=true|false``
(default false: the live view, a Foxglove WebSocket server on 127.0.0.1:``view_port``,
default 8765). The per-node parameters
come from the same function as ``zvshape launch`` uses (:func:`zvshape_ros.nodes.launcher.run_parameters`), on top of
the installed ``config/zvshape.yaml``. Ctrl-C: each node stops in a controlled way
within 3 s idle and 5 s with three simulated suites on two cores (a move in progress
is brought to rest and its goal answered), below the
5 s after which ``ros2 launch`` escalates to SIGTERM. The nodes obey the ROS environment
the launch runs in (ROS_DOMAIN_ID, ROS_AUTOMATIC_DISCOVERY_RANGE, ROS_STATIC_PEERS,
RMW_IMPLEMENTATION), as every ROS node does: set it before launching.
"""

import os

from ament_index_python.packages import get_package_share_directory
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, OpaqueFunction
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node

from zvshape_ros import names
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
    namespace = names.namespace(LaunchConfiguration("namespace").perform(context))
    nodes = list(NODES)
    if _true(context, "view"):
        nodes.append("viewer")
        overrides.setdefault("viewer", {})["port"] = int(LaunchConfiguration("view_port").perform(context))
    env = {} if os.environ.get("FASTRTPS_DEFAULT_PROFILES_FILE") else \
        {"FASTRTPS_DEFAULT_PROFILES_FILE": profile}
    return [Node(package="zvshape_ros", executable=name, namespace=namespace,
                 output="screen", respawn=respawn,
                 respawn_delay=1.0, additional_env=env,
                 remappings=[(names.CLOCK_TOPIC, names.SUITE_CLOCK_TOPIC)],
                 parameters=[params] + ([overrides[name]] if name in overrides else []))
            for name in nodes]


def generate_launch_description():
    return LaunchDescription([
        DeclareLaunchArgument("rig", default_value="measured"),
        DeclareLaunchArgument("clock", default_value="lockstep"),
        DeclareLaunchArgument("bag_root", default_value="bags/runs"),
        DeclareLaunchArgument("respawn", default_value="true"),
        DeclareLaunchArgument("namespace", default_value=names.DEFAULT_NAMESPACE.lstrip("/")),
        DeclareLaunchArgument("view", default_value="false"),
        DeclareLaunchArgument("view_port", default_value="8765"),
        OpaqueFunction(function=_nodes),
    ])
