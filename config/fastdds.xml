<?xml version="1.0" encoding="UTF-8" ?>
<!--
  Fast DDS transport profile of the flexlink graph (rmw_fastrtps_cpp, the Jazzy default).

  `flexlink up`, sim.launch.py, the tests and the benches point FASTRTPS_DEFAULT_PROFILES_FILE
  here unless you set FASTRTPS_DEFAULT_PROFILES_FILE or FASTDDS_DEFAULT_PROFILES_FILE yourself
  (then yours is used and this file is not read); see docs/recording.md, "Known limits".

  The same transports as Fast DDS's built-in default (shared memory between processes of one
  host, UDPv4 otherwise), with a deeper shared-memory queue: a lockstep graph sends the recorder
  7-8 messages per tick, 15-20k messages/s. With Fast DDS's defaults (port queue 512 messages,
  segment 512 KB) a recorder that the machine deschedules for more than about 30-70 ms lost a
  block of ticks on every topic, before any reader queue. Measured with the recorder stopped
  (SIGSTOP) mid-episode in a lockstep graph (tests/record/test_recorder_stall.py): defaults lost
  166-305 ticks of a 0.15 s stall; this profile loses none of a 0.3 s stall and 140-210 of 0.6 s.

  Costs: each participant maps a 4 MB segment (was 512 KB) and each receive port holds 8192
  descriptors (its file in /dev/shm is about 200 KB, was 52 KB). Fast DDS sizes a port when it
  creates it and removes it when its last user closes it (after a crash, when another process
  finds it broken): mixing processes with and without this profile on one ROS domain can leave
  some ports at the default size.

  Discovery settings (ROS_AUTOMATIC_DISCOVERY_RANGE, ROS_STATIC_PEERS) are applied by the rmw on
  top of this profile and work as usual.
-->
<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <transport_descriptors>
    <transport_descriptor>
      <transport_id>flexlink_shm</transport_id>
      <type>SHM</type>
      <segment_size>4194304</segment_size>
      <port_queue_capacity>8192</port_queue_capacity>
    </transport_descriptor>
    <transport_descriptor>
      <transport_id>flexlink_udpv4</transport_id>
      <type>UDPv4</type>
    </transport_descriptor>
  </transport_descriptors>
  <participant profile_name="flexlink_participant" is_default_profile="true">
    <rtps>
      <userTransports>
        <transport_id>flexlink_shm</transport_id>
        <transport_id>flexlink_udpv4</transport_id>
      </userTransports>
      <useBuiltinTransports>false</useBuiltinTransports>
    </rtps>
  </participant>
</profiles>
