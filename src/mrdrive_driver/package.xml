<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>mrdrive_driver</name>
  <version>0.2.0</version>
  <description>The rig driver of mrdrive: backend protocol, command gate and pacers (ROS-free), and one generic lifecycle driver node publishing the topic contract for any backend (the simulator, the UDP link, a lab's own DAQ).</description>
  <maintainer email="mrdrive@example.com">mrdrive developers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>builtin_interfaces</exec_depend>
  <exec_depend>lifecycle_msgs</exec_depend>
  <exec_depend>mrdrive_msgs</exec_depend>
  <exec_depend>mrdrive_common</exec_depend>
  <exec_depend>mrdrive_core</exec_depend>
  <exec_depend>python3-numpy</exec_depend>

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
