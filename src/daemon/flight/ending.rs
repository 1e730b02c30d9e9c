//! The end of this member's mission: the arrival (its part of any later round is fixed) and
//! the end-of-mission action, COOP_END's mode asked for until the heartbeat shows it.

use super::*;
use crate::daemon::flight::phase::{EndAction, Ending};

/// The end-of-mission mode is asked for this many times, this far apart (vehicle s).
pub const END_TRIES: u32 = 3;
pub const END_RETRY_S: f64 = 2.0;

impl Flight {
    fn set_end_action(&mut self, action: Option<EndAction>) {
        if let Some(a) = self.phase.end_action_mut() {
            *a = action;
        }
    }

    /// The end-of-mission action (COOP_END): the mode asked for, again if refused or not seen
    /// in the heartbeat, at most END_TRIES times.
    pub(super) fn end_action(&mut self, out: &mut Vec<Out>, retry: bool) {
        let Some(now) = self.now_v() else { return };
        if !retry {
            let (mode, name) = match self.params.get(params::END) as u32 {
                0 => (12, "LOITER"),
                1 => (11, "RTL"),
                _ => (10, "AUTO"),
            };
            self.set_end_action(Some(EndAction {
                mode,
                name,
                tries: 0,
                next_at: now,
            }));
        }
        let Some(EndAction {
            mode, name, tries, ..
        }) = self.phase.end_action().copied()
        else {
            return;
        };
        if tries >= END_TRIES {
            self.say(
                out,
                MavSeverity::MAV_SEVERITY_ERROR,
                format!("the autopilot did not take {name} after the arrival: it keeps its last setpoints"),
            );
            self.set_end_action(None);
            return;
        }
        self.set_end_action(Some(EndAction {
            mode,
            name,
            tries: tries + 1,
            next_at: now + END_RETRY_S,
        }));
        self.send(
            out,
            MavMessage::COMMAND_LONG(COMMAND_LONG_DATA {
                param1: 1.0, // MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
                param2: mode as f32,
                command: MavCmd::MAV_CMD_DO_SET_MODE,
                target_system: self.cfg.system_id,
                target_component: 1,
                ..Default::default()
            }),
        );
    }

    /// The end action seen through (the mode in the heartbeat), or due again.
    pub(super) fn check_end(&mut self, tel: &Telemetry, out: &mut Vec<Out>) {
        let Some(EndAction {
            mode,
            name,
            next_at,
            ..
        }) = self.phase.end_action().copied()
        else {
            return;
        };
        if tel.mode == Some(mode) {
            self.set_end_action(None);
            self.say(
                out,
                MavSeverity::MAV_SEVERITY_INFO,
                format!("after the arrival: {name}"),
            );
        } else if tel.m.t >= next_at {
            self.end_action(out, true);
        }
    }

    /// The arrival is behind this member: its part of any later round is fixed.
    pub(super) fn arrived(&mut self, out: &mut Vec<Out>) {
        if let Phase::Agreeing(mission) | Phase::Flying(mission) = *self.phase.settled() {
            *self.phase.settled_mut() = Phase::Ending(Ending {
                mission,
                action: None,
            });
        }
        self.team.set_arrived(true);
        self.end_action(out, false);
        out.push(Out::SaveState(Resume::to_text(None)));
        self.status(out);
    }
}
