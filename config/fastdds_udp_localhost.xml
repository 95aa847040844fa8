<?xml version="1.0" encoding="UTF-8"?>
<!-- Fast DDS participant profile: this host only, over UDPv4, without the shared-memory
     transport. What rmw_fastrtps sets up itself for ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST
     (no multicast, discovery through the unicast ports of 127.0.0.1), minus shared
     memory, whose port check can hold a node's publishing for a third of a second when a
     new participant appears (README, "Using it with the ROS 2 tools"). The package's nodes
     load it themselves in that case (nodes/node_support.py); it only takes effect with
     ROS_AUTOMATIC_DISCOVERY_RANGE=SYSTEM_DEFAULT, since LOCALHOST replaces the transports.
     Its writer profile is the same as fastdds_writer_heartbeat.xml's. -->
<dds xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <profiles>
    <transport_descriptors>
      <transport_descriptor>
        <transport_id>eac_udpv4</transport_id>
        <type>UDPv4</type>
        <!-- as many participants on this host as rmw_fastrtps's LOCALHOST set-up reaches -->
        <maxInitialPeersRange>32</maxInitialPeersRange>
      </transport_descriptor>
    </transport_descriptors>
    <participant profile_name="eac_localhost_udpv4" is_default_profile="true">
      <rtps>
        <builtin>
          <!-- a unicast locator: no default multicast locator, nothing from other hosts -->
          <metatrafficUnicastLocatorList>
            <locator><udpv4/></locator>
          </metatrafficUnicastLocatorList>
          <initialPeersList>
            <locator><udpv4><address>127.0.0.1</address></udpv4></locator>
          </initialPeersList>
        </builtin>
        <userTransports>
          <transport_id>eac_udpv4</transport_id>
        </userTransports>
        <useBuiltinTransports>false</useBuiltinTransports>
      </rtps>
    </participant>
    <!-- reliable writers: a heartbeat every 0.1 s rather than Fast DDS's 3 s, so that a reader
         that missed a message has it resent within 0.1 s, and a node that stops (it waits
         for its subscribers' acknowledgements, nodes/publisher_flush.py) hears them
         within 0.1 s: a reader acknowledges in answer to a heartbeat -->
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
