<?xml version="1.0" encoding="UTF-8"?>
<!--
  Fast DDS participant profile of the navkf_ros nodes (doc/dds.md): discovery and
  data on this machine only (like ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST), over UDP on
  the loopback interface, WITHOUT the shared-memory transport.

  Why: a Fast DDS 2.x participant that starts sending to a newly discovered participant
  over shared memory opens that participant's port and checks it ("healthy check"); when
  the port's listener is idle the check sleeps a third of healthy_check_timeout_ms (333 ms
  by default), with the sending writer's mutex held. A node's publish() on that writer
  waits all that time (measured: 320-340 ms stalls of ekf_node's odom, doc/benchmarks.md
  #latency). Without shared memory no port is ever opened.

  Used with ROS_AUTOMATIC_DISCOVERY_RANGE=SYSTEM_DEFAULT (with LOCALHOST, rmw_fastrtps
  replaces the transports of any profile by its own shared-memory + UDP pair), set with
  FASTRTPS_DEFAULT_PROFILES_FILE by scripts/bringup_lib.sh and the system benchmarks.
  Other processes (ros2 CLI, rviz) need nothing: in LOCALHOST or SUBNET mode they find
  these participants on 127.0.0.1 and talk to them over UDP.
-->
<dds xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <profiles>
    <transport_descriptors>
      <transport_descriptor>
        <transport_id>navkf_udp_loopback</transport_id>
        <type>UDPv4</type>
        <interfaceWhiteList>
          <address>127.0.0.1</address>
        </interfaceWhiteList>
        <!-- participants on this machine found by unicast (as rmw_fastrtps's LOCALHOST) -->
        <maxInitialPeersRange>32</maxInitialPeersRange>
      </transport_descriptor>
    </transport_descriptors>
    <participant profile_name="navkf_localhost_udp" is_default_profile="true">
      <rtps>
        <userTransports>
          <transport_id>navkf_udp_loopback</transport_id>
        </userTransports>
        <useBuiltinTransports>false</useBuiltinTransports>
        <builtin>
          <!-- a unicast locator and no multicast one: no multicast discovery -->
          <metatrafficUnicastLocatorList>
            <locator>
              <udpv4>
                <address>127.0.0.1</address>
              </udpv4>
            </locator>
          </metatrafficUnicastLocatorList>
          <initialPeersList>
            <locator>
              <udpv4>
                <address>127.0.0.1</address>
              </udpv4>
            </locator>
          </initialPeersList>
        </builtin>
        <defaultUnicastLocatorList>
          <locator>
            <udpv4>
              <address>127.0.0.1</address>
            </udpv4>
          </locator>
        </defaultUnicastLocatorList>
      </rtps>
    </participant>
  </profiles>
</dds>
