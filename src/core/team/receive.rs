//! What a member does with each message from the team link.

use super::*;

impl Team {
    /// A message from system `from` on the team link.
    pub fn receive(&mut self, now: WallTime, from: u8, msg: &MavMessage, out: &mut Vec<Event>) {
        if from == self.me {
            if self.strangers.insert(from) {
                out.push(Event::Note(format!(
                    "another daemon on the team link uses this UAV's system id {from}"
                )));
            }
            return;
        }
        if self.expected & bit(from) == 0 {
            if self.strangers.insert(from) {
                out.push(Event::Note(format!(
                    "UAV {from} is on the team link but not in COOP_TEAM ({}): ignored",
                    list(self.expected)
                )));
            }
            return;
        }
        let peer = self.peers.entry(from).or_insert(Peer {
            last: now,
            state: CoopPeerState::COOP_PEER_NOT_READY,
            mission: 0,
            round: 0,
        });
        peer.last = now;
        match msg {
            MavMessage::COOP_PEER(p) => self.on_peer(now, from, p, out),
            MavMessage::COOP_FUNCTION(f) => self.on_function(now, from, f, out),
            MavMessage::COOP_DECISION(d) => self.on_decision(now, from, d, out),
            MavMessage::COOP_ACK(a) => self.on_ack(from, a),
            MavMessage::COOP_THREAT(t) => self.on_threat(now, from, t, out),
            _ => {}
        }
    }

    /// Sends `m` to teammate `from` in answer to its frame, within its budget
    /// ([`ANSWERS_PER_S`], [`ANSWER_BURST`]); answers withheld are counted and said at most
    /// every [`WITHHELD_SAY_S`]. A withheld acknowledgement only makes a real teammate send
    /// its frame again.
    fn answer(&mut self, now: WallTime, from: u8, m: MavMessage, out: &mut Vec<Event>) {
        let b = self.answers.entry(from).or_insert(Budget {
            tokens: ANSWER_BURST,
            at: now,
            withheld: 0,
            said_at: WallTime::NEG_INFINITY,
        });
        b.tokens = (b.tokens + (now - b.at).max(0.0) * ANSWERS_PER_S).min(ANSWER_BURST);
        b.at = now;
        if b.tokens >= 1.0 {
            b.tokens -= 1.0;
            out.push(Event::Send(Dest::Member(from), m));
            return;
        }
        b.withheld += 1;
        let since = now - b.said_at;
        if since >= WITHHELD_SAY_S {
            let how_many = if since.is_finite() {
                format!("{} answers withheld in the last {since:.0} s", b.withheld)
            } else {
                format!("answering at most {ANSWERS_PER_S:.0} a second")
            };
            out.push(Event::Note(format!(
                "team link: UAV {from} sends more than {ANSWERS_PER_S:.0} frames a second that need an answer \
                 (a flood, or a teammate gone wrong): {how_many}"
            )));
            b.withheld = 0;
            b.said_at = now;
        }
    }

    fn on_peer(&mut self, now: WallTime, from: u8, p: &COOP_PEER_DATA, out: &mut Vec<Event>) {
        if let Some(peer) = self.peers.get_mut(&from) {
            peer.state = p.state;
            peer.mission = p.team_mission;
            peer.round = p.round;
        }
        if let (Some(mine), true) = (self.vehicle_now(now), p.time_unix_usec > 0) {
            let skew = VehicleTime::from_unix_us(p.time_unix_usec) - mine;
            if skew.abs() > CLOCK_SKEW_S {
                if self.skewed.insert(from) {
                    out.push(Event::Note(format!(
                        "UAV {from}'s clock is {:.1} s {} this UAV's: the team's times will not agree \
                         (fly a simulated team in one simulator; real vehicles on GPS time)",
                        skew.abs(),
                        if skew > 0.0 { "ahead of" } else { "behind" }
                    )));
                }
            } else {
                self.skewed.remove(&from);
            }
        }
        self.highest_mission = self.highest_mission.max(p.team_mission);
        let active = matches!(
            p.state,
            CoopPeerState::COOP_PEER_ACTIVE | CoopPeerState::COOP_PEER_ARRIVED
        );
        if active && self.ready && p.team_mission > self.mission {
            self.join(p.team_mission, from, out);
            self.round = p.round;
        }
        self.check_view(now, out);
    }

