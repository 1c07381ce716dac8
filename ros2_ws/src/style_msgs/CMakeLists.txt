cmake_minimum_required(VERSION 3.8)
project(style_msgs)

find_package(ament_cmake REQUIRED)
find_package(rosidl_default_generators REQUIRED)
find_package(builtin_interfaces REQUIRED)
find_package(std_msgs REQUIRED)
find_package(geometry_msgs REQUIRED)
find_package(action_msgs REQUIRED)

# The list below is the whole StyleG1 interface; tests read the same files to
# register the types with the rosbags typestore, so keep msg/srv/action here only.
rosidl_generate_interfaces(${PROJECT_NAME}
  "msg/HumanMotion.msg"
  "msg/FeasibilityReport.msg"
  "msg/RobotReference.msg"
  "msg/JointTargets.msg"
  "msg/RobotState.msg"
  "msg/FootContacts.msg"
  "msg/TrackingStatus.msg"
  "srv/GenerateMotion.srv"
  "srv/RetargetMotion.srv"
  "srv/ResetSim.srv"
  "srv/Perturb.srv"
  "srv/SetPhase.srv"
  "srv/ChangeStyle.srv"
  "srv/RegenerateMotion.srv"
  "srv/UpdateReference.srv"
  "action/TrackReference.action"
  DEPENDENCIES builtin_interfaces std_msgs geometry_msgs action_msgs
)

ament_export_dependencies(rosidl_default_runtime)
ament_package()
