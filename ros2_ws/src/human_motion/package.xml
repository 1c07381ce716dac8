<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>human_motion</name>
  <version>0.1.0</version>
  <description>Human motion for StyleG1, below the generator and the retargeter: BVH I/O, SMPL-22 skeleton maps, HumanML3D 263-dim features and J(.), metrics and evaluation networks, renders, the data set's labels, index and split. No rclpy.</description>
  <maintainer email="dev@styleg1.org">StyleG1 developers</maintainer>
  <license>Apache-2.0</license>
  <exec_depend>styleg1_common</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-torch</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
