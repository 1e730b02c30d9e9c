//! The mission of one UAV in its team, as a pure state machine: what the daemon does between
//! MISSION_START and the arrival. Inputs are the vehicle's telemetry, the autopilot's stores,
//! the parameters, commands and acknowledgements from the autopilot link, messages from the
//! team link, finished planning jobs and the passing of (wall) time; what comes out is
//! messages for either link, planning jobs to run, texts for the ground station and files to
//! write ([`Out`]).
//!
//! A mission is a team mission (a team of one when COOP_TEAM names no teammate): the daemon
//! holds its course while the team agrees, plans the path it is assigned, flies it with the
//! tracker, and takes part in a new round (re-plans from where it will be, publishes its new
//! coordination function, flies the new decision) whenever the world, the parameters or the
//! team change, or it falls too far behind.

pub mod resume;
pub mod rounds;
mod status;
mod tracking;

use std::sync::Arc;

use crate::daemon::autopilot::stores::Stores;
use crate::daemon::autopilot::telemetry::Telemetry;
use crate::daemon::config::Airframe;
use crate::daemon::flight::resume::Resume;
use crate::daemon::guidance::pilot::{self, Action, Flown, Phase, Pilot};
use crate::daemon::guidance::tracker::{Measured, TrackerConfig};
use crate::daemon::params::{self, CoopParams};
use crate::daemon::planning::world::{self, World};
use crate::daemon::planning::{self, Candidates, Plan, PlanningError};
use cotiming_core::geom::V2;
use cotiming_core::team::{Dest, Team, wire::Circle};
use cotiming_mav::dialect::cotiming::*;
use cotiming_mav::frame::Frame;
use cotiming_mav::geodesy::LocalFrame;

/// ArduPlane's GUIDED custom mode.
pub const GUIDED: u32 = 15;
/// A round's plan starts at least this far ahead (vehicle s): time to plan, agree, and for the
/// first setpoints to reach the autopilot.
pub const REPLAN_LEAD_S: f64 = 3.0;
/// An agreement that comes this long after the plan's start (vehicle s) is not flown: the
/// aircraft is no longer where the plan starts. A new round with more lead follows.
pub const LATE_S: f64 = 1.0;
/// After a round that failed (infeasible, or no plan), try again this much later (vehicle s).
pub const RETRY_S: f64 = 10.0;
/// After planning failed with the plan flown entering a keep-out, try again this much later
/// (vehicle s).
pub const RETRY_FAST_S: f64 = 3.0;
/// Teammates' threat reports start a round at most this often (vehicle s); reports in
/// between wait for the next, which plans around them all. Without it a teammate gone wrong
/// (or a forger, on an unsigned team link) reporting a threat every 100 ms kept the team
/// re-agreeing ten times a second.
pub const THREAT_ROUND_GAP_S: f64 = 5.0;
/// Telemetry older than this (wall s) is stale: the UAV cannot plan from it (it keeps its plan
/// and time in a round) nor join a mission.
pub const TEL_STALE_S: f64 = 2.0;
/// A MISSION_START waiting for the stores to be read again fails after this long (wall s).
pub const START_REFRESH_S: f64 = 10.0;
/// The end-of-mission mode is asked for this many times, this far apart (vehicle s).
pub const END_TRIES: u32 = 3;
pub const END_RETRY_S: f64 = 2.0;
/// How long a hold lasts at most (vehicle s): far longer than any agreement.
pub const HOLD_S: f64 = 1800.0;
/// Airspeed kept in hand beyond the wind when narrowing the planning speeds (m/s): the
/// pacing needs room to slow down and speed up, and a real autopilot's energy controller
/// does not reach its limits promptly, least of all in a turn (ArduPlane SITL with
/// AIRSPEED_MIN 10 held 13-14 m/s in turns when asked for 10). Each m/s costs the team
/// timing flexibility: at 2.5 the 6 m/s team sequence in tests/team_sim.rs no longer fits.
pub const WIND_MARGIN: f64 = 2.0;

/// What the daemon is configured as, for the flight.
#[derive(Debug, Clone)]
pub struct FlightConfig {
    pub system_id: u8,
    pub airframe: Airframe,
    pub frame: LocalFrame,
    /// Write the plan as GeoJSON at every plan.
    pub geojson: bool,
}

