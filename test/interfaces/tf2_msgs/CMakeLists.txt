# Test-only copy of ROS 2 Jazzy's tf2_msgs, reduced to msg/TFMessage.msg (same definition,
# same type hash). Built by scripts/dev_env.sh only when no tf2_msgs is installed.
cmake_minimum_required(VERSION 3.8)
project(tf2_msgs)
find_package(ament_cmake REQUIRED)
find_package(geometry_msgs REQUIRED)
find_package(rosidl_default_generators REQUIRED)
rosidl_generate_interfaces(${PROJECT_NAME} "msg/TFMessage.msg" DEPENDENCIES geometry_msgs)
ament_export_dependencies(rosidl_default_runtime)
ament_package()
