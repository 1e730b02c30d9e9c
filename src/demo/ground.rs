//! The demo's ground station for the whole team, over MAVLink only: for each vehicle it
//! uploads the mission and the fence by the mission protocol and sets the UAV's window
//! (COOP_* parameters, PARAM_SET to the daemon, component 191); once every daemon hears the
//! whole team ready it sends MISSION_START to UAV 1 alone (which starts the team's mission),
//! then follows the flight (GLOBAL_POSITION_INT, COOP_STATUS, STATUSTEXT) until every UAV has
//! arrived, or says why not.
//!
//! Pure, in the house style of `daemon::pilot`: wall time and messages in, messages to send
//! and what happened out. The shell (`demo::shell`) owns the sockets and the clock.

use crate::daemon::planning::world;
use cotiming_core::geom::V2;
use cotiming_mav::dialect::cotiming::{
    COMMAND_LONG_DATA, COOP_STATUS_DATA, CoopState, HEARTBEAT_DATA, MISSION_ITEM_INT_DATA,
    MavAutopilot, MavCmd, MavMessage, MavMissionType, MavModeFlag, MavParamType, MavResult,
    MavState, MavType, PARAM_SET_DATA,
};
use cotiming_mav::geodesy::LocalFrame;

use super::upload::{self, Uploader};

/// The daemon's component id on its autopilot's link.
pub const DAEMON_COMPONENT: u8 = 191;
/// Vehicle time the start waits for (s of boot time): the daemons' wind and clock estimates
/// have settled by then.
pub const START_BOOT_S: f64 = 5.0;
/// Wall seconds between repeats of an unanswered PARAM_SET or MISSION_START.
const RETRY_S: f64 = 1.0;
const TRIES: u32 = 5;
/// Wall seconds a vehicle may stay silent before the demo gives up on it.
const SILENCE_S: f64 = 10.0;
/// Wall seconds after MISSION_START was accepted by which every daemon must have left IDLE (the
/// team agrees in well under a second; a daemon still idle has refused the mission, e.g. when
/// the team's timing cannot be met, and says why in a STATUSTEXT).
const START_GRACE_S: f64 = 5.0;
/// Vehicle seconds past its agreed arrival by which a UAV must have arrived.
const LATE_S: f64 = 60.0;

/// What one vehicle gets before the start.
#[derive(Debug, Clone)]
pub struct Setup {
    pub sysid: u8,
    pub mission: Vec<MISSION_ITEM_INT_DATA>,
    pub fence: Vec<MISSION_ITEM_INT_DATA>,
    /// COOP_* parameters set on its daemon, in order.
    pub params: Vec<(String, f32)>,
}

/// The vehicle's position report, in the local frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Fix {
    /// Boot time (s).
    pub t: f64,
    pub pos: V2,
    pub alt: f64,
    /// Ground velocity north, east (m/s).
    pub vel: V2,
}

/// Where one vehicle's preparation is.
#[derive(Debug, Clone)]
enum Prep {
    Heartbeat,
    Upload(Box<Uploader>),
    Param { index: usize, next: f64, tries: u32 },
    Ready,
}

/// One team member (its vehicle and daemon) as the ground station sees it.
#[derive(Debug, Clone)]
pub struct Member {
    pub setup: Setup,
    prep: Prep,
    uploads_left: Vec<MavMissionType>,
    pub heard: Option<f64>,
    /// Every position report, in boot-time order.
    pub track: Vec<Fix>,
    /// The daemon's latest COOP_STATUS.
    pub status: Option<COOP_STATUS_DATA>,
    /// Its STATUSTEXTs (chunks joined), with the boot time of the latest fix.
    pub texts: Vec<(f64, String)>,
    /// A long text whose chunks are still arriving: (id, text so far).
    pending: Option<(u16, String)>,
}

impl Member {
    fn new(setup: Setup) -> Member {
        Member {
            setup,
            prep: Prep::Heartbeat,
            // Popped from the end: the mission, then the fence.
            uploads_left: vec![
                MavMissionType::MAV_MISSION_TYPE_FENCE,
                MavMissionType::MAV_MISSION_TYPE_MISSION,
            ],
            heard: None,
            track: Vec::new(),
            status: None,
            texts: Vec::new(),
            pending: None,
        }
    }