/// One planning job (step 1 from a start state), run off the event loop.
#[derive(Debug, Clone)]
pub struct PlanJob {
    pub id: u64,
    pub world: World,
    pub params: CoopParams,
    pub start: Measured,
}

impl PlanJob {
    pub fn run(&self) -> Result<Candidates, PlanningError> {
        planning::candidates(&self.world, &self.params, &self.start)
    }
}

/// What the flight asks of the shell.
#[derive(Debug, Clone)]
pub enum Out {
    Autopilot(MavMessage),
    /// COMMAND_ACK UNSUPPORTED for a command id the dialect has no name for.
    UnknownCommandAck {
        command: u16,
        to: (u8, u8),
    },
    Team(Dest, MavMessage),
    Plan(Box<PlanJob>),
    /// A STATUSTEXT (and the log).
    Say(MavSeverity, String),
    /// The state file's new text.
    SaveState(String),
    /// The GeoJSON file's new text.
    SaveGeoJson(String),
    /// Read the mission and fence again now (polled stores, at MISSION_START).
    RefreshStores,
    /// In a mission (the fence is polled fast) or not.
    InMission(bool),
}

#[derive(Debug, Clone, Copy, PartialEq)]
enum Mission {
    Idle,
    /// In a team mission; `ts_min` bounds Ts (COOP_TS_MIN after its start).
    Active {
        ts_min: Option<f64>,
        arrived: bool,
    },
}

/// This member's work on the current round.
#[derive(Debug, Clone)]
struct RoundWork {
    mission: u32,
    round: u32,
    /// Wall time the round began here.
    started: f64,
    /// A planning job running for it: (id, wall time asked).
    job: Option<(u64, f64)>,
    candidates: Option<Candidates>,
    /// Published a fixed arrival (arrived, or too close to change).
    fixed: bool,
}

/// Vehicle seconds per wall second (the simulator's speedup; 1 in flight), estimated from the
/// telemetry's time against the wall clock.
#[derive(Debug, Clone, Copy)]
struct ClockRate {
    rate: f64,
    sample: Option<(f64, f64)>,
}

impl ClockRate {
    fn observe(&mut self, vehicle: f64, wall: f64) {
        match self.sample {
            Some((v, w)) if wall - w >= 0.5 => {
                let r = (vehicle - v) / (wall - w);
                if r.is_finite() && r > 0.0 {
                    self.rate = 0.5 * self.rate + 0.5 * r;
                }
                self.sample = Some((vehicle, wall));
            }
            None => self.sample = Some((vehicle, wall)),
            _ => {}
        }
    }
}

pub struct Flight {
    cfg: FlightConfig,
    params: CoopParams,
    stores: Option<Arc<Stores>>,
    in_sync: bool,
    /// The world from this autopilot's stores, and with teammates' reported threats added.
    own: Option<World>,
    reported: Vec<(V2, f64)>,
    world: Option<World>,
    tel: Option<Telemetry>,
    clock: ClockRate,
    mission: Mission,
    /// Someone else took the vehicle out of GUIDED: out of the team until the next start.
    paused: bool,
    team: Team,
    pilot: Pilot,
    plan_id: u16,
    work: Option<RoundWork>,
    next_job: u64,
    resume: Option<Resume>,
    last_status: f64,
    last_ack_warning: f64,
    saw_guided: bool,
    retry_at: Option<f64>,
    /// Rounds for teammates' threat reports: when the last began, and the one waiting for
    /// [`THREAT_ROUND_GAP_S`] to pass (vehicle s).
    threat_round_at: f64,
    threat_round_due: Option<f64>,
    behind_since: Option<f64>,
    last_behind: f64,
    /// Wall seconds planning and agreeing took last (moving averages).
    plan_wall: f64,
    agree_wall: f64,
    /// Grows when agreements come too late for their start.
    lead_boost: f64,
    clock_warned: bool,
    /// The world changed while the stores were downloading: a round is due once they are in.
    round_when_synced: bool,
    /// Wall time of the latest telemetry, and whether it is older than TEL_STALE_S.
    tel_wall: f64,
    tel_stale: bool,
    /// A MISSION_START answered IN_PROGRESS while the stores are read again: who asked, and
    /// when (wall s).
    start_pending: Option<((u8, u8), f64)>,
    /// Told the shell whether a mission is in progress.
    said_in_mission: bool,
    /// The end-of-mission mode asked for and not yet seen: (mode, name, tries, next try at,
    /// vehicle s).
    end: Option<(u32, &'static str, u32, f64)>,
    /// The autopilot restarted mid-mission: hold and re-agree from the first position report
    /// of the new boot.
    replan_on_fix: bool,
}

impl Flight {
    pub fn new(cfg: FlightConfig, params: CoopParams, resume: Option<Resume>) -> Flight {
        let tcfg = TrackerConfig {
            airspeed_min: cfg.airframe.airspeed_min,
            airspeed_max: cfg.airframe.airspeed_max,
            ..TrackerConfig::default()
        };
        let mask = params.get(params::TEAM) as u32;
        if let Some(r) = &resume {
            tracing::info!(
                "state file: a mission was in flight (plan {}); resuming once the vehicle is heard",
                r.plan_id
            );
        }
        Flight {
            team: Team::new(cfg.system_id, mask),
            plan_id: resume.as_ref().map_or(0, |r| r.plan_id),
            cfg,
            params,
            stores: None,
            in_sync: false,
            own: None,
            reported: Vec::new(),
            world: None,
            tel: None,
            clock: ClockRate {
                rate: 1.0,
                sample: None,
            },
            mission: Mission::Idle,
            paused: false,
            pilot: Pilot::new(tcfg),
            work: None,
            next_job: 0,
            resume,
            last_status: f64::NEG_INFINITY,
            last_ack_warning: f64::NEG_INFINITY,
            saw_guided: false,
            retry_at: None,
            threat_round_at: f64::NEG_INFINITY,
            threat_round_due: None,
            behind_since: None,
            last_behind: f64::NEG_INFINITY,
            plan_wall: 0.01,
            agree_wall: 0.05,
            lead_boost: 1.0,
            clock_warned: false,
            round_when_synced: false,
            tel_wall: f64::NEG_INFINITY,
            tel_stale: false,
            start_pending: None,
            said_in_mission: false,
            end: None,
            replan_on_fix: false,
        }
    }

