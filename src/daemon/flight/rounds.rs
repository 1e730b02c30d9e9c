//! The flight's part in the team's rounds: joining a teammate's mission, planning this
//! member's function when a round begins (from where it will be, on the plan it flies now),
//! publishing it, and flying what the team agrees. A round under way is the Agreeing phase;
//! its agreement (or failure) settles it into Flying.

use super::*;
use cotiming_core::cf::Piece;
use cotiming_core::team::{Agreement, Event, Members, Offer};

/// An aircraft further than this from where its plan has it (seconds of the plan's speed,
/// along and across together) is off the plan: a re-plan starts from where it really is,
/// not from where the plan would have it (after a long autopilot-link outage it flew its
/// last course straight on, hundreds of metres from the plan, and a splice onto the plan
/// put the new one's start there: it was at once 40 s "ahead" of it, and the team went
/// through four more rounds before it flew a plan from where it was).
pub const OFF_PLAN_S: f64 = 4.0;

/// A planning job running for a round.
#[derive(Debug, Clone, Copy)]
pub(super) struct Job {
    pub id: u64,
    /// When it was asked for (wall s).
    pub asked: WallTime,
}

/// This member's work on the current round.
#[derive(Debug, Clone)]
pub(super) struct RoundWork {
    pub mission: u32,
    pub round: u32,
    /// Wall time the round began here.
    pub started: WallTime,
    pub job: Option<Job>,
    pub candidates: Option<Candidates>,
    /// Published a fixed arrival (arrived, or too close to change).
    pub fixed: bool,
}

/// The rounds as this member takes part in them: its work on the current one, how long
/// planning and agreeing took (the lead of the next), and when the next is due for a reason
/// of its own (a retry, threats reported, falling behind).
#[derive(Debug, Clone)]
pub(super) struct Rounds {
    pub work: Option<RoundWork>,
    pub next_job: u64,
    /// Wall seconds planning and agreeing took last (moving averages).
    pub plan_wall: f64,
    pub agree_wall: f64,
    /// Grows when agreements come too late for their start.
    pub lead_boost: f64,
    /// A round again then (vehicle s): after one that failed, or a plan entering a keep-out.
    pub retry_at: Option<VehicleTime>,
    /// Rounds for teammates' threat reports: when the last began, and the one waiting for
    /// [`THREAT_ROUND_GAP_S`] to pass (vehicle s).
    pub threat_round_at: VehicleTime,
    pub threat_round_due: Option<VehicleTime>,
    /// Falling behind the plan beyond recovery since then, and when it last made the team
    /// re-agree (vehicle s).
    pub behind_since: Option<VehicleTime>,
    pub last_behind: VehicleTime,
    /// The world changed while the stores were downloading: a round is due once they are in.
    pub when_synced: bool,
    /// The paths of the last rounds before the current one: a teammate's commit of one of them
    /// can arrive after this member has moved on (it then flies that agreement).
    pub recent: std::collections::VecDeque<(u32, u32, Candidates)>,
}

/// Rounds whose paths are kept after the next begins.
pub const RECENT_ROUNDS: usize = 4;

impl Rounds {
    pub fn new() -> Rounds {
        Rounds {
            work: None,
            next_job: 0,
            plan_wall: 0.01,
            agree_wall: 0.05,
            lead_boost: 1.0,
            retry_at: None,
            threat_round_at: VehicleTime::NEG_INFINITY,
            threat_round_due: None,
            behind_since: None,
            last_behind: VehicleTime::NEG_INFINITY,
            when_synced: false,
            recent: std::collections::VecDeque::new(),
        }
    }
}

