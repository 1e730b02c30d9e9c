//! Flying the agreed plan between rounds: each measurement tracked, the arrival detected,
//! the autopilot's answers checked, and falling behind beyond recovery noticed.

use super::*;
use crate::daemon::flight::phase::EndAction;

impl Flight {
    /// The vehicle clock jumped by `jump` and has held at the new time: it is the clock now.
    /// The plan's times no longer mean what they did, so in a mission the aircraft holds its
    /// course and the team re-agrees from here.
    pub fn on_clock_reset(&mut self, now: WallTime, tel: Telemetry, jump: f64) -> Vec<Out> {
        let mut out = Vec::new();
        self.say(
            &mut out,
            MavSeverity::MAV_SEVERITY_WARNING,
            format!("vehicle clock jumped by {jump:+.1} s and held: taken as the clock now"),
        );
        // The clock's rate is measured afresh from here: across the step it would read as
        // the step over the wall time between two reports.
        self.fresh.restart_rate();
        self.take_report(now, tel);
        if self.phase.underway() {
            self.hold_here(&tel.m);
            self.new_round(now, &mut out);
        }
        out
    }

    /// The autopilot restarted under the daemon (its boot time went back): wherever the new
    /// boot finds the aircraft, the plan it flew is no longer where it is, so in a mission it
    /// holds and the team re-agrees from its first position report.
    pub fn on_autopilot_restart(&mut self) {
        let underway = self.phase.underway();
        if let Some(m) = self.phase.mission_mut() {
            m.replan_on_fix = underway;
        }
    }

    /// A position report as the vehicle's state now: fresh telemetry (a round plans from
    /// it), the clock's rate, the team's clock. Both a report and a clock reset come here: a
    /// reset handled as stale telemetry after an outage offered the round no function and
    /// ended the mission.
    fn take_report(&mut self, now: WallTime, tel: Telemetry) {
        let first = self.fresh.take(now, tel);
        if tel.absolute {
            self.team.set_clock(tel.m.t, now, self.fresh.clock.rate);
        }
        if first {
            self.update_ready();
        }
    }

    /// A measurement: tracking, arrival, the clock rate, falling behind, retries.
    pub fn on_telemetry(&mut self, now: WallTime, tel: Telemetry) -> Vec<Out> {
        let mut out = Vec::new();
        self.take_report(now, tel);
        self.pilot.set_air(tel.eas_per_tas, tel.wind);
        let replan = self
            .phase
            .mission_mut()
            .is_some_and(|m| std::mem::take(&mut m.replan_on_fix));
        if replan {
            self.hold_here(&tel.m);
            self.new_round(now, &mut out);
        }
        let actions = self.pilot.on_measurement(&tel.m);
        if tel.mode == Some(GUIDED) {
            self.saw_guided = true;
        } else if self.saw_guided && self.pilot.progress() == Progress::Flying && tel.mode.is_some()
        {
            // Someone else took the vehicle out of GUIDED: stand back until told again.
            self.say(
                &mut out,
                MavSeverity::MAV_SEVERITY_WARNING,
                format!(
                    "mode changed to {} by someone else: mission paused",
                    tel.mode.map_or("?".into(), plane_mode)
                ),
            );
            self.pilot.stop();
            *self.phase.settled_mut() = Phase::Idle { paused: true };
            self.team.leave();
            self.update_ready();
            self.status(&mut out);
            return out;
        }
        for a in actions {
            match a {
                Action::Setpoint(sp) => {
                    let accel = 9.81 * self.cfg.airframe.roll_limit.tan();
                    self.command_int(
                        &mut out,
                        MavCmd::MAV_CMD_GUIDED_CHANGE_HEADING,
                        MavFrame::MAV_FRAME_GLOBAL,
                        [
                            0.0,
                            (sp.course.to_degrees() as f32).rem_euclid(360.0) % 360.0,
                            accel as f32,
                            0.0,
                        ],
                        0.0,
                    );
                    self.command_int(
                        &mut out,
                        MavCmd::MAV_CMD_GUIDED_CHANGE_SPEED,
                        MavFrame::MAV_FRAME_GLOBAL,
                        [0.0, sp.airspeed as f32, 0.0, 0.0],
                        0.0,
                    );
                }
                Action::Arrived(pilot::Arrival { at, miss, error }) => {
                    self.say(
                        &mut out,
                        MavSeverity::MAV_SEVERITY_NOTICE,
                        format!(
                            "arrived: {error:+.2} s from the plan, {miss:.1} m from the target (boot {:.2} s)",
                            at - tel.clock_offset
                        ),
                    );
                    self.arrived(&mut out);
                }
                Action::Missed { closest } => {
                    self.say(
                        &mut out,
                        MavSeverity::MAV_SEVERITY_ERROR,
                        format!("missed the target: closest {closest:.0} m"),
                    );
                    self.arrived(&mut out);
                }
            }
        }
        self.check_behind(now, &tel, &mut out);
        self.check_end(&tel, &mut out);
        self.threat_round_if_due(now, tel.m.t, &mut out);
        if self.rounds.retry_at.is_some_and(|t| tel.m.t >= t) {
            self.rounds.retry_at = None;
            if self.in_mission() {
                self.new_round(now, &mut out);
            }
        }
        self.try_resume(now, &mut out);
        if tel.m.t - self.reporting.last_status >= 1.0 {
            self.status(&mut out);
        }
        out
    }