    /// Moves to `(mission, round)` when it is ahead of this member. `false`: stale.
    fn catch_up(
        &mut self,
        now: WallTime,
        from: u8,
        mission: u32,
        round: u32,
        out: &mut Vec<Event>,
    ) -> bool {
        self.highest_mission = self.highest_mission.max(mission);
        if mission > self.mission {
            if !self.ready {
                return false;
            }
            self.join(mission, from, out);
        }
        if mission < self.mission || round < self.round {
            return false;
        }
        if round > self.round || !self.r.entered {
            self.start_by = None;
            self.view = self.compute_view(now);
            self.enter(now, round, out);
        }
        true
    }

    fn on_function(
        &mut self,
        now: WallTime,
        from: u8,
        f: &COOP_FUNCTION_DATA,
        out: &mut Vec<Event>,
    ) {
        self.answer(
            now,
            from,
            ack(
                CoopAckKind::COOP_ACK_FUNCTION,
                from,
                f.team_mission,
                f.round,
                f.chunk,
            ),
            out,
        );
        if !self.catch_up(now, from, f.team_mission, f.round, out) {
            return;
        }
        if self.r.functions.contains_key(&from) {
            return;
        }
        let r = match self.r.assemblies.get_mut(&from) {
            Some(a) => a.add(f),
            None => Assembly::new(f).map(|a| {
                self.r.assemblies.insert(from, a);
            }),
        };
        if let Err(e) = r {
            out.push(Event::Note(format!(
                "UAV {from}: coordination function refused: {e}"
            )));
            return;
        }
        if let Some(func) = self.r.assemblies.get(&from).and_then(|a| a.function(from)) {
            self.r.assemblies.remove(&from);
            if let Err(e) = func.plausible(self.vehicle_now(now).map(VehicleTime::secs)) {
                out.push(Event::Note(format!(
                    "team round {}: coordination function from UAV {from} refused ({e}): \
                     waiting for a valid one",
                    self.round
                )));
                return;
            }
            self.r.functions.insert(from, func);
            self.try_decide(now, out);
        }
    }

    fn on_decision(
        &mut self,
        now: WallTime,
        from: u8,
        d: &COOP_DECISION_DATA,
        out: &mut Vec<Event>,
    ) {
        self.answer(
            now,
            from,
            ack(
                CoopAckKind::COOP_ACK_DECISION,
                from,
                d.team_mission,
                d.round,
                0,
            ),
            out,
        );
        if !self.catch_up(now, from, d.team_mission, d.round, out) {
            return;
        }
        self.r.decisions.insert(from, DecisionMsg::of(d));
        self.try_commit(now, out);
    }

    fn on_ack(&mut self, from: u8, a: &COOP_ACK_DATA) {
        if a.target_system != self.me {
            return;
        }
        let key = Key {
            kind: a.kind as u8,
            mission: a.team_mission,
            number: a.number,
            chunk: a.chunk,
        };
        for o in &mut self.outbox {
            if o.key == key {
                o.pending.remove(&from);
            }
        }
        self.outbox.retain(|o| !o.pending.is_empty());
    }

    fn on_threat(&mut self, now: WallTime, from: u8, t: &COOP_THREAT_DATA, out: &mut Vec<Event>) {
        self.answer(
            now,
            from,
            ack(
                CoopAckKind::COOP_ACK_THREAT,
                from,
                t.team_mission,
                t.report,
                t.chunk,
            ),
            out,
        );
        if self.threats_seen.insert((from, t.report, t.chunk)) {
            // Bounded: the lowest report numbers (a sender's oldest) are forgotten first; one
            // of those arriving again is a repeat the flight recognises by its position.
            while self.threats_seen.len() > MAX_THREAT_CHUNKS_SEEN {
                self.threats_seen.pop_first();
            }
            let circles = wire::threat_circles(t);
            if !circles.is_empty() {
                out.push(Event::Threats { from, circles });
            }
        }
    }
}
