<?xml version="1.0" encoding="UTF-8" ?>
<!--
  gridnav's Fast DDS profile: every gridnav process reads it (FASTRTPS_DEFAULT_PROFILES_FILE,
  set by gridnav_core.node.apply_transport_default) unless you named a profile of your own.

  Why: Fast DDS's default shared-memory segment is 512 KiB, and a bigger message goes over
  loopback UDP in 64 KiB fragments instead. A 640x512 camera frame is 983 KB: between
  processes it took 17 ms that way, against 7 ms through a 4 MiB segment (the frame-to-state
  hop of docs/bench/loop_latency.md). A segment is a sparse file in /dev/shm: only what is
  written to it takes memory. Frames bigger than a quarter of it (about 1280x1024) fall back
  to UDP as before: raise segment_size for bigger cameras.

  The transports are Fast DDS's defaults otherwise (shared memory and UDPv4); discovery
  (ROS_AUTOMATIC_DISCOVERY_RANGE, ROS_STATIC_PEERS) is left to the RMW as ever.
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