    pub fn team(&self) -> &Team {
        &self.team
    }

    pub fn pilot(&self) -> &Pilot {
        &self.pilot
    }

    pub fn world(&self) -> Option<&World> {
        self.world.as_ref()
    }

    /// The vehicle's time now (s, absolute), from the latest telemetry.
    fn now_v(&self) -> Option<f64> {
        self.tel.map(|t| t.m.t)
    }

    fn say(&mut self, out: &mut Vec<Out>, severity: MavSeverity, text: String) {
        out.push(Out::Say(severity, text));
    }

    fn send(&self, out: &mut Vec<Out>, m: MavMessage) {
        out.push(Out::Autopilot(m));
    }

    fn command_int(
        &self,
        out: &mut Vec<Out>,
        command: MavCmd,
        frame: MavFrame,
        p: [f32; 4],
        z: f32,
    ) {
        self.send(
            out,
            MavMessage::COMMAND_INT(COMMAND_INT_DATA {
                param1: p[0],
                param2: p[1],
                param3: p[2],
                param4: p[3],
                x: 0,
                y: 0,
                z,
                command,
                target_system: self.cfg.system_id,
                target_component: 1,
                frame,
                current: 0,
                autocontinue: 0,
            }),
        );
    }

    /// Asks for the target's altitude, in the frame its mission item gives it.
    fn target_altitude(&self, out: &mut Vec<Out>, target: &crate::daemon::planning::world::Target) {
        self.command_int(
            out,
            MavCmd::MAV_CMD_GUIDED_CHANGE_ALTITUDE,
            target.alt_frame,
            [0.0; 4],
            target.alt as f32,
        );
    }

    /// Asks for GUIDED. Until the vehicle reports it, a report of the mode it had (a heartbeat
    /// already on its way) is not someone else taking the vehicle back.
    fn set_guided(&mut self, out: &mut Vec<Out>) {
        self.saw_guided = false;
        self.send(
            out,
            MavMessage::COMMAND_LONG(COMMAND_LONG_DATA {
                param1: 1.0, // MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
                param2: GUIDED as f32,
                command: MavCmd::MAV_CMD_DO_SET_MODE,
                target_system: self.cfg.system_id,
                target_component: 1,
                ..Default::default()
            }),
        );
    }

    fn ack(&self, out: &mut Vec<Out>, to: (u8, u8), command: MavCmd, result: MavResult) {
        self.send(
            out,
            MavMessage::COMMAND_ACK(COMMAND_ACK_DATA {
                command,
                result,
                progress: 0,
                result_param2: 0,
                target_system: to.0,
                target_component: to.1,
            }),
        );
    }

