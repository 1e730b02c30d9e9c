//! How a mission begins: MISSION_START (refused with the reason while the daemon cannot take
//! part; on an autopilot without store ids, after the mission and fence are read again), and
//! a state file's mission resumed after a restart.

use super::*;
use crate::daemon::flight::phase::{Mission, StartCommand};

impl Flight {
    /// MISSION_START: refused with the reason while the daemon cannot take part; otherwise
    /// accepted, and the team mission is started (or, when one is in progress, it is kept:
    /// a repeated start changes nothing).
    pub(super) fn mission_start(&mut self, now: WallTime, from: (u8, u8), out: &mut Vec<Out>) {
        let command = MavCmd::MAV_CMD_MISSION_START;
        let polled = self.known.stores.as_ref().is_some_and(|s| s.polled);
        let why = if self.fresh.tel.is_none() {
            Some("no telemetry from the vehicle yet")
        } else if self.known.stores.is_none() || (!self.known.in_sync && !polled) {
            Some("mission and fence still downloading")
        } else {
            None
        };
        if let Some(text) = why {
            self.ack(
                out,
                from,
                command,
                MavResult::MAV_RESULT_TEMPORARILY_REJECTED,
            );
            let text = format!("mission start refused: {text}");
            self.say(out, MavSeverity::MAV_SEVERITY_WARNING, text);
            return;
        }
        if self.phase.underway() {
            self.ack(out, from, command, MavResult::MAV_RESULT_ACCEPTED);
            self.say(
                out,
                MavSeverity::MAV_SEVERITY_INFO,
                format!(
                    "mission start: team mission {} already in progress (round {})",
                    self.team.mission(),
                    self.team.round()
                ),
            );
            return;
        }
        // An autopilot that gives no ids for its stores (ArduPilot): they are read again first,
        // so a mission uploaded a moment ago is the one flown; the final answer follows.
        if polled {
            if self.phase.starting().is_none_or(|s| s.command.is_none()) {
                let command = Some(StartCommand {
                    asked_by: from,
                    since: now,
                });
                match &mut self.phase {
                    Phase::Starting(s) => s.command = command,
                    p => {
                        let before = std::mem::replace(p, Phase::Idle { paused: false });
                        *p = Phase::Starting(Box::new(Starting {
                            resume: None,
                            command,
                            before,
                        }));
                    }
                }
                self.say(
                    out,
                    MavSeverity::MAV_SEVERITY_INFO,
                    "mission start: reading the mission and fence again".into(),
                );
                out.push(Out::RefreshStores);
            }
            self.ack(out, from, command, MavResult::MAV_RESULT_IN_PROGRESS);
            return;
        }
        self.mission_start_now(now, from, out);
    }

    /// The start itself, with the stores known to be the autopilot's: refused (DENIED, with the
    /// reason) without a usable target or, in a team, an absolute clock.
    pub(super) fn mission_start_now(&mut self, now: WallTime, from: (u8, u8), out: &mut Vec<Out>) {
        let command = MavCmd::MAV_CMD_MISSION_START;
        let why = match self.fresh.tel {
            _ if self.known.world.is_none() => {
                Some("no usable mission target (see earlier errors)")
            }
            Some(t) if !t.absolute && !self.team.solo() => Some(
                "no absolute clock: the vehicle's SYSTEM_TIME has no unix time (no GPS fix?), and a team mission compares times",
            ),
            _ => None,
        };
        if let Some(text) = why {
            self.ack(out, from, command, MavResult::MAV_RESULT_DENIED);
            let text = format!("mission start refused: {text}");
            self.say(out, MavSeverity::MAV_SEVERITY_WARNING, text);
            return;
        }
        self.ack(out, from, command, MavResult::MAV_RESULT_ACCEPTED);
        let Some(tel) = self.fresh.tel else { return };
        if !tel.absolute && !self.fresh.clock_warned {
            self.fresh.clock_warned = true;
            self.say(
                out,
                MavSeverity::MAV_SEVERITY_WARNING,
                "no absolute clock (SYSTEM_TIME has no unix time): timing on the vehicle's boot time".into(),
            );
        }
        // A new mission: whatever it was (idle, paused, arrived, a state file's mission not yet
        // resumed), the flight now agrees on this one.
        self.rounds.retry_at = None;
        self.phase = Phase::Agreeing(self.begin(&tel));
        self.update_ready();
        self.pilot.forget_last_plan();
        self.hold_here(&tel.m);
        self.set_guided(out);
        // After an arrival the team still counts this member arrived (`begin` leaves that to
        // the team): so the start is a new mission, not a new round of the one flown, whose
        // arrived members would join it with their old times.
        let mut ev = Vec::new();
        if !self.team.start_mission(now, &mut ev) {
            self.team.new_round(now, &mut ev);
        }
        self.handle(now, ev, out);
        self.status(out);
    }