impl Flight {
    /// What the team machine said.
    pub(super) fn handle(&mut self, now: WallTime, events: Vec<Event>, out: &mut Vec<Out>) {
        for e in events {
            match e {
                Event::Send(d, m) => out.push(Out::Team(d, m)),
                Event::NeedFunction { mission, round } => {
                    self.need_function(now, mission, round, out)
                }
                Event::Joined { mission, by } => {
                    // Idle, or arrived in an earlier mission: this one is new work. Flying an
                    // earlier mission's plan, it keeps it until this one's round re-plans.
                    let fresh = !self.phase.underway();
                    if let (true, Some(tel)) = (fresh, self.fresh.tel) {
                        self.say(
                            out,
                            MavSeverity::MAV_SEVERITY_INFO,
                            format!("joining team mission {mission} (started by UAV {by})"),
                        );
                        *self.phase.settled_mut() = Phase::Agreeing(self.begin(&tel));
                        self.update_ready();
                        self.hold_here(&tel.m);
                        self.set_guided(out);
                    }
                    self.team.set_arrived(false);
                }
                Event::Round {
                    mission,
                    round,
                    view,
                } => {
                    tracing::info!("team mission {mission} round {round}: members {view}");
                    if !self.team.solo() {
                        let missing = self.team.roster().minus(&view);
                        let tail = if missing.is_empty() {
                            String::new()
                        } else {
                            format!(" (not {missing}: not reachable, left out, or a shared id)")
                        };
                        self.say(
                            out,
                            MavSeverity::MAV_SEVERITY_INFO,
                            format!("team round {round}: agreeing with UAVs {view}{tail}"),
                        );
                    }
                    self.status(out);
                }
                Event::Agreed(a) => self.on_agreed(now, a, out),
                Event::Failed {
                    round,
                    members,
                    error,
                    ..
                } => self.on_failed(round, members, &error, out),
                Event::Lost(id) => {
                    let text = format!(
                        "team: UAV {id} lost (unreachable {:.1} s, left out, or its id shared)",
                        cotiming_core::team::SILENCE_S
                    );
                    self.say(out, MavSeverity::MAV_SEVERITY_WARNING, text);
                }
                Event::Back(id) => self.say(
                    out,
                    MavSeverity::MAV_SEVERITY_INFO,
                    format!("team: UAV {id} counted again"),
                ),
                Event::Threats { from, circles } => self.on_threats(now, from, &circles, out),
                Event::Note(s) => self.say(out, MavSeverity::MAV_SEVERITY_WARNING, s),
            }
        }
    }

    /// The round under way is settled (agreed, or failed): Agreeing becomes Flying.
    fn settle(&mut self) {
        if let Phase::Agreeing(m) = *self.phase.settled() {
            *self.phase.settled_mut() = Phase::Flying(m);
        }
    }

    pub(super) fn new_round(&mut self, now: WallTime, out: &mut Vec<Out>) {
        // Any round plans in the world as it is now: threats waiting for theirs are in it.
        self.rounds.threat_round_due = None;
        let mut ev = Vec::new();
        self.team.new_round(now, &mut ev);
        self.handle(now, ev, out);
    }

    fn need_function(&mut self, now: WallTime, mission: u32, round: u32, out: &mut Vec<Out>) {
        // A round begun anywhere in the team plans in the world as it is now: threats waiting
        // for a round of their own are in this one, and the gap runs from it. (Reports reach
        // every member, forwarded: each would otherwise start its own round for them.)
        if self.rounds.threat_round_due.take().is_some() {
            self.rounds.threat_round_at = self.now_v().unwrap_or(self.rounds.threat_round_at);
        }
        if let Phase::Flying(m) = *self.phase.settled() {
            *self.phase.settled_mut() = Phase::Agreeing(m);
        }
        if let Some(w) = self.rounds.work.take()
            && let Some(c) = w.candidates
        {
            self.rounds.recent.push_back((w.mission, w.round, c));
            while self.rounds.recent.len() > RECENT_ROUNDS {
                self.rounds.recent.pop_front();
            }
        }
        self.rounds.work = Some(RoundWork {
            mission,
            round,
            started: now,
            job: None,
            candidates: None,
            fixed: false,
        });
        if self.phase.arrived() {
            let at = flown_plan(&self.pilot).map(|p| p.arrival);
            self.publish_fixed(now, at, out);
            return;
        }
        if self.fresh.stale() {
            // No fresh telemetry (the autopilot link is down): where the aircraft will be is
            // not known, so it keeps its plan and time.
            let at = flown_plan(&self.pilot).map(|p| p.arrival);
            self.say(
                out,
                MavSeverity::MAV_SEVERITY_WARNING,
                "no fresh telemetry: keeping the current plan and its time in this round".into(),
            );
            self.publish_fixed(now, at, out);
            return;
        }
        // A job of an earlier round may still run: its result will be of no use and is
        // dropped (jobs are a few milliseconds; waiting for it would only add latency).
        self.start_job(now, out);
    }

