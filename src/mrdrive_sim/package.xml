<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>mrdrive_sim</name>
  <version>0.2.0</version>
  <description>Emulated drive-train test rig with MR rotary dampers: the plant node (the core's hybrid/FEM torsional line coupled to an induction motor) behind the topic contract.</description>
  <maintainer email="mrdrive@example.com">mrdrive developers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>builtin_interfaces</exec_depend>
  <exec_depend>mrdrive_msgs</exec_depend>
  <exec_depend>mrdrive_common</exec_depend>
  <exec_depend>mrdrive_driver</exec_depend>
  <exec_depend>lifecycle_msgs</exec_depend>
  <exec_depend>mrdrive_core</exec_depend>
  <exec_depend>mrdrive_driver</exec_depend>
  <exec_depend>ament_index_python</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-scipy</exec_depend>

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
