//! The team: every UAV's daemon agrees with its teammates on one coordination variable `Ts`
//! (the paper's figure 2), as a pure state machine. Time (the wall clock, seconds) and
//! deliveries are passed in; messages to send and what happened come out as [`Event`]s.
//!
//! Built for a radio network, not a full mesh: links are one-way for seconds, some pairs
//! never hear each other, frames are lost in bursts and strangers transmit. Every message is a
//! broadcast; nothing is acknowledged per receiver. What travels is state, and members
//! forward what others lack, so a team whose "who hears whom" graph is connected agrees.
//!
//! **Rounds.** A team mission is a number shared by its members (the first to start it picks
//! one after any it has seen; the others join when they hear of it). Agreement happens in
//! rounds, numbered upwards within the mission; a new round starts when the mission starts
//! and whenever any member's world, parameters or view change. Counters compare in RFC 1982
//! serial order and are followed only from a member in good standing (counted in the view),
//! at most [`MAX_STEP`] ahead, so one forged frame cannot wrap them. On entering a round a
//! member fixes its *view* and publishes its coordination function with it (or an
//! abstention: not ready, or its own function fails the checks it applies to a teammate's).
//! A member *votes* when it holds a function from every member of its view, all with the same
//! view: it runs the CM on those functions as decoded from the wire and puts the digest, Ts
//! and cost in its heartbeat with the set of members known to have voted the same (merged
//! from every equal vote heard). It *commits* when that set covers its view. A member that
//! hears a teammate fly a later agreement it missed commits it when it voted the same, or
//! asks for its functions (COOP_WANT) and checks them against the digest.
//!
//! **Membership.** The view is the roster's members alive by any path (COOP_REACH relays
//! heartbeat counts: one whose count has not moved for [`SILENCE_S`] is dropped by every
//! member alike), less those left out (no function counting this member for
//! [`FUNCTION_WAIT_S`]: a ghost, or a member that hears nobody) and those sharing one system id
//! between two daemons (found by their incarnations alternating, and said by every member).
//!
//! **Delivery.** A member's heartbeat says which functions of the round it holds; whoever it
//! hears and holds what it lacks sends it: the function's own sender, or when the lacking
//! member does not hear the sender, the [`FORWARDERS`] lowest ids among the holders it hears,
//! and more of them for every [`FALLBACK_S`] it goes on lacking it; each function at most every
//! [`RESEND_S`].

mod gossip;
mod liveness;
mod members;
mod offline;
mod receive;
mod round;
pub mod wire;

pub use members::{MAX_ID, Members, MembersError, after, ahead, next};
pub use offline::agree_offline;

use std::collections::{BTreeMap, BTreeSet};

use crate::cf::Piece;
use crate::cm::{Assignment, CmError, Decision};
use crate::time::{VehicleTime, WallTime};
use cotiming_mav::dialect::cotiming::{CoopPeerState, MavMessage};
use wire::{Assembly, Circle, Function, Vote};

/// A member whose heartbeat count has moved for this long (wall s), first or second hand,
/// is dropped from the team by every member alike.
pub const SILENCE_S: f64 = 2.5;
/// A member in the view from which no function counting this member comes for this long
/// (wall s, over rounds) is left out until one comes (twice this when its function counts
/// this member but with another view).
pub const FUNCTION_WAIT_S: f64 = 2.5;
/// A function is sent again at most this often (wall s), while a member that hears it lacks it.
pub const RESEND_S: f64 = 0.2;
/// COOP_PEER and COOP_REACH, the team heartbeat, go out this often (wall s) ...
pub const PEER_PERIOD_S: f64 = 0.25;
/// ... and this often while the member lacks functions of its round.
pub const LACKING_PERIOD_S: f64 = 0.1;
/// Holders of a function that a member lacks and that it cannot hear the sender of forward it:
/// the lowest ids among those it hears, at once ...
pub const FORWARDERS: usize = 2;
/// ... and FORWARDERS more of them for every this long it has lacked it (wall s; also when it
/// hears the sender, whose frames may be what is lost).
pub const FALLBACK_S: f64 = 0.5;
/// A heartbeat with a changed vote goes out early, but never sooner than this after the last
/// (wall s).
pub const MIN_BEAT_GAP_S: f64 = 0.05;
/// A round that has not decided after this long (wall s) is reported as stuck, once.
pub const STUCK_S: f64 = 5.0;
/// Teammates whose vehicle clocks differ by more than this (s) are warned about: the team's
/// times would not mean the same to them.
pub const CLOCK_SKEW_S: f64 = 2.0;
/// A mission's first round waits this long at most (wall s) for teammates that are heard but
/// not ready yet (still downloading their mission, say), so they plan in it from the start;
/// a member resuming after a restart listens this long for the team's round.
pub const START_WAIT_S: f64 = 2.0;
/// Threat report chunks remembered to forward each once: bounded, so that a stream of
/// reports cannot grow the team's memory.
pub const MAX_THREAT_CHUNKS_SEEN: usize = 1024;
/// A sender sends each chunk of its threat report this many times, [`RESEND_S`] apart.
pub const THREAT_REPEATS: u32 = 3;
/// A mission or round number is followed at most this far ahead (serial order).
pub const MAX_STEP: u32 = 1024;