    /// Whether this member can take part in a team mission now; the team is told. In a
    /// mission it stays ready while it has telemetry and a world (a fence re-downloaded in
    /// flight is not a reason to leave the team); to join one it also needs the stores in
    /// step with the autopilot and, in a team, an absolute clock.
    fn update_ready(&mut self) {
        let clock_ok = self.team.solo() || self.tel.is_some_and(|t| t.absolute);
        let base = self.tel.is_some() && self.world.is_some() && !self.paused;
        let joinable = self.in_sync && clock_ok && !self.tel_stale;
        self.team.set_ready(base && (self.in_mission() || joinable));
    }

    /// The parameters a plan is made with: the ground speeds narrowed, when the wind would
    /// need airspeeds outside the autopilot's limits to fly them, by the wind estimate and a
    /// margin (a plan the aircraft cannot fly in this wind would be a lie). When that leaves
    /// no speeds, the parameters are used as set.
    fn planning_params(&self) -> CoopParams {
        planning_params(
            &self.params,
            &self.cfg.airframe,
            self.pilot.wind(),
            self.pilot.eas_per_tas(),
        )
    }

    /// The world from the stores and parameters, with teammates' reported threats; a problem
    /// is said, and the last good world (and plan) stays. `true` when the world changed.
    fn rebuild_world(&mut self, out: &mut Vec<Out>) -> bool {
        if let Some(s) = self.stores.clone() {
            match world::build(
                &self.cfg.frame,
                &s.mission,
                &s.fence,
                s.skip_home,
                self.params.get(params::ACC_RAD),
            ) {
                Ok(w) => {
                    for note in &w.ignored {
                        tracing::info!("{note}");
                    }
                    self.own = Some(w);
                }
                Err(world::WorldError::NoTarget) if s.mission.is_empty() => {
                    tracing::info!("no mission on the autopilot yet");
                }
                Err(e) => {
                    let keep = if self.pilot.flown().is_some() {
                        "; keeping the current plan"
                    } else {
                        ""
                    };
                    self.say(
                        out,
                        MavSeverity::MAV_SEVERITY_ERROR,
                        format!("mission/fence rejected: {e}{keep}"),
                    );
                }
            }
        }
        let Some(mut w) = self.own.clone() else {
            return false;
        };
        for &(c, r) in &self.reported {
            let known = w
                .keep_out
                .iter()
                .any(|&(k, kr)| (k - c).norm() < 1.0 && (kr - r).abs() < 1.0);
            let at_target = (c - w.target.pos).norm() <= r;
            if !known && !at_target {
                w.threats.push(c);
                w.keep_out.push((c, r));
            }
        }
        let changed = self.world.as_ref() != Some(&w);
        self.world = Some(w);
        self.update_ready();
        changed
    }

    /// New stores from the autopilot. In a mission, new exclusion circles are reported to the
    /// team, and a changed world starts a new round.
    pub fn on_stores(&mut self, now: f64, stores: Arc<Stores>) -> Vec<Out> {
        let mut out = Vec::new();
        let before: Vec<(V2, f64)> = self.own.as_ref().map_or(Vec::new(), |w| w.keep_out.clone());
        self.stores = Some(stores.clone());
        let changed = self.rebuild_world(&mut out);
        if changed && self.in_mission() {
            let popped = self.new_circles(&stores, &before);
            if !popped.is_empty() {
                let n = popped.len();
                let mut ev = Vec::new();
                self.team.report_threats(now, &popped, &mut ev);
                self.handle(now, ev, &mut out);
                if !self.team.solo() {
                    tracing::info!("reported {n} new threat(s) to the team");
                }
            }
            if let Mission::Active { arrived: true, .. } = self.mission {
                // This UAV's part is flown: a new mission is flown when it is started, not
                // because it was uploaded (teammates still flying re-agree on what was
                // reported to them, with this UAV's arrival fixed).
                self.say(
                    &mut out,
                    MavSeverity::MAV_SEVERITY_INFO,
                    "mission or fence changed after the arrival: MISSION_START flies it".into(),
                );
            } else {
                self.say(
                    &mut out,
                    MavSeverity::MAV_SEVERITY_INFO,
                    "mission or fence changed: re-agreeing".into(),
                );
                // The round starts once the stores are in step with the autopilot (at once
                // when they are already), so it plans against what the autopilot holds.
                if self.in_sync {
                    self.new_round(now, &mut out);
                } else {
                    self.round_when_synced = true;
                }
            }
        }
        self.try_resume(now, &mut out);
        out
    }

