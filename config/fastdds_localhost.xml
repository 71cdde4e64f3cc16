<?xml version="1.0" encoding="UTF-8" ?>
<!--
  gridnav's default Fast DDS profile for a graph that is not opened to the network.

  Every gridnav process (gridnav_core.node) points Fast DDS at this file unless the graph is
  opened (ROS_STATIC_PEERS set, or ROS_AUTOMATIC_DISCOVERY_RANGE other than LOCALHOST) or
  FASTRTPS_DEFAULT_PROFILES_FILE already names a profile (docs/security.md).

  Why: ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST only stops this host from looking for others;
  its UDP sockets still listen on every interface, so a process on another host that names
  this host in its own ROS_STATIC_PEERS (one-sided) was heard, and drove the robot. Here the
  only transports are shared memory (Fast DDS's default 512 KiB segment, as before) and UDP on
  the loopback interface: nothing from another host reaches a reader.

  Processes of this host without this profile (a plain rclpy script, a ROS install's ros2
  command) still talk to gridnav's nodes over loopback and shared memory.
-->
<dds xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <profiles>
    <transport_descriptors>
      <transport_descriptor>
        <transport_id>gridnav_shm</transport_id>
        <type>SHM</type>
      </transport_descriptor>
      <transport_descriptor>
        <transport_id>gridnav_udp_loopback</transport_id>
        <type>UDPv4</type>
        <interfaceWhiteList>
          <address>127.0.0.1</address>
        </interfaceWhiteList>
      </transport_descriptor>
    </transport_descriptors>
    <participant profile_name="gridnav_localhost" is_default_profile="true">
      <rtps>
        <userTransports>
          <transport_id>gridnav_shm</transport_id>
          <transport_id>gridnav_udp_loopback</transport_id>
        </userTransports>
        <useBuiltinTransports>false</useBuiltinTransports>
      </rtps>
    </participant>
  </profiles>
</dds>
