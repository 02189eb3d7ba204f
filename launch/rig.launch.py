"""Start the zvshape_ros node suite on a ROS 2 install: ``ros2 launch zvshape_ros rig.launch.py``.

Arguments: ``rig:=measured|table4|ideal|<yaml>``, ``clock:=lockstep|realtime``,
``bag_root:=<folder>``. Without a ROS install use ``zvshape launch`` (same nodes, same
parameters file). DDS confinement: each node applies zvshape_ros.rosenv (loopback unless
ZVSHAPE_NETWORK=rig is set on purpose).
"""

import os

from ament_index_python.packages import get_package_share_directory
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node


def generate_launch_description():
    params = os.path.join(get_package_share_directory("zvshape_ros"), "config", "zvshape.yaml")
    rig = LaunchConfiguration("rig")
    clock = LaunchConfiguration("clock")
    bag_root = LaunchConfiguration("bag_root")
    return LaunchDescription([
        DeclareLaunchArgument("rig", default_value="measured"),
        DeclareLaunchArgument("clock", default_value="lockstep"),
        DeclareLaunchArgument("bag_root", default_value="bags/runs"),
        Node(package="zvshape_ros", executable="shaper", parameters=[params], output="screen"),
        Node(package="zvshape_ros", executable="rig_simulator", output="screen",
             parameters=[params, {"config": rig, "clock": clock}]),
        Node(package="zvshape_ros", executable="evaluator", parameters=[params], output="screen"),
        Node(package="zvshape_ros", executable="recorder", output="screen",
             parameters=[params, {"bag_root": bag_root}]),
        Node(package="zvshape_ros", executable="player", parameters=[params], output="screen"),
    ])
