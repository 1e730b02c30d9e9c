//! The vehicle's state as the daemon sees it, assembled from the autopilot's telemetry:
//! SYSTEM_TIME for the clock, GLOBAL_POSITION_INT for position and ground velocity, ATTITUDE
//! for the heading, VFR_HUD for the airspeed, HEARTBEAT for the mode, and WIND (ArduPilot's
//! own estimate) where the autopilot sends it.
//!
//! Air data: `VFR_HUD.airspeed` is an equivalent airspeed (ArduPilot; the project's SITL
//! reports the same); it becomes true airspeed with the ISA density at the aircraft's
//! altitude, and the factor goes along so airspeed commands go back as EAS.
//!
//! The clock: plans and the team use absolute time, the vehicle's unix time. SYSTEM_TIME gives
//! the offset between its `time_unix_usec` and `time_boot_ms`; without a unix time (0, as on
//! ArduPilot before a GPS fix) boot time stands in and the telemetry says it is not absolute,
//! so a team mission (whose members compare times) is refused.
//!
//! Pure: messages in, the latest state out.

use crate::daemon::guidance::tracker::Measured;
use cotiming_core::geom::V2;
use cotiming_core::time::{VehicleTime, WallTime};
use cotiming_mav::dialect::cotiming::MavMessage;
use cotiming_mav::geodesy::{Geodetic, LocalFrame};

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
    /// EAS per unit of TAS at the aircraft's altitude (what `m.airspeed` was divided by).
    pub eas_per_tas: f64,
    /// The autopilot's wind estimate (north, east, m/s, the way it blows), when it sends a
    /// fresh one.
    pub wind: Option<V2>,
}

/// A WIND older than this many position reports is not used.
const WIND_FRESH_REPORTS: u32 = 30;

#[derive(Debug, Clone)]
pub struct TelemetryState {
    frame: LocalFrame,
    offset: Option<(f64, bool)>,
    yaw: f64,
    airspeed: f64,
    mode: Option<u32>,
    wind: Option<V2>,
    since_wind: u32,
}

