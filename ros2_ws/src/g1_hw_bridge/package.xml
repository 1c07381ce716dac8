<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>g1_hw_bridge</name>
  <version>0.1.0</version>
  <description>The real-G1 path behind StyleG1's topics: the hardware bridge node (lowstate -&gt; /g1/state, /g1/joint_targets -&gt; signed lowcmd, the safety state machine on /g1/hw/phase, /diagnostics, dry run), Unitree hg LowCmd / LowState packing and CRC.</description>
  <maintainer email="dev@styleg1.org">StyleG1 developers</maintainer>
  <license>Apache-2.0</license>
  <exec_depend>g1_robot</exec_depend>
  <exec_depend>unitree_lowlevel</exec_depend>
  <exec_depend>styleg1_common</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>rclpy</exec_depend>
  <exec_depend>styleg1_ros</exec_depend>
  <exec_depend>style_msgs</exec_depend>
  <exec_depend>unitree_hg</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
