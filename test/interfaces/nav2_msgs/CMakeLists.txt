# Test-only copy of ROS 2 Jazzy's nav2_msgs, reduced to action/NavigateToPose.action and
# action/FollowPath.action (same definitions). Built by scripts/dev_env.sh only when no nav2_msgs is installed.
cmake_minimum_required(VERSION 3.8)
project(nav2_msgs)
find_package(ament_cmake REQUIRED)
find_package(builtin_interfaces REQUIRED)
find_package(geometry_msgs REQUIRED)
find_package(action_msgs REQUIRED)
find_package(nav_msgs REQUIRED)
find_package(std_msgs REQUIRED)
find_package(rosidl_default_generators REQUIRED)
rosidl_generate_interfaces(${PROJECT_NAME} "action/NavigateToPose.action"
  "action/FollowPath.action"
  DEPENDENCIES builtin_interfaces geometry_msgs action_msgs nav_msgs std_msgs)
ament_export_dependencies(rosidl_default_runtime)
ament_package()
