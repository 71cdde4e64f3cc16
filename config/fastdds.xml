<?xml version="1.0" encoding="UTF-8" ?>
<!--
  gridnav's Fast DDS profile: OPT-IN. Nothing reads it unless you point Fast DDS at it:
      export FASTRTPS_DEFAULT_PROFILES_FILE=$PWD/config/fastdds.xml
  (in every shell that starts gridnav or ROS 2 processes; docs/interfaces.md).

  What it does: Fast DDS's default shared-memory segment is 512 KiB, and a bigger message goes
  over loopback UDP in 64 KiB fragments instead. A 640x512 camera frame is 983 KB: between
  processes it took 17 ms that way, against 7 ms through this profile's 4 MiB segment
  (docs/bench/loop_latency_profile.md). A segment is a sparse file in /dev/shm: only what is
  written to it takes memory. Frames bigger than about 1280x1024 fall back to UDP as before.

  Why it is not the default: with it, camera frames travel through shared memory, and in Fast
  DDS 2.14 a reader killed with SIGKILL can leave big-data shared-memory delivery broken for
  the processes after it (eProsima/Fast-DDS issue 5469). In gridnav's own test suite, with this
  profile on, one run out of four saw perception receive no frame for 20 s. Over UDP a frame
  is slower but such a kill does not stop the camera. The composed mode (bringup with its compose option) meets
  the 15 ms loop without it.

  It keeps the graph on this host as gridnav's default profile does (config/fastdds_localhost.xml,
  docs/security.md): shared memory and UDP on the loopback interface only, so opting in for
  speed never lets another host in. For a graph opened to other hosts (ROS_STATIC_PEERS) with
  the big segment, use config/fastdds_network.xml instead: the same, with UDP on every interface.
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
        <interfaceWhiteList>
          <address>127.0.0.1</address>
        </interfaceWhiteList>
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