/// Where a team message goes.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Dest {
    /// Every teammate: the team link's broadcast, multicast or configured peers.
    All,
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
    pub members: Members,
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
        view: Members,
    },
    /// Every member of the round voted the same decision: fly it.
    Agreed(Agreement),
    /// The round's functions admit no timing (the same verdict at every member).
    Failed {
        mission: u32,
        round: u32,
        members: Members,
        error: CmError,
    },
    /// A member was dropped (unreachable, left out, or its system id shared).
    Lost(u8),
    /// A member is counted (again).
    Back(u8),
    /// Exclusion circles a teammate reports (a pop-up threat in its fence).
    Threats {
        from: u8,
        circles: Vec<Circle>,
    },
    /// Something the operator should know (a stuck round, a misconfigured teammate).
    Note(String),
}

/// What a teammate said of itself in its last heartbeat, heard first hand.
#[derive(Debug, Clone, PartialEq)]
struct Peer {
    /// Its last frame heard first hand (wall s).
    last: WallTime,
    state: CoopPeerState,
    mission: u32,
    round: u32,
    agreed_round: u32,
    agreed_digest: [u8; 16],
    view: Members,
    have: Members,
    direct: Members,
    voted: Members,
    vote: Option<Vote>,
    incarnation: u32,
    /// The incarnation before the last change, and when it changed: the old one again soon
    /// after is two daemons with one system id.
    before: Option<(u32, WallTime)>,
}

/// A member's heartbeat count as last known, first or second hand, and when it last moved.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Beat {
    count: u8,
    moved: WallTime,
}

/// One round as this member takes part in it.
#[derive(Debug, Clone, Default)]
struct RoundState {
    mission: u32,
    round: u32,
    /// Entered: the view is fixed and this member takes part (otherwise the number is only
    /// known, from a teammate's heartbeat).
    entered: bool,
    view: Members,
    started: WallTime,
    published: bool,
    assemblies: BTreeMap<u8, Assembly>,
    functions: BTreeMap<u8, Function>,
    own: Option<(Vote, Result<Decision, CmError>)>,
    /// Members known to have voted as this member did.
    voted: Members,
    stuck_said: bool,
    done: bool,
    /// When each function was last sent by this member (wall s).
    sent: BTreeMap<u8, WallTime>,
    /// Since when (lacking member, function's sender) has been lacking, as heard.
    lacking: BTreeMap<(u8, u8), WallTime>,
}

/// A catch-up on an agreement a teammate flies and this member missed.
#[derive(Debug, Clone)]
struct Wanted {
    mission: u32,
    round: u32,
    digest: [u8; 16],
    asked: WallTime,
    assemblies: BTreeMap<u8, Assembly>,
    functions: BTreeMap<u8, Function>,
}

/// Heartbeats a member that left its mission keeps saying its committed vote in.
pub const LINGER_BEATS: u8 = 10;

/// The vote of a round committed before leaving its mission, still said.
#[derive(Debug, Clone, Copy)]
struct Linger {
    mission: u32,
    round: u32,
    vote: Vote,
    voted: Members,
    beats: u8,
}

/// A threat report chunk this member sends again.
#[derive(Debug, Clone)]
struct Repeat {
    msg: MavMessage,
    left: u32,
    next: WallTime,
}

