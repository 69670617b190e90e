cmake_minimum_required(VERSION 3.8)
project(flexlink_msgs)

find_package(ament_cmake REQUIRED)
find_package(rosidl_default_generators REQUIRED)
find_package(std_msgs REQUIRED)
find_package(builtin_interfaces REQUIRED)
find_package(action_msgs REQUIRED)

rosidl_generate_interfaces(${PROJECT_NAME}
  "msg/EncoderReading.msg"
  "msg/StrainGaugeReading.msg"
  "msg/MotorCommand.msg"
  "msg/MotorDrive.msg"
  "msg/PlantGroundTruth.msg"
  "msg/Setpoint.msg"
  "msg/TuningProgress.msg"
  "srv/ResetEpisode.srv"
  "srv/RunEpisode.srv"
  "action/MoveHub.action"
  DEPENDENCIES std_msgs builtin_interfaces action_msgs
)

ament_export_dependencies(rosidl_default_runtime)
ament_package()