    /// Falling behind the reference by more than the speed range can make up (for a few
    /// seconds, not just after a turn) makes the team re-agree from where this UAV really is.
    pub(super) fn check_behind(&mut self, now: WallTime, tel: &Telemetry, out: &mut Vec<Out>) {
        let Some(f) = self.pilot.flown() else { return };
        let Some(sp) = self.pilot.last_setpoint() else {
            return;
        };
        if f.hold || self.pilot.progress() != Progress::Flying || !self.in_mission() {
            self.rounds.behind_since = None;
            return;
        }
        let t = tel.m.t;
        let remaining = f.plan.arrival - t;
        let p = self.planning_params();
        let (lo, hi) = (p.get(params::V_MIN), p.get(params::V_MAX));
        let need = f.plan.speed - sp.along / remaining.max(1e-3);
        let off = (sp.along / f.plan.speed).abs();
        let cannot = need > hi + BEHIND_MARGIN || need < lo - BEHIND_MARGIN;
        if remaining < 2.0 * self.lead() + 10.0 || off < 2.0 || !cannot {
            self.rounds.behind_since = None;
            return;
        }
        let since = *self.rounds.behind_since.get_or_insert(t);
        if t - since < BEHIND_FOR_S || t - self.rounds.last_behind < BEHIND_GAP_S {
            return;
        }
        self.rounds.behind_since = None;
        self.rounds.last_behind = t;
        self.say(
            out,
            MavSeverity::MAV_SEVERITY_WARNING,
            format!(
                "{:.1} s {} the plan, which would need {need:.1} m/s (speeds {lo:.1}..{hi:.1}): re-agreeing from here",
                off,
                if sp.along < 0.0 { "behind" } else { "ahead of" }
            ),
        );
        self.hold_here(&tel.m);
        self.new_round(now, out);
    }

    /// Holds the measured course from `m` (the next plan starts on this straight).
    pub(super) fn hold_here(&mut self, m: &Measured) {
        let rate = self.params.get(params::TURN_RATE).to_radians();
        if let Ok(plan) = planning::hold(m, HOLD_S, rate) {
            let target = self
                .known
                .world
                .as_ref()
                .map_or(V2::zeros(), |w| w.target.pos);
            self.pilot.fly(Flown {
                id: self.plan_id,
                plan,
                target,
                radius: 0.0,
                hold: true,
            });
        }
    }

    /// A COMMAND_ACK from the autopilot for one of ours.
    pub fn on_ack(&mut self, _now: WallTime, a: &COMMAND_ACK_DATA) -> Vec<Out> {
        let mut out = Vec::new();
        if a.result == MavResult::MAV_RESULT_ACCEPTED {
            return out;
        }
        if let (MavCmd::MAV_CMD_DO_SET_MODE, Some(EndAction { name, .. })) =
            (a.command, self.phase.end_action().copied())
        {
            self.say(
                &mut out,
                MavSeverity::MAV_SEVERITY_WARNING,
                format!(
                    "the autopilot refused {name} after the arrival ({:?})",
                    a.result
                ),
            );
            return out;
        }
        let now = self.now_v().unwrap_or(VehicleTime(0.0));
        let guided_cmd = matches!(
            a.command,
            MavCmd::MAV_CMD_GUIDED_CHANGE_HEADING
                | MavCmd::MAV_CMD_GUIDED_CHANGE_SPEED
                | MavCmd::MAV_CMD_GUIDED_CHANGE_ALTITUDE
        );
        if now - self.reporting.last_ack_warning >= 5.0 {
            self.reporting.last_ack_warning = now;
            self.say(
                &mut out,
                MavSeverity::MAV_SEVERITY_WARNING,
                format!("autopilot answered {:?} with {:?}", a.command, a.result),
            );
        }
        if guided_cmd
            && a.result == MavResult::MAV_RESULT_FAILED
            && self.pilot.progress() == Progress::Flying
            && !self.saw_guided
        {
            self.set_guided(&mut out);
        }
        out
    }
}

/// ArduPlane's name of a custom mode, for what is said ("mode 9" for one not named here).
fn plane_mode(mode: u32) -> String {
    const NAMES: [&str; 16] = [
        "MANUAL",
        "CIRCLE",
        "STABILIZE",
        "TRAINING",
        "ACRO",
        "FBWA",
        "FBWB",
        "CRUISE",
        "AUTOTUNE",
        "",
        "AUTO",
        "RTL",
        "LOITER",
        "TAKEOFF",
        "AVOID_ADSB",
        "GUIDED",
    ];
    match NAMES.get(mode as usize) {
        Some(n) if !n.is_empty() => (*n).to_string(),
        _ => format!("mode {mode}"),
    }
}