    /// The text being assembled, complete: kept and said.
    fn flush_text(&mut self) -> Option<Effect> {
        let (_, text) = self.pending.take()?;
        let say = Effect::Say(format!("UAV {}: {text}", self.setup.sysid));
        self.texts.push((self.boot(), text));
        Some(say)
    }

    pub fn boot(&self) -> f64 {
        self.track.last().map_or(0.0, |f| f.t)
    }

    pub fn ready(&self) -> bool {
        matches!(self.prep, Prep::Ready)
    }

    /// What it is doing, in a word or two, for the progress line.
    pub fn state(&self) -> String {
        match (&self.prep, &self.status) {
            (Prep::Heartbeat, _) => "waiting for its heartbeat".into(),
            (Prep::Upload(_), _) => "uploading".into(),
            (Prep::Param { .. }, _) => "setting parameters".into(),
            (Prep::Ready, None) => "ready".into(),
            (Prep::Ready, Some(s)) => match s.state {
                CoopState::COOP_STATE_IDLE => "ready".into(),
                CoopState::COOP_STATE_PLANNING => "planning".into(),
                CoopState::COOP_STATE_FLYING => "flying".into(),
                CoopState::COOP_STATE_ARRIVED => "arrived".into(),
                CoopState::COOP_STATE_MISSED => "MISSED the target".into(),
                CoopState::COOP_STATE_PAUSED => "paused".into(),
            },
        }
    }

    fn param_set(&self, index: usize) -> Option<MavMessage> {
        let (name, value) = self.setup.params.get(index)?;
        Some(MavMessage::PARAM_SET(PARAM_SET_DATA {
            param_value: *value,
            target_system: self.setup.sysid,
            target_component: DAEMON_COMPONENT,
            param_id: name.as_str().into(),
            param_type: MavParamType::MAV_PARAM_TYPE_REAL32,
        }))
    }

    /// The next preparation step after the current one ended.
    fn advance(&mut self, now: f64) -> Vec<Effect> {
        let i = usize::from(self.setup.sysid - 1);
        if let Some(kind) = self.uploads_left.pop() {
            let items = if kind == MavMissionType::MAV_MISSION_TYPE_FENCE {
                self.setup.fence.clone()
            } else {
                self.setup.mission.clone()
            };
            let (u, ev) = Uploader::start(kind, (self.setup.sysid, 1), items, now);
            self.prep = Prep::Upload(Box::new(u));
            return self.uploaded(now, vec![ev]);
        }
        let index = match self.prep {
            Prep::Param { index, .. } => index + 1,
            _ => 0,
        };
        match self.param_set(index) {
            Some(m) => {
                self.prep = Prep::Param {
                    index,
                    next: now + RETRY_S,
                    tries: 1,
                };
                vec![Effect::Send(i, Box::new(m))]
            }
            None => {
                self.prep = Prep::Ready;
                Vec::new()
            }
        }
    }

    fn uploaded(&mut self, now: f64, evs: Vec<upload::Event>) -> Vec<Effect> {
        let i = usize::from(self.setup.sysid - 1);
        let mut out = Vec::new();
        for ev in evs {
            match ev {
                upload::Event::Send(m) => out.push(Effect::Send(i, m)),
                upload::Event::Done => out.extend(self.advance(now)),
                upload::Event::Failed(why) => {
                    out.push(Effect::Failed(format!("UAV {}: {why}", self.setup.sysid)))
                }
            }
        }
        out
    }
}

/// What the team is doing.
#[derive(Debug, Clone, PartialEq)]
pub enum Phase {
    Preparing,
    /// MISSION_START sent to UAV 1: (next repeat, tries, whether it answered IN_PROGRESS).
    Starting {
        next: f64,
        tries: u32,
        pending: bool,
    },
    /// Since this wall time.
    Flying(f64),
    Done,
    Failed(String),
}

