<?xml version="1.0" encoding="UTF-8"?>
<!-- Fast DDS profile the package's nodes load with the default discovery range ("udp" in
     nodes/node_support.py, beside FASTDDS_BUILTIN_TRANSPORTS=UDPv4): only the reliable
     writers' times, everything else Fast DDS's defaults. A heartbeat every 0.1 s rather
     than every 3 s: a reader that missed a message has it resent within 0.1 s, and a node
     that stops (it waits for its subscribers' acknowledgements, nodes/publisher_flush.py)
     hears them within 0.1 s, since a reader acknowledges in answer to a heartbeat.
     fastdds_udp_localhost.xml has the same writer profile. -->
<dds xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <profiles>
    <data_writer profile_name="eac_reliable_writer" is_default_profile="true">
      <times>
        <heartbeatPeriod>
          <sec>0</sec>
          <nanosec>100000000</nanosec>
        </heartbeatPeriod>
      </times>
    </data_writer>
  </profiles>
</dds>
