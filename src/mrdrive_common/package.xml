<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>mrdrive_common</name>
  <version>0.2.0</version>
  <description>Shared ROS 2 shell of the mrdrive graph, needed by the simulated plant, the estimator, the controller and a real-rig driver alike: topic contract, parameter declaration, node runner, DriveState packing; the MCAP recorder and replayer nodes.</description>
  <maintainer email="mrdrive@example.com">mrdrive developers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>builtin_interfaces</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>lifecycle_msgs</exec_depend>
  <exec_depend>ament_index_python</exec_depend>
  <exec_depend>mrdrive_msgs</exec_depend>
  <exec_depend>mrdrive_core</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>python3-threadpoolctl</exec_depend>

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
