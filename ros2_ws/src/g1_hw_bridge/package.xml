<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>g1_hw_bridge</name>
  <version>0.1.0</version>
  <description>The real-G1 path behind StyleG1's topics: Unitree hg LowCmd / LowState packing and CRC and the safety state machine (the core so far; the bridge node and the simulated robot behind lowstate / lowcmd are issue 17's next steps).</description>
  <maintainer email="dev@styleg1.org">StyleG1 developers</maintainer>
  <license>Apache-2.0</license>
  <exec_depend>g1_robot</exec_depend>
  <exec_depend>styleg1_common</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