/// What the shell must do.
#[derive(Debug, Clone, PartialEq)]
pub enum Effect {
    /// Send to the vehicle at this index (system id index + 1).
    Send(usize, Box<MavMessage>),
    /// A line for the operator (the start, a daemon's message).
    Say(String),
    /// Every UAV arrived (or the demo stopped): the run is over.
    Done,
    Failed(String),
}

/// The ground station of a team of vehicles with system ids 1..=n.
pub struct Ground {
    frame: LocalFrame,
    pub vehicles: Vec<Member>,
    pub phase: Phase,
    next_heartbeat: f64,
    /// The wall time every UAV had arrived (the run ends a moment later, for the last fixes).
    arrived_at: Option<f64>,
}

impl Ground {
    /// `setups` must be system ids 1, 2, ... in order.
    pub fn new(frame: LocalFrame, setups: Vec<Setup>) -> Ground {
        Ground {
            frame,
            vehicles: setups.into_iter().map(Member::new).collect(),
            phase: Phase::Preparing,
            next_heartbeat: f64::NEG_INFINITY,
            arrived_at: None,
        }
    }

    /// Bit i-1 for every system id i of the team.
    pub fn team_mask(&self) -> [u8; 32] {
        cotiming_core::team::Members::range(1, self.vehicles.len() as u8).bytes()
    }

    fn fail(&mut self, why: String) -> Vec<Effect> {
        if matches!(self.phase, Phase::Done | Phase::Failed(_)) {
            return Vec::new();
        }
        self.phase = Phase::Failed(why.clone());
        vec![Effect::Failed(why)]
    }

    fn start_command() -> MavMessage {
        MavMessage::COMMAND_LONG(COMMAND_LONG_DATA {
            target_system: 1,
            target_component: DAEMON_COMPONENT,
            command: MavCmd::MAV_CMD_MISSION_START,
            ..Default::default()
        })
    }

    /// A message received on the link of vehicle `index` from (`sysid`, `compid`).
    pub fn on_message(
        &mut self,
        now: f64,
        index: usize,
        sysid: u8,
        compid: u8,
        msg: &MavMessage,
    ) -> Vec<Effect> {
        let Some(v) = self.vehicles.get_mut(index) else {
            return Vec::new();
        };
        if sysid != v.setup.sysid {
            return Vec::new();
        }
        let mut out = Vec::new();
        v.heard = Some(now);
        match (compid, msg) {
            (1, MavMessage::HEARTBEAT(_)) if matches!(v.prep, Prep::Heartbeat) => {
                out.extend(v.advance(now));
            }
            (1, MavMessage::GLOBAL_POSITION_INT(g)) => {
                if let Ok(pos) = world::local(&self.frame, g.lat, g.lon) {
                    let t = f64::from(g.time_boot_ms) * 1e-3;
                    if v.track.last().is_none_or(|f| f.t < t) {
                        v.track.push(Fix {
                            t,
                            pos,
                            alt: f64::from(g.relative_alt) * 1e-3,
                            vel: V2::new(f64::from(g.vx), f64::from(g.vy)) * 0.01,
                        });
                    }
                }
            }
            (DAEMON_COMPONENT, MavMessage::COOP_STATUS(s)) => v.status = Some(s.clone()),
            (DAEMON_COMPONENT, MavMessage::STATUSTEXT(s)) => {
                // Chunks of one long text share an id; a chunk shorter than the field is the
                // last (a text of exactly 50k bytes ends with the next message).
                let text = chars(&s.text);
                let last = s.id == 0 || text.len() < 50;
                match &mut v.pending {
                    Some((id, acc)) if s.id != 0 && *id == s.id && s.chunk_seq > 0 => {
                        acc.push_str(&text)
                    }
                    _ => {
                        out.extend(v.flush_text());
                        v.pending = Some((s.id, text));
                    }
                }
                if last {
                    out.extend(v.flush_text());
                }
            }
            (DAEMON_COMPONENT, MavMessage::PARAM_VALUE(p)) => {
                if let Prep::Param { index: k, .. } = v.prep
                    && let Some((name, value)) = v.setup.params.get(k)
                    && chars(&p.param_id) == *name
                {
                    if (p.param_value - value).abs() <= 1e-4 * value.abs().max(1.0) {
                        out.extend(v.advance(now));
                    } else {
                        let why = format!(
                            "UAV {sysid}: the daemon kept {name} = {} (asked {value})",
                            p.param_value
                        );
                        return self.fail(why);
                    }
                }
            }
            (DAEMON_COMPONENT, MavMessage::COMMAND_ACK(a))
                if sysid == 1 && a.command == MavCmd::MAV_CMD_MISSION_START =>
            {
                if let Phase::Starting { next, tries, .. } = self.phase {
                    match a.result {
                        MavResult::MAV_RESULT_ACCEPTED => {
                            self.phase = Phase::Flying(now);
                            out.push(Effect::Say("MISSION_START accepted by UAV 1".into()));
                        }
                        MavResult::MAV_RESULT_IN_PROGRESS => {
                            self.phase = Phase::Starting {
                                next: now + 15.0,
                                tries,
                                pending: true,
                            }
                        }
                        MavResult::MAV_RESULT_TEMPORARILY_REJECTED => {
                            self.phase = Phase::Starting {
                                next: next.min(now + 0.3),
                                tries,
                                pending: false,
                            }
                        }
                        r => return self.fail(format!("UAV 1 refused MISSION_START: {r:?}")),
                    }
                }
            }
            _ => {}
        }
        if let Prep::Upload(u) = &mut v.prep {
            let evs = u.on_message(now, msg);
            out.extend(v.uploaded(now, evs));
        }
        out
    }

