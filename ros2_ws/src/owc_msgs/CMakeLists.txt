cmake_minimum_required(VERSION 3.8)
project(owc_msgs)

find_package(ament_cmake REQUIRED)
find_package(rosidl_default_generators REQUIRED)
find_package(std_msgs REQUIRED)
find_package(builtin_interfaces REQUIRED)

rosidl_generate_interfaces(${PROJECT_NAME}
  "msg/LineScan.msg"
  "msg/Beacon.msg"
  "msg/OwcFrame.msg"
  "msg/OpticalSignal.msg"
  "msg/RobotPose.msg"
  "msg/MoveCommand.msg"
  "msg/EpisodeStatus.msg"
  "msg/OwcLinks.msg"
  "srv/ResetWorld.srv"
  DEPENDENCIES std_msgs builtin_interfaces
)

ament_export_dependencies(rosidl_default_runtime)
ament_package()
