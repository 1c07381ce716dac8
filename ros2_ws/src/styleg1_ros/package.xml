<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>styleg1_ros</name>
  <version>0.1.0</version>
  <description>The ROS contract of StyleG1, below every node and the launcher: topic / service / action table with QoS, the ready line, run_node (init, signals, spin, bounded shutdown), node options as declared ROS parameters, realtime process placement, and the conversions between core types and style_msgs.</description>
  <maintainer email="dev@styleg1.org">StyleG1 developers</maintainer>
  <license>Apache-2.0</license>
  <exec_depend>styleg1_common</exec_depend>
  <exec_depend>g1_robot</exec_depend>
  <exec_depend>rclpy</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>style_msgs</exec_depend>
  <exec_depend>tf2_msgs</exec_depend>
  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
