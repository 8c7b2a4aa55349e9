cmake_minimum_required(VERSION 3.8)
project(crossmap_interfaces)

find_package(ament_cmake REQUIRED)
find_package(rosidl_default_generators REQUIRED)
find_package(std_msgs REQUIRED)
find_package(geometry_msgs REQUIRED)

rosidl_generate_interfaces(${PROJECT_NAME}
  "msg/Edge.msg"
  "msg/Panorama.msg"
  "msg/Waypoint.msg"
  "msg/NavigatedPath.msg"
  "msg/WaypointStatus.msg"
  "srv/GetAdjacentEdges.srv"
  "srv/DescribePath.srv"
  "srv/ResetRobot.srv"
  "action/FollowInstruction.action"
  DEPENDENCIES std_msgs geometry_msgs
)

ament_export_dependencies(rosidl_default_runtime)
ament_package()
