<?xml version="1.0" encoding="UTF-8" ?>
<!--
  modalab QoS profiles for hosts and containers WITHOUT multicast (Docker bridge networks,
  cloud VPCs, separate network namespaces): every participant discovers the others through
  a Fast DDS Discovery Server instead of multicast Simple discovery. docs/deploy.md.

  Selected with MODALAB_QOS=/usr/local/share/modalab/qos/modalab-discovery-client.xml.
  The profile names are those of modalab.xml, and everything from the first data_writer
  profile on is a verbatim copy of it (tests/integration/discovery_server_test.sh checks
  that): only the transports and the discovery of "modalab_participant" differ.

  - Transport: UDPv4 only, 4 MiB socket buffers (the kernel caps them at
    net.core.rmem_max / wmem_max). No shared memory: it needs one /dev/shm for both
    ends, and containers each have their own (with network_mode: host, Fast DDS would
    take two containers for one host and try SHM between them in vain).
  - Discovery: CLIENT of two redundant servers, id 0 (GUID prefix
    44.53.00.5f.45.50.52.4f.53.49.4d.41, what `fast-discovery-server -i 0` uses) at
    172.28.77.10:11811 and id 1 (44.53.01...) at 172.28.77.11:11811, the fixed addresses
    of the `discovery` and `discovery-2` services in deploy/compose.yml. Each server
    learns of every participant from the participant itself, so either alone keeps the
    lab discovering when the other dies (tests/integration/netns_lab_test.sh kills one).
    With one server only, delete the second <RemoteServer> (a missing one costs a ping
    a second). For other servers, copy this file and change <address> and <port> (the
    integration tests do that with sed). Fast DDS
    2.9 also takes a host name there, but resolves it once, when the file is loaded,
    and refuses the whole file when it cannot: a fixed address depends neither on the
    server's container being up first nor on it keeping its address across restarts.
    ROS_DISCOVERY_SERVER does NOT override this: Fast DDS 2.9 applies that variable
    only to participants whose profile says SIMPLE discovery.
  - Domain ids do not separate participants that share a Discovery Server (Fast DDS 2.9
    matches a domain 51 client with a domain 52 one through it): use one server per lab
    (or per test), and partitions inside it.
  - "modalab_discovery_server" is the profile for fast-discovery-server itself (-x), so
    that the server too is UDPv4 only.