    /// Plans this member's function for the current round, from where the aircraft will be
    /// `lead` seconds from now on the plan it flies (a straight held if it flies none).
    fn start_job(&mut self, now: WallTime, out: &mut Vec<Out>) {
        let (Some(w), Some(tel)) = (self.known.world.clone(), self.fresh.tel) else {
            return;
        };
        let t_from = tel.m.t + self.lead();
        let min_straight =
            self.params.get(params::V_MAX) / self.params.get(params::TURN_RATE).to_radians();
        if let Some(p) = flown_plan(&self.pilot) {
            if p.arrival - tel.m.t < self.lead() + 5.0 {
                let at = Some(p.arrival);
                self.say(
                    out,
                    MavSeverity::MAV_SEVERITY_INFO,
                    "too close to the arrival to change the plan: its time is fixed".into(),
                );
                self.publish_fixed(now, at, out);
                return;
            }
        }
        if let (Some(f), Some(sp)) = (self.pilot.flown(), self.pilot.last_setpoint()) {
            let off = sp.along.hypot(sp.cross);
            if !f.hold && off > OFF_PLAN_S * f.plan.speed {
                let text = format!(
                    "{off:.0} m off plan {} ({:.1} s {}, {:.0} m to the side): re-planning from where the aircraft is",
                    f.id,
                    (sp.along / f.plan.speed).abs(),
                    if sp.along < 0.0 { "behind" } else { "ahead" },
                    sp.cross.abs()
                );
                self.say(out, MavSeverity::MAV_SEVERITY_NOTICE, text);
                self.hold_here(&tel.m);
            }
        }
        // Where the plan flown will have the aircraft: on a straight long enough for any entry
        // turn, else on the next straight, else (a plan of turns) wherever it is then. The
        // plan flown is kept until the team agrees, so a failed round leaves it in place.
        // Each step down that chain is said: the new plan starts somewhere less good.
        let mut fallback = None;
        let spliced = self.pilot.latest().and_then(|f| {
            planning::splice(&f.plan, t_from, min_straight, &w.keep_out)
                .or_else(|| planning::splice(&f.plan, t_from, 0.0, &w.keep_out))
                .or_else(|| {
                    if f.hold {
                        None
                    } else {
                        fallback = Some(format!(
                            "re-planning from mid-turn: plan {} has no straight left clear of the keep-outs",
                            f.id
                        ));
                        planning::state_at(&f.plan, t_from)
                    }
                })
        });
        if let Some(text) = fallback.filter(|_| spliced.is_some()) {
            self.say(out, MavSeverity::MAV_SEVERITY_NOTICE, text);
        }
        let start = match spliced {
            Some(s) => s,
            None => {
                if self.pilot.latest().is_some() {
                    self.say(
                        out,
                        MavSeverity::MAV_SEVERITY_NOTICE,
                        "re-planning from a hold here: the plan flown cannot be joined".into(),
                    );
                }
                self.hold_here(&tel.m);
                let held = self
                    .pilot
                    .latest()
                    .and_then(|f| planning::splice(&f.plan, t_from, 0.0, &[]));
                match held {
                    Some(s) => s,
                    None => return,
                }
            }
        };
        self.rounds.next_job += 1;
        let id = self.rounds.next_job;
        if let Some(work) = &mut self.rounds.work {
            work.job = Some(Job { id, asked: now });
        }
        out.push(Out::Plan(Box::new(PlanJob {
            id,
            world: w,
            params: self.planning_params(),
            start,
        })));
    }

    fn ts_min_us(&self) -> u64 {
        self.ts_min().map_or(0, |t| t.unix_us().max(1))
    }

