<?xml version="1.0" encoding="UTF-8"?>
<!--
  CycloneDDS configuration that keeps DDS on this machine: the loopback interface only,
  multicast off, and unicast discovery of peers on 127.0.0.1. vkctask's tests set it
  (CYCLONEDDS_URI), and `vkc serve` / `vkc robot-sim` use it unless CYCLONEDDS_URI is set.

  To talk to a robot, copy this file, put the robot network's interface in NetworkInterface
  (or remove <Interfaces> to let CycloneDDS choose), list the robot's address as a Peer or
  turn multicast back on, and point CYCLONEDDS_URI at your copy (see docs/robot.md).
-->
<CycloneDDS xmlns="https://cdds.io/config">
  <Domain Id="any">
    <General>
      <Interfaces>
        <NetworkInterface address="127.0.0.1"/>
      </Interfaces>
      <AllowMulticast>false</AllowMulticast>
    </General>
    <Discovery>
      <ParticipantIndex>auto</ParticipantIndex>
      <MaxAutoParticipantIndex>32</MaxAutoParticipantIndex>
      <Peers>
        <Peer address="127.0.0.1"/>
      </Peers>
    </Discovery>
  </Domain>
</CycloneDDS>