-->
<dds xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <profiles>
    <transport_descriptors>
      <transport_descriptor>
        <transport_id>modalab_udp</transport_id>
        <type>UDPv4</type>
        <sendBufferSize>4194304</sendBufferSize>
        <receiveBufferSize>4194304</receiveBufferSize>
      </transport_descriptor>
    </transport_descriptors>

    <participant profile_name="modalab_participant" is_default_profile="true">
      <rtps>
        <useBuiltinTransports>false</useBuiltinTransports>
        <userTransports>
          <transport_id>modalab_udp</transport_id>
        </userTransports>
        <builtin>
          <discovery_config>
            <discoveryProtocol>CLIENT</discoveryProtocol>
            <discoveryServersList>
              <RemoteServer prefix="44.53.00.5f.45.50.52.4f.53.49.4d.41">
                <metatrafficUnicastLocatorList>
                  <locator>
                    <udpv4>
                      <address>172.28.77.10</address>
                      <port>11811</port>
                    </udpv4>
                  </locator>
                </metatrafficUnicastLocatorList>
              </RemoteServer>
              <RemoteServer prefix="44.53.01.5f.45.50.52.4f.53.49.4d.41">
                <metatrafficUnicastLocatorList>
                  <locator>
                    <udpv4>
                      <address>172.28.77.11</address>
                      <port>11811</port>
                    </udpv4>
                  </locator>
                </metatrafficUnicastLocatorList>
              </RemoteServer>
            </discoveryServersList>
            <leaseDuration><sec>4</sec></leaseDuration>
            <leaseAnnouncement><sec>1</sec></leaseAnnouncement>
          </discovery_config>
        </builtin>
      </rtps>
    </participant>

    <!-- The Discovery Server itself, UDPv4 only (no shared-memory segments to leak):
           fast-discovery-server -i 0 -l ADDRESS -p PORT \
             -x modalab_discovery_server@/usr/local/share/modalab/qos/modalab-discovery-client.xml
         -i, -l and -p override what this profile would set. -->
    <participant profile_name="modalab_discovery_server">
      <rtps>
        <useBuiltinTransports>false</useBuiltinTransports>
        <userTransports>
          <transport_id>modalab_udp</transport_id>
        </userTransports>
        <builtin>
          <discovery_config>
            <discoveryProtocol>SERVER</discoveryProtocol>
            <leaseDuration><sec>4</sec></leaseDuration>
            <leaseAnnouncement><sec>1</sec></leaseAnnouncement>
          </discovery_config>
        </builtin>
      </rtps>
    </participant>

    <!-- Sample blocks: nothing may be lost. The writer keeps what is not yet acknowledged
         by DDS; the acquisition client keeps what is not yet acknowledged as stored. -->
    <data_writer profile_name="samples_writer">
      <topic>
        <historyQos><kind>KEEP_ALL</kind></historyQos>
        <resourceLimitsQos>
          <max_samples>256</max_samples>
          <max_instances>1</max_instances>
          <max_samples_per_instance>256</max_samples_per_instance>
        </resourceLimitsQos>
      </topic>
      <qos>
        <reliability><kind>RELIABLE</kind><max_blocking_time><sec>1</sec></max_blocking_time></reliability>
        <durability><kind>VOLATILE</kind></durability>
        <publishMode><kind>ASYNCHRONOUS</kind></publishMode>
      </qos>
      <historyMemoryPolicy>PREALLOCATED_WITH_REALLOC</historyMemoryPolicy>
    </data_writer>
    <data_reader profile_name="samples_reader">
      <topic>
        <historyQos><kind>KEEP_ALL</kind></historyQos>
        <resourceLimitsQos>
          <max_samples>1024</max_samples>
          <max_instances>1</max_instances>
          <max_samples_per_instance>1024</max_samples_per_instance>
        </resourceLimitsQos>
      </topic>
      <qos>
        <reliability><kind>RELIABLE</kind></reliability>
        <durability><kind>VOLATILE</kind></durability>
      </qos>
      <historyMemoryPolicy>PREALLOCATED_WITH_REALLOC</historyMemoryPolicy>
    </data_reader>

    <!-- Descriptions (runs, channels, acks, status, results): the latest per instance,
         kept for readers that join late. A 0.5 s heartbeat (Fast DDS' default is 3 s)
         gets them to a late reader, also a Cyclone DDS one, within half a second. -->
    <data_writer profile_name="state_writer">
      <topic>
        <historyQos><kind>KEEP_LAST</kind><depth>1</depth></historyQos>
        <resourceLimitsQos>
          <max_samples>100000</max_samples>
          <max_instances>100000</max_instances>
          <max_samples_per_instance>1</max_samples_per_instance>
        </resourceLimitsQos>
      </topic>
      <qos>
        <reliability><kind>RELIABLE</kind></reliability>
        <durability><kind>TRANSIENT_LOCAL</kind></durability>
      </qos>
      <times><heartbeatPeriod><sec>0</sec><nanosec>500000000</nanosec></heartbeatPeriod></times>
      <historyMemoryPolicy>PREALLOCATED_WITH_REALLOC</historyMemoryPolicy>
    </data_writer>
    <data_reader profile_name="state_reader">
      <topic>
        <historyQos><kind>KEEP_LAST</kind><depth>1</depth></historyQos>
        <resourceLimitsQos>
          <max_samples>100000</max_samples>
          <max_instances>100000</max_instances>
          <max_samples_per_instance>1</max_samples_per_instance>
        </resourceLimitsQos>
      </topic>
      <qos>
        <reliability><kind>RELIABLE</kind></reliability>
        <durability><kind>TRANSIENT_LOCAL</kind></durability>
      </qos>
      <historyMemoryPolicy>PREALLOCATED_WITH_REALLOC</historyMemoryPolicy>
    </data_reader>

    <!-- Requests, progress and replies: reliable, a few kept for late matching. -->
    <data_writer profile_name="request_writer">
      <topic><historyQos><kind>KEEP_LAST</kind><depth>64</depth></historyQos></topic>
      <qos>
        <reliability><kind>RELIABLE</kind></reliability>
        <durability><kind>TRANSIENT_LOCAL</kind></durability>
      </qos>
      <times><heartbeatPeriod><sec>0</sec><nanosec>500000000</nanosec></heartbeatPeriod></times>
      <historyMemoryPolicy>PREALLOCATED_WITH_REALLOC</historyMemoryPolicy>
    </data_writer>
    <data_reader profile_name="request_reader">
      <topic><historyQos><kind>KEEP_LAST</kind><depth>64</depth></historyQos></topic>
      <qos>
        <reliability><kind>RELIABLE</kind></reliability>
        <durability><kind>TRANSIENT_LOCAL</kind></durability>
      </qos>
      <historyMemoryPolicy>PREALLOCATED_WITH_REALLOC</historyMemoryPolicy>
    </data_reader>

    <!-- Bulk data of a reply (a stored run served to an export or a remote analysis). -->
    <data_writer profile_name="bulk_writer">
      <topic>
        <historyQos><kind>KEEP_ALL</kind></historyQos>
        <resourceLimitsQos>
          <max_samples>128</max_samples>
          <max_instances>1</max_instances>
          <max_samples_per_instance>128</max_samples_per_instance>
        </resourceLimitsQos>
      </topic>
      <qos>
        <reliability><kind>RELIABLE</kind><max_blocking_time><sec>5</sec></max_blocking_time></reliability>
        <durability><kind>VOLATILE</kind></durability>
        <publishMode><kind>ASYNCHRONOUS</kind></publishMode>
      </qos>
      <!-- A writer whose 128 samples are all unacknowledged blocks until the reader's
           ACKNACK, which the reader sends on a heartbeat: at Fast DDS' 3 s default a reply
           of thousands of chunks stalled seconds at a time (measured: a 118 MB export in
           10.9-26.3 s; with 50 ms, 3.8-4.0 s, and 10 ms is no faster). -->
      <times><heartbeatPeriod><sec>0</sec><nanosec>50000000</nanosec></heartbeatPeriod></times>
      <historyMemoryPolicy>PREALLOCATED_WITH_REALLOC</historyMemoryPolicy>
    </data_writer>
    <data_reader profile_name="bulk_reader">
      <topic>
        <historyQos><kind>KEEP_ALL</kind></historyQos>
        <resourceLimitsQos>
          <max_samples>1024</max_samples>
          <max_instances>1</max_instances>
          <max_samples_per_instance>1024</max_samples_per_instance>
        </resourceLimitsQos>
      </topic>
      <qos>
        <reliability><kind>RELIABLE</kind></reliability>
        <durability><kind>VOLATILE</kind></durability>
      </qos>
      <historyMemoryPolicy>PREALLOCATED_WITH_REALLOC</historyMemoryPolicy>
    </data_reader>
  </profiles>
</dds>
