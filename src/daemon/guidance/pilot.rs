//! The flight logic of one UAV between plans: follow the flown plan's reference with the
//! tracker, decide when setpoints go out (at least 5 Hz of vehicle time, and at once on a large
//! change), and detect the arrival (closest approach inside the acceptance radius).
//!
//! Pure: measurements in, actions out.

use crate::daemon::guidance::pacing::Pacing;
use crate::daemon::guidance::tracker::{Measured, Setpoint, Tracker, TrackerConfig};
use crate::daemon::planning::Plan;
use cotiming_core::geom::{V2, wrap_pi};
use cotiming_core::time::VehicleTime;

/// Setpoints go out at least this often (vehicle time, s): a little more than 5 Hz, so that
/// 5 Hz holds over any window, its ends included...
pub const SETPOINT_PERIOD: f64 = 0.19;
/// ...give or take the jitter of the telemetry that carries them (a real autopilot's 10 Hz
/// reports come 95-105 ms apart: without this, every third report instead of every second).
pub const SETPOINT_SLACK: f64 = 0.03;

/// The measured arrival.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Arrival {
    /// Time of the closest approach.
    pub at: VehicleTime,
    /// Distance from the target then (m).
    pub miss: f64,
    /// Measured minus planned arrival (s).
    pub error: f64,
}

#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Progress {
    Idle,
    Flying,
    Arrived(Arrival),
    /// The reference ended and the target was never within its radius.
    Missed {
        closest: f64,
    },
}

#[derive(Debug, Clone, PartialEq)]
pub enum Action {
    /// Course over ground (rad) and airspeed (m/s) to command.
    Setpoint(Setpoint),
    Arrived(Arrival),
    Missed {
        closest: f64,
    },
}

/// The plan being flown, with what identifies it.
#[derive(Debug, Clone)]
pub struct Flown {
    pub id: u16,
    pub plan: Plan,
    pub target: V2,
    pub radius: f64,
    /// A straight held while the team agrees (no arrival to detect on it).
    pub hold: bool,
}

#[derive(Debug, Clone)]
pub struct Pilot {
    tracker: Tracker,
    flown: Option<Flown>,
    /// The flown plan's path prepared for pacing.
    pacing: Option<Pacing>,
    /// The last plan flown that was not a hold: what a failed re-agreement goes back to.
    last_plan: Option<Flown>,
    /// A re-plan that starts later on the flown path (its t0), taken over when that time comes.
    pending: Option<Flown>,
    last_t: VehicleTime,
    progress: Progress,
    last_sent: Option<(VehicleTime, Setpoint)>,
    /// When the next periodic setpoint is due.
    next_due: VehicleTime,
    last: Option<Setpoint>,
    /// Previous measurement and its distance to the target, for the closest approach.
    prev: Option<(Measured, f64)>,
    closest: f64,
}

impl Pilot {
    pub fn new(cfg: TrackerConfig) -> Pilot {
        Pilot {
            tracker: Tracker::new(cfg),
            flown: None,
            pacing: None,
            last_plan: None,
            pending: None,
            last_t: VehicleTime::NEG_INFINITY,
            progress: Progress::Idle,
            last_sent: None,
            next_due: VehicleTime::NEG_INFINITY,
            last: None,
            prev: None,
            closest: f64::INFINITY,
        }
    }

    /// The wind estimate (north, east, m/s), zero before any measurement.
    pub fn wind(&self) -> V2 {
        self.tracker.wind()
    }

    /// Air data for the next measurements (see [`Tracker::set_air`]).
    pub fn set_air(&mut self, eas_per_tas: f64, wind: Option<V2>) {
        self.tracker.set_air(eas_per_tas, wind);
    }

    /// EAS per unit of TAS now.
    pub fn eas_per_tas(&self) -> f64 {
        self.tracker.eas_per_tas()
    }

    pub fn progress(&self) -> Progress {
        self.progress
    }

    pub fn flown(&self) -> Option<&Flown> {
        self.flown.as_ref()
    }

    pub fn last_setpoint(&self) -> Option<Setpoint> {
        self.last
    }

    /// The plan flown now, or the re-plan waiting to take over if there is one.
    pub fn latest(&self) -> Option<&Flown> {
        self.pending.as_ref().or(self.flown.as_ref())
    }

    /// Flies `f`: at once, or, when it starts later on the flown path (a re-plan spliced onto
    /// it), from its t0. The wind estimate is kept.
    pub fn fly(&mut self, f: Flown) {
        if self.progress == Progress::Flying && self.flown.is_some() && f.plan.t0 > self.last_t {
            self.pending = Some(f);
            return;
        }
        self.pending = None;
        self.take(f);
    }

