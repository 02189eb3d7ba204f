cmake_minimum_required(VERSION 3.8)
project(zvshape_interfaces)

find_package(ament_cmake REQUIRED)
find_package(rosidl_default_generators REQUIRED)
find_package(std_msgs REQUIRED)
find_package(trajectory_msgs REQUIRED)
find_package(action_msgs REQUIRED)
find_package(builtin_interfaces REQUIRED)

rosidl_generate_interfaces(${PROJECT_NAME}
  "msg/MoveRequest.msg"
  "msg/SetpointStats.msg"
  "msg/RigMoveStats.msg"
  "msg/Setpoint.msg"
  "msg/MoveEvent.msg"
  "msg/PendulumAngle.msg"
  "msg/ResidualReport.msg"
  "msg/MovePlan.msg"
  "msg/RecorderStatus.msg"
  "msg/ModalReport.msg"
  "srv/PlanMove.srv"
  "srv/Record.srv"
  "srv/ShapeTrajectory.srv"
  "action/ExecuteMove.action"
  DEPENDENCIES builtin_interfaces std_msgs trajectory_msgs action_msgs
)

ament_export_dependencies(rosidl_default_runtime)
ament_package()
