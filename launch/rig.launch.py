"""Start the zvshape_ros node suite on a ROS 2 install: ``ros2 launch zvshape_ros rig.launch.py``.

Arguments: ``rig:=measured|table4|ideal|<yaml>``, ``clock:=lockstep|realtime``,
``bag_root:=<folder>``, ``respawn:=true|false`` (default true: a node that exits is
started after 1 s), ``namespace:=<ns>`` (default zvshape: every topic, service and
the action under /zvshape/...; ``namespace:=crane_a`` moves the whole suite to
/crane_a/..., so several suites, one per rig, share a graph), ``view:=true|false``
(default false: the live view, a Foxglove WebSocket server on 127.0.0.1:``view_port``,
default 8765). The per-node parameters
come from the same function as ``zvshape launch`` uses (:func:`zvshape_ros.suite.launcher.run_parameters`), on top of
the installed ``config/zvshape.yaml``. A bad argument (``rig:=bogus``, ``clock:=fast``)
is refused before any node starts, with the line the node would stop with
(:func:`zvshape_ros.suite.launcher.check_parameters`; launch prints it and exits 1).
Ctrl-C: each node stops in a controlled way within 3 s idle and 5 s with three
simulated suites on two cores (a move in progress is brought to rest and its goal
answered), below the 5 s after which ``ros2 launch`` escalates to SIGTERM. The nodes obey the ROS environment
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
from zvshape_ros.suite.launcher import (LAUNCH_ARGUMENTS, NODES, check_parameters, launch_flag,
                                        launch_port, run_parameters)


def _arg(context, name):
    return LaunchConfiguration(name).perform(context)


def _nodes(context):
    # every argument is checked, by the nodes' own start-up checks, before any node is
    # started (a refused node would be respawned forever beside the others); launch
    # prints the ConfigError as one line and exits 1
    respawn = launch_flag("respawn", _arg(context, "respawn"))
    view = launch_flag("view", _arg(context, "view"))
    namespace = names.namespace(_arg(context, "namespace"))
    overrides = run_parameters(_arg(context, "rig"), _arg(context, "clock"),
                               _arg(context, "bag_root"))
    nodes = list(NODES)
    if view:
        nodes.append("viewer")
        overrides.setdefault("viewer", {})["port"] = launch_port(_arg(context, "view_port"))
    check_parameters(overrides)
    share = get_package_share_directory("zvshape_ros")
    params = os.path.join(share, "config", "zvshape.yaml")
    profile = os.path.join(share, "config", "fastdds_profiles.xml")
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
        *(DeclareLaunchArgument(name, default_value=default, description=text)
          for name, (default, text) in LAUNCH_ARGUMENTS.items()),
        OpaqueFunction(function=_nodes),
    ])