    /// Back from a hold to the last plan that was not one (a re-agreement failed): its id,
    /// or `None` when the hold is all there is.
    pub fn back_to_last_plan(&mut self) -> Option<u16> {
        if !self.flown.as_ref().is_some_and(|f| f.hold) {
            return None;
        }
        let f = self.last_plan.clone()?;
        let id = f.id;
        self.pending = None;
        self.take(f);
        Some(id)
    }

    /// A new mission: no plan of an earlier one is gone back to.
    pub fn forget_last_plan(&mut self) {
        self.last_plan = None;
    }

    fn take(&mut self, f: Flown) {
        if !f.hold {
            self.last_plan = Some(f.clone());
        }
        self.pacing = (!f.hold).then(|| Pacing::new(&f.plan.path));
        self.tracker.new_path();
        self.flown = Some(f);
        self.progress = Progress::Flying;
        self.last_sent = None;
        self.prev = None;
        self.closest = f64::INFINITY;
    }

    /// Stops tracking (the mission was cleared); the autopilot keeps its last setpoints.
    pub fn stop(&mut self) {
        self.flown = None;
        self.last_plan = None;
        self.pending = None;
        self.progress = Progress::Idle;
    }

    /// A measurement: the wind estimate, arrival detection, and the setpoint if one is due.
    pub fn on_measurement(&mut self, m: &Measured) -> Vec<Action> {
        self.tracker.observe(m);
        self.last_t = m.t;
        if self.pending.as_ref().is_some_and(|p| m.t >= p.plan.t0) {
            if let Some(p) = self.pending.take() {
                self.take(p);
            }
        }
        let mut out = Vec::new();
        let Some(f) = &self.flown else {
            return out;
        };
        if self.progress != Progress::Flying {
            return out;
        }
        let tau = m.t - f.plan.t0;
        let end = f.plan.path.duration();
        if f.hold {
            let r = f.plan.path.sample(tau.clamp(0.0, end));
            let sp = self.tracker.setpoint(&r, m);
            return self.send(m.t, sp, out);
        }
        // Arrival: the closest approach while inside the radius, refined around the nearest
        // sample by its velocity (straight flight over one sample period either side: the
        // nearest sample may be just past the target as well as just before it).
        let d = (m.pos - f.target).norm();
        self.closest = self.closest.min(d);
        if let Some((pm, pd)) = self.prev {
            if pd <= f.radius && d > pd {
                let e = pm.pos - f.target;
                let v = pm.vel;
                let vv = v.dot(&v);
                let dt = if vv > 0.0 {
                    (-e.dot(&v) / vv).clamp(-(m.t - pm.t), m.t - pm.t)
                } else {
                    0.0
                };
                let at = pm.t + dt;
                let miss = (e + v * dt).norm();
                let error = at - f.plan.arrival;
                let a = Arrival { at, miss, error };
                self.progress = Progress::Arrived(a);
                out.push(Action::Arrived(a));
                return out;
            }
        }
        self.prev = Some((*m, d));
        if tau > end + 60.0 && d > f.radius {
            self.progress = Progress::Missed {
                closest: self.closest,
            };
            out.push(Action::Missed {
                closest: self.closest,
            });
            return out;
        }
        if tau <= end {
            if let Some(pc) = &self.pacing {
                let sp = self.tracker.follow(pc, tau.max(0.0), m);
                return self.send(m.t, sp, out);
            }
        }
        // Past the end the reference runs on along the last heading, so a late aircraft is
        // still pulled through the target.
        let mut r = f.plan.path.sample(tau.clamp(0.0, end));
        if tau > end {
            r.pos += cotiming_core::geom::unit(r.heading) * r.speed * (tau - end);
            r.turn_rate = 0.0;
        }
        let sp = self.tracker.setpoint(&r, m);
        self.send(m.t, sp, out)
    }

    /// Whether the plan flown now is a hold.
    pub fn holding(&self) -> bool {
        self.flown.as_ref().is_some_and(|f| f.hold) && self.pending.is_none()
    }

