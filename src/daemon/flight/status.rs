//! What the daemon tells the ground station about its mission: COOP_STATUS at 1 Hz of vehicle
//! time and on every change, with the plan, the tracking errors and the team's round; and the
//! key figures again as NAMED_VALUE_FLOAT, which an ArduPilot autopilot routes to its ground
//! stations (it drops the private dialect's COOP_STATUS):
//!
//! | name | value |
//! |---|---|
//! | `CT_STATE` | COOP_STATE (0 idle, 1 planning, 2 flying, 3 arrived, 4 missed, 5 paused) |
//! | `CT_ARRIVE` | planned arrival, vehicle boot time (s) |
//! | `CT_TS` | the team's Ts, vehicle boot time (s) |
//! | `CT_ALONG`, `CT_CROSS` | along- and cross-track error (m) |
//! | `CT_ERR` | arrival error (s), once arrived |
//! | `CT_ROUND` | agreement round of the plan flown |
//! | `CT_TEAM` | how many members it was agreed by |

use super::*;

/// What has been told, and when.
#[derive(Debug, Clone)]
pub(super) struct Reporting {
    /// The last COOP_STATUS (vehicle s).
    pub last_status: VehicleTime,
    /// The last warning about a refused command (vehicle s).
    pub last_ack_warning: VehicleTime,
    /// Told the shell whether a mission is in progress.
    pub said_in_mission: bool,
}

impl Reporting {
    pub fn new() -> Reporting {
        Reporting {
            last_status: VehicleTime::NEG_INFINITY,
            last_ack_warning: VehicleTime::NEG_INFINITY,
            said_in_mission: false,
        }
    }
}

impl Flight {
    /// What the daemon is doing, as COOP_STATE.
    pub fn state(&self) -> CoopState {
        let flying_plan = flown_plan(&self.pilot).is_some();
        match (self.in_mission(), self.pilot.progress()) {
            (_, Progress::Arrived(_)) => CoopState::COOP_STATE_ARRIVED,
            (_, Progress::Missed { .. }) => CoopState::COOP_STATE_MISSED,
            (true, Progress::Flying) if flying_plan => CoopState::COOP_STATE_FLYING,
            (true, _) => CoopState::COOP_STATE_PLANNING,
            (false, _) if self.phase.paused() => CoopState::COOP_STATE_PAUSED,
            _ => CoopState::COOP_STATE_IDLE,
        }
    }

    pub(super) fn status(&mut self, out: &mut Vec<Out>) {
        let Some(tel) = self.fresh.tel else { return };
        self.reporting.last_status = tel.m.t;
        let sp = self.pilot.last_setpoint().filter(|_| !self.pilot.holding());
        let mut m = COOP_STATUS_DATA {
            time_boot_ms: tel.boot_ms,
            state: self.state(),
            along_track_error: sp.map_or(f32::NAN, |s| s.along as f32),
            cross_track_error: sp.map_or(f32::NAN, |s| s.cross as f32),
            arrival_error: match self.pilot.progress() {
                Progress::Arrived(a) => a.error as f32,
                _ => f32::NAN,
            },
            team_mission: self.team.mission(),
            round_pending: self.team.round(),
            view: self.team.view().bytes(),
            ..Default::default()
        };
        if let Some(f) = self.pilot.latest().filter(|f| !f.hold) {
            let p = &f.plan;
            m.t0_unix_usec = p.t0.unix_us();
            m.arrival_unix_usec = p.arrival.unix_us();
            m.ts_unix_usec = p.ts.unix_us();
            m.arrival_boot_ms = ((p.arrival - tel.clock_offset).secs() * 1e3)
                .round()
                .max(0.0) as u32;
            m.speed = p.speed as f32;
            m.length = p.length as f32;
            m.cost = p.cost as f32;
            m.plan_id = f.id;
            m.path_index = p.piece.min(255) as u8;
            m.candidates = p.candidates.len().min(255) as u8;
            m.round = p.round;
            m.members = p.members.bytes();
        }
        let boot = |us: u64| {
            if us == 0 {
                f32::NAN
            } else {
                (us as f64 * 1e-6 - tel.clock_offset) as f32
            }
        };
        let named = [
            ("CT_STATE", m.state as u8 as f32),
            ("CT_ARRIVE", boot(m.arrival_unix_usec)),
            ("CT_TS", boot(m.ts_unix_usec)),
            ("CT_ALONG", m.along_track_error),
            ("CT_CROSS", m.cross_track_error),
            ("CT_ERR", m.arrival_error),
            ("CT_ROUND", m.round as f32),
            ("CT_TEAM", Members::from_bytes(m.members).len() as f32),
        ];
        self.send(out, MavMessage::COOP_STATUS(m));
        for (name, value) in named {
            self.send(
                out,
                MavMessage::NAMED_VALUE_FLOAT(NAMED_VALUE_FLOAT_DATA {
                    time_boot_ms: tel.boot_ms,
                    name: name.into(),
                    value,
                }),
            );
        }
    }
}
