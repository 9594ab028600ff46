cmake_minimum_required(VERSION 3.8)
project(gearbox_msgs)

find_package(ament_cmake REQUIRED)
find_package(rosidl_default_generators REQUIRED)
find_package(std_msgs REQUIRED)

rosidl_generate_interfaces(${PROJECT_NAME}
  "msg/ToothForces.msg"
  "msg/BearingLoads.msg"
  "msg/MeshStates.msg"
  "msg/GearboxState.msg"
  "msg/Vibration.msg"
  "msg/Accelerometers.msg"
  "msg/Tacho.msg"
  "msg/Fault.msg"
  "msg/FaultState.msg"
  "msg/MeshTeeth.msg"
  "msg/ToothContacts.msg"
  "srv/InjectFault.srv"
  "srv/ClearFaults.srv"
  DEPENDENCIES std_msgs
)

ament_export_dependencies(rosidl_default_runtime)
ament_package()
