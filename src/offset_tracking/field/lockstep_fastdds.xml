<?xml version="1.0" encoding="UTF-8" ?>
<!-- Fast DDS profile for the lock-step of offset-tracking-sim-robot and the tracking node (docs/ros2.md):
     reliable writers send a heartbeat every 1 ms and answer a negative acknowledgement at once, and
     readers acknowledge a heartbeat at once, so that Publisher.wait_for_all_acked returns as soon as
     the other process holds the sample (about 1 ms instead of a heartbeat period). Needed in both
     processes; the ROS QoS of each endpoint still applies. -->
<dds xmlns="http://www.eprosima.com">
  <profiles>
    <data_writer profile_name="offset_tracking_lockstep_writer" is_default_profile="true">
      <qos>
        <reliability><kind>RELIABLE</kind></reliability>
      </qos>
      <times>
        <heartbeat_period><sec>0</sec><nanosec>1000000</nanosec></heartbeat_period>
        <nack_response_delay><sec>0</sec><nanosec>0</nanosec></nack_response_delay>
      </times>
    </data_writer>
    <data_reader profile_name="offset_tracking_lockstep_reader" is_default_profile="true">
      <times>
        <heartbeat_response_delay><sec>0</sec><nanosec>0</nanosec></heartbeat_response_delay>
      </times>
    </data_reader>
  </profiles>
</dds>
