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
  <enums>
    <enum name="COOP_STATE">
      <description>What a cotiming daemon is doing.</description>
      <entry value="0" name="COOP_STATE_IDLE"><description>No cooperative mission started.</description></entry>
      <entry value="1" name="COOP_STATE_PLANNING"><description>Started; the first plan is being made.</description></entry>
      <entry value="2" name="COOP_STATE_FLYING"><description>Tracking the plan in GUIDED.</description></entry>
      <entry value="3" name="COOP_STATE_ARRIVED"><description>Passed the target inside its acceptance radius.</description></entry>
      <entry value="4" name="COOP_STATE_MISSED"><description>The plan ended without reaching the target.</description></entry>
      <entry value="5" name="COOP_STATE_PAUSED"><description>Someone else changed the mode: not commanding.</description></entry>
    </enum>
  </enums>
  <messages>
    <message id="45000" name="COOP_STATUS">
      <description>A cotiming daemon's plan and tracking, sent by its component (191) at 1 Hz of vehicle time and on every change. Times are the vehicle's clock (SYSTEM_TIME).</description>
      <field type="uint64_t" name="t0_unix_usec" units="us">When the flown plan was made: its time zero (0 before any plan).</field>
      <field type="uint64_t" name="arrival_unix_usec" units="us">Planned arrival at the target.</field>
      <field type="uint64_t" name="ts_unix_usec" units="us">The coordination variable Ts of the plan (team window opening).</field>
      <field type="uint32_t" name="time_boot_ms" units="ms">Vehicle time of this report.</field>
      <field type="uint32_t" name="arrival_boot_ms" units="ms">Planned arrival in the vehicle's boot time.</field>
      <field type="float" name="speed" units="m/s">Ground speed of the plan.</field>
      <field type="float" name="length" units="m">Length of the planned path.</field>
      <field type="float" name="cost">Cost of the plan (threat and fuel).</field>
      <field type="float" name="along_track_error" units="m">Ahead (+) or behind (-) the reference.</field>
      <field type="float" name="cross_track_error" units="m">Right (+) or left (-) of the reference.</field>
      <field type="float" name="arrival_error" units="s">Measured minus planned arrival once arrived; NaN before.</field>
      <field type="uint16_t" name="plan_id">Increments with every new plan.</field>
      <field type="uint8_t" name="state" enum="COOP_STATE">What the daemon is doing.</field>
      <field type="uint8_t" name="path_index">Index of the flown path among the candidates (cost order).</field>
      <field type="uint8_t" name="candidates">Candidate paths in the coordination function.</field>
    </message>
  </messages>
</mavlink>