    /// Publishes a function fixed at `arrival` (arrived, or no time to change): the team's Ts
    /// must fit it. Without an arrival, a function with no pieces (no path).
    fn publish_fixed(&mut self, now: WallTime, arrival: Option<VehicleTime>, out: &mut Vec<Out>) {
        let Some(work) = &mut self.rounds.work else {
            return;
        };
        work.fixed = true;
        let (mission, round) = (work.mission, work.round);
        let offer = match arrival {
            Some(t) => Offer {
                t0_us: (t - 1.0).unix_us(),
                ts_min_us: self.ts_min_us(),
                delta: self.params.values[params::DELTA],
                tau: self.params.values[params::TAU],
                flags: CoopFunctionFlags::COOP_FUNCTION_FIXED.bits(),
                pieces: vec![Piece {
                    theta_min: 1.0,
                    theta_max: 1.0,
                    a: 0.0,
                    b: 0.0,
                }],
            },
            None => Offer {
                t0_us: self.now_v().map_or(0, VehicleTime::unix_us),
                ts_min_us: self.ts_min_us(),
                delta: self.params.values[params::DELTA],
                tau: self.params.values[params::TAU],
                flags: CoopFunctionFlags::COOP_FUNCTION_NO_PATH.bits(),
                pieces: Vec::new(),
            },
        };
        let mut ev = Vec::new();
        self.team.publish(now, mission, round, &offer, &mut ev);
        self.handle(now, ev, out);
    }

    /// A planning job finished.
    pub fn on_planned(
        &mut self,
        now: WallTime,
        id: u64,
        result: Result<Candidates, PlanningError>,
    ) -> Vec<Out> {
        let mut out = Vec::new();
        let current = self
            .rounds
            .work
            .as_ref()
            .and_then(|w| w.job)
            .filter(|j| j.id == id);
        if let Some(Job { asked, .. }) = current {
            let took = (now - asked).max(0.0);
            self.rounds.plan_wall = 0.5 * self.rounds.plan_wall + 0.5 * took;
            let ts_min = self.ts_min();
            if let Some(c) = result.as_ref().ok().filter(|c| c.truncated) {
                self.say(
                    &mut out,
                    MavSeverity::MAV_SEVERITY_WARNING,
                    format!(
                        "path search stopped at its cap of {} walks: these {} paths may not be the best",
                        c.walks,
                        c.candidates.len()
                    ),
                );
            }
            if let Ok(c) = &result {
                for w in &c.waived {
                    let text = if w.edge <= 0.0 {
                        format!(
                            "the plan starts inside keep-out zone {}: its paths leave it, keeping at least {:.0} m from its centre",
                            w.index, w.kept
                        )
                    } else {
                        format!(
                            "keep-out zone {} is {:.0} m from where the plan starts, too close to turn away from: its paths cross it, keeping at least {:.0} m from its centre",
                            w.index, w.edge, w.kept
                        )
                    };
                    self.say(&mut out, MavSeverity::MAV_SEVERITY_CRITICAL, text);
                }
            }
            let Some(work) = &mut self.rounds.work else {
                return out;
            };
            work.job = None;
            let (mission, round) = (work.mission, work.round);
            match result {
                Ok(c) => {
                    let offer = planning::offer(&c, &self.params, ts_min);
                    work.candidates = Some(c);
                    let mut ev = Vec::new();
                    self.team.publish(now, mission, round, &offer, &mut ev);
                    self.handle(now, ev, &mut out);
                }
                Err(e) => {
                    let keep = flown_plan(&self.pilot).map(|p| p.arrival);
                    let tail = if keep.is_some() {
                        "; keeping the current plan and its time"
                    } else {
                        ""
                    };
                    self.say(
                        &mut out,
                        MavSeverity::MAV_SEVERITY_ERROR,
                        format!("planning failed: {e}{tail}"),
                    );
                    self.warn_if_entering(&mut out);
                    self.publish_fixed(now, keep, &mut out);
                }
            }
        } else {
            tracing::debug!("planning job {id} finished after its round: dropped");
        }
        out
    }

    /// The plan kept (no new one could be made) enters a keep-out ahead: said at CRITICAL, and
    /// the team tries again soon, from further on (the geometry changes as the aircraft flies).
    fn warn_if_entering(&mut self, out: &mut Vec<Out>) {
        let (Some(p), Some(w), Some(now_v)) = (
            flown_plan(&self.pilot),
            self.known.world.as_ref(),
            self.now_v(),
        ) else {
            return;
        };
        let from = (now_v - p.t0).max(0.0);
        let Some((i, at)) = planning::entered_after(&p.path, from, &w.keep_out) else {
            return;
        };
        let text = format!(
            "the plan flown enters keep-out zone {i} in {:.0} s and no other path was found: trying again in {:.0} s",
            at - from,
            RETRY_FAST_S
        );
        self.say(out, MavSeverity::MAV_SEVERITY_CRITICAL, text);
        self.rounds.retry_at = Some(now_v + RETRY_FAST_S);
    }

