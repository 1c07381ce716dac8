cmake_minimum_required(VERSION 3.8)
project(tf2_msgs)

find_package(ament_cmake REQUIRED)
find_package(rosidl_default_generators REQUIRED)
find_package(geometry_msgs REQUIRED)

# ROS 2's tf2_msgs/TFMessage, the same definition as upstream (the type /tf and /tf_static carry, which RViz
# and Foxglove read); no wheel of it exists for the PyPI ROS 2 this project installs, so it is built here.
rosidl_generate_interfaces(${PROJECT_NAME}
  "msg/TFMessage.msg"
  DEPENDENCIES geometry_msgs
)

ament_export_dependencies(rosidl_default_runtime)
ament_package()