    /// Time passing (call at 10 Hz or more): heartbeats, repeats, timeouts, and the phase.
    pub fn on_tick(&mut self, now: f64) -> Vec<Effect> {
        let mut out = Vec::new();
        if now >= self.next_heartbeat {
            self.next_heartbeat = now + 1.0;
            for i in 0..self.vehicles.len() {
                out.push(Effect::Send(i, Box::new(heartbeat())));
            }
        }
        for v in &mut self.vehicles {
            match &mut v.prep {
                Prep::Upload(u) => {
                    let evs = u.on_tick(now);
                    out.extend(v.uploaded(now, evs));
                }
                Prep::Param { index, next, tries } if now >= *next => {
                    if *tries >= TRIES {
                        let name = v.setup.params[*index].0.clone();
                        let why = format!("UAV {}: no answer to PARAM_SET {name}", v.setup.sysid);
                        out.push(Effect::Failed(why));
                    } else {
                        *tries += 1;
                        *next = now + RETRY_S;
                        let k = *index;
                        if let Some(m) = v.param_set(k) {
                            out.push(Effect::Send(usize::from(v.setup.sysid - 1), Box::new(m)));
                        }
                    }
                }
                _ => {}
            }
        }
        if let Some(why) = out.iter().find_map(|e| match e {
            Effect::Failed(w) => Some(w.clone()),
            _ => None,
        }) {
            out.retain(|e| !matches!(e, Effect::Failed(_)));
            out.extend(self.fail(why));
            return out;
        }
        if !matches!(self.phase, Phase::Done | Phase::Failed(_))
            && let Some(v) = self
                .vehicles
                .iter()
                .find(|v| v.heard.is_some_and(|h| now - h > SILENCE_S))
        {
            let why = format!("UAV {}: nothing heard for {SILENCE_S} s", v.setup.sysid);
            out.extend(self.fail(why));
            return out;
        }
        let mask = self.team_mask();
        match self.phase.clone() {
            Phase::Preparing => {
                let all_ready = self.vehicles.iter().all(|v| {
                    v.ready()
                        && v.boot() >= START_BOOT_S
                        && v.status.as_ref().is_some_and(|s| s.view == mask)
                });
                if all_ready {
                    self.phase = Phase::Starting {
                        next: now + RETRY_S,
                        tries: 1,
                        pending: false,
                    };
                    out.push(Effect::Say(
                        "every daemon hears the whole team: MISSION_START to UAV 1".into(),
                    ));
                    out.push(Effect::Send(0, Box::new(Self::start_command())));
                }
            }
            Phase::Starting {
                next,
                tries,
                pending,
            } if now >= next => {
                if tries >= 3 * TRIES {
                    let why = if pending {
                        "UAV 1 never finished MISSION_START".to_string()
                    } else {
                        format!("no answer to MISSION_START after {tries} tries")
                    };
                    out.extend(self.fail(why));
                } else {
                    self.phase = Phase::Starting {
                        next: now + RETRY_S,
                        tries: tries + 1,
                        pending: false,
                    };
                    out.push(Effect::Send(0, Box::new(Self::start_command())));
                }
            }
            Phase::Flying(since) => out.extend(self.follow(now, since)),
            _ => {}
        }
        out
    }

