cmake_minimum_required(VERSION 3.16)
project(vsr_interfaces)

find_package(ament_cmake REQUIRED)
find_package(rosidl_default_generators REQUIRED)
find_package(std_msgs REQUIRED)
find_package(builtin_interfaces REQUIRED)

rosidl_generate_interfaces(${PROJECT_NAME}
  "msg/VoxelSensors.msg"
  "msg/SensorReadings.msg"
  "msg/Actuation.msg"
  "msg/RobotState.msg"
  "msg/ChannelMessage.msg"
  "msg/EvolutionProgress.msg"
  "srv/Prune.srv"
  "srv/GetStatus.srv"
  "srv/GetTrajectory.srv"
  "action/Evolve.action"
  DEPENDENCIES std_msgs builtin_interfaces
)

ament_export_dependencies(rosidl_default_runtime)
ament_package()
