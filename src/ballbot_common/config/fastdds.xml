<?xml version="1.0" encoding="UTF-8"?>
<!--
  The Fast DDS participant profile for the one-process-per-node layout
  (ballbot_common.fastdds_profile; the fault benches and tests start their graphs with it).

  Fast DDS's default transports (shared memory, then UDPv4), with one change: the shared-memory
  port health check times out after 50 ms instead of 1000 ms. When a participant joins the graph,
  each process that opens its shared-memory port checks the port's listeners and, meanwhile, every
  publish of that process through shared memory waits, for a third of the timeout: 333 ms by
  default, 66 control periods at 200 Hz, long enough for hw_sim's 50 ms watchdog to cut the motors
  when the waiting process is in the balance loop. With 50 ms the wait is 17 ms for a port whose
  listener answers, 50 ms at most. The cost: a listener that does not answer within 50 ms has its
  port recreated, losing what was in flight.

  Use: export FASTRTPS_DEFAULT_PROFILES_FILE=<this file> before starting the nodes.
-->
<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <transport_descriptors>
    <transport_descriptor>
      <transport_id>ballbot_shm</transport_id>
      <type>SHM</type>
      <healthy_check_timeout_ms>50</healthy_check_timeout_ms>
    </transport_descriptor>
    <transport_descriptor>
      <transport_id>ballbot_udpv4</transport_id>
      <type>UDPv4</type>
    </transport_descriptor>
  </transport_descriptors>
  <participant profile_name="ballbot_participant" is_default_profile="true">
    <rtps>
      <userTransports>
        <transport_id>ballbot_shm</transport_id>
        <transport_id>ballbot_udpv4</transport_id>
      </userTransports>
      <useBuiltinTransports>false</useBuiltinTransports>
    </rtps>
  </participant>
</profiles>