    fn follow(&mut self, now: f64, since: f64) -> Vec<Effect> {
        if now - since > START_GRACE_S
            && let Some(v) = self.vehicles.iter().find(|v| {
                v.status
                    .as_ref()
                    .is_none_or(|s| s.state == CoopState::COOP_STATE_IDLE)
            })
        {
            let last = v
                .texts
                .iter()
                .rev()
                .take(2)
                .map(|t| t.1.as_str())
                .collect::<Vec<_>>();
            let why = format!(
                "UAV {} did not start the mission{}",
                v.setup.sysid,
                if last.is_empty() {
                    String::new()
                } else {
                    format!(
                        ": {}",
                        last.into_iter().rev().collect::<Vec<_>>().join("; ")
                    )
                }
            );
            return self.fail(why);
        }
        let arrived = |v: &Member| {
            v.status
                .as_ref()
                .is_some_and(|s| s.state == CoopState::COOP_STATE_ARRIVED)
        };
        if let Some(v) = self.vehicles.iter().find(|v| {
            v.status
                .as_ref()
                .is_some_and(|s| s.state == CoopState::COOP_STATE_MISSED)
        }) {
            let why = format!("UAV {} missed its target", v.setup.sysid);
            return self.fail(why);
        }
        if let Some(v) = self.vehicles.iter().find(|v| {
            !arrived(v)
                && v.status.as_ref().is_some_and(|s| {
                    s.arrival_boot_ms > 0 && v.boot() > f64::from(s.arrival_boot_ms) * 1e-3 + LATE_S
                })
        }) {
            let why = format!(
                "UAV {} has not arrived {LATE_S} s after its agreed time",
                v.setup.sysid
            );
            return self.fail(why);
        }
        if self.vehicles.iter().all(arrived) {
            // Half a second more for the fixes just past the target.
            let t = *self.arrived_at.get_or_insert(now);
            if now - t >= 0.5 {
                self.phase = Phase::Done;
                return vec![Effect::Done];
            }
        }
        Vec::new()
    }
}

fn heartbeat() -> MavMessage {
    MavMessage::HEARTBEAT(HEARTBEAT_DATA {
        custom_mode: 0,
        mavtype: MavType::MAV_TYPE_GCS,
        autopilot: MavAutopilot::MAV_AUTOPILOT_INVALID,
        base_mode: MavModeFlag::empty(),
        system_status: MavState::MAV_STATE_ACTIVE,
        mavlink_version: 3,
    })
}

/// A UAV's closest approach to `target` over its track, between fixes by their velocity (as a
/// referee with the telemetry alone would measure the arrival): (distance, boot time).
pub fn closest_approach(track: &[Fix], target: V2) -> Option<(f64, f64)> {
    let mut best: Option<(f64, f64)> = None;
    for w in track.windows(2) {
        let (p, q) = (w[0], w[1]);
        let e = p.pos - target;
        let vv = p.vel.norm_squared();
        let dt = if vv > 0.0 {
            (-(e.dot(&p.vel)) / vv).clamp(0.0, q.t - p.t)
        } else {
            0.0
        };
        let d = (e + p.vel * dt).norm();
        if best.is_none_or(|b| d < b.0) {
            best = Some((d, p.t + dt));
        }
    }
    best
}

/// A MAVLink char array as text (NUL padding and invalid bytes dropped).
fn chars<const N: usize>(a: &mavlink_core::types::CharArray<N>) -> String {
    a.to_str().unwrap_or("").trim_end_matches('\0').to_string()
}

#[cfg(test)]
#[path = "ground_tests.rs"]
mod tests;