impl TelemetryState {
    pub fn new(frame: LocalFrame) -> TelemetryState {
        TelemetryState {
            frame,
            offset: None,
            yaw: f64::NAN,
            airspeed: f64::NAN,
            mode: None,
            wind: None,
            since_wind: 0,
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
            MavMessage::WIND(w)
                if w.direction.is_finite() && w.speed.is_finite() && w.speed.abs() < 100.0 =>
            {
                // `direction` is where the wind comes from: it blows the other way.
                let d = (w.direction as f64).to_radians();
                let s = w.speed as f64;
                self.wind = Some(V2::new(-s * d.cos(), -s * d.sin()));
                self.since_wind = 0;
            }
            MavMessage::GLOBAL_POSITION_INT(g) => {
                let (off, absolute) = self.offset?;
                let geo = Geodetic::new(
                    g.lat as f64 * 1e-7,
                    g.lon as f64 * 1e-7,
                    g.alt as f64 * 1e-3,
                )
                .ok()?;
                let [n, e, _] = self.frame.to_ned(&geo);
                let eas_per_tas = cotiming_mav::atmosphere::eas_per_tas(geo.alt_m);
                self.since_wind = self.since_wind.saturating_add(1);
                return Some(Telemetry {
                    m: Measured {
                        t: VehicleTime(off + g.time_boot_ms as f64 * 1e-3),
                        pos: V2::new(n, e),
                        vel: V2::new(g.vx as f64 * 0.01, g.vy as f64 * 0.01),
                        yaw: self.yaw,
                        airspeed: self.airspeed / eas_per_tas,
                    },
                    boot_ms: g.time_boot_ms,
                    clock_offset: off,
                    absolute,
                    mode: self.mode,
                    eas_per_tas,
                    wind: self.wind.filter(|_| self.since_wind <= WIND_FRESH_REPORTS),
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
    use cotiming_mav::dialect::cotiming::{GLOBAL_POSITION_INT_DATA, SYSTEM_TIME_DATA};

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
        assert!((tel.m.t - VehicleTime(1_800_000_012.0)).abs() < 1e-6);
        assert!(tel.m.pos.norm() < 1e-6 && (tel.m.vel.x - 25.0).abs() < 1e-12);
        // Before a GPS fix ArduPilot sends 0: boot time, flagged.
        t.on_message(&MavMessage::SYSTEM_TIME(SYSTEM_TIME_DATA {
            time_unix_usec: 0,
            time_boot_ms: 10_000,
        }));
        let tel = t.on_message(&pos).unwrap();
        assert!(!tel.absolute);
        assert_eq!(tel.m.t, VehicleTime(12.0));
    }
}

/// What [`ClockGuard::check`] makes of a sample's vehicle time.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Verdict {
    /// In step with the samples before.
    Ok,
    /// A jump (by `jump` s; forward, back, a `time_boot_ms` wrap, a forged frame): the sample
    /// is not used. `first`: the first of this fault.
    Ignored { jump: f64, first: bool },
    /// The new time has held for [`CLOCK_SETTLE`] samples in a row: it is the clock now.
    Reset { jump: f64 },
}

/// Samples in a row in step with each other after a jump before the new time is believed.
pub const CLOCK_SETTLE: u32 = 5;

/// Watches the vehicle clock of the position reports: a report whose time does not follow from
/// the previous one (at the vehicle's clock rate against the wall clock) is a clock fault, never
/// the end of a mission. Pure: wall time is an argument.
#[derive(Debug, Clone)]
pub struct ClockGuard {
    last: Option<Reading>,
    rate: f64,
    rate_sample: Option<Reading>,
    /// After a jump: the first sample at the new time and how many since agree with it.
    candidate: Option<(Reading, u32)>,
}

/// A vehicle time, and the wall time it was received at.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Reading {
    t: VehicleTime,
    wall: WallTime,
}

impl Default for ClockGuard {
    fn default() -> Self {
        ClockGuard {
            last: None,
            rate: 1.0,
            rate_sample: None,
            candidate: None,
        }
    }
}

impl ClockGuard {
    fn in_step(&self, from: Reading, now: Reading) -> bool {
        let dv = now.t - from.t;
        let expect = self.rate * (now.wall - from.wall).max(0.0);
        dv >= -0.5 && dv <= 2.0 + 3.0 * expect
    }

    /// The sample at vehicle time `t`, received at wall time `wall`.
    pub fn check(&mut self, wall: WallTime, t: VehicleTime) -> Verdict {
        let now = Reading { t, wall };
        let Some(last) = self.last else {
            self.last = Some(now);
            return Verdict::Ok;
        };
        if self.in_step(last, now) {
            self.candidate = None;
            self.last = Some(now);
            match self.rate_sample {
                Some(s) if wall - s.wall >= 0.5 => {
                    let r = (t - s.t) / (wall - s.wall);
                    if r.is_finite() && r > 0.0 {
                        self.rate = 0.5 * self.rate + 0.5 * r;
                    }
                    self.rate_sample = Some(now);
                }
                None => self.rate_sample = Some(now),
                _ => {}
            }
            return Verdict::Ok;
        }
        let jump = t - last.t;
        match self.candidate {
            Some((c, n)) if self.in_step(c, now) && t >= c.t => {
                if n + 1 >= CLOCK_SETTLE {
                    self.candidate = None;
                    self.last = Some(now);
                    self.rate_sample = Some(now);
                    Verdict::Reset { jump }
                } else {
                    self.candidate = Some((c, n + 1));
                    Verdict::Ignored { jump, first: false }
                }
            }
            _ => {
                let first = self.candidate.is_none();
                self.candidate = Some((now, 1));
                Verdict::Ignored { jump, first }
            }
        }
    }
}

#[cfg(test)]
mod guard_tests {
    use super::*;

    #[test]
    fn a_forged_or_wrapped_time_is_ignored_and_a_lasting_one_believed() {
        let mut g = ClockGuard::default();
        // 10 Hz samples at speedup 20 (0.1 s of vehicle time every 5 ms of wall time).
        let mut wall = 0.0;
        let mut t = 1000.0;
        for _ in 0..100 {
            assert_eq!(g.check(WallTime(wall), VehicleTime(t)), Verdict::Ok);
            wall += 0.005;
            t += 0.1;
        }
        // One forged sample far ahead: ignored; the next ordinary one is fine.
        assert!(
            matches!(g.check(WallTime(wall), VehicleTime(t + 4.0e6)), Verdict::Ignored { jump, first: true } if jump > 3.9e6)
        );
        wall += 0.005;
        t += 0.1;
        assert_eq!(g.check(WallTime(wall), VehicleTime(t)), Verdict::Ok);
        // Backwards (a wrap of time_boot_ms, a rebooted autopilot): ignored until it lasts.
        let mut verdicts = Vec::new();
        let mut tb = 5.0;
        for _ in 0..6 {
            wall += 0.005;
            tb += 0.1;
            verdicts.push(g.check(WallTime(wall), VehicleTime(tb)));
        }
        assert!(matches!(verdicts[0], Verdict::Ignored { first: true, .. }));
        assert!(
            verdicts[1..4]
                .iter()
                .all(|v| matches!(v, Verdict::Ignored { first: false, .. }))
        );
        assert!(matches!(verdicts[4], Verdict::Reset { jump } if jump < -1000.0));
        assert_eq!(verdicts[5], Verdict::Ok);
        // A link gap of 2 s of wall time at 20x: 40 s of vehicle time is in step.
        wall += 2.0;
        tb += 40.0;
        assert_eq!(g.check(WallTime(wall), VehicleTime(tb)), Verdict::Ok);
    }
}
