<?xml version="1.0"?>
<package format="3">
  <name>nav2_msgs</name>
  <version>1.3.14</version>
  <description>Test-only subset of Nav2 Jazzy's nav2_msgs (action/NavigateToPose, action/FollowPath), for navkf_ros tests.</description>
  <maintainer email="maintainers@navkf-ros.org">navkf_ros maintainers</maintainer>
  <license>Apache-2.0</license>
  <buildtool_depend>ament_cmake</buildtool_depend>
  <buildtool_depend>rosidl_default_generators</buildtool_depend>
  <depend>builtin_interfaces</depend>
  <depend>geometry_msgs</depend>
  <depend>action_msgs</depend>
  <depend>nav_msgs</depend>
  <depend>std_msgs</depend>
  <exec_depend>rosidl_default_runtime</exec_depend>
  <member_of_group>rosidl_interface_packages</member_of_group>
  <export>
    <build_type>ament_cmake</build_type>
  </export>
</package>
