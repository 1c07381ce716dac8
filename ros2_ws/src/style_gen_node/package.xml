<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>style_gen_node</name>
  <version>0.1.0</version>
  <description>StyleG1 generator: motion representation (BVH, HumanML3D features, metrics), models, sampler and service node.</description>
  <maintainer email="dev@styleg1.org">StyleG1 developers</maintainer>
  <license>Apache-2.0</license>
  <exec_depend>styleg1_ros</exec_depend>
  <exec_depend>styleg1_common</exec_depend>
  <exec_depend>human_motion</exec_depend>
  <exec_depend>rclpy</exec_depend>
  <exec_depend>style_msgs</exec_depend>
  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
