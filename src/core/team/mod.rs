//! The team: every UAV's daemon agrees with its teammates on one coordination variable `Ts`
//! (the paper's figure 2), as a pure state machine. Time (the wall clock, seconds) and
//! deliveries are passed in; messages to send and what happened come out as [`Event`]s.
//!
//! **Rounds.** A team mission is a number shared by its members (the first member to start
//! it picks one above any it has seen; the others join when they hear of it). Agreement
//! happens in rounds, numbered upwards within the mission; a new round starts when the mission
//! starts and whenever any member's world, parameters or membership change. On entering a
//! round a member fixes its *view* (the members it hears, ready, in its `COOP_TEAM`), plans from
//! where it will be, and publishes its coordination function with that view. A member
//! *decides* when it holds a function from every member of its view, all published with the
//! same view: it runs the CM on those functions as decoded from the wire and announces the
//! decision with a digest of them. It *commits* (flies the decision) when every member of the
//! view has announced the same digest. Rounds below the current one are stale and ignored; a
//! message from a higher round pulls a member up to it. Until a round commits, every member
//! keeps flying the last agreed plan.
//!
//! **Membership.** Teammates send COOP_PEER four times a second; one silent for
//! [`SILENCE_S`] is dropped and, in a mission, the rest re-agree without it. One that comes
//! back (or becomes ready) is counted again, which starts the next round with it.
//!
//! **Delivery.** Functions, decisions and threat reports are re-sent every [`RESEND_S`] to each
//! member that has not acknowledged them (COOP_ACK), until acknowledged or superseded by a
//! newer round; duplicates are acknowledged and otherwise ignored.

mod offline;
mod receive;
pub mod wire;

pub use offline::agree_offline;

use std::collections::{BTreeMap, BTreeSet};

use crate::cf::Piece;
use crate::cm::{Assignment, CmError, Decision};
use crate::time::{VehicleTime, WallTime};
use cotiming_mav::dialect::cotiming::{
    COOP_ACK_DATA, COOP_DECISION_DATA, COOP_FUNCTION_DATA, COOP_PEER_DATA, COOP_THREAT_DATA,
    CoopAckKind, CoopPeerState, MavMessage,
};
use wire::{Assembly, Circle, DecisionMsg, Function, bit, ids};

/// A member not heard for this long (wall s) is dropped from the team: one silent for 3 s
/// always is, and the rest have re-agreed without it by then (ten heartbeats missed in a row,
/// about 6e-6 at 30% loss).
pub const SILENCE_S: f64 = 2.5;
/// Unacknowledged messages are re-sent this often (wall s).
pub const RESEND_S: f64 = 0.2;
/// COOP_PEER, the team heartbeat, goes out this often (wall s).
pub const PEER_PERIOD_S: f64 = 0.25;
/// A round that has not decided after this long (wall s) is reported as stuck, once.
pub const STUCK_S: f64 = 5.0;
/// Teammates whose vehicle clocks differ by more than this (s) are warned about: the team's
/// times would not mean the same to them.
pub const CLOCK_SKEW_S: f64 = 2.0;
/// A mission's first round waits this long at most (wall s) for teammates that are heard but
/// not ready yet (still downloading their mission, say), so they plan in it from the start.
pub const START_WAIT_S: f64 = 2.0;
/// Threat report chunks remembered to answer repeats without re-announcing them: (sender,
/// report, chunk). Bounded, so that a stream of reports cannot grow the team's memory.
pub const MAX_THREAT_CHUNKS_SEEN: usize = 1024;

/// Where a team message goes.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Dest {
    /// Every teammate (and every configured peer address).
    All,
    /// One teammate.
    Member(u8),
}

/// A member's own contribution to a round, exact (it is quantised for the wire here).
#[derive(Debug, Clone, PartialEq)]
pub struct Offer {
    /// Time zero of the pieces (vehicle clock, unix us).
    pub t0_us: u64,
    /// Earliest Ts this member accepts (unix us), 0 for none.
    pub ts_min_us: u64,
    pub delta: f32,
    pub tau: f32,
    /// COOP_FUNCTION_FLAGS bits.
    pub flags: u8,
    pub pieces: Vec<Piece>,
}

