<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>zvshape_ros</name>
  <version>0.1.0</version>
  <description>
    Time-domain zero-vibration command generation (Veciana and Cardona) for crane-like
    carriage-pendulum systems: a shaper service, a 1 kHz setpoint player, a simulated
    PI-carriage + gyro-pendulum rig, a residual evaluator, MCAP recording and bag analysis.
  </description>
  <maintainer email="maintainers@zvshape-ros.org">zvshape_ros maintainers</maintainer>
  <license>Apache-2.0</license>

  <!-- Every import of the code (zvshape_ros/, launch/) and of its tests (test/):
       test/test_package_xml.py keeps this list complete. -->
  <buildtool_depend>ament_python</buildtool_depend>
  <build_depend>python3-setuptools</build_depend>

  <depend>zvshape_interfaces</depend>
  <exec_depend>rclpy</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>trajectory_msgs</exec_depend>
  <exec_depend>action_msgs</exec_depend>
  <exec_depend>builtin_interfaces</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>rmw_fastrtps_cpp</exec_depend>
  <exec_depend>launch</exec_depend>
  <exec_depend>launch_ros</exec_depend>
  <exec_depend>ament_index_python</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-scipy</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <!-- bags: rosbag2 directories (MCAP) written and read without rosbag2_py (PyPI) -->
  <exec_depend>python3-rosbags</exec_depend>
  <exec_depend>python3-mcap</exec_depend>

  <!-- the live view (nodes/viewer/node.py) and its protocol client (nodes/viewer/foxglove_client.py) -->
  <exec_depend>python3-foxglove-sdk-pip</exec_depend>
  <exec_depend>python3-websockets</exec_depend>

  <test_depend>python3-pytest</test_depend>
  <test_depend>python3-pytest-timeout</test_depend>
  <test_depend>python3-mcap-ros2-support</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
