<?xml version="1.0" encoding="UTF-8" ?>
<!--
  Fast DDS profile of zvshape_ros. The response writers of services wait up to 5 s (not
  Fast DDS's 100 ms) for a new client's response reader to be discovered before sending.
  Without it, the first answer to a client that called right after discovery is lost on a
  busy machine ("failed to send response (timeout): client will not receive response",
  rmw_fastrtps rmw_response.cpp; ros2/ros2#1253, rmw_fastrtps#556, #706, pull #704).

  rmw_fastrtps applies the publisher profile named "service" to the response writer of
  every service (PlanMove, Record, the ExecuteMove goal/cancel/result services and the
  parameter services). The wait ends as soon as the reader is matched, or at once when the
  client has gone.

  The participant profile shortens the discovery lease from Fast DDS's 20 s to 3 s
  (announced every second): a node killed with SIGKILL leaves the graph within 3 s instead
  of 20, so a client no longer sends its requests to a dead server while a restarted one
  is coming up. Announcements come from Fast DDS's own threads, not Python's, so a busy
  process keeps its lease. Where traffic goes is not changed: discovery range, domain and
  transports stay those of your ROS environment.

  The suite's node executables use this file when FASTRTPS_DEFAULT_PROFILES_FILE is not set;
  to combine it with a profile of your own, copy the <data_writer> element into yours.
-->
<dds xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <profiles>
    <participant profile_name="zvshape_participant" is_default_profile="true">
      <rtps>
        <builtin>
          <discovery_config>
            <leaseDuration><sec>3</sec><nanosec>0</nanosec></leaseDuration>
            <leaseAnnouncement><sec>1</sec><nanosec>0</nanosec></leaseAnnouncement>
          </discovery_config>
        </builtin>
        <sendSocketBufferSize>4194304</sendSocketBufferSize>
        <listenSocketBufferSize>4194304</listenSocketBufferSize>
      </rtps>
    </participant>
    <data_writer profile_name="zvshape_writer" is_default_profile="true">
      <times>
        <heartbeatPeriod><sec>0</sec><nanosec>100000000</nanosec></heartbeatPeriod>
      </times>
    </data_writer>
    <data_writer profile_name="service">
      <qos>
        <reliability>
          <kind>RELIABLE</kind>
          <max_blocking_time>
            <sec>5</sec>
            <nanosec>0</nanosec>
          </max_blocking_time>
        </reliability>
      </qos>
    </data_writer>
  </profiles>
</dds>