impl Offer {
    /// A member's contribution to a round (step 1's output as published): its pieces with
    /// their time zero `t0` (absolute s; microseconds on the wire), its window and the earliest
    /// Ts it accepts.
    pub fn new(
        pieces: &[Piece],
        t0: VehicleTime,
        ts_min: Option<VehicleTime>,
        delta: f32,
        tau: f32,
    ) -> Offer {
        Offer {
            t0_us: t0.unix_us(),
            ts_min_us: ts_min.map_or(0, |t| t.unix_us().max(1)),
            delta,
            tau,
            flags: 0,
            pieces: pieces.to_vec(),
        }
    }
}

/// A committed round: the decision every member of it computed from the same functions.
#[derive(Debug, Clone, PartialEq)]
pub struct Agreement {
    pub mission: u32,
    pub round: u32,
    pub members: u32,
    pub digest: [u8; 16],
    pub decision: Decision,
    /// The functions it was computed from, as decoded, ascending sender.
    pub functions: Vec<Function>,
}

impl Agreement {
    /// What the decision asks of member `id`.
    pub fn assignment(&self, id: u8) -> Option<&Assignment> {
        self.decision.members.iter().find(|a| a.id == id as u32)
    }

    pub fn function(&self, id: u8) -> Option<&Function> {
        self.functions.iter().find(|f| f.sender == id)
    }
}

/// What happened, and what to do.
#[derive(Debug, Clone, PartialEq)]
pub enum Event {
    Send(Dest, MavMessage),
    /// Plan from where the aircraft will be and [`Team::publish`] the function for this round.
    NeedFunction {
        mission: u32,
        round: u32,
    },
    /// A teammate is in a team mission this member was not in: it now is too.
    Joined {
        mission: u32,
        by: u8,
    },
    /// A round began (`view`: the members counted in it).
    Round {
        mission: u32,
        round: u32,
        view: u32,
    },
    /// Every member of the round announced the same decision: fly it.
    Agreed(Agreement),
    /// The round's functions admit no timing (the same verdict at every member).
    Failed {
        mission: u32,
        round: u32,
        members: u32,
        error: CmError,
    },
    /// A member was dropped (silent, or no longer ready).
    Lost(u8),
    /// A member is heard (again), ready.
    Back(u8),
    /// Exclusion circles a teammate reports (a pop-up threat in its fence).
    Threats {
        from: u8,
        circles: Vec<Circle>,
    },
    /// Something the operator should know (a stuck round, a misconfigured teammate).
    Note(String),
}

#[derive(Debug, Clone, Copy, PartialEq)]
struct Peer {
    last: WallTime,
    state: CoopPeerState,
    mission: u32,
    round: u32,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
struct Key {
    kind: u8,
    mission: u32,
    number: u32,
    chunk: u8,
}

#[derive(Debug, Clone)]
struct Outgoing {
    key: Key,
    msg: MavMessage,
    pending: BTreeSet<u8>,
    next: WallTime,
}

/// The current round's collections.
#[derive(Debug, Clone, Default)]
struct RoundState {
    /// Entered: the view is fixed and this member takes part (otherwise the number is only
    /// known, from a teammate's heartbeat).
    entered: bool,
    view: u32,
    started: WallTime,
    published: bool,
    assemblies: BTreeMap<u8, Assembly>,
    functions: BTreeMap<u8, Function>,
    own: Option<(DecisionMsg, Result<Decision, CmError>)>,
    decisions: BTreeMap<u8, DecisionMsg>,
    stuck_said: bool,
    done: bool,
}

/// One member's side of the agreement.
#[derive(Debug, Clone)]
pub struct Team {
    me: u8,
    expected: u32,
    ready: bool,
    arrived: bool,
    mission: u32,
    round: u32,
    highest_mission: u32,
    r: RoundState,
    peers: BTreeMap<u8, Peer>,
    view: u32,
    agreed: Option<Agreement>,
    outbox: Vec<Outgoing>,
    next_peer: WallTime,
    report: u32,
    threats_seen: BTreeSet<(u8, u32, u8)>,
    strangers: BTreeSet<u8>,
    /// A mission started here whose first round waits for teammates until then (wall s).
    start_by: Option<WallTime>,
    /// This vehicle's clock, as last read.
    clock: Option<Reading>,
    /// Teammates whose clock disagreement has been said.
    skewed: BTreeSet<u8>,
    /// Per teammate, what is left of its answers' budget.
    answers: BTreeMap<u8, Budget>,
}

/// Acknowledgements a teammate's frames earn, a second, and in a burst: a member's round is
/// a few chunks resent every [`RESEND_S`], far below this; a flood of forged frames (on an
/// unsigned team) or a teammate gone wrong would otherwise get one answer per frame.
pub const ANSWERS_PER_S: f64 = 50.0;
pub const ANSWER_BURST: f64 = 100.0;
/// How often answers withheld are said, at most (wall s).
pub const WITHHELD_SAY_S: f64 = 10.0;

/// A token bucket of answers to one teammate.
#[derive(Debug, Clone, Copy)]
struct Budget {
    tokens: f64,
    at: WallTime,
    /// Answers withheld since it was last said, and when that was.
    withheld: u64,
    said_at: WallTime,
}

/// The vehicle's clock read at a wall time, and its rate.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Reading {
    vehicle: VehicleTime,
    wall: WallTime,
    /// Vehicle seconds per wall second.
    rate: f64,
}

