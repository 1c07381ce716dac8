<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>g1_robot</name>
  <version>0.1.0</version>
  <description>The one table for the Unitree G1 (29 DoF): joint order, limits, motors, gains, default pose, control period, action scale, model location; the MuJoCo model builder; the G1 reference type and its file format.</description>
  <maintainer email="dev@styleg1.org">StyleG1 developers</maintainer>
  <license>Apache-2.0</license>
  <exec_depend>styleg1_common</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-mujoco</exec_depend>
  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