    /// Exclusion circles of `stores` that were not among the keep-outs `before`.
    fn new_circles(&self, stores: &Stores, before: &[(V2, f64)]) -> Vec<Circle> {
        let mut v = Vec::new();
        for it in &stores.fence {
            if it.command != MavCmd::MAV_CMD_NAV_FENCE_CIRCLE_EXCLUSION {
                continue;
            }
            let Ok(c) = world::local(&self.cfg.frame, it.x, it.y) else {
                continue;
            };
            let r = it.param1 as f64;
            if !before
                .iter()
                .any(|&(k, kr)| (k - c).norm() < 1.0 && (kr - r).abs() < 1.0)
            {
                v.push(Circle {
                    lat_e7: it.x,
                    lon_e7: it.y,
                    radius: it.param1,
                });
            }
        }
        v
    }

    pub fn on_in_sync(&mut self, now: f64, in_sync: bool) -> Vec<Out> {
        self.in_sync = in_sync;
        self.update_ready();
        let mut out = Vec::new();
        if in_sync && std::mem::take(&mut self.round_when_synced) && self.in_mission() {
            self.new_round(now, &mut out);
        }
        if in_sync {
            if let Some((from, _)) = self.start_pending.take() {
                self.mission_start_now(now, from, &mut out);
            }
        }
        self.try_resume(now, &mut out);
        out
    }

    /// New parameters (one changed): COOP_TEAM changes the team; in a mission every other
    /// change but COOP_TIMING (documentation) starts a new round.
    pub fn on_params(&mut self, now: f64, p: CoopParams, changed: usize) -> Vec<Out> {
        let mut out = Vec::new();
        self.params = p;
        self.team.set_members(p.get(params::TEAM) as u32);
        self.rebuild_world(&mut out);
        if self.in_mission() && changed != params::TIMING {
            self.new_round(now, &mut out);
        }
        out
    }

    /// Whether a team mission is being flown (agreed or being agreed).
    pub fn in_mission(&self) -> bool {
        matches!(self.mission, Mission::Active { .. })
    }

    /// A command addressed to this daemon: MISSION_START starts (or joins) the team mission;
    /// anything else is UNSUPPORTED.
    pub fn on_command(&mut self, now: f64, frame: &Frame, msg: Option<&MavMessage>) -> Vec<Out> {
        let mut out = Vec::new();
        let Some((cmd, _, _)) = frame.raw_command() else {
            return out;
        };
        let from = (frame.sysid, frame.compid);
        let command = match msg {
            Some(MavMessage::COMMAND_LONG(c)) => c.command,
            Some(MavMessage::COMMAND_INT(c)) => c.command,
            _ => {
                out.push(Out::UnknownCommandAck {
                    command: cmd,
                    to: from,
                });
                return out;
            }
        };
        if command != MavCmd::MAV_CMD_MISSION_START {
            self.ack(&mut out, from, command, MavResult::MAV_RESULT_UNSUPPORTED);
            return out;
        }
        self.mission_start(now, from, &mut out);
        out
    }

    /// Time passing (wall): the team's heartbeat, re-sends and membership.
    pub fn tick(&mut self, now: f64) -> Vec<Out> {
        let mut out = Vec::new();
        if let Some((from, since)) = self.start_pending {
            if now - since > START_REFRESH_S {
                self.start_pending = None;
                self.ack(
                    &mut out,
                    from,
                    MavCmd::MAV_CMD_MISSION_START,
                    MavResult::MAV_RESULT_FAILED,
                );
                self.say(
                    &mut out,
                    MavSeverity::MAV_SEVERITY_WARNING,
                    format!("mission start failed: the mission and fence could not be read again in {START_REFRESH_S:.0} s"),
                );
            }
        }
        if self.in_mission() != self.said_in_mission {
            self.said_in_mission = self.in_mission();
            out.push(Out::InMission(self.said_in_mission));
        }
        let stale = self.tel.is_some() && now - self.tel_wall > TEL_STALE_S;
        if stale != self.tel_stale {
            self.tel_stale = stale;
            self.update_ready();
        }
        let mut ev = Vec::new();
        self.team.tick(now, &mut ev);
        self.handle(now, ev, &mut out);
        out
    }