    fn ts_min(&self) -> Option<VehicleTime> {
        self.phase.mission().and_then(|m| m.ts_min)
    }

    fn on_agreed(&mut self, now: WallTime, a: Agreement, out: &mut Vec<Out>) {
        let me = self.cfg.system_id;
        let ours = self
            .rounds
            .work
            .as_ref()
            .is_none_or(|w| (w.mission, w.round) == (a.mission, a.round));
        if ours {
            self.settle();
        }
        let (Some(mine), Some(f)) = (a.assignment(me).copied(), a.function(me).cloned()) else {
            return;
        };
        // A teammate's commit of an older round than the one flown (it arrived late): the
        // plan flown is already newer.
        if flown_plan(&self.pilot)
            .is_some_and(|p| p.mission == a.mission && cotiming_core::team::after(p.round, a.round))
        {
            return;
        }
        if let Some(w) = &self.rounds.work {
            if (w.mission, w.round) == (a.mission, a.round) {
                self.rounds.agree_wall =
                    0.5 * self.rounds.agree_wall + 0.5 * (now - w.started).max(0.0);
            }
        }
        let boot = |t: f64| t - self.fresh.tel.map_or(0.0, |t| t.clock_offset);
        if !self.team.solo() {
            let text = format!(
                "team round {} agreed (UAVs {}): Ts boot {:.1} s; UAV {me} arrives Ts{:+.1} s (boot {:.1} s)",
                a.round,
                a.members,
                boot(a.decision.ts),
                mine.arrival - a.decision.ts,
                boot(mine.arrival)
            );
            self.say(out, MavSeverity::MAV_SEVERITY_INFO, text);
        }
        if f.flags & CoopFunctionFlags::COOP_FUNCTION_FIXED.bits() != 0 {
            self.status(out);
            return;
        }
        let cands = self
            .rounds
            .work
            .as_ref()
            .filter(|w| (w.mission, w.round) == (a.mission, a.round))
            .and_then(|w| w.candidates.clone())
            .or_else(|| {
                self.rounds
                    .recent
                    .iter()
                    .find(|(m, r, _)| (*m, *r) == (a.mission, a.round))
                    .map(|(_, _, c)| c.clone())
            });
        let (Some(c), Some(w)) = (cands, self.known.world.clone()) else {
            self.say(
                out,
                MavSeverity::MAV_SEVERITY_ERROR,
                format!(
                    "team round {} agreed, but this UAV has no paths for it",
                    a.round
                ),
            );
            return;
        };
        let plan = planning::smooth(
            &c,
            mine.piece,
            mine.theta,
            VehicleTime(f.t0()),
            VehicleTime(a.decision.ts),
            mine.cost,
            &w.keep_out,
            (a.mission, a.round, a.members),
        );
        match plan {
            Ok(p) => {
                let late = self.now_v().map_or(0.0, |t| t - p.t0);
                if late > LATE_S {
                    self.rounds.lead_boost = (self.rounds.lead_boost * 2.0).min(16.0);
                    self.say(
                        out,
                        MavSeverity::MAV_SEVERITY_WARNING,
                        format!(
                            "team round {} agreed {late:.1} s after this UAV's plan begins: re-agreeing with more lead",
                            a.round
                        ),
                    );
                    self.new_round(now, out);
                    return;
                }
                self.rounds.lead_boost = (self.rounds.lead_boost * 0.5).max(1.0);
                self.fly(now, p, out);
            }
            Err(e) => {
                self.say(
                    out,
                    MavSeverity::MAV_SEVERITY_ERROR,
                    format!("cannot fly the agreed path: {e}; keeping the current plan"),
                );
                self.rounds.retry_at = self.now_v().map(|t| t + RETRY_S);
            }
        }
    }

