//! What a member sends unasked: its heartbeat (COOP_PEER: state, holdings, vote; COOP_REACH:
//! the heartbeat counts it knows), the functions teammates it hears lack, and its threat
//! reports. Everything is a broadcast; a frame's traffic is bounded by the heartbeat rate,
//! whatever arrives.

use super::liveness::next_beat;
use super::*;
use cotiming_mav::dialect::cotiming::{
    COOP_PEER_DATA, COOP_REACH_DATA, COOP_THREAT_DATA, CoopVoteStatus,
};

impl Team {
    /// The round lacks functions of its view (so the heartbeat goes out faster).
    fn lacking(&self) -> bool {
        self.r.entered
            && !self.r.done
            && self
                .r
                .view
                .iter()
                .any(|i| !self.r.functions.contains_key(&i))
    }

    /// Members heard first hand now.
    pub(super) fn direct(&self, now: WallTime) -> Members {
        self.peers
            .iter()
            .filter(|(_, p)| now - p.last < SILENCE_S)
            .map(|(&id, _)| id)
            .collect()
    }

    pub(super) fn heartbeat(&mut self, now: WallTime, out: &mut Vec<Event>) {
        // A vote formed, grown or committed goes out at once (at most every MIN_BEAT_GAP_S):
        // votes travel in heartbeats, and a commit should not wait a whole period.
        let early = self.beat_soon && now - self.last_beat >= MIN_BEAT_GAP_S;
        if now < self.next_peer && !early {
            return;
        }
        self.beat_soon = false;
        self.last_beat = now;
        let period = if self.lacking() {
            LACKING_PERIOD_S
        } else {
            PEER_PERIOD_S
        };
        self.next_peer = now + period;
        self.my_beat = next_beat(self.my_beat);
        let (mut vote, mut voted) = match &self.r.own {
            Some((v, _)) if self.r.entered => (Some(*v), self.r.voted),
            _ => (None, Members::EMPTY),
        };
        let (mut mission, mut round) = (self.mission, self.round);
        if let Some(l) = &mut self.linger {
            if self.mission == 0 && l.beats > 0 {
                l.beats -= 1;
                (mission, round, vote, voted) = (l.mission, l.round, Some(l.vote), l.voted);
            } else {
                self.linger = None;
            }
        }
        let have: Members = self.r.functions.keys().copied().collect();
        let a = self.agreed.as_ref();
        out.push(Event::Send(
            Dest::All,
            MavMessage::COOP_PEER(COOP_PEER_DATA {
                time_unix_usec: self.vehicle_now(now).map_or(0, VehicleTime::unix_us),
                vote_ts_unix_usec: vote.map_or(0, |v| v.ts_us),
                team_mission: mission,
                round,
                agreed_round: a.map_or(0, |a| a.round),
                incarnation: self.incarnation,
                vote_cost: vote.map_or(0.0, |v| f32::from_bits(v.cost_bits)),
                state: self.state(),
                vote_status: vote.map_or(CoopVoteStatus::COOP_VOTE_NONE, |v| v.status()),
                view: self.view.bytes(),
                have: have.bytes(),
                voted: voted.bytes(),
                direct: self.direct(now).bytes(),
                duplicated: self.first_hand_duplicates(now).bytes(),
                vote_digest: vote.map_or([0; 16], |v| v.digest),
                agreed_digest: a.map_or([0; 16], |a| a.digest),
            }),
        ));
        let mut heard = [0u8; 250];
        heard[self.me as usize - 1] = self.my_beat;
        for (&id, b) in &self.beats {
            if now - b.moved < SILENCE_S && (1..=MAX_ID).contains(&id) {
                heard[id as usize - 1] = b.count;
            }
        }
        out.push(Event::Send(
            Dest::All,
            MavMessage::COOP_REACH(COOP_REACH_DATA { heard }),
        ));
    }

