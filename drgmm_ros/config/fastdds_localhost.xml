<?xml version="1.0" encoding="UTF-8"?>
<!--
  Fast DDS profile for every ROS 2 process of this project (tests, CI, demo).
  Use it together with ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST:
    export ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST
    export FASTRTPS_DEFAULT_PROFILES_FILE=$PWD/drgmm_ros/config/fastdds_localhost.xml
    export FASTDDS_DEFAULT_PROFILES_FILE=$PWD/drgmm_ros/config/fastdds_localhost.xml

  - UDPv4 only on the loopback interface (interfaceWhiteList 127.0.0.1).
  - Shared memory with an 8 MiB segment: a 1280x720 rgb8 image is 2.76 MB,
    so a few of them fit in flight without fragmentation.
  - No built-in transports (they would listen on every interface).
  - Participants re-announce every 250 ms instead of every 3 s, so a process
    that starts late is discovered quickly.
-->
<dds xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <profiles>
    <transport_descriptors>
      <transport_descriptor>
        <transport_id>drgmm_udp_loopback</transport_id>
        <type>UDPv4</type>
        <interfaceWhiteList>
          <address>127.0.0.1</address>
        </interfaceWhiteList>
      </transport_descriptor>
      <transport_descriptor>
        <transport_id>drgmm_shm</transport_id>
        <type>SHM</type>
        <segment_size>8388608</segment_size>
        <maxMessageSize>8388608</maxMessageSize>
      </transport_descriptor>
    </transport_descriptors>

    <participant profile_name="drgmm_localhost_participant" is_default_profile="true">
      <rtps>
        <builtin>
          <discovery_config>
            <leaseDuration>
              <sec>10</sec>
            </leaseDuration>
            <leaseAnnouncement>
              <sec>0</sec>
              <nanosec>250000000</nanosec>
            </leaseAnnouncement>
            <initialAnnouncements>
              <count>5</count>
              <period>
                <sec>0</sec>
                <nanosec>100000000</nanosec>
              </period>
            </initialAnnouncements>
          </discovery_config>
        </builtin>
        <userTransports>
          <transport_id>drgmm_shm</transport_id>
          <transport_id>drgmm_udp_loopback</transport_id>
        </userTransports>
        <useBuiltinTransports>false</useBuiltinTransports>
      </rtps>
    </participant>
  </profiles>
</dds>
