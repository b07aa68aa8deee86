cmake_minimum_required(VERSION 3.8)
project(ring_sensor_msgs)

find_package(ament_cmake REQUIRED)
find_package(rosidl_default_generators REQUIRED)
find_package(std_msgs REQUIRED)

rosidl_generate_interfaces(${PROJECT_NAME}
  "msg/AccelChunk.msg"
  "msg/MotorState.msg"
  "msg/GroundTruth.msg"
  "msg/StiffnessEstimate.msg"
  "msg/ScheduleProgress.msg"
  "srv/LoadSchedule.srv"
  "srv/LoadPreset.srv"
  DEPENDENCIES std_msgs
)

ament_export_dependencies(rosidl_default_runtime)
ament_package()
