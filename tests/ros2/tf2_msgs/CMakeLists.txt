# Test-only: the message of ROS 2 Jazzy's tf2_msgs (geometry2), which has no
# PyPI wheel, so the rclpy test can decode /tf. Same package, type name and
# definition as upstream, hence the same DDS type and type hash; its
# services and actions are left out.
cmake_minimum_required(VERSION 3.8)
project(tf2_msgs)

find_package(ament_cmake REQUIRED)
find_package(rosidl_default_generators REQUIRED)
find_package(geometry_msgs REQUIRED)

rosidl_generate_interfaces(${PROJECT_NAME}
  "msg/TFMessage.msg"
  DEPENDENCIES geometry_msgs
)

ament_export_dependencies(rosidl_default_runtime)
ament_package()
