<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>tf2_msgs</name>
  <version>0.0.1</version>
  <description>
    Stand-in for tf2_msgs/msg/TFMessage where the ROS 2 Jazzy PyPI wheels do not carry tf2_msgs:
    the same definition (so the same type hash), built into crossmap_ros's venv by scripts/setup.sh
    only when tf2_msgs is not importable. A real Jazzy install uses its own tf2_msgs.
  </description>
  <maintainer email="crossmap@example.org">crossmap_ros developers</maintainer>
  <license>Apache-2.0</license>

  <buildtool_depend>ament_cmake</buildtool_depend>
  <buildtool_depend>rosidl_default_generators</buildtool_depend>
  <depend>geometry_msgs</depend>
  <exec_depend>rosidl_default_runtime</exec_depend>
  <member_of_group>rosidl_interface_packages</member_of_group>

  <export>
    <build_type>ament_cmake</build_type>
  </export>
</package>
