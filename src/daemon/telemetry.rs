//! The vehicle's state as the daemon sees it, assembled from the autopilot's telemetry:
//! SYSTEM_TIME for the clock, GLOBAL_POSITION_INT for position and ground velocity, ATTITUDE
//! for the heading, VFR_HUD for the airspeed, HEARTBEAT for the mode.
//!
//! The clock: plans and the team use absolute time, the vehicle's unix time. SYSTEM_TIME gives
//! the offset between its `time_unix_usec` and `time_boot_ms`; without a unix time (0, as on
//! ArduPilot before a GPS fix) boot time stands in and the telemetry says it is not absolute,
//! so a team mission (whose members compare times) is refused.
//!
//! Pure: messages in, the latest state out.

use crate::daemon::tracker::Measured;
use crate::dialect::cotiming::MavMessage;
use crate::geodesy::{Geodetic, LocalFrame};
use crate::geom::V2;

/// Telemetry of the vehicle at one GLOBAL_POSITION_INT.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Telemetry {
    pub m: Measured,
    pub boot_ms: u32,
    /// Vehicle clock (unix s) minus boot time (s).
    pub clock_offset: f64,
    /// The clock is the vehicle's unix time (not boot time standing in).
    pub absolute: bool,
    pub mode: Option<u32>,
}

#[derive(Debug, Clone)]
pub struct TelemetryState {
    frame: LocalFrame,
    offset: Option<(f64, bool)>,
    yaw: f64,
    airspeed: f64,
    mode: Option<u32>,
}

impl TelemetryState {
    pub fn new(frame: LocalFrame) -> TelemetryState {
        TelemetryState {
            frame,
            offset: None,
            yaw: f64::NAN,
            airspeed: f64::NAN,
            mode: None,
        }
    }

    /// A message from the autopilot; the new state at each position report.
    pub fn on_message(&mut self, msg: &MavMessage) -> Option<Telemetry> {
        match msg {
            MavMessage::SYSTEM_TIME(s) => {
                let boot = s.time_boot_ms as f64 * 1e-3;
                self.offset = Some(if s.time_unix_usec > 0 {
                    (s.time_unix_usec as f64 * 1e-6 - boot, true)
                } else {
                    (0.0, false)
                });
            }
            MavMessage::ATTITUDE(a) if a.yaw.is_finite() => self.yaw = a.yaw as f64,
            MavMessage::VFR_HUD(v) if v.airspeed.is_finite() => self.airspeed = v.airspeed as f64,
            MavMessage::HEARTBEAT(h) => self.mode = Some(h.custom_mode),
            MavMessage::GLOBAL_POSITION_INT(g) => {
                let (off, absolute) = self.offset?;
                let geo = Geodetic::new(
                    g.lat as f64 * 1e-7,
                    g.lon as f64 * 1e-7,
                    g.alt as f64 * 1e-3,
                )
                .ok()?;
                let [n, e, _] = self.frame.to_ned(&geo);
                return Some(Telemetry {
                    m: Measured {
                        t: off + g.time_boot_ms as f64 * 1e-3,
                        pos: V2::new(n, e),
                        vel: V2::new(g.vx as f64 * 0.01, g.vy as f64 * 0.01),
                        yaw: self.yaw,
                        airspeed: self.airspeed,
                    },
                    boot_ms: g.time_boot_ms,
                    clock_offset: off,
                    absolute,
                    mode: self.mode,
                });
            }
            _ => {}
        }
        None
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::dialect::cotiming::{GLOBAL_POSITION_INT_DATA, SYSTEM_TIME_DATA};

    #[test]
    fn the_clock_is_the_vehicles_unix_time_or_says_it_is_not() {
        let origin = Geodetic::new(40.0, -111.0, 1400.0).unwrap();
        let mut t = TelemetryState::new(LocalFrame::new(origin));
        let pos = MavMessage::GLOBAL_POSITION_INT(GLOBAL_POSITION_INT_DATA {
            time_boot_ms: 12_000,
            lat: 400_000_000,
            lon: -1_110_000_000,
            alt: 1_500_000,
            vx: 2500,
            ..Default::default()
        });
        assert!(t.on_message(&pos).is_none(), "no clock yet");
        t.on_message(&MavMessage::SYSTEM_TIME(SYSTEM_TIME_DATA {
            time_unix_usec: 1_800_000_010_000_000,
            time_boot_ms: 10_000,
        }));
        let tel = t.on_message(&pos).unwrap();
        assert!(tel.absolute);
        assert!((tel.m.t - 1_800_000_012.0).abs() < 1e-6);
        assert!(tel.m.pos.norm() < 1e-6 && (tel.m.vel.x - 25.0).abs() < 1e-12);
        // Before a GPS fix ArduPilot sends 0: boot time, flagged.
        t.on_message(&MavMessage::SYSTEM_TIME(SYSTEM_TIME_DATA {
            time_unix_usec: 0,
            time_boot_ms: 10_000,
        }));
        let tel = t.on_message(&pos).unwrap();
        assert!(!tel.absolute);
        assert_eq!(tel.m.t, 12.0);
    }
}
