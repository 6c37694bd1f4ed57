<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>mrdrive_core</name>
  <version>0.2.0</version>
  <description>ROS-free core of the mrdrive rig emulator (no rclpy): rig files, hybrid and FEM structural models, induction motor, load, MR dampers and the plant integrator, the output schema and MCAP reading/writing, FRFs and the paper's control laws (eqs. 9, 10), analysis and experiments.</description>
  <maintainer email="mrdrive@example.com">mrdrive developers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-scipy</exec_depend>
  <exec_depend>python3-threadpoolctl</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>python3-numba</exec_depend>
  <exec_depend>python3-mcap</exec_depend>

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
