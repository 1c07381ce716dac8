cmake_minimum_required(VERSION 3.8)
project(unitree_hg)

find_package(ament_cmake REQUIRED)
find_package(rosidl_default_generators REQUIRED)

# Unitree's low-level interface of the G1 / H1-2 ("hg" series), field for field as the robot publishes it on
# rt/lowstate and reads it on rt/lowcmd, so a node built on these types talks to a real robot's DDS.
rosidl_generate_interfaces(${PROJECT_NAME}
  "msg/MotorCmd.msg"
  "msg/LowCmd.msg"
  "msg/IMUState.msg"
  "msg/MotorState.msg"
  "msg/LowState.msg"
)

ament_export_dependencies(rosidl_default_runtime)
ament_package()
