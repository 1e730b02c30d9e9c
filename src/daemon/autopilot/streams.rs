//! The telemetry the tracker needs, asked of the autopilot: ArduPilot streams about 1 Hz on a
//! port until told otherwise. On link-up (a restarted autopilot comes back through a link
//! loss) each message is asked for at its rate with MAV_CMD_SET_MESSAGE_INTERVAL; a message
//! whose request is refused is said once; and when positions still come slower than
//! [`MIN_POSITION_HZ`] (vehicle time) the requests are made again, at most every
//! [`REASK_S`].
//!
//! Pure: times are arguments, commands come out.

use cotiming_core::time::VehicleTime;
use cotiming_mav::dialect::cotiming::{
    COMMAND_ACK_DATA, COMMAND_LONG_DATA, MavCmd, MavMessage, MavResult,
};

/// (message id, interval us): positions, attitude and air data at 10 Hz, the clock and the
/// mission's state at 1 Hz, ArduPilot's wind estimate at 2 Hz.
pub const WANTED: [(u32, f32); 6] = [
    (33, 100_000.0),   // GLOBAL_POSITION_INT
    (30, 100_000.0),   // ATTITUDE
    (74, 100_000.0),   // VFR_HUD
    (2, 1_000_000.0),  // SYSTEM_TIME
    (42, 1_000_000.0), // MISSION_CURRENT
    (168, 500_000.0),  // WIND (ArduPilot)
];

/// Positions slower than this (per vehicle second, over [`WINDOW_S`]) are asked for again.
pub const MIN_POSITION_HZ: f64 = 4.0;
pub const WINDOW_S: f64 = 5.0;
/// Requests are repeated at most this often (vehicle s).
pub const REASK_S: f64 = 10.0;

#[derive(Debug, Clone, Default)]
pub struct Streams {
    system_id: u8,
    /// Vehicle time of the last requests.
    asked: Option<VehicleTime>,
    /// Position reports since `window_from`.
    window_from: Option<VehicleTime>,
    positions: u32,
    refused: Vec<u32>,
    /// Requests not answered yet, in the order sent (COMMAND_ACK does not say which message
    /// it answers; the autopilot answers in order).
    pending: std::collections::VecDeque<u32>,
    slow_said: bool,
}

impl Streams {
    pub fn new(system_id: u8) -> Streams {
        Streams {
            system_id,
            ..Streams::default()
        }
    }

    fn requests(&mut self) -> Vec<MavMessage> {
        self.pending = WANTED.iter().map(|w| w.0).collect();
        WANTED
            .iter()
            .map(|&(id, us)| {
                MavMessage::COMMAND_LONG(COMMAND_LONG_DATA {
                    param1: id as f32,
                    param2: us,
                    command: MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL,
                    target_system: self.system_id,
                    target_component: 1,
                    ..Default::default()
                })
            })
            .collect()
    }

    /// The link is up (first contact, or back after a loss): ask for everything.
    pub fn on_link_up(&mut self) -> Vec<MavMessage> {
        self.asked = None;
        self.window_from = None;
        self.positions = 0;
        self.refused.clear();
        self.requests()
    }

    /// A position report at vehicle time `t`; more requests when positions are too slow.
    pub fn on_position(&mut self, t: VehicleTime) -> Vec<MavMessage> {
        let from = *self.window_from.get_or_insert(t);
        self.positions += 1;
        if t - from < WINDOW_S {
            return Vec::new();
        }
        let hz = f64::from(self.positions) / (t - from);
        self.window_from = Some(t);
        self.positions = 0;
        let due = self.asked.is_none_or(|a| t - a >= REASK_S);
        if hz < MIN_POSITION_HZ && due {
            self.asked = Some(t);
            if !self.slow_said {
                self.slow_said = true;
                tracing::warn!(
                    "positions come at {hz:.1} Hz: asking the autopilot again for 10 Hz"
                );
            }
            return self.requests();
        }
        if self.asked.is_none() {
            self.asked = Some(t);
        }
        Vec::new()
    }

    /// The answer to one of our requests (matched by order); a refusal is said once per message.
    pub fn on_ack(&mut self, a: &COMMAND_ACK_DATA) -> Option<String> {
        if a.command != MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL {
            return None;
        }
        let id = self.pending.pop_front()?;
        if a.result == MavResult::MAV_RESULT_ACCEPTED {
            return None;
        }
        if self.refused.contains(&id) {
            return None;
        }
        self.refused.push(id);
        Some(format!(
            "the autopilot does not stream message {id} ({:?}){}",
            a.result,
            if id == 168 {
                ": the daemon estimates the wind itself"
            } else {
                ""
            }
        ))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn asks_on_link_up_and_again_while_positions_are_slow() {
        let mut s = Streams::new(3);
        let first = s.on_link_up();
        assert_eq!(first.len(), WANTED.len());
        assert!(matches!(&first[0], MavMessage::COMMAND_LONG(c)
            if c.command == MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL && c.param1 == 33.0 && c.param2 == 100_000.0
            && c.target_system == 3 && c.target_component == 1));
        // 10 Hz: nothing more.
        let mut more = 0;
        for k in 0..200 {
            more += s.on_position(VehicleTime(100.0 + 0.1 * k as f64)).len();
        }
        assert_eq!(more, 0);
        // 1 Hz (the autopilot ignored us): asked again, not more often than REASK_S.
        let mut asks = Vec::new();
        for k in 0..60 {
            let t = 120.0 + k as f64;
            if !s.on_position(VehicleTime(t)).is_empty() {
                asks.push(t);
            }
        }
        assert!(asks.len() >= 3, "{asks:?}");
        assert!(asks.windows(2).all(|w| w[1] - w[0] >= REASK_S));
    }

    #[test]
    fn a_refused_stream_is_said_once() {
        let mut s = Streams::new(1);
        s.on_link_up();
        let ack = |result| COMMAND_ACK_DATA {
            command: MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL,
            result,
            ..Default::default()
        };
        for _ in 0..5 {
            assert!(s.on_ack(&ack(MavResult::MAV_RESULT_ACCEPTED)).is_none());
        }
        let said = s.on_ack(&ack(MavResult::MAV_RESULT_FAILED)).unwrap();
        assert!(
            said.contains("168") && said.contains("estimates the wind itself"),
            "{said}"
        );
        assert!(s.on_ack(&ack(MavResult::MAV_RESULT_FAILED)).is_none());
    }
}
