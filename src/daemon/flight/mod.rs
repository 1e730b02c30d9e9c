//! The mission of one UAV in its team, as a pure state machine: what the daemon does between
//! MISSION_START and the arrival. Inputs are the vehicle's telemetry, the autopilot's stores,
//! the parameters, commands and acknowledgements from the autopilot link, messages from the
//! team link, finished planning jobs and the passing of (wall) time; what comes out is
//! messages for either link, planning jobs to run, texts for the ground station and files to
//! write ([`Out`]).
//!
//! A mission is a team mission (a team of one when `[team] members` names no teammate): the daemon
//! holds its course while the team agrees, plans the path it is assigned, flies it with the
//! tracker, and takes part in a new round (re-plans from where it will be, publishes its new
//! coordination function, flies the new decision) whenever the world, the parameters or the
//! team change, or it falls too far behind.

mod ending;
mod freshness;
pub mod phase;
pub mod resume;
mod rounds;
mod start;
mod status;
mod surroundings;
mod tracking;

use cotiming_core::time::{VehicleTime, WallTime};
use std::sync::Arc;

pub use ending::{END_RETRY_S, END_TRIES};
use freshness::Freshness;
pub use freshness::TEL_STALE_S;
use phase::{Phase, Starting};
use rounds::Rounds;
use status::Reporting;
pub use surroundings::MAX_REPORTED_THREATS;
use surroundings::Surroundings;

use crate::daemon::autopilot::stores::Stores;
use crate::daemon::autopilot::telemetry::Telemetry;
use crate::daemon::config::Airframe;
use crate::daemon::flight::resume::Resume;
use crate::daemon::guidance::pilot::{self, Action, Flown, Pilot, Progress};
use crate::daemon::guidance::tracker::{Measured, TrackerConfig};
use crate::daemon::params::{self, CoopParams};
use crate::daemon::planning::world::{self, World};
use crate::daemon::planning::{self, Candidates, Plan, PlanningError};
use cotiming_core::geom::V2;
use cotiming_core::team::{Dest, Members, Team, wire::Circle};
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
/// A MISSION_START waiting for the stores to be read again fails after this long (wall s).
pub const START_REFRESH_S: f64 = 10.0;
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
    /// The team's members (`[team] members`; this UAV alone without a team link).
    pub roster: Members,
    /// This run of the daemon, random: tells two daemons with one system id apart.
    pub incarnation: u32,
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

/// The mission of one UAV in its team (see the module's documentation).
pub struct Flight {
    cfg: FlightConfig,
    params: CoopParams,
    /// Where the flight is in a mission; each phase owns its data.
    phase: Phase,
    /// The autopilot's stores and the world built from them.
    known: Surroundings,
    /// The latest telemetry and its freshness.
    fresh: Freshness,
    team: Team,
    pilot: Pilot,
    plan_id: u16,
    /// This member's part in the team's rounds.
    rounds: Rounds,
    /// What has been told, and when.
    reporting: Reporting,
    /// The vehicle was seen in GUIDED since the daemon last asked for it (until then, a
    /// report of the mode it had is not someone else taking the vehicle back).
    saw_guided: bool,
}

impl Flight {
    pub fn new(cfg: FlightConfig, params: CoopParams, resume: Option<Resume>) -> Flight {
        let tcfg = TrackerConfig {
            airspeed_min: cfg.airframe.airspeed_min,
            airspeed_max: cfg.airframe.airspeed_max,
            ..TrackerConfig::default()
        };
        if let Some(r) = &resume {
            tracing::info!(
                "state file: a mission was in flight (plan {}); resuming once the vehicle is heard",
                r.plan_id
            );
        }
        let idle = Phase::Idle { paused: false };
        Flight {
            team: Team::new(cfg.system_id, cfg.roster, cfg.incarnation),
            plan_id: resume.as_ref().map_or(0, |r| r.plan_id),
            phase: match resume {
                Some(r) => Phase::Starting(Box::new(Starting {
                    resume: Some(r),
                    command: None,
                    before: idle,
                })),
                None => idle,
            },
            cfg,
            params,
            known: Surroundings::default(),
            fresh: Freshness::new(),
            pilot: Pilot::new(tcfg),
            rounds: Rounds::new(),
            reporting: Reporting::new(),
            saw_guided: false,
        }
    }

    pub fn team(&self) -> &Team {
        &self.team
    }

    pub fn pilot(&self) -> &Pilot {
        &self.pilot
    }

    pub fn world(&self) -> Option<&World> {
        self.known.world.as_ref()
    }

    /// Where the flight is in a mission.
    pub fn phase(&self) -> &Phase {
        &self.phase
    }

    /// The vehicle's time now (s, absolute), from the latest telemetry.
    fn now_v(&self) -> Option<VehicleTime> {
        self.fresh.now_v()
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
        let clock_ok = self.team.solo() || self.fresh.tel.is_some_and(|t| t.absolute);
        let base = self.fresh.tel.is_some() && self.known.world.is_some() && !self.phase.paused();
        let joinable = self.known.in_sync && clock_ok && !self.fresh.stale();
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

    /// New parameters (one changed): in a mission every change but COOP_TIMING
    /// (documentation) starts a new round.
    pub fn on_params(&mut self, now: WallTime, p: CoopParams, changed: usize) -> Vec<Out> {
        let mut out = Vec::new();
        self.params = p;
        self.rebuild_world(&mut out);
        if self.in_mission() && changed != params::TIMING {
            self.new_round(now, &mut out);
        }
        out
    }

    /// Whether a team mission is being flown (being agreed, flown, or arrived: an arrived
    /// member's time is fixed in the team's later rounds).
    pub fn in_mission(&self) -> bool {
        self.phase.in_mission()
    }

    /// A command addressed to this daemon: MISSION_START starts (or joins) the team mission;
    /// anything else is UNSUPPORTED.
    pub fn on_command(
        &mut self,
        now: WallTime,
        frame: &Frame,
        msg: Option<&MavMessage>,
    ) -> Vec<Out> {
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

    /// Time passing (wall): a start that waited too long for the stores, the team's
    /// heartbeat, re-sends and membership.
    pub fn tick(&mut self, now: WallTime) -> Vec<Out> {
        let mut out = Vec::new();
        self.start_timeout(now, &mut out);
        if self.in_mission() != self.reporting.said_in_mission {
            self.reporting.said_in_mission = self.in_mission();
            out.push(Out::InMission(self.reporting.said_in_mission));
        }
        if self.fresh.tick(now) {
            self.update_ready();
        }
        let mut ev = Vec::new();
        self.team.tick(now, &mut ev);
        self.handle(now, ev, &mut out);
        out
    }

    /// A message from the team link (from system `from`).
    pub fn on_team(&mut self, now: WallTime, from: u8, msg: &MavMessage) -> Vec<Out> {
        let mut out = Vec::new();
        let mut ev = Vec::new();
        self.team.receive(now, from, msg, &mut ev);
        self.handle(now, ev, &mut out);
        out
    }

    /// The lead (vehicle s) of a round's plan: enough for planning and agreeing at the
    /// vehicle's clock rate, three times over, and never less than [`REPLAN_LEAD_S`].
    fn lead(&self) -> f64 {
        let wall = self.rounds.plan_wall
            + if self.team.solo() {
                0.0
            } else {
                self.rounds.agree_wall
            };
        REPLAN_LEAD_S.max(3.0 * wall * self.fresh.clock.rate) * self.rounds.lead_boost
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