    /// A message from the team link (from system `from`).
    pub fn on_team(&mut self, now: f64, from: u8, msg: &MavMessage) -> Vec<Out> {
        let mut out = Vec::new();
        let mut ev = Vec::new();
        self.team.receive(now, from, msg, &mut ev);
        self.handle(now, ev, &mut out);
        out
    }

    /// After a restart with a mission in flight: once world and telemetry are back, fly the
    /// stored plan on and take part in the team again (a new round if the mission or fence
    /// changed meanwhile, or the plan cannot be read back).
    fn try_resume(&mut self, now: f64, out: &mut Vec<Out>) {
        let Some(r) = self.resume.clone() else { return };
        let (Some(w), Some(stores), Some(tel)) =
            (self.world.clone(), self.stores.clone(), self.tel)
        else {
            return;
        };
        if !self.in_sync {
            return;
        }
        self.resume = None;
        self.paused = false;
        self.update_ready();
        self.mission = Mission::Active {
            ts_min: r.ts_min,
            arrived: false,
        };
        self.team.resume(r.team_mission, r.round);
        match r.plan() {
            Ok(plan) => {
                self.say(
                    out,
                    MavSeverity::MAV_SEVERITY_NOTICE,
                    format!("resuming plan {} after a restart", r.plan_id),
                );
                self.pilot.fly(Flown {
                    id: r.plan_id,
                    plan,
                    target: w.target.pos,
                    radius: w.target.radius,
                    hold: false,
                });
                self.set_guided(out);
                self.target_altitude(out, &w.target);
                if stores.mission_id != r.mission_id || stores.fence_id != r.fence_id {
                    self.say(
                        out,
                        MavSeverity::MAV_SEVERITY_INFO,
                        "mission or fence changed meanwhile: re-agreeing".into(),
                    );
                    self.new_round(now, out);
                }
                self.status(out);
            }
            Err(e) => {
                self.say(
                    out,
                    MavSeverity::MAV_SEVERITY_WARNING,
                    format!("resuming after a restart: stored plan unusable ({e}); re-agreeing"),
                );
                self.hold_here(&tel.m);
                self.set_guided(out);
                self.new_round(now, out);
            }
        }
    }

    /// The lead (vehicle s) of a round's plan: enough for planning and agreeing at the
    /// vehicle's clock rate, three times over, and never less than [`REPLAN_LEAD_S`].
    fn lead(&self) -> f64 {
        let wall = self.plan_wall
            + if self.team.solo() {
                0.0
            } else {
                self.agree_wall
            };
        REPLAN_LEAD_S.max(3.0 * wall * self.clock.rate) * self.lead_boost
    }
}

/// Falling behind: the speed needed to make up the time may exceed the range by this (m/s)...
const BEHIND_MARGIN: f64 = 0.5;
/// ...for this long (vehicle s) before the team re-agrees...
const BEHIND_FOR_S: f64 = 3.0;
/// ...and not more often than this (vehicle s).
const BEHIND_GAP_S: f64 = 20.0;

/// The planning speeds narrowed for the wind (see [`Flight::planning_params`]): ground
/// speeds every leg heading can be flown at, from downwind at the slowest true airspeed to
/// upwind at the fastest (the airframe's limits are EAS: `eas_per_tas` converts them), with
/// [`WIND_MARGIN`] each side.
pub fn planning_params(p: &CoopParams, af: &Airframe, wind: V2, eas_per_tas: f64) -> CoopParams {
    let w = wind.norm();
    if !(w.is_finite() && eas_per_tas.is_finite() && eas_per_tas > 0.0) {
        return *p;
    }
    let (tas_min, tas_max) = (af.airspeed_min / eas_per_tas, af.airspeed_max / eas_per_tas);
    let lo = p.get(params::V_MIN).max(tas_min + w + WIND_MARGIN);
    let hi = p.get(params::V_MAX).min(tas_max - w - WIND_MARGIN);
    let mut q = *p;
    if lo <= hi {
        q.values[params::V_MIN] = lo as f32;
        q.values[params::V_MAX] = hi as f32;
    }
    q
}

/// The plan being flown, for status and the state file.
fn flown_plan(p: &Pilot) -> Option<&Plan> {
    p.latest().filter(|f| !f.hold).map(|f| &f.plan)
}

#[cfg(test)]
mod tests;