/// One member's side of the agreement.
#[derive(Debug, Clone)]
pub struct Team {
    me: u8,
    incarnation: u32,
    roster: Members,
    ready: bool,
    arrived: bool,
    /// In the mission as a member that plans (told the flight with `Joined` or started it).
    joined: bool,
    mission: u32,
    round: u32,
    highest_mission: u32,
    r: RoundState,
    /// The round before, decided and not committed: a teammate's commit of it still counts.
    prev: Option<RoundState>,
    peers: BTreeMap<u8, Peer>,
    beats: BTreeMap<u8, Beat>,
    my_beat: u8,
    view: Members,
    agreed: Option<Agreement>,
    wanted: Option<Wanted>,
    linger: Option<Linger>,
    /// Agreements re-sent on request, and when (wall s).
    resent: BTreeMap<(u32, u32), WallTime>,
    next_peer: WallTime,
    /// A heartbeat is due before its period (a vote changed), and when the last went.
    beat_soon: bool,
    last_beat: WallTime,
    report: u32,
    repeats: Vec<Repeat>,
    threats_seen: BTreeSet<(u8, u32, u32, u8)>,
    strangers: BTreeSet<u8>,
    /// Since when each member of the view has been awaited without a function counting this
    /// member (wall s).
    waiting: BTreeMap<u8, WallTime>,
    /// Members left out, and whether for a view that differs (rather than no function).
    left_out: BTreeMap<u8, bool>,
    /// Members found sharing a system id, first hand (until then, wall s) ...
    dup_seen: BTreeMap<u8, WallTime>,
    /// ... and as teammates report it.
    dup_reported: BTreeMap<u8, WallTime>,
    dup_said: BTreeSet<u8>,
    /// A mission started here whose first round waits for teammates until then (wall s),
    /// and whether the wait was said.
    start_by: Option<WallTime>,
    start_said: bool,
    /// Resumed after a restart: listening for the team's round until then (wall s).
    resume_by: Option<WallTime>,
    /// This vehicle's clock, as last read.
    clock: Option<Reading>,
    /// Teammates whose clock disagreement has been said.
    skewed: BTreeSet<u8>,
    /// When a teammate on another agreement was last said (wall s).
    other_said: WallTime,
}

/// The vehicle's clock read at a wall time, and its rate.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Reading {
    vehicle: VehicleTime,
    wall: WallTime,
    /// Vehicle seconds per wall second.
    rate: f64,
}

