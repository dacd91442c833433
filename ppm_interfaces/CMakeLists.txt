cmake_minimum_required(VERSION 3.8)
project(ppm_interfaces)

find_package(ament_cmake REQUIRED)
find_package(rosidl_default_generators REQUIRED)
find_package(builtin_interfaces REQUIRED)
find_package(std_msgs REQUIRED)

rosidl_generate_interfaces(${PROJECT_NAME}
  "msg/AssemblyMode.msg"
  "msg/WorkingMode.msg"
  "msg/SingularityMargins.msg"
  "msg/WorkingModeSolution.msg"
  "msg/AssemblyModeSolution.msg"
  "msg/DriveState.msg"
  "msg/PlatformState.msg"
  "msg/DriveStates.msg"
  "srv/SolveIK.srv"
  "srv/SolveFK.srv"
  "srv/InjectFault.srv"
  "action/MoveTo.action"
  DEPENDENCIES builtin_interfaces std_msgs
)

ament_export_dependencies(rosidl_default_runtime)
ament_package()
