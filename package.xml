<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>formation_keeping</name>
  <version>0.1.0</version>
  <description>Onboard formation keeping for UAV clusters with passive (bearing-only) positioning, as ROS 2 nodes over DDS</description>
  <maintainer email="formation-keeping@example.org">formation_keeping developers</maintainer>
  <license>Apache-2.0</license>

  <buildtool_depend>rosidl_default_generators</buildtool_depend>
  <depend>builtin_interfaces</depend>
  <depend>geometry_msgs</depend>
  <depend>nav_msgs</depend>
  <depend>std_msgs</depend>
  <exec_depend>rosidl_default_runtime</exec_depend>
  <member_of_group>rosidl_interface_packages</member_of_group>

  <export>
    <build_type>ament_cargo</build_type>
  </export>
</package>
