<?xml version="1.0" encoding="UTF-8"?>
<!--
  Fast DDS participant profile: every node, client and test process of this stack talks over
  127.0.0.1 only. Fast DDS otherwise opens its receiving sockets on 0.0.0.0 and the network
  interfaces, and a participant elsewhere that names these ports as static peers can discover the
  nodes, reset the robot and run a goal. With this profile the receiving (unicast) sockets bind
  to 127.0.0.1 and no shared-memory or other transport is used; Fast DDS still opens send-only
  sockets, which it never reads.

  Used by: crossmap_ros/test/conftest.py, scripts/demo.sh, launch/crossmap.launch.py (argument
  dds_profile), through FASTRTPS_DEFAULT_PROFILES_FILE (Fast DDS 2.x, ROS 2 Jazzy) and
  FASTDDS_DEFAULT_PROFILES_FILE (Fast DDS 3.x). Keep ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST as
  well. A robot whose graph spans machines needs a different profile, and SROS2 (README).
-->
<dds xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <profiles>
    <transport_descriptors>
      <transport_descriptor>
        <transport_id>crossmap_loopback_udp</transport_id>
        <type>UDPv4</type>
        <interfaceWhiteList>
          <address>127.0.0.1</address>
        </interfaceWhiteList>
      </transport_descriptor>
    </transport_descriptors>
    <participant profile_name="crossmap_loopback" is_default_profile="true">
      <rtps>
        <userTransports>
          <transport_id>crossmap_loopback_udp</transport_id>
        </userTransports>
        <useBuiltinTransports>false</useBuiltinTransports>
      </rtps>
    </participant>
  </profiles>
</dds>