    /// Sends the functions of the round that teammates it hears lack (see the module's
    /// delivery rule).
    pub(super) fn send_lacking(&mut self, now: WallTime, out: &mut Vec<Event>) {
        if !self.r.entered {
            return;
        }
        let (mission, round) = (self.mission, self.round);
        let me = self.me;
        // Teammates heard first hand, in the round (or behind it), with what they hold.
        let hearers: Vec<(u8, Members, Members, bool)> = self
            .peers
            .iter()
            .filter(|(id, p)| {
                now - p.last < SILENCE_S && self.roster.contains(**id) && p.mission == mission
            })
            .filter(|(_, p)| p.round == round || after(round, p.round))
            .map(|(&id, p)| (id, p.have, p.direct, p.round == round))
            .collect();
        let holders_of = |z: u8| -> Members {
            let mut h: Members = hearers
                .iter()
                .filter(|(_, have, _, same)| *same && have.contains(z))
                .map(|(id, ..)| *id)
                .collect();
            h.insert(me);
            h
        };
        // Members of the view this member does not hear say nothing of what they lack:
        // until the round commits here, what it holds goes out every FALLBACK_S for them.
        let unseen = !self
            .r
            .view
            .minus(&self.direct(now))
            .minus(&Members::one(me))
            .is_empty()
            && !self.r.done;
        let ids: Vec<u8> = self.r.functions.keys().copied().collect();
        for z in ids {
            let last = self.r.sent.get(&z).copied();
            if last.is_some_and(|t| now - t < RESEND_S) {
                continue;
            }
            let holders = holders_of(z);
            let mut send = unseen && last.is_none_or(|t| now - t >= FALLBACK_S);
            for (y, have, direct, same) in &hearers {
                let lacks = !*same || !have.contains(z);
                if !lacks || *y == z {
                    self.r.lacking.remove(&(*y, z));
                    continue;
                }
                let since = *self.r.lacking.entry((*y, z)).or_insert(now);
                if !direct.contains(me) && *y != z {
                    // It does not hear this member: sending is of no use to it.
                    continue;
                }
                // Forwarders: when it does not hear the sender, the FORWARDERS lowest ids among
                // the holders it hears at once; the longer it lacks the function, the more of
                // them (FORWARDERS more every FALLBACK_S), so a lost frame is repaired without
                // every holder sending at once.
                let widen = ((now - since) / FALLBACK_S).floor().max(0.0) as usize;
                let k = if direct.contains(z) { 0 } else { FORWARDERS } + FORWARDERS * widen;
                if z == me {
                    send = true;
                } else if k > 0 {
                    let heard = holders.intersection(direct);
                    send |= heard.iter().take(k).any(|h| h == me) || heard.is_empty();
                }
            }
            if send && let Some(f) = self.r.functions.get(&z) {
                for c in f.chunks() {
                    out.push(Event::Send(Dest::All, MavMessage::COOP_FUNCTION(c)));
                }
                self.r.sent.insert(z, now);
            }
        }
        let live: BTreeSet<u8> = hearers.iter().map(|h| h.0).collect();
        self.r.lacking.retain(|(y, _), _| live.contains(y));
    }

    /// Reports exclusion circles to the team (a pop-up threat in this member's fence): each
    /// chunk now and [`THREAT_REPEATS`] - 1 times more; teammates forward each once.
    pub fn report_threats(&mut self, now: WallTime, circles: &[Circle], out: &mut Vec<Event>) {
        if circles.is_empty() || self.solo() {
            return;
        }
        self.report = next(self.report);
        for c in wire::threat_chunks(self.me, self.mission, self.report, circles) {
            self.threats_seen
                .insert((self.me, c.team_mission, c.report, c.chunk));
            let msg = MavMessage::COOP_THREAT(c);
            out.push(Event::Send(Dest::All, msg.clone()));
            self.repeats.push(Repeat {
                msg,
                left: THREAT_REPEATS - 1,
                next: now + RESEND_S,
            });
        }
        self.bound_threats();
    }

    pub(super) fn repeat_threats(&mut self, now: WallTime, out: &mut Vec<Event>) {
        for r in &mut self.repeats {
            if now >= r.next && r.left > 0 {
                r.left -= 1;
                r.next = now + RESEND_S;
                out.push(Event::Send(Dest::All, r.msg.clone()));
            }
        }
        self.repeats.retain(|r| r.left > 0);
    }

    /// A threat chunk from the team (first hand or forwarded): new ones are forwarded once
    /// and announced.
    pub(super) fn on_threat(&mut self, t: &COOP_THREAT_DATA, out: &mut Vec<Event>) {
        let from = t.sender;
        if from == self.me || !self.roster.contains(from) {
            return;
        }
        if !self
            .threats_seen
            .insert((from, t.team_mission, t.report, t.chunk))
        {
            return;
        }
        self.bound_threats();
        out.push(Event::Send(Dest::All, MavMessage::COOP_THREAT(t.clone())));
        let circles = wire::threat_circles(t);
        if !circles.is_empty() {
            out.push(Event::Threats { from, circles });
        }
    }

    /// Bounded: the lowest keys (a sender's oldest) are forgotten first; one of those
    /// arriving again is a repeat the flight recognises by its position.
    fn bound_threats(&mut self) {
        while self.threats_seen.len() > MAX_THREAT_CHUNKS_SEEN {
            self.threats_seen.pop_first();
        }
    }
}