fn ack(kind: CoopAckKind, to: u8, mission: u32, number: u32, chunk: u8) -> MavMessage {
    MavMessage::COOP_ACK(COOP_ACK_DATA {
        team_mission: mission,
        number,
        target_system: to,
        kind,
        chunk,
    })
}

/// Member ids in `mask`, for messages.
pub fn list(mask: u32) -> String {
    let v: Vec<String> = ids(mask).map(|i| i.to_string()).collect();
    if v.is_empty() {
        "none".into()
    } else {
        v.join(",")
    }
}

impl Team {
    /// Member `me` of the team `members` (bit i-1 for system id i; `me` is always a member).
    pub fn new(me: u8, members: u32) -> Team {
        Team {
            me,
            expected: members | bit(me),
            ready: false,
            arrived: false,
            mission: 0,
            round: 0,
            highest_mission: 0,
            r: RoundState::default(),
            peers: BTreeMap::new(),
            view: 0,
            agreed: None,
            outbox: Vec::new(),
            next_peer: WallTime::NEG_INFINITY,
            report: 0,
            threats_seen: BTreeSet::new(),
            strangers: BTreeSet::new(),
            start_by: None,
            clock: None,
            skewed: BTreeSet::new(),
            answers: BTreeMap::new(),
        }
    }

    /// The vehicle's clock (absolute s) read at wall time `wall`, running at `rate` vehicle
    /// seconds per wall second: sent in COOP_PEER so teammates can compare clocks.
    pub fn set_clock(&mut self, vehicle: VehicleTime, wall: WallTime, rate: f64) {
        self.clock = Some(Reading {
            vehicle,
            wall,
            rate,
        });
    }

    /// The vehicle's clock now, extrapolated from the last reading.
    fn vehicle_now(&self, wall: WallTime) -> Option<VehicleTime> {
        self.clock
            .map(|c| c.vehicle + (wall - c.wall).max(0.0) * c.rate)
    }

    pub fn me(&self) -> u8 {
        self.me
    }

    /// The team mission (0: none) and the current round.
    pub fn mission(&self) -> u32 {
        self.mission
    }

    pub fn round(&self) -> u32 {
        self.round
    }

    /// The members counted now (alive, ready, in COOP_TEAM).
    pub fn view(&self) -> u32 {
        self.view
    }

    pub fn expected(&self) -> u32 {
        self.expected
    }

    /// A team of one needs no link.
    pub fn solo(&self) -> bool {
        self.expected == bit(self.me)
    }

    /// The last committed round.
    pub fn agreed(&self) -> Option<&Agreement> {
        self.agreed.as_ref()
    }

    /// The round in progress is settled (decided and committed, or failed).
    pub fn settled(&self) -> bool {
        self.r.done
    }

    /// Changes the membership (COOP_TEAM); takes effect at the next view check.
    pub fn set_members(&mut self, members: u32) {
        self.expected = members | bit(self.me);
    }

