<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<!-- The node as a ROS 2 package: colcon-ros-cargo builds it with cargo
     (cargo-ament-build) and installs lib/gearbox-sim/gearbox-sim, so
     `ros2 run gearbox-sim gearbox-sim run` works. The name is the Cargo
     package's, which cargo-ament-build installs under. -->
<package format="3">
  <name>gearbox-sim</name>
  <version>0.1.0</version>
  <description>Real-time nonlinear planetary gearbox simulator (Guo-Parker model with tooth wedging) as a ROS 2 node.</description>
  <maintainer email="gearbox-sim@example.invalid">gearbox-sim developers</maintainer>
  <license>Apache-2.0</license>

  <!-- Its topics' types; the node itself carries their wire code. -->
  <exec_depend>gearbox_msgs</exec_depend>

  <export>
    <build_type>ament_cargo</build_type>
  </export>
</package>
