//! What a member does with each frame from the team link. `from` is the system that
//! transmitted it (a forwarder, perhaps); a function's or a report's own sender is in it.

use super::*;
use cotiming_mav::dialect::cotiming::{COOP_FUNCTION_DATA, COOP_PEER_DATA, COOP_REACH_DATA};

impl Team {
    /// A message from system `from` on the team link.
    pub fn receive(&mut self, now: WallTime, from: u8, msg: &MavMessage, out: &mut Vec<Event>) {
        if from == self.me {
            // This member's own broadcast come back, or another daemon with its id.
            if let MavMessage::COOP_PEER(p) = msg
                && p.incarnation != self.incarnation
            {
                self.own_id_elsewhere(now, out);
            }
            return;
        }
        if !self.roster.contains(from) {
            if self.strangers.insert(from) {
                out.push(Event::Note(format!(
                    "UAV {from} is on the team link but not in the team's members ({}): ignored",
                    self.roster
                )));
            }
            return;
        }
        let peer = self.peers.entry(from).or_insert(Peer {
            last: now,
            state: CoopPeerState::COOP_PEER_NOT_READY,
            mission: 0,
            round: 0,
            agreed_round: 0,
            agreed_digest: [0; 16],
            view: Members::EMPTY,
            have: Members::EMPTY,
            direct: Members::EMPTY,
            voted: Members::EMPTY,
            vote: None,
            incarnation: 0,
            before: None,
        });
        peer.last = now;
        match msg {
            MavMessage::COOP_PEER(p) => self.on_peer(now, from, p, out),
            MavMessage::COOP_REACH(r) => self.on_reach(now, from, r),
            MavMessage::COOP_FUNCTION(f) => self.on_function(now, f, out),
            MavMessage::COOP_THREAT(t) => self.on_threat(t, out),
            MavMessage::COOP_WANT(w) => self.on_want(now, w.team_mission, w.round, w.digest, out),
            _ => {}
        }
    }

    fn on_reach(&mut self, now: WallTime, from: u8, r: &COOP_REACH_DATA) {
        for (k, &count) in r.heard.iter().enumerate() {
            let id = k as u8 + 1;
            self.on_count(now, id, count, id == from);
        }
    }

    fn on_peer(&mut self, now: WallTime, from: u8, p: &COOP_PEER_DATA, out: &mut Vec<Event>) {
        let vote = Vote::from_wire(
            p.vote_status,
            p.vote_digest,
            p.vote_ts_unix_usec,
            p.vote_cost,
        );
        if let Some(peer) = self.peers.get_mut(&from) {
            if peer.incarnation == 0 {
                peer.incarnation = p.incarnation;
            }
            peer.state = p.state;
            peer.mission = p.team_mission;
            peer.round = p.round;
            peer.agreed_round = p.agreed_round;
            peer.agreed_digest = p.agreed_digest;
            peer.view = Members::from_bytes(p.view);
            peer.have = Members::from_bytes(p.have);
            peer.direct = Members::from_bytes(p.direct);
            peer.voted = Members::from_bytes(p.voted);
            peer.vote = vote;
        }
        self.on_incarnation(now, from, p.incarnation, out);
        for id in Members::from_bytes(p.duplicated).iter() {
            if self.roster.contains(id) {
                self.dup_reported.insert(id, now + SILENCE_S);
                self.say_duplicate(id, out);
            }
        }
        self.check_clock(now, from, p, out);
        self.check_view(now, out);
        if !self.standing(now, from) {
            return;
        }
        let active = matches!(
            p.state,
            CoopPeerState::COOP_PEER_ACTIVE | CoopPeerState::COOP_PEER_ARRIVED
        );
        if active && p.team_mission != self.mission && p.team_mission != 0 {
            self.follow_mission(now, from, p.team_mission, out);
        }
        self.join_when_ready(now, out);
        if p.team_mission == self.mission && self.mission != 0 {
            if self.resume_by.is_some() || self.r.entered {
                let behind = after(p.round, self.round) || !self.r.entered;
                if behind && p.round != 0 {
                    self.catch_up(now, from, p.team_mission, p.round, out);
                }
            }
            if let Some(v) = vote {
                let voted = Members::from_bytes(p.voted);
                self.on_vote(now, from, (p.team_mission, p.round), v, voted, out);
            }
            if p.agreed_round != 0 {
                self.teammate_agreed(
                    now,
                    from,
                    (p.team_mission, p.agreed_round, p.agreed_digest),
                    out,
                );
            }
        }
    }

    fn check_clock(&mut self, now: WallTime, from: u8, p: &COOP_PEER_DATA, out: &mut Vec<Event>) {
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
    }

    fn on_function(&mut self, now: WallTime, f: &COOP_FUNCTION_DATA, out: &mut Vec<Event>) {
        let sender = f.sender;
        if !self.roster.contains(sender) {
            return;
        }
        let wanted = self
            .wanted
            .as_ref()
            .is_some_and(|w| (w.mission, w.round) == (f.team_mission, f.round));
        if wanted {
            self.assemble_wanted(f, out);
        }
        if sender == self.me || self.duplicated(now, sender) {
            return;
        }
        if !self.catch_up(now, sender, f.team_mission, f.round, out) {
            return;
        }
        if self.r.functions.contains_key(&sender) {
            return;
        }
        let func = match wire::assemble(&mut self.r.assemblies, sender, f) {
            Ok(Some(func)) => func,
            Ok(None) => return,
            Err(e) => {
                // A chunk of another incarnation's function, say: begun again from the next.
                out.push(Event::Note(format!(
                    "UAV {sender}: coordination function chunk refused: {e}"
                )));
                return;
            }
        };
        if !func.abstains()
            && let Err(e) = func.plausible(self.vehicle_now(now).map(VehicleTime::secs))
        {
            out.push(Event::Note(format!(
                "team round {}: coordination function from UAV {sender} refused ({e}): \
                 waiting for a valid one",
                self.round
            )));
            return;
        }
        self.take_function(now, func, out);
    }

    fn assemble_wanted(&mut self, f: &COOP_FUNCTION_DATA, out: &mut Vec<Event>) {
        let Some(w) = &mut self.wanted else { return };
        if w.functions.contains_key(&f.sender) {
            return;
        }
        if let Ok(Some(func)) = wire::assemble(&mut w.assemblies, f.sender, f) {
            self.take_wanted(func, out);
        }
    }
}