impl Team {
    /// Member `me` of the team `roster` (`me` is always a member), this run of its daemon
    /// being `incarnation` (random: it tells two daemons with one system id apart).
    pub fn new(me: u8, roster: Members, incarnation: u32) -> Team {
        let mut roster = roster;
        roster.insert(me);
        Team {
            me,
            incarnation,
            roster,
            ready: false,
            arrived: false,
            joined: false,
            mission: 0,
            round: 0,
            highest_mission: 0,
            r: RoundState::default(),
            prev: None,
            peers: BTreeMap::new(),
            beats: BTreeMap::new(),
            my_beat: 0,
            view: Members::EMPTY,
            agreed: None,
            wanted: None,
            linger: None,
            resent: BTreeMap::new(),
            next_peer: WallTime::NEG_INFINITY,
            beat_soon: false,
            last_beat: WallTime::NEG_INFINITY,
            report: 0,
            repeats: Vec::new(),
            threats_seen: BTreeSet::new(),
            strangers: BTreeSet::new(),
            waiting: BTreeMap::new(),
            left_out: BTreeMap::new(),
            dup_seen: BTreeMap::new(),
            dup_reported: BTreeMap::new(),
            dup_said: BTreeSet::new(),
            start_by: None,
            start_said: false,
            resume_by: None,
            clock: None,
            skewed: BTreeSet::new(),
            other_said: WallTime::NEG_INFINITY,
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

    pub fn incarnation(&self) -> u32 {
        self.incarnation
    }

    /// The team mission (0: none) and the current round.
    pub fn mission(&self) -> u32 {
        self.mission
    }

    pub fn round(&self) -> u32 {
        self.round
    }

    /// The members counted now (reachable, in the roster, not left out, this one included).
    pub fn view(&self) -> Members {
        self.view
    }

    /// The configured team.
    pub fn roster(&self) -> Members {
        self.roster
    }

    /// A team of one needs no link.
    pub fn solo(&self) -> bool {
        self.roster == Members::one(self.me)
    }

    /// The last committed round.
    pub fn agreed(&self) -> Option<&Agreement> {
        self.agreed.as_ref()
    }

    /// The round in progress is settled (decided and committed, or failed).
    pub fn settled(&self) -> bool {
        self.r.done
    }

    /// Changes the roster; takes effect at the next view check.
    pub fn set_roster(&mut self, roster: Members) {
        self.roster = roster;
        self.roster.insert(self.me);
    }

    /// Whether this member can take part (telemetry, mission, fence, clock). Not ready, it
    /// abstains in the rounds of its mission; once ready it joins them (a new round).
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

    /// MISSION_START: starts a team mission, or does nothing when one is in progress (a
    /// repeated start is idempotent). `true` when a mission was started.
    pub fn start_mission(&mut self, now: WallTime, out: &mut Vec<Event>) -> bool {
        if self.mission != 0 && !self.arrived {
            return false;
        }
        let m = next(
            if self.mission != 0 && after(self.mission, self.highest_mission) {
                self.mission
            } else {
                self.highest_mission
            },
        );
        self.set_mission(m);
        self.joined = true;
        self.start_by = Some(now + START_WAIT_S);
        self.start_said = false;
        self.begin_when_ready(now, out);
        true
    }

    fn set_mission(&mut self, mission: u32) {
        self.mission = mission;
        if self.highest_mission == 0 || after(mission, self.highest_mission) {
            self.highest_mission = mission;
        }
        self.round = 0;
        self.r = RoundState::default();
        self.prev = None;
        self.agreed = None;
        self.wanted = None;
        self.arrived = false;
        self.start_by = None;
        self.resume_by = None;
    }

    /// The first round of a mission started here begins once every teammate heard first
    /// hand is ready, or at `start_by`.
    fn begin_when_ready(&mut self, now: WallTime, out: &mut Vec<Event>) {
        let Some(by) = self.start_by else { return };
        // Teammates heard not ready and not in this mission yet (one that has joined it is
        // taking part; one not ready in it abstains).
        let waiting: Members = self
            .peers
            .iter()
            .filter(|(id, p)| {
                // Heard first hand lately: a state heard once, before a link went one way, is
                // no teammate getting ready.
                self.roster.contains(**id)
                    && now - p.last < 3.0 * PEER_PERIOD_S
                    && p.state == CoopPeerState::COOP_PEER_NOT_READY
                    && p.mission != self.mission
            })
            .map(|(&id, _)| id)
            .collect();
        if !waiting.is_empty() && !self.start_said {
            self.start_said = true;
            out.push(Event::Note(format!(
                "team mission {}: waiting up to {START_WAIT_S:.0} s for UAVs {waiting} (heard, not ready)",
                self.mission
            )));
        }
        if waiting.is_empty() || now >= by {
            self.start_by = None;
            self.enter(now, 1, out);
        }
    }

    /// After a restart with a mission in flight: back in mission `mission` (a new number when
    /// the state file has none), at round `round`. It listens [`START_WAIT_S`] for the team's
    /// round and joins it (or, hearing none, starts the next one itself).
    pub fn resume(&mut self, now: WallTime, mission: u32, round: u32) {
        let mission = if mission == 0 {
            next(self.highest_mission)
        } else {
            mission
        };
        self.set_mission(mission);
        self.round = round;
        self.joined = true;
        self.resume_by = Some(now + START_WAIT_S);
    }

    /// Leaves the team mission (stopped by the operator): no more rounds until the next.
    pub fn leave(&mut self) {
        // A round committed here (a first round found infeasible, say) is still said for a
        // while: teammates that have not heard every vote yet commit it too, instead of
        // waiting for a vote this member would no longer send.
        self.linger = match &self.r.own {
            Some((v, _)) if self.r.done => Some(Linger {
                mission: self.mission,
                round: self.round,
                vote: *v,
                voted: self.r.voted,
                beats: LINGER_BEATS,
            }),
            _ => None,
        };
        self.set_mission(0);
        self.joined = false;
    }

    /// Starts a new round of the mission in progress (the world, the parameters or this
    /// member's progress changed). Nothing outside a mission.
    pub fn new_round(&mut self, now: WallTime, out: &mut Vec<Event>) {
        if self.mission == 0 {
            return;
        }
        self.start_by = None;
        self.resume_by = None;
        let r = next(self.round);
        self.enter(now, r, out);
    }

    /// Time passing: the team heartbeat, forwarding, membership, stuck rounds.
    pub fn tick(&mut self, now: WallTime, out: &mut Vec<Event>) {
        if self.solo() {
            self.view = Members::one(self.me);
            return;
        }
        self.check_view(now, out);
        self.begin_when_ready(now, out);
        self.join_when_ready(now, out);
        if let Some(by) = self.resume_by
            && now >= by
        {
            self.resume_by = None;
            self.new_round(now, out);
        }
        self.heartbeat(now, out);
        self.send_lacking(now, out);
        self.repeat_threats(now, out);
        self.want_missed(now, out);
        if self.r.entered && !self.r.done && !self.r.stuck_said && now - self.r.started > STUCK_S {
            self.r.stuck_said = true;
            out.push(Event::Note(self.why_stuck()));
        }
    }

    fn why_stuck(&self) -> String {
        let view = self.r.view;
        let missing: Vec<String> = view
            .iter()
            .filter(|i| !self.r.functions.contains_key(i))
            .map(|i| i.to_string())
            .collect();
        let differ: Vec<String> = self
            .r
            .functions
            .values()
            .filter(|f| f.view != view)
            .map(|f| format!("UAV {} counts {}", f.sender, f.view))
            .collect();
        let mut s = format!(
            "team round {} not agreed after {STUCK_S:.0} s: members {view}",
            self.round
        );
        if !missing.is_empty() {
            s += &format!("; no function from {}", missing.join(","));
        }
        if !differ.is_empty() {
            s += &format!("; views differ: {}", differ.join(", "));
        }
        if self.r.own.is_some() {
            let not: Members = view.minus(&self.r.voted);
            s += &format!("; no equal vote heard from {not}");
        }
        s
    }
}

#[cfg(test)]
mod tests;