    /// Whether this member can take part (telemetry, mission, fence, clock).
    pub fn set_ready(&mut self, ready: bool) {
        self.ready = ready;
    }

    /// Its arrival is behind it: teammates see it as arrived.
    pub fn set_arrived(&mut self, arrived: bool) {
        self.arrived = arrived;
    }

    fn state(&self) -> CoopPeerState {
        match (self.ready, self.mission != 0, self.arrived) {
            (false, _, _) => CoopPeerState::COOP_PEER_NOT_READY,
            (true, false, _) => CoopPeerState::COOP_PEER_READY,
            (true, true, false) => CoopPeerState::COOP_PEER_ACTIVE,
            (true, true, true) => CoopPeerState::COOP_PEER_ARRIVED,
        }
    }

    fn compute_view(&self, now: WallTime) -> u32 {
        let mut v = if self.ready { bit(self.me) } else { 0 };
        for (&id, p) in &self.peers {
            if self.expected & bit(id) != 0
                && now - p.last < SILENCE_S
                && p.state != CoopPeerState::COOP_PEER_NOT_READY
            {
                v |= bit(id);
            }
        }
        v
    }

    /// MISSION_START: starts a team mission, or does nothing when one is in progress (a
    /// repeated start is idempotent). `true` when a mission was started.
    pub fn start_mission(&mut self, now: WallTime, out: &mut Vec<Event>) -> bool {
        if self.mission != 0 && !self.arrived {
            return false;
        }
        self.mission = self.highest_mission.max(self.mission) + 1;
        self.highest_mission = self.mission;
        self.round = 0;
        self.r = RoundState::default();
        self.agreed = None;
        self.arrived = false;
        self.start_by = Some(now + START_WAIT_S);
        self.begin_when_ready(now, out);
        true
    }

    /// The first round of a mission started here begins once every teammate heard is ready,
    /// or at `start_by`.
    fn begin_when_ready(&mut self, now: WallTime, out: &mut Vec<Event>) {
        let Some(by) = self.start_by else { return };
        let heard = (self.alive_mask(now) & self.expected) | bit(self.me);
        let view = self.compute_view(now);
        if view == heard || now >= by {
            self.start_by = None;
            self.view = view;
            self.enter(now, 1, out);
        }
    }

    /// After a restart with a mission in flight: back in mission `mission` (a new number when
    /// the state file has none), at round `round`, without entering a round; teammates count
    /// this member again and the next round includes it.
    pub fn resume(&mut self, mission: u32, round: u32) {
        let mission = if mission == 0 {
            self.highest_mission + 1
        } else {
            mission
        };
        if mission < self.mission {
            return;
        }
        self.mission = mission;
        self.highest_mission = self.highest_mission.max(mission);
        self.round = round;
        self.r = RoundState::default();
        self.arrived = false;
    }

    /// Leaves the team mission (stopped by the operator): no more rounds until the next.
    pub fn leave(&mut self) {
        self.start_by = None;
        self.mission = 0;
        self.round = 0;
        self.r = RoundState::default();
        self.agreed = None;
        self.arrived = false;
        self.outbox
            .retain(|o| o.key.kind == CoopAckKind::COOP_ACK_THREAT as u8);
    }

    /// Starts a new round of the mission in progress (the world, the parameters or this
    /// member's progress changed). Nothing outside a mission.
    pub fn new_round(&mut self, now: WallTime, out: &mut Vec<Event>) {
        if self.mission == 0 {
            return;
        }
        let next = self.round + 1;
        self.view = self.compute_view(now);
        self.enter(now, next, out);
    }

    fn enter(&mut self, now: WallTime, round: u32, out: &mut Vec<Event>) {
        self.start_by = None;
        self.round = round;
        self.r = RoundState {
            entered: true,
            view: self.view,
            started: now,
            ..RoundState::default()
        };
        // Older functions and decisions are superseded.
        let (m, r) = (self.mission, round);
        self.outbox.retain(|o| {
            o.key.kind == CoopAckKind::COOP_ACK_THREAT as u8
                || (o.key.mission, o.key.number) >= (m, r)
        });
        out.push(Event::Round {
            mission: m,
            round: r,
            view: self.view,
        });
        if self.view & bit(self.me) != 0 {
            out.push(Event::NeedFunction {
                mission: m,
                round: r,
            });
        }
    }

