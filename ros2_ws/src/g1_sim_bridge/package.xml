<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>g1_sim_bridge</name>
  <version>0.1.0</version>
  <description>MuJoCo G1 simulator core (1 kHz PD, resets, pushes, domain randomisation), its ROS bridge node, and the simulated robot behind Unitree's lowcmd / lowstate (unitree_sim).</description>
  <maintainer email="dev@styleg1.org">StyleG1 developers</maintainer>
  <license>Apache-2.0</license>
  <exec_depend>styleg1_ros</exec_depend>
  <exec_depend>styleg1_common</exec_depend>
  <exec_depend>rclpy</exec_depend>
  <exec_depend>style_msgs</exec_depend>
  <exec_depend>g1_robot</exec_depend>
  <exec_depend>unitree_lowlevel</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>nav_msgs</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>unitree_hg</exec_depend>
  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