    /// The mission beginning here (started or joined): Ts no earlier than COOP_TS_MIN from now.
    pub(super) fn begin(&self, tel: &Telemetry) -> Mission {
        let ts_min = self.params.get(params::TS_MIN);
        Mission {
            ts_min: (ts_min > 0.0).then_some(tel.m.t + ts_min),
            replan_on_fix: false,
        }
    }

    /// The MISSION_START waiting for the stores, taken to be answered now: the flight leaves
    /// Starting unless a state file's mission still waits too.
    pub(super) fn take_start_command(&mut self) -> Option<StartCommand> {
        let c = self.starting_mut()?.command.take()?;
        self.leave_starting_when_done();
        Some(c)
    }

    /// The state file's mission, taken to be resumed now (as [`Self::take_start_command`]).
    fn take_resume(&mut self) -> Option<Resume> {
        let r = self.starting_mut()?.resume.take()?;
        self.leave_starting_when_done();
        Some(r)
    }

    fn starting_mut(&mut self) -> Option<&mut Starting> {
        match &mut self.phase {
            Phase::Starting(s) => Some(s),
            _ => None,
        }
    }

    /// A start with nothing left to wait for becomes the phase it was over.
    fn leave_starting_when_done(&mut self) {
        if let Phase::Starting(s) = &mut self.phase
            && s.resume.is_none()
            && s.command.is_none()
        {
            self.phase = std::mem::replace(&mut s.before, Phase::Idle { paused: false });
        }
    }

    /// A MISSION_START that waited [`START_REFRESH_S`] for the stores fails: FAILED, said, and
    /// the flight goes on in the phase it had.
    pub(super) fn start_timeout(&mut self, now: WallTime, out: &mut Vec<Out>) {
        let due = self
            .phase
            .starting()
            .and_then(|s| s.command)
            .is_some_and(|c| now - c.since > START_REFRESH_S);
        if !due {
            return;
        }
        let Some(c) = self.take_start_command() else {
            return;
        };
        self.ack(
            out,
            c.asked_by,
            MavCmd::MAV_CMD_MISSION_START,
            MavResult::MAV_RESULT_FAILED,
        );
        self.say(
            out,
            MavSeverity::MAV_SEVERITY_WARNING,
            format!("mission start failed: the mission and fence could not be read again in {START_REFRESH_S:.0} s"),
        );
    }

    /// After a restart with a mission in flight: once world and telemetry are back, fly the
    /// stored plan on and take part in the team again (a new round if the mission or fence
    /// changed meanwhile, or the plan cannot be read back).
    pub(super) fn try_resume(&mut self, now: WallTime, out: &mut Vec<Out>) {
        if self.phase.starting().is_none_or(|s| s.resume.is_none()) {
            return;
        }
        let (Some(w), Some(stores), Some(tel)) = (
            self.known.world.clone(),
            self.known.stores.clone(),
            self.fresh.tel,
        ) else {
            return;
        };
        if !self.known.in_sync {
            return;
        }
        let Some(r) = self.take_resume() else { return };
        *self.phase.settled_mut() = Phase::Flying(Mission {
            ts_min: r.ts_min,
            replan_on_fix: false,
        });
        self.update_ready();
        self.team.resume(now, r.team_mission, r.round);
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
}
