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
      <entry value="4" name="COOP_FUNCTION_ABSTAIN"><description>The sender takes no part in this round (not ready, or its own function failed the checks every member applies to a teammate's): it has no pieces, and the team decides without it.</description></entry>
    </enum>
    <enum name="COOP_VOTE_STATUS">
      <description>What a member's vote in COOP_PEER says.</description>
      <entry value="0" name="COOP_VOTE_NONE"><description>No vote: the member has not yet every function of its round.</description></entry>
      <entry value="1" name="COOP_VOTE_OK"><description>A team-optimal Ts was found from the functions of the digest.</description></entry>
      <entry value="2" name="COOP_VOTE_INFEASIBLE"><description>No Ts satisfies every member's window: the team keeps flying its last agreed plan.</description></entry>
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
    <!-- 45002 (COOP_DECISION) and 45004 (COOP_ACK) are retired: votes travel in COOP_PEER and
         what a member holds replaces acknowledgements. Their ids are not reused. -->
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
      <field type="uint8_t[32]" name="members">Members of that round: bit (id % 8) of byte (id / 8) for system id id.</field>
      <field type="uint32_t" name="round_pending">Round being agreed now; equal to round when the team is settled.</field>
      <field type="uint8_t[32]" name="view">Teammates this daemon counts now (reachable by any path, in its roster, not left out; itself included): bit (id % 8) of byte (id / 8) for system id id.</field>
    </message>
    <message id="45001" name="COOP_FUNCTION">
      <description>One UAV's coordination function for one agreement round, broadcast by its daemon (component 191) on the team link and forwarded by teammates to members that lack it (COOP_PEER have); the transmitting system may so differ from sender. Piece p is phi_p(theta) = a[p] theta + b[p] / theta on theta_min[p] &lt;= theta &lt;= theta_max[p], theta being seconds after t0_unix_usec; the function is the lower envelope of its pieces. Every member, the sender included, decides from the values as they are on the wire. A function of more than 10 pieces is sent in chunks: chunk k carries pieces 10k .. 10k+9 (233 bytes of payload at most, under any radio's MTU).</description>
      <field type="uint64_t" name="t0_unix_usec" units="us">Time zero of the pieces on the vehicle clock (SYSTEM_TIME time_unix_usec): when the path starts.</field>
      <field type="uint64_t" name="ts_min_unix_usec" units="us">Earliest Ts this member accepts (COOP_TS_MIN after the mission start); 0 for none.</field>
      <field type="uint32_t" name="team_mission">Team mission the function belongs to.</field>
      <field type="uint32_t" name="round">Agreement round; rounds of one mission increase (RFC 1982 serial order), and a member publishes one function per round.</field>
      <field type="uint32_t" name="incarnation">The sender daemon's random number for this run (tells two daemons with one system id apart).</field>
      <field type="float" name="delta" units="s">The sender's window opens at Ts + delta (COOP_DELTA).</field>
      <field type="float" name="tau" units="s">Width of the sender's window (COOP_TAU): it must arrive in [Ts + delta, Ts + delta + tau].</field>
      <field type="float[10]" name="theta_min" units="s">Earliest arrival of each piece of this chunk, seconds after t0.</field>
      <field type="float[10]" name="theta_max" units="s">Latest arrival of each piece of this chunk, seconds after t0.</field>
      <field type="float[10]" name="a" units="1/s">Coefficient a of each piece ((1 - kappa) c_threat I / L).</field>
      <field type="float[10]" name="b" units="s">Coefficient b of each piece (kappa c_fuel L^2).</field>
      <field type="uint8_t" name="sender">System id of the member whose function this is.</field>
      <field type="uint8_t" name="count">Pieces in the whole function (all chunks).</field>
      <field type="uint8_t" name="chunk">Index of this chunk, from 0.</field>
      <field type="uint8_t" name="chunks">Chunks of the whole function (at least 1, also when count is 0).</field>
      <field type="uint8_t" name="flags" enum="COOP_FUNCTION_FLAGS" display="bitmask">What the function is.</field>
      <field type="uint8_t[32]" name="view">Members the sender counts in this round (Members as a 256-bit set: bit (id % 8) of byte (id / 8) for system id id (1-250)), itself included. A decision needs a function from every member of the view, all with the same view.</field>
    </message>
    <message id="45003" name="COOP_THREAT">
      <description>A pop-up threat report: exclusion circles that appeared in the sender's fence during a team mission, so every teammate plans around them too. Sent on the team link in chunks of 16 circles, three times by its sender, and forwarded once by every member the first time it hears each chunk.</description>
      <field type="uint32_t" name="team_mission">Team mission the report belongs to.</field>
      <field type="uint32_t" name="report">The sender's report number (increasing).</field>
      <field type="int32_t[16]" name="lat" units="degE7">Latitude of each circle's centre (WGS-84).</field>
      <field type="int32_t[16]" name="lon" units="degE7">Longitude of each circle's centre (WGS-84).</field>
      <field type="float[16]" name="radius" units="m">Radius of each circle: a keep-out no planned path enters.</field>
      <field type="uint8_t" name="count">Circles in the whole report.</field>
      <field type="uint8_t" name="chunk">Index of this chunk, from 0.</field>
      <field type="uint8_t" name="chunks">Chunks of the whole report.</field>
      <field type="uint8_t" name="sender">System id of the member that reported it.</field>
    </message>
    <message id="45005" name="COOP_PEER">
      <description>A daemon's team heartbeat on the team link, 4 times a second (10 while it lacks functions of its round): its state, what it holds of the round (so teammates forward what it lacks) and its vote. A member commits a round when the votes it has heard for its own decision (voted, merged from every teammate's equal vote) cover its view.</description>
      <field type="uint64_t" name="time_unix_usec" units="us">Its vehicle's clock when sent (0: unknown), so teammates notice clocks that disagree.</field>
      <field type="uint64_t" name="vote_ts_unix_usec" units="us">The Ts of its vote (0 when infeasible or none).</field>
      <field type="uint32_t" name="team_mission">Team mission it takes part in (0: none).</field>
      <field type="uint32_t" name="round">Its current round of that mission.</field>
      <field type="uint32_t" name="agreed_round">Round of the agreement it flies (0: none).</field>
      <field type="uint32_t" name="incarnation">Its daemon's random number for this run.</field>
      <field type="float" name="vote_cost">The team cost F(Ts) of its vote.</field>
      <field type="uint8_t" name="state" enum="COOP_PEER_STATE">Its part in the team.</field>
      <field type="uint8_t" name="vote_status" enum="COOP_VOTE_STATUS">Its vote on its current round.</field>
      <field type="uint8_t[32]" name="view">Members it counts in its current round (Members as a 256-bit set: bit (id % 8) of byte (id / 8) for system id id (1-250)).</field>
      <field type="uint8_t[32]" name="have">Members whose function of its current round it holds.</field>
      <field type="uint8_t[32]" name="voted">Members known to have voted as it did (same digest, Ts, cost and status), itself included.</field>
      <field type="uint8_t[32]" name="direct">Members it hears itself (not through others) now.</field>
      <field type="uint8_t[32]" name="duplicated">Members it has found sharing one system id between two daemons (first hand): every member leaves them out while they do.</field>
      <field type="uint8_t[16]" name="vote_digest">Digest of the functions its vote is on (see the README: team protocol).</field>
      <field type="uint8_t[16]" name="agreed_digest">Digest of the agreement it flies.</field>
    </message>
    <message id="45006" name="COOP_REACH">
      <description>Who is alive, by any path: with every heartbeat a member sends the last heartbeat count it knows of every system id, heard itself or from others' COOP_REACH. A member whose count has not moved for 2.5 s, first or second hand, is dropped by every member alike; a count is believed from others only when at most 40 beats ahead (so one forged frame cannot hold a ghost up for long).</description>
      <field type="uint8_t[250]" name="heard">Entry id-1 for system id id: 0 for never heard, else the last count (1-255, cycling, serial order) of its heartbeats known; the sender's own entry is its own count.</field>
    </message>
    <message id="45007" name="COOP_WANT">
      <description>Asks the team for the functions of an agreement a teammate flies and this member does not (it missed the commit): every member that flies it broadcasts them again, at most every 0.2 s.</description>
      <field type="uint32_t" name="team_mission">Team mission of the agreement.</field>
      <field type="uint32_t" name="round">Its round.</field>
      <field type="uint8_t[16]" name="digest">Its digest, as the teammate's COOP_PEER agreed_digest says.</field>
    </message>
  </messages>
</mavlink>
