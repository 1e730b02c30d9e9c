<?xml version="1.0"?>
<!-- The cotiming MAVLink dialect: ardupilotmega.xml (common.xml, which carries ArduPilot's
     MAV_CMD_GUIDED_CHANGE_SPEED/ALTITUDE/HEADING, 43000-43002, and ArduPilot's own messages
     such as WIND, 168, so that the daemon reads an ArduPilot autopilot's estimates and its
     tlog keeps every frame decodable) plus the team messages of the cooperative-timing
     daemons in the private id range 45000-45099.
     Generated into Rust at build time by mavlink-bindgen (build.rs) and into Python by
     pymavlink's mavgen for the scripted tests. ardupilotmega.xml and the files it includes
     (common, standard, minimal, uAvionix, icarous, loweheiser, cubepilot, csAirLink) are the
     MAVLink project's definitions as shipped with mavlink 0.21 (COPYING.mavlink). -->
<mavlink>
  <include>ardupilotmega.xml</include>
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
    <enum name="COOP_FUNCTION_FLAGS" bitmask="true">
      <description>What a published coordination function is.</description>
      <entry value="1" name="COOP_FUNCTION_FIXED"><description>The sender's arrival is fixed (it has arrived, or is too close to change its plan): its only piece is a single arrival time.</description></entry>
      <entry value="2" name="COOP_FUNCTION_NO_PATH"><description>The sender found no flyable path; the function has no pieces and the team cannot meet its timing with it.</description></entry>
    </enum>
    <enum name="COOP_DECISION_STATUS">
      <description>Outcome of the Coordination Manager on a complete set of functions.</description>
      <entry value="0" name="COOP_DECISION_OK"><description>A team-optimal Ts was found; the arrays hold every member's assignment.</description></entry>
      <entry value="1" name="COOP_DECISION_INFEASIBLE"><description>No Ts satisfies every member's window: the team keeps flying its last agreed plan.</description></entry>
    </enum>
    <enum name="COOP_ACK_KIND">
      <description>Which team message a COOP_ACK acknowledges.</description>
      <entry value="0" name="COOP_ACK_FUNCTION"><description>One chunk of a COOP_FUNCTION (number = round).</description></entry>
      <entry value="1" name="COOP_ACK_DECISION"><description>A COOP_DECISION (number = round, chunk 0).</description></entry>
      <entry value="2" name="COOP_ACK_THREAT"><description>One chunk of a COOP_THREAT report (number = report).</description></entry>
    </enum>
    <enum name="COOP_PEER_STATE">
      <description>A cotiming daemon's part in its team, as it tells its teammates.</description>
      <entry value="0" name="COOP_PEER_NOT_READY"><description>Cannot take part: no telemetry, mission or fence not downloaded, no usable target, or no absolute clock.</description></entry>
      <entry value="1" name="COOP_PEER_READY"><description>Ready to take part in a team mission; none started.</description></entry>
      <entry value="2" name="COOP_PEER_ACTIVE"><description>In the team mission named by team_mission.</description></entry>
      <entry value="3" name="COOP_PEER_ARRIVED"><description>In the team mission and arrived: its arrival is fixed.</description></entry>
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
      <extensions/>
      <field type="uint32_t" name="team_mission">Team mission number (0: none). Every member of one team mission has the same number.</field>
      <field type="uint32_t" name="round">Agreement round of the plan being flown (0 before any agreement).</field>
      <field type="uint32_t" name="members">Members of that round: bit i-1 set for system id i.</field>
      <field type="uint32_t" name="round_pending">Round being agreed now; equal to round when the team is settled.</field>
      <field type="uint32_t" name="view">Teammates this daemon hears and counts now (alive and ready, itself included): bit i-1 for system id i.</field>
    </message>
    <message id="45001" name="COOP_FUNCTION">
      <description>One UAV's coordination function for one agreement round, sent by its daemon (component 191) on the team link to every teammate, re-sent until each acknowledges it (COOP_ACK) or a newer round supersedes it. Piece p is phi_p(theta) = a[p] theta + b[p] / theta on theta_min[p] &lt;= theta &lt;= theta_max[p], theta being seconds after t0_unix_usec; the function is the lower envelope of its pieces. Every member, the sender included, decides from the values as they are on the wire. A function of more than 12 pieces is sent in chunks: chunk k carries pieces 12k .. 12k+11.</description>
      <field type="uint64_t" name="t0_unix_usec" units="us">Time zero of the pieces on the vehicle clock (SYSTEM_TIME time_unix_usec): when the path starts.</field>
      <field type="uint64_t" name="ts_min_unix_usec" units="us">Earliest Ts this member accepts (COOP_TS_MIN after the mission start); 0 for none.</field>
      <field type="uint32_t" name="team_mission">Team mission the function belongs to.</field>
      <field type="uint32_t" name="round">Agreement round; rounds of one mission increase, and a member publishes one function per round.</field>
      <field type="uint32_t" name="view">Members the sender counts in this round (bit i-1 for system id i, itself included). A decision needs every member's function, all with the same view.</field>
      <field type="float" name="delta" units="s">The sender's window opens at Ts + delta (COOP_DELTA).</field>
      <field type="float" name="tau" units="s">Width of the sender's window (COOP_TAU): it must arrive in [Ts + delta, Ts + delta + tau].</field>
      <field type="float[12]" name="theta_min" units="s">Earliest arrival of each piece of this chunk, seconds after t0.</field>
      <field type="float[12]" name="theta_max" units="s">Latest arrival of each piece of this chunk, seconds after t0.</field>
      <field type="float[12]" name="a" units="1/s">Coefficient a of each piece ((1 - kappa) c_threat I / L).</field>
      <field type="float[12]" name="b" units="s">Coefficient b of each piece (kappa c_fuel L^2).</field>
      <field type="uint8_t" name="count">Pieces in the whole function (all chunks).</field>
      <field type="uint8_t" name="chunk">Index of this chunk, from 0.</field>
      <field type="uint8_t" name="chunks">Chunks of the whole function (at least 1, also when count is 0).</field>
      <field type="uint8_t" name="flags" enum="COOP_FUNCTION_FLAGS" display="bitmask">What the function is.</field>
    </message>
    <message id="45002" name="COOP_DECISION">
      <description>The Coordination Manager's decision on one round, sent by every member on the team link once it holds the complete set of functions of the round (re-sent until acknowledged or superseded). A member flies the decision when every member's decision carries the same digest: they then computed it from the same functions, bit for bit. Arrays are in ascending system id over the members bitmask.</description>
      <field type="uint64_t" name="ts_unix_usec" units="us">The team's coordination variable Ts (opening of the first window) on the vehicle clock; 0 when infeasible.</field>
      <field type="uint32_t" name="team_mission">Team mission of the round.</field>
      <field type="uint32_t" name="round">The round decided.</field>
      <field type="uint32_t" name="members">Members of the round (bit i-1 for system id i).</field>
      <field type="float" name="cost">Team cost F(Ts), the sum of the members' costs.</field>
      <field type="float[24]" name="arrival" units="s">Each member's assigned arrival, seconds after Ts.</field>
      <field type="uint8_t[24]" name="piece">Each member's chosen piece (path) of its function.</field>
      <field type="uint8_t" name="status" enum="COOP_DECISION_STATUS">Whether the timing could be met.</field>
      <field type="uint8_t[16]" name="digest">First 16 bytes of SHA-256 over the round's functions as on the wire (see the README: team protocol).</field>
    </message>
    <message id="45003" name="COOP_THREAT">
      <description>A pop-up threat report: exclusion circles that appeared in the sender's fence during a team mission, so every teammate plans around them too. Sent on the team link in chunks of 16 circles, re-sent until acknowledged.</description>
      <field type="uint32_t" name="team_mission">Team mission the report belongs to.</field>
      <field type="uint32_t" name="report">The sender's report number (increasing).</field>
      <field type="int32_t[16]" name="lat" units="degE7">Latitude of each circle's centre (WGS-84).</field>
      <field type="int32_t[16]" name="lon" units="degE7">Longitude of each circle's centre (WGS-84).</field>
      <field type="float[16]" name="radius" units="m">Radius of each circle: a keep-out no planned path enters.</field>
      <field type="uint8_t" name="count">Circles in the whole report.</field>
      <field type="uint8_t" name="chunk">Index of this chunk, from 0.</field>
      <field type="uint8_t" name="chunks">Chunks of the whole report.</field>
    </message>
    <message id="45004" name="COOP_ACK">
      <description>Acknowledges a team message (a chunk of a function or threat report, or a decision) to its sender, so it stops re-sending it. Duplicates and stale rounds are acknowledged too.</description>
      <field type="uint32_t" name="team_mission">Team mission of the message acknowledged.</field>
      <field type="uint32_t" name="number">Its round (function, decision) or report number (threat).</field>
      <field type="uint8_t" name="target_system">System id of the sender of the acknowledged message.</field>
      <field type="uint8_t" name="kind" enum="COOP_ACK_KIND">Which message.</field>
      <field type="uint8_t" name="chunk">Which chunk (0 for a decision).</field>
    </message>
    <message id="45005" name="COOP_PEER">
      <description>A daemon's team heartbeat on the team link, 4 times a second: a member not heard for 2.5 s is dropped from the team and the rest re-agree without it.</description>
      <field type="uint32_t" name="team_mission">Team mission it takes part in (0: none).</field>
      <field type="uint32_t" name="round">Highest round of that mission it knows.</field>
      <field type="uint32_t" name="agreed_round">Round of the plan it flies (0: none).</field>
      <field type="uint32_t" name="view">Members it counts now (bit i-1 for system id i).</field>
      <field type="uint8_t" name="state" enum="COOP_PEER_STATE">Its part in the team.</field>
      <extensions/>
      <field type="uint64_t" name="time_unix_usec" units="us">Its vehicle's clock when sent (0: unknown), so teammates notice clocks that disagree.</field>
    </message>
  </messages>
</mavlink>