    fn on_failed(
        &mut self,
        round: u32,
        members: Members,
        error: &cotiming_core::cm::CmError,
        out: &mut Vec<Out>,
    ) {
        self.settle();
        let who = if self.team.solo() {
            String::new()
        } else {
            format!("team round {round} (UAVs {members}): ")
        };
        self.say(
            out,
            MavSeverity::MAV_SEVERITY_ERROR,
            format!("{who}timing cannot be met: {error}"),
        );
        let back = if flown_plan(&self.pilot).is_none() && self.in_mission() {
            // Holding for a re-agreement that failed: the last good plan flies on.
            self.pilot.back_to_last_plan()
        } else {
            None
        };
        if let Some(id) = back {
            self.say(
                out,
                MavSeverity::MAV_SEVERITY_WARNING,
                format!("back to plan {id} from the hold; trying again in {RETRY_S:.0} s"),
            );
            self.rounds.retry_at = self.now_v().map(|t| t + RETRY_S);
            self.status(out);
            return;
        }
        match flown_plan(&self.pilot).map(|_| self.plan_id) {
            None => {
                self.say(
                    out,
                    MavSeverity::MAV_SEVERITY_ERROR,
                    "mission not started".into(),
                );
                self.pilot.stop();
                *self.phase.settled_mut() = Phase::Idle { paused: false };
                self.team.leave();
                self.update_ready();
            }
            Some(id) => {
                self.say(
                    out,
                    MavSeverity::MAV_SEVERITY_WARNING,
                    format!("keeping plan {id}; trying again in {RETRY_S:.0} s"),
                );
                self.rounds.retry_at = self.now_v().map(|t| t + RETRY_S);
            }
        }
        self.status(out);
    }

    /// Flies `plan`: at once, or from its start if that is later (a splice onto the flown
    /// path), in GUIDED at the target's altitude.
    fn fly(&mut self, now: WallTime, plan: Plan, out: &mut Vec<Out>) {
        let Some(w) = self.known.world.clone() else {
            return;
        };
        self.rounds.retry_at = None;
        let first = flown_plan(&self.pilot).is_none();
        self.plan_id = self.plan_id.wrapping_add(1);
        let (arrival, speed, piece, n, t0, duration) = (
            plan.arrival,
            plan.speed,
            plan.piece,
            plan.candidates.len(),
            plan.t0,
            plan.path.duration(),
        );
        if self.cfg.geojson {
            out.push(Out::SaveGeoJson(
                crate::daemon::planning::geojson::plan_geojson(
                    &self.cfg.frame,
                    &plan,
                    self.plan_id,
                    &w,
                ),
            ));
        }
        let wind = self.pilot.wind();
        let (need_lo, need_hi) =
            planning::airspeeds_needed(&plan.path, wind, self.pilot.eas_per_tas());
        let af = &self.cfg.airframe;
        let outside = need_lo < af.airspeed_min - 0.5 || need_hi > af.airspeed_max + 0.5;
        self.pilot.fly(Flown {
            id: self.plan_id,
            plan,
            target: w.target.pos,
            radius: w.target.radius,
            hold: false,
        });
        if outside {
            self.say(
                out,
                MavSeverity::MAV_SEVERITY_WARNING,
                format!(
                    "plan {} in the wind of {:.1} m/s needs airspeeds {need_lo:.1}..{need_hi:.1} m/s, outside the airframe's {:.0}..{:.0}: \
                     where it cannot it will drift off its time, and re-agree",
                    self.plan_id,
                    wind.norm(),
                    af.airspeed_min,
                    af.airspeed_max
                ),
            );
        }
        // GUIDED first (the autopilot refuses guided setpoints otherwise), then the altitude,
        // then the first course and speed from the latest measurement.
        if self.fresh.tel.and_then(|t| t.mode) != Some(GUIDED) {
            self.set_guided(out);
        }
        self.saw_guided = false;
        self.target_altitude(out, &w.target);
        let kind = if first { "planned" } else { "replanned" };
        let offset = self.fresh.tel.map_or(0.0, |t| t.clock_offset);
        let since = self.fresh.tel.map_or(t0, |t| t.m.t) - t0;
        let text = format!(
            "{kind} {}: arrive in {:.1} s (boot {:.1} s), path {}/{n}, {speed:.1} m/s",
            self.plan_id,
            duration - since,
            arrival - offset,
            piece + 1
        );
        self.say(out, MavSeverity::MAV_SEVERITY_INFO, text);
        let ts_min = self.ts_min();
        let state = self
            .pilot
            .latest()
            .map(|f| Resume::of(f.id, self.known.stores.as_deref(), &f.plan, ts_min));
        out.push(Out::SaveState(Resume::to_text(state.as_ref())));
        if let Some(tel) = self.fresh.tel {
            out.extend(self.on_telemetry(now, tel));
        }
        self.status(out);
    }
}