    /// `sp` goes out when due: at least every SETPOINT_PERIOD, at once on a large change.
    fn send(&mut self, t: VehicleTime, sp: Setpoint, mut out: Vec<Action>) -> Vec<Action> {
        self.last = Some(sp);
        let periodic = t >= self.next_due - SETPOINT_SLACK;
        let due = match self.last_sent {
            None => true,
            Some((_, s)) => {
                periodic
                    || wrap_pi(sp.course - s.course).abs() > 5f64.to_radians()
                    || (sp.airspeed - s.airspeed).abs() > 1.0
            }
        };
        if due {
            // The periodic sends keep to a grid of SETPOINT_PERIOD, not to the last send: with
            // jittery telemetry a period counted from each send would average a little longer.
            if periodic || self.last_sent.is_none() {
                self.next_due = if t - self.next_due > SETPOINT_PERIOD {
                    t + SETPOINT_PERIOD
                } else {
                    self.next_due + SETPOINT_PERIOD
                };
            }
            self.tracker.commanded(sp.course);
            self.last_sent = Some((t, sp));
            out.push(Action::Setpoint(sp));
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::daemon::guidance::tracker::Measured;
    use crate::daemon::planning;
    use cotiming_core::geom::unit;

    /// The aircraft exactly on `f`'s path at vehicle time `t`, at the plan's speed.
    fn on_plan(f: &Flown, t: VehicleTime) -> Measured {
        let r = f.plan.path.sample(t - f.plan.t0);
        Measured {
            t,
            pos: r.pos,
            vel: unit(r.heading) * r.speed,
            yaw: r.heading,
            airspeed: r.speed,
        }
    }

    fn flown() -> Flown {
        let w = crate::daemon::planning::world::tests::world();
        let p = crate::daemon::params::CoopParams::default();
        let m = Measured {
            t: VehicleTime(100.0),
            pos: V2::zeros(),
            vel: V2::new(25.0, 0.0),
            yaw: 0.0,
            airspeed: 25.0,
        };
        let plan = planning::plan_alone(&w, &p, 1, &m, None).unwrap();
        Flown {
            id: 1,
            plan,
            target: w.target.pos,
            radius: 30.0,
            hold: false,
        }
    }

    /// A vehicle that is exactly on the reference at 10 Hz: setpoints at 5 Hz and no faster
    /// while nothing changes, and the arrival detected at the reference's arrival time to
    /// within the sampling (the closest approach is refined between samples).
    #[test]
    fn setpoint_rate_and_arrival_time() {
        let f = flown();
        let (t0, end) = (f.plan.t0, f.plan.path.duration());
        let arrival = f.plan.arrival;
        let mut p = Pilot::new(TrackerConfig::default());
        p.fly(f.clone());
        let mut sent = 0;
        let mut arrived = None;
        let mut k = 0;
        while arrived.is_none() && k < 100_000 {
            let tau = k as f64 * 0.1 + 0.037;
            let m = on_plan(&f, t0 + tau);
            for a in p.on_measurement(&m) {
                match a {
                    Action::Setpoint(_) => sent += 1,
                    Action::Arrived(a) => arrived = Some(a),
                    Action::Missed { .. } => panic!("missed"),
                }
            }
            k += 1;
        }
        let a = arrived.unwrap();
        assert!(a.error.abs() < 0.01, "{}", a.error);
        assert!((a.at - arrival).abs() < 0.01 && a.miss < 0.5, "{a:?}");
        // 5 Hz on the straights; turns (course changes above 5 degrees) may add a few.
        let min = (end * 5.0) as usize;
        assert!(
            sent >= min && sent < min + min / 5,
            "{sent} setpoints over {end} s"
        );
        assert_eq!(p.progress(), Progress::Arrived(a));
    }

    /// A re-plan that starts later on the path waits for its time.
    /// Telemetry 60-140 ms apart (10 Hz with jitter): periodic setpoints still average at
    /// least 5 Hz, because the period is kept on a grid and not counted from each send.
    #[test]
    fn setpoints_keep_5_hz_over_jittery_telemetry() {
        let f = flown();
        let t0 = f.plan.t0;
        let mut p = Pilot::new(TrackerConfig::default());
        p.fly(f.clone());
        let (mut tau, mut seed, mut sent) = (0.0, 12345u64, 0usize);
        while tau < 200.0 {
            seed = seed
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            tau += 0.06 + 0.08 * ((seed >> 33) as f64 / (1u64 << 31) as f64);
            let m = on_plan(&f, t0 + tau);
            sent += p
                .on_measurement(&m)
                .iter()
                .filter(|a| matches!(a, Action::Setpoint(_)))
                .count();
        }
        let rate = sent as f64 / tau;
        assert!((5.0..5.6).contains(&rate), "{rate} Hz");
    }

    #[test]
    fn a_spliced_plan_takes_over_at_its_start() {
        let f = flown();
        let mut p = Pilot::new(TrackerConfig::default());
        p.fly(f.clone());
        let m = |t: f64| on_plan(&f, VehicleTime(t));
        p.on_measurement(&m(110.0));
        let mut later = f.clone();
        later.id = 2;
        later.plan.t0 = VehicleTime(115.0);
        p.fly(later);
        assert_eq!(p.flown().unwrap().id, 1);
        assert_eq!(p.latest().unwrap().id, 2);
        p.on_measurement(&m(114.9));
        assert_eq!(p.flown().unwrap().id, 1);
        p.on_measurement(&m(115.0));
        assert_eq!(p.flown().unwrap().id, 2);
    }
}
