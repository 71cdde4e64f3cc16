<?xml version="1.0" encoding="UTF-8" ?>
<!--
  gridnav's Fast DDS profile for an OPENED graph (other hosts named in ROS_STATIC_PEERS, or a
  discovery range beyond LOCALHOST), with the same 4 MiB shared-memory segment as
  config/fastdds.xml (docs/interfaces.md): UDP on every interface, so the named hosts are heard.
      export FASTRTPS_DEFAULT_PROFILES_FILE=$PWD/config/fastdds_network.xml
  Whoever can reach this host then reaches the graph: docs/security.md.
-->
<dds xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <profiles>
    <transport_descriptors>
      <transport_descriptor>
        <transport_id>gridnav_shm</transport_id>
        <type>SHM</type>
        <segment_size>4194304</segment_size>
        <maxMessageSize>4194304</maxMessageSize>
      </transport_descriptor>
      <transport_descriptor>
        <transport_id>gridnav_udp</transport_id>
        <type>UDPv4</type>
      </transport_descriptor>
    </transport_descriptors>
    <participant profile_name="gridnav" is_default_profile="true">
      <rtps>
        <userTransports>
          <transport_id>gridnav_shm</transport_id>
          <transport_id>gridnav_udp</transport_id>
        </userTransports>
        <useBuiltinTransports>false</useBuiltinTransports>
      </rtps>
    </participant>
  </profiles>
</dds>
