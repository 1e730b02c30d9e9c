<?xml version="1.0"?>
<!-- The cotiming MAVLink dialect: common.xml (which already carries ArduPilot's
     MAV_CMD_GUIDED_CHANGE_SPEED/ALTITUDE/HEADING, 43000-43002) plus the team messages of the
     cooperative-timing daemons in the private id range 45000-45099.
     Generated into Rust at build time by mavlink-bindgen (build.rs) and into Python by
     pymavlink's mavgen for the scripted tests. common.xml, standard.xml and minimal.xml are
     the MAVLink project's definitions as shipped with mavlink 0.21 (COPYING.mavlink). -->
<mavlink>
  <include>common.xml</include>
  <dialect>45</dialect>
  <messages>
  </messages>
</mavlink>