    fn join(&mut self, mission: u32, by: u8, out: &mut Vec<Event>) {
        self.mission = mission;
        self.highest_mission = self.highest_mission.max(mission);
        self.round = 0;
        self.r = RoundState::default();
        self.agreed = None;
        self.arrived = false;
        out.push(Event::Joined { mission, by });
    }

    fn queue(&mut self, now: WallTime, key: Key, msg: MavMessage, to: u32, out: &mut Vec<Event>) {
        if self.solo() {
            return;
        }
        let pending: BTreeSet<u8> = ids(to).filter(|&i| i != self.me).collect();
        out.push(Event::Send(Dest::All, msg.clone()));
        if !pending.is_empty() {
            self.outbox.retain(|o| o.key != key);
            self.outbox.push(Outgoing {
                key,
                msg,
                pending,
                next: now + RESEND_S,
            });
        }
    }

    /// This member's function for `round` (ignored when the round is no longer current).
    pub fn publish(
        &mut self,
        now: WallTime,
        mission: u32,
        round: u32,
        offer: &Offer,
        out: &mut Vec<Event>,
    ) {
        if (mission, round) != (self.mission, self.round) || !self.r.entered || self.r.published {
            return;
        }
        let f = Function::new(
            self.me,
            mission,
            round,
            self.r.view,
            offer.t0_us,
            offer.ts_min_us,
            offer.delta,
            offer.tau,
            offer.flags,
            &offer.pieces,
        );
        self.r.published = true;
        let view = self.r.view;
        for c in f.chunks() {
            let key = Key {
                kind: CoopAckKind::COOP_ACK_FUNCTION as u8,
                mission,
                number: round,
                chunk: c.chunk,
            };
            self.queue(now, key, MavMessage::COOP_FUNCTION(c), view, out);
        }
        self.r.functions.insert(self.me, f);
        self.try_decide(now, out);
    }

    /// Reports exclusion circles to the team (a pop-up threat in this member's fence).
    pub fn report_threats(&mut self, now: WallTime, circles: &[Circle], out: &mut Vec<Event>) {
        if circles.is_empty() {
            return;
        }
        self.report += 1;
        let to = self.view | (self.expected & !bit(self.me));
        for c in wire::threat_chunks(self.mission, self.report, circles) {
            let key = Key {
                kind: CoopAckKind::COOP_ACK_THREAT as u8,
                mission: self.mission,
                number: self.report,
                chunk: c.chunk,
            };
            let to = to & self.alive_mask(now);
            self.queue(now, key, MavMessage::COOP_THREAT(c), to, out);
        }
    }

    fn alive_mask(&self, now: WallTime) -> u32 {
        self.peers
            .iter()
            .filter(|(_, p)| now - p.last < SILENCE_S)
            .fold(0, |m, (&id, _)| m | bit(id))
    }

    fn try_decide(&mut self, now: WallTime, out: &mut Vec<Event>) {
        if self.r.own.is_some() || !self.r.published {
            return;
        }
        let view = self.r.view;
        let mut fs: Vec<&Function> = Vec::new();
        for id in ids(view) {
            match self.r.functions.get(&id) {
                Some(f) if f.view == view => fs.push(f),
                _ => return,
            }
        }
        let outcome = wire::decide(&fs);
        let digest = wire::digest(self.mission, self.round, view, &fs);
        let msg = wire::decision_message(self.mission, self.round, view, digest, &outcome);
        let own = DecisionMsg::of(&msg);
        self.r.own = Some((own, outcome));
        let key = Key {
            kind: CoopAckKind::COOP_ACK_DECISION as u8,
            mission: self.mission,
            number: self.round,
            chunk: 0,
        };
        self.queue(now, key, MavMessage::COOP_DECISION(msg), view, out);
        self.try_commit(now, out);
    }

