<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>gridnav_firebird</name>
  <version>0.2.0</version>
  <description>Firebird V 2560 serial bridge: absolute-heading actions to the motor command bytes of the robot's stock serial firmware, and an emulator of that firmware on a pseudo-terminal.</description>
  <maintainer email="gridnav@example.org">gridnav developers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>gridnav_core</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>python3-serial</exec_depend>
  <exec_depend>python3-yaml</exec_depend>

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
