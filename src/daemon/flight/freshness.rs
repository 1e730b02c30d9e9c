//! How fresh the flight's view of the vehicle is: the latest telemetry, when it came (wall
//! time), whether it is stale (the autopilot link down: the UAV cannot plan from it, nor join
//! a mission), and the vehicle clock's rate against the wall clock (the simulator's speedup;
//! 1 in flight), which sizes a round's lead.

use crate::daemon::autopilot::telemetry::Telemetry;
use cotiming_core::time::{VehicleTime, WallTime};

/// Telemetry older than this (wall s) is stale: the UAV cannot plan from it (it keeps its plan
/// and time in a round) nor join a mission.
pub const TEL_STALE_S: f64 = 2.0;

/// Vehicle seconds per wall second, estimated from the telemetry's time against the wall
/// clock.
#[derive(Debug, Clone, Copy)]
pub struct ClockRate {
    pub rate: f64,
    /// The reading the next estimate is measured from.
    sample: Option<(VehicleTime, WallTime)>,
}

impl Default for ClockRate {
    fn default() -> Self {
        ClockRate {
            rate: 1.0,
            sample: None,
        }
    }
}

impl ClockRate {
    fn observe(&mut self, vehicle: VehicleTime, wall: WallTime) {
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

#[derive(Debug, Clone, Default)]
pub struct Freshness {
    /// The latest position report taken.
    pub tel: Option<Telemetry>,
    /// When it was taken (wall s).
    wall: WallTime,
    stale: bool,
    pub clock: ClockRate,
    /// "No absolute clock" was said (once per daemon).
    pub clock_warned: bool,
}

impl Freshness {
    pub fn new() -> Freshness {
        Freshness {
            wall: WallTime::NEG_INFINITY,
            ..Freshness::default()
        }
    }

    /// The vehicle's time now (s, absolute), from the latest telemetry.
    pub fn now_v(&self) -> Option<VehicleTime> {
        self.tel.map(|t| t.m.t)
    }

    pub fn stale(&self) -> bool {
        self.stale
    }

    /// A position report taken as the vehicle's state now (wall `now`): `true` when it is the
    /// first, or the first after the telemetry went stale.
    pub fn take(&mut self, now: WallTime, tel: Telemetry) -> bool {
        let first = self.tel.is_none() || self.stale;
        self.tel = Some(tel);
        self.wall = now;
        self.stale = false;
        self.clock.observe(tel.m.t, now);
        first
    }

    /// The clock's rate is measured afresh from the next report (after a step of the vehicle
    /// clock, which would read as the step over the wall time between two reports).
    pub fn restart_rate(&mut self) {
        self.clock.sample = None;
    }

    /// Time passing: `true` when the telemetry just went stale or fresh.
    pub fn tick(&mut self, now: WallTime) -> bool {
        let stale = self.tel.is_some() && now - self.wall > TEL_STALE_S;
        let changed = stale != self.stale;
        self.stale = stale;
        changed
    }
}