    fn try_commit(&mut self, now: WallTime, out: &mut Vec<Event>) {
        if self.r.done {
            return;
        }
        let Some((own, outcome)) = &self.r.own else {
            return;
        };
        let view = self.r.view;
        for id in ids(view).filter(|&i| i != self.me) {
            match self.r.decisions.get(&id) {
                None => return,
                Some(d) if d.digest == own.digest && d.members == own.members => {}
                Some(_) => {
                    out.push(Event::Note(format!(
                        "team round {}: UAV {id} decided on other functions; starting round {}",
                        self.round,
                        self.round + 1
                    )));
                    self.new_round(now, out);
                    return;
                }
            }
        }
        self.r.done = true;
        match outcome {
            Ok(d) => {
                let functions: Vec<Function> = ids(view)
                    .filter_map(|i| self.r.functions.get(&i).cloned())
                    .collect();
                let a = Agreement {
                    mission: self.mission,
                    round: self.round,
                    members: view,
                    digest: own.digest,
                    decision: d.clone(),
                    functions,
                };
                self.agreed = Some(a.clone());
                out.push(Event::Agreed(a));
            }
            Err(e) => out.push(Event::Failed {
                mission: self.mission,
                round: self.round,
                members: view,
                error: e.clone(),
            }),
        }
    }

    /// Membership from the liveness of teammates: a change in a mission starts a new round.
    fn check_view(&mut self, now: WallTime, out: &mut Vec<Event>) {
        let v = self.compute_view(now);
        if v == self.view {
            return;
        }
        for id in ids(self.view & !v).filter(|&i| i != self.me) {
            out.push(Event::Lost(id));
        }
        for id in ids(v & !self.view).filter(|&i| i != self.me) {
            out.push(Event::Back(id));
        }
        let gone = self.view & !v;
        self.view = v;
        for o in &mut self.outbox {
            o.pending.retain(|&i| bit(i) & gone == 0);
        }
        self.outbox.retain(|o| !o.pending.is_empty());
        if self.start_by.is_some() {
            self.begin_when_ready(now, out);
        } else if self.mission != 0 && self.ready {
            self.new_round(now, out);
        }
    }

    /// Time passing: the team heartbeat, re-sends, membership, stuck rounds.
    pub fn tick(&mut self, now: WallTime, out: &mut Vec<Event>) {
        if self.solo() {
            self.view = if self.ready { bit(self.me) } else { 0 };
            return;
        }
        if now >= self.next_peer {
            self.next_peer = now + PEER_PERIOD_S;
            out.push(Event::Send(
                Dest::All,
                MavMessage::COOP_PEER(COOP_PEER_DATA {
                    team_mission: self.mission,
                    round: self.round,
                    agreed_round: self.agreed.as_ref().map_or(0, |a| a.round),
                    view: self.view,
                    state: self.state(),
                    time_unix_usec: self.vehicle_now(now).map_or(0, VehicleTime::unix_us),
                }),
            ));
        }
        for o in &mut self.outbox {
            if now >= o.next {
                o.next = now + RESEND_S;
                for &id in &o.pending {
                    out.push(Event::Send(Dest::Member(id), o.msg.clone()));
                }
            }
        }
        self.check_view(now, out);
        self.begin_when_ready(now, out);
        if self.r.entered && !self.r.done && !self.r.stuck_said && now - self.r.started > STUCK_S {
            self.r.stuck_said = true;
            out.push(Event::Note(self.why_stuck()));
        }
    }

    fn why_stuck(&self) -> String {
        let view = self.r.view;
        let missing: Vec<String> = ids(view)
            .filter(|i| !self.r.functions.contains_key(i))
            .map(|i| i.to_string())
            .collect();
        let differ: Vec<String> = self
            .r
            .functions
            .values()
            .filter(|f| f.view != view)
            .map(|f| format!("UAV {} counts {}", f.sender, list(f.view)))
            .collect();
        let mut s = format!(
            "team round {} not agreed after {STUCK_S:.0} s: members {}",
            self.round,
            list(view)
        );
        if !missing.is_empty() {
            s += &format!("; no function from {}", missing.join(","));
        }
        if !differ.is_empty() {
            s += &format!("; views differ: {}", differ.join(", "));
        }
        s
    }
}

#[cfg(test)]
mod tests;
