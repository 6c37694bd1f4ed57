<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>mrdrive_launch</name>
  <version>0.2.0</version>
  <description>Launch-free start of the mrdrive node graph: a process supervisor of the installed executables, one recorded run of the graph, a matrix of runs on ROS domains of their own, and the claim of free ROS domain ids. Used by `mrdrive run`, the benchmarks and the integration tests.</description>
  <maintainer email="mrdrive@example.com">mrdrive developers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>ament_index_python</exec_depend>
  <exec_depend>mrdrive_common</exec_depend>
  <exec_depend>mrdrive_sim</exec_depend>
  <exec_depend>mrdrive_controller</exec_depend>

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
