<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>gridnav_bringup</name>
  <version>0.2.0</version>
  <description>Starts gridnav: the whole graph (bringup), the quickstart of make run, and the transfer experiment, through one process-supervision module.</description>
  <maintainer email="gridnav@example.org">gridnav developers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>gridnav_core</exec_depend>
  <exec_depend>gridnav_sim</exec_depend>
  <exec_depend>gridnav_perception</exec_depend>
  <exec_depend>gridnav_agent</exec_depend>
  <exec_depend>gridnav_firebird</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>std_srvs</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
