<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>unitree_lowlevel</name>
  <version>0.1.0</version>
  <description>Unitree hg LowCmd / LowState as the robot sees them, without ROS: the C-struct packing and the CRC the robot checks, the robot table's joint order to motor slots, and a fast codec between the messages' serialized (CDR) bytes and arrays, shared by the hardware bridge and the simulated robot behind the same topics.</description>
  <maintainer email="dev@styleg1.org">StyleG1 developers</maintainer>
  <license>Apache-2.0</license>
  <exec_depend>g1_robot</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
