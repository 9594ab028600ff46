<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>gearbox_msgs</name>
  <version>0.1.0</version>
  <description>Messages and services of gearbox-sim: tooth forces, bearing loads, mesh contact states, state and vibration of a simulated planetary gearbox; faults (ground truth, inject_fault, clear_faults) and the teeth in contact.</description>
  <maintainer email="gearbox-sim@example.invalid">gearbox-sim developers</maintainer>
  <license>Apache-2.0</license>

  <buildtool_depend>ament_cmake</buildtool_depend>
  <buildtool_depend>rosidl_default_generators</buildtool_depend>
  <depend>std_msgs</depend>
  <exec_depend>rosidl_default_runtime</exec_depend>
  <member_of_group>rosidl_interface_packages</member_of_group>

  <export>
    <build_type>ament_cmake</build_type>
  </export>
</package>
