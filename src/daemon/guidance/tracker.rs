//! The tracker: the smoother's reference at the vehicle's current time against the measured
//! position and velocity, turned into a course and an airspeed for the autopilot.
//!
//! Along-track error (ahead of or behind the reference) changes the ground speed asked for;
//! cross-track error bends the course towards the path (a vector field that approaches at
//! up to `approach` and is tangent on it); a wind estimate (ground velocity minus air velocity,
//! low-passed; the autopilot's own estimate instead when it sends one) turns the ground
//! velocity wanted into an airspeed, so wind does not become arrival-time error. Airspeeds are
//! true inside and equivalent (EAS) on the way out, as autopilots take them. The course is
//! led by the reference's turn rate times the autopilot's course lag, learned in turns
//! ([`CourseLag`]): ArduPlane's GUIDED heading loop is proportional, so it turns only as far
//! behind its command as its bank needs (about 2 s at 20 m/s), and a fixed lead flies wide.
//! Pure: time comes with the measurement.

use crate::daemon::guidance::pacing::{Pacing, ground_speed};
use cotiming_core::dts::Reference;
use cotiming_core::geom::{V2, unit, wrap_pi};
use cotiming_core::time::VehicleTime;

/// The nearest point is looked for this far behind the last one (m)...
const PROGRESS_BACK_M: f64 = 150.0;
/// ...and this many seconds of the plan's speed ahead of it.
const PROGRESS_AHEAD_S: f64 = 25.0;

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TrackerConfig {
    /// Ground speed change per metre of along-track error (1/s).
    pub k_along: f64,
    /// Largest ground speed change for along-track error (m/s).
    pub max_speed_correction: f64,
    /// Cross-track gain of the vector field (1/m).
    pub k_cross: f64,
    /// Course offset far from the path (rad).
    pub approach: f64,
    /// Course lead for the autopilot's course lag (s) until one is learned: the reference's
    /// turn rate times the lag is added to the course.
    pub lead: f64,
    /// Time constant of the wind estimate (s).
    pub wind_tau: f64,
    /// Airspeed limits of the autopilot (m/s, EAS).
    pub airspeed_min: f64,
    pub airspeed_max: f64,
}

impl Default for TrackerConfig {
    fn default() -> Self {
        TrackerConfig {
            k_along: 0.15,
            max_speed_correction: 6.0,
            k_cross: 1.0 / 40.0,
            approach: 50f64.to_radians(),
            lead: 0.8,
            wind_tau: 4.0,
            airspeed_min: 15.0,
            airspeed_max: 35.0,
        }
    }
}

/// What the vehicle reports.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Measured {
    /// Vehicle time.
    pub t: VehicleTime,
    /// North, east (m).
    pub pos: V2,
    /// Ground velocity north, east (m/s).
    pub vel: V2,
    /// Heading of the nose (rad).
    pub yaw: f64,
    /// True airspeed (m/s).
    pub airspeed: f64,
}

impl Measured {
    /// Course over ground, or the heading when too slow for one.
    pub fn course(&self) -> f64 {
        if self.vel.norm() > 3.0 {
            self.vel.y.atan2(self.vel.x)
        } else {
            self.yaw
        }
    }
}

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Setpoint {
    /// Course over ground (rad, wrapped to [0, 2 pi)).
    pub course: f64,
    /// Airspeed to command (m/s, EAS, within the autopilot's limits).
    pub airspeed: f64,
    /// Metres ahead of the reference along it (negative: behind).
    pub along: f64,
    /// Metres right of the reference.
    pub cross: f64,
    pub wind: V2,
}

#[derive(Debug, Clone)]
pub struct Tracker {
    cfg: TrackerConfig,
    wind: Option<V2>,
    last_t: VehicleTime,
    /// EAS per unit of TAS now, and the autopilot's wind estimate if it sends one.
    eas_per_tas: f64,
    autopilot_wind: Option<V2>,
    lag: CourseLag,
    /// Arc length of the nearest point last time, on the path paced now.
    progress: Option<f64>,
}

/// Turns slower than this (rad/s) say too little about the lag to be counted.
const LAG_MIN_RATE: f64 = 0.035;
/// Memory of the lag estimate (s of turning).
const LAG_MEMORY_S: f64 = 20.0;
/// Course rates come from measurements at least this far apart (s): GPS course noise over
/// 0.1 s would bias the estimate low.
const LAG_RATE_SPAN_S: f64 = 0.3;
/// Evidence (rad^2/s, the sum of rate^2 dt) before the learned lag is used: about 3 s of a
/// 6 deg/s turn.
const LAG_EVIDENCE: f64 = 0.033;
/// The learned lag is kept within these (s).
const LAG_RANGE: (f64, f64) = (0.2, 4.0);

/// The autopilot's course lag, learned while it turns: in a steady turn an autopilot that
/// lags by `tau` is `rate * tau` behind its command, so `tau` is the least-squares fit of the
/// course error (command minus measurement) to the measured course rate, with a forgetting
/// memory of [`LAG_MEMORY_S`]. Transients (entering a turn, a new command) weigh little
/// because the fit weights by rate squared.
#[derive(Debug, Clone, Default)]
pub struct CourseLag {
    /// Sums of error * rate * dt and rate^2 * dt, forgetting.
    s_er: f64,
    s_rr: f64,
    /// The measurement the next rate is taken from: (t, course).
    anchor: Option<(VehicleTime, f64)>,
    /// The course commanded last (rad).
    commanded: Option<f64>,
}

impl CourseLag {
    /// The course last commanded to the autopilot.
    pub fn commanded(&mut self, course: f64) {
        if course.is_finite() {
            self.commanded = Some(course);
        }
    }

    /// A measured course over ground at time `t`.
    pub fn observe(&mut self, t: VehicleTime, course: f64) {
        if !(t.is_finite() && course.is_finite()) {
            return;
        }
        let Some((t0, c0)) = self.anchor else {
            self.anchor = Some((t, course));
            return;
        };
        let dt = t - t0;
        if !(0.0..=2.0).contains(&dt) {
            self.anchor = Some((t, course));
            return;
        }
        if dt < LAG_RATE_SPAN_S {
            return;
        }
        self.anchor = Some((t, course));
        let rate = wrap_pi(course - c0) / dt;
        let Some(cmd) = self.commanded else { return };
        if rate.abs() < LAG_MIN_RATE {
            return;
        }
        let error = wrap_pi(cmd - course);
        if error * rate < 0.0 || (error / rate) > 2.0 * LAG_RANGE.1 {
            // Turning away from the command, or far behind it (a new command): not a lag.
            return;
        }
        // Forgetting by turning time, so straight legs keep what the turns taught.
        let keep = (-dt / LAG_MEMORY_S).exp();
        self.s_er *= keep;
        self.s_rr *= keep;
        self.s_er += error * rate * dt;
        self.s_rr += rate * rate * dt;
    }

    /// The learned lag (s), once turns have shown it.
    pub fn lag(&self) -> Option<f64> {
        (self.s_rr >= LAG_EVIDENCE).then(|| (self.s_er / self.s_rr).clamp(LAG_RANGE.0, LAG_RANGE.1))
    }
}

impl Tracker {
    pub fn new(cfg: TrackerConfig) -> Tracker {
        Tracker {
            cfg,
            wind: None,
            last_t: VehicleTime(f64::NAN),
            eas_per_tas: 1.0,
            autopilot_wind: None,
            lag: CourseLag::default(),
            progress: None,
        }
    }

    /// A new path is paced from now on: its nearest point is looked for afresh.
    pub fn new_path(&mut self) {
        self.progress = None;
    }

    /// The course lead in use (s): the learned course lag, or the configured lead before one
    /// is learned.
    pub fn lead(&self) -> f64 {
        self.lag.lag().unwrap_or(self.cfg.lead)
    }

    /// The course the autopilot was last commanded (what the lag is measured against).
    pub fn commanded(&mut self, course: f64) {
        self.lag.commanded(course);
    }

    /// The air data that comes with the next measurements: EAS per unit of TAS at the
    /// aircraft's altitude, and the autopilot's wind estimate (used instead of the tracker's
    /// own while it comes).
    pub fn set_air(&mut self, eas_per_tas: f64, wind: Option<V2>) {
        if eas_per_tas.is_finite() && eas_per_tas > 0.1 && eas_per_tas <= 1.5 {
            self.eas_per_tas = eas_per_tas;
        }
        self.autopilot_wind = wind.filter(|w| w.x.is_finite() && w.y.is_finite());
    }

    /// EAS per unit of TAS now.
    pub fn eas_per_tas(&self) -> f64 {
        self.eas_per_tas
    }

    pub fn wind(&self) -> V2 {
        self.wind.unwrap_or_else(V2::zeros)
    }

    /// Folds a measurement into the wind estimate (call for every measurement, tracking or not).
    pub fn observe(&mut self, m: &Measured) {
        if m.vel.norm() > 3.0 {
            self.lag.observe(m.t, m.course());
        }
        if let Some(w) = self.autopilot_wind {
            self.wind = Some(w);
            self.last_t = m.t;
            return;
        }
        if !(m.airspeed.is_finite()
            && m.yaw.is_finite()
            && m.vel.x.is_finite()
            && m.vel.y.is_finite())
        {
            return;
        }
        let w = m.vel - unit(m.yaw) * m.airspeed;
        self.wind = Some(match self.wind {
            None => w,
            Some(old) => {
                let dt = (m.t - self.last_t).clamp(0.0, 1.0);
                let a = (dt / self.cfg.wind_tau).min(1.0);
                old + (w - old) * a
            }
        });
        self.last_t = m.t;
    }

    /// The setpoint `tau` seconds into the paced path (see [`crate::daemon::guidance::pacing`]): the
    /// course from the nearest point of the path (its heading, its turn led by the learned
    /// lag, the cross-track correction), the airspeed that flies the rest of it in the time
    /// left in this wind, and how far ahead of the plan the aircraft is.
    pub fn follow(&mut self, pacing: &Pacing, tau: f64, m: &Measured) -> Setpoint {
        let c = self.cfg;
        let v = pacing.speed();
        let (lo, hi) = match self.progress {
            Some(s) => (s - PROGRESS_BACK_M, s + PROGRESS_AHEAD_S * v),
            // Afresh: around where the plan is now.
            None => {
                let s = v * tau;
                (s - PROGRESS_AHEAD_S * v, s + PROGRESS_AHEAD_S * v)
            }
        };
        let pr = pacing.project(m.pos, lo, hi);
        self.progress = Some(pr.s);
        let t = unit(pr.heading);
        let n = V2::new(-t.y, t.x);
        let cross = (m.pos - pr.pos).dot(&n);
        let wind = self.wind();
        let (va_lo, va_hi) = (
            c.airspeed_min / self.eas_per_tas,
            c.airspeed_max / self.eas_per_tas,
        );
        let left = pacing.duration() - tau;
        let va = pacing.airspeed_for(pr.s, left, wind, va_lo, va_hi);
        let along = pacing.ahead(pr.s, tau, wind, va_lo, va_hi) * v;
        let g = ground_speed(t, va, wind).unwrap_or(v);
        let offset = -c.approach * std::f64::consts::FRAC_2_PI * (c.k_cross * cross).atan();
        // The lag made good by aiming at the path's heading where the aircraft will be one
        // lag ahead: in a steady turn that is the turn rate times the lag, and at a turn's end
        // no further than the next leg's heading (a lead of rate times lag would overshoot it).
        let course = pacing.heading_at(pr.s + g * self.lead()) + offset;
        let ground = g / offset.cos().max(0.5);
        let air = unit(course) * ground - wind;
        Setpoint {
            course: wrap_pi(course).rem_euclid(std::f64::consts::TAU),
            airspeed: (air.norm() * self.eas_per_tas).clamp(c.airspeed_min, c.airspeed_max),
            along,
            cross,
            wind,
        }
    }

    /// The setpoint for reference `r` (at the measurement's time): holds, and past the path's
    /// end, where there is no time left to pace to.
    pub fn setpoint(&self, r: &Reference, m: &Measured) -> Setpoint {
        let c = &self.cfg;
        let t = unit(r.heading);
        let n = V2::new(-t.y, t.x);
        let e = m.pos - r.pos;
        let along = e.dot(&t);
        let cross = e.dot(&n);
        let speed =
            r.speed + (-c.k_along * along).clamp(-c.max_speed_correction, c.max_speed_correction);
        let offset = -c.approach * std::f64::consts::FRAC_2_PI * (c.k_cross * cross).atan();
        let course = r.heading + r.turn_rate * self.lead() + offset;
        // Ground speed along the commanded course whose component along the path is `speed`.
        let ground = speed / offset.cos().max(0.5);
        let air = unit(course) * ground - self.wind();
        Setpoint {
            course: wrap_pi(course).rem_euclid(std::f64::consts::TAU),
            airspeed: (air.norm() * self.eas_per_tas).clamp(c.airspeed_min, c.airspeed_max),
            along,
            cross,
            wind: self.wind(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use cotiming_core::dts::Route;

    /// The closed loop on an ideal vehicle whose autopilot holds the commanded course over
    /// ground (crabbing into the wind, as the SITL's course loop does) at the commanded
    /// airspeed, with first-order lags: started off the path and behind, it ends on the path
    /// and on time, wind or not.
    #[test]
    fn closed_loop_converges_in_wind() {
        let route = Route::new(&[
            V2::new(0.0, 0.0),
            V2::new(3000.0, 0.0),
            V2::new(3000.0, 3000.0),
        ])
        .unwrap();
        let path = route.smooth(24.0, 8f64.to_radians()).unwrap();
        for wind in [V2::zeros(), V2::new(0.0, 5.0), V2::new(-5.0, 0.0)] {
            let mut tr = Tracker::new(TrackerConfig::default());
            let mut pos = V2::new(-60.0, 80.0);
            let mut course: f64 = 0.3;
            let mut airspeed: f64 = 24.0;
            let dt = 0.02;
            let mut t = 0.0;
            let mut worst_late: f64 = 0.0;
            while t < path.duration() {
                // Ground speed along the course for this airspeed in this wind.
                let u = unit(course);
                let side = cotiming_core::geom::cross(u, wind);
                let gs = u.dot(&wind) + (airspeed * airspeed - side * side).sqrt();
                let vel = u * gs;
                let air = vel - wind;
                let m = Measured {
                    t: VehicleTime(t),
                    pos,
                    vel,
                    yaw: air.y.atan2(air.x),
                    airspeed,
                };
                tr.observe(&m);
                let r = path.sample(t);
                let sp = tr.setpoint(&r, &m);
                if t > 60.0 {
                    worst_late = worst_late.max(sp.along.abs() / r.speed);
                    assert!(
                        sp.cross.abs() < 15.0,
                        "wind {wind:?} t {t}: cross {}",
                        sp.cross
                    );
                }
                // Lagged response: course at up to 17 deg/s with a 1 s time constant, airspeed
                // with 1.5 s.
                let dc = wrap_pi(sp.course - course);
                course += (dc * dt / 1.0).clamp(-0.3 * dt, 0.3 * dt);
                airspeed += (sp.airspeed - airspeed) * dt / 1.5;
                pos += vel * dt;
                t += dt;
            }
            assert!(worst_late < 0.5, "wind {wind:?}: {worst_late} s off time");
        }
    }

    /// ArduPlane's GUIDED heading loop as it is built (bank = 50 deg per radian of course
    /// error, up to 45 deg; a 0.3 s roll lag; the bank turns the nose) and an energy
    /// controller's slow airspeed, on a route of sharp turns planned at 10 deg/s ending with
    /// a 125 degree turn 35 s before the target. Paced (`pace`) or following a point at the
    /// plan's ground speed; the course lag learned (`learn`) or the fixed lead. Returns the
    /// worst cross-track error after the first turns (m), the arrival error (s) and miss
    /// distance (m) at the closest approach to the path's end, and the lead used.
    fn fly_proportional_heading_loop(learn: bool, pace: bool, wind: V2) -> (f64, f64, f64, f64) {
        let route = Route::new(&[
            V2::new(0.0, 0.0),
            V2::new(1500.0, 0.0),
            V2::new(1500.0, 1500.0),
            V2::new(300.0, 600.0),
            V2::new(300.0, 2400.0),
            V2::new(800.0, 2050.0),
        ])
        .unwrap();
        // The slowest ground speed planned in this wind (10 m/s airspeed, 1 m/s margin).
        let speed = 17.0;
        let path = route.smooth(speed, 10f64.to_radians()).unwrap();
        let pacing = Pacing::new(&path);
        let mut tr = Tracker::new(TrackerConfig {
            airspeed_min: 10.0,
            ..TrackerConfig::default()
        });
        let kp = 50f64.to_radians();
        let (mut pos, mut yaw, mut roll, mut air) = (V2::zeros(), 0.0f64, 0.0f64, speed);
        let dt = 0.02;
        let (mut t, mut next) = (0.0, 0.0);
        let mut worst_cross = 0.0f64;
        let mut cmd = (0.0, speed);
        let end = path.sample(path.duration()).pos;
        let mut closest = (f64::INFINITY, 0.0);
        while t < path.duration() + 20.0 {
            let vel = unit(yaw) * air + wind;
            if t >= next {
                // 10 Hz measurements and setpoints.
                next += 0.1;
                let m = Measured {
                    t: VehicleTime(t),
                    pos,
                    vel,
                    yaw,
                    airspeed: air,
                };
                tr.observe(&m);
                let sp = if pace {
                    tr.follow(&pacing, t.min(path.duration()), &m)
                } else {
                    tr.setpoint(&path.sample(t), &m)
                };
                if learn {
                    tr.commanded(sp.course);
                }
                cmd = (sp.course, sp.airspeed);
                if t > 120.0 && t < path.duration() {
                    worst_cross = worst_cross.max(sp.cross.abs());
                }
            }
            let error = wrap_pi(cmd.0 - vel.y.atan2(vel.x));
            let demand = (kp * error).clamp(-0.785, 0.785);
            roll += ((demand - roll) * dt / 0.3).clamp(-dt, dt);
            yaw += 9.81 * roll.tan() / air * dt;
            // An energy controller's airspeed: a 4 s lag, slowing by at most 0.5 m/s^2.
            air += ((cmd.1 - air) * dt / 4.0).clamp(-0.5 * dt, 1.0 * dt);
            let d = (pos - end).norm();
            if d < closest.0 {
                closest = (d, t);
            }
            pos += vel * dt;
            t += dt;
        }
        (
            worst_cross,
            closest.1 - path.duration(),
            closest.0,
            tr.lead(),
        )
    }

    #[test]
    fn course_lag_is_learned_from_a_proportional_heading_loop() {
        let winds = [
            V2::zeros(),
            V2::new(4.0, -4.0),
            V2::new(0.0, 6.0),
            V2::new(-6.0, 0.0),
            V2::new(6.0, 0.0),
        ];
        let mut fixed_cross = 0.0f64;
        for wind in winds {
            let (cross, error, miss, lead) = fly_proportional_heading_loop(true, true, wind);
            // In a steady turn the loop is behind by the bank's error: about V / (g kp) =
            // 17 / (9.81 * 0.873) = 2.0 s.
            assert!((1.5..2.8).contains(&lead), "wind {wind:?}: lead {lead}");
            assert!(cross < 20.0, "wind {wind:?}: cross {cross}");
            assert!(
                error.abs() < 0.1 && miss < 5.0,
                "wind {wind:?}: {error} s, {miss} m"
            );
            let (cross, _, _, lead) = fly_proportional_heading_loop(false, true, wind);
            assert_eq!(lead, TrackerConfig::default().lead);
            fixed_cross = fixed_cross.max(cross);
            // The point at the plan's ground speed gets there too in this model (it is the
            // real autopilot's energy controller that it outruns in turns: tests/test_arduplane.py).
            let (_, error, _, _) = fly_proportional_heading_loop(true, false, wind);
            assert!(error.abs() < 0.1, "wind {wind:?}: {error} s");
        }
        assert!(
            fixed_cross > 25.0,
            "the fixed lead flies turns wide: {fixed_cross}"
        );
    }

    #[test]
    fn course_lag_ignores_straight_flight_and_new_commands() {
        let mut lag = CourseLag::default();
        lag.commanded(1.0);
        for i in 0..200 {
            // Straight: no turning, nothing learned however far the command is.
            lag.observe(VehicleTime(i as f64 * 0.1), 0.2);
        }
        assert_eq!(lag.lag(), None);
        // Turning away from the command is not a lag.
        for i in 0..200 {
            lag.observe(VehicleTime(20.0 + i as f64 * 0.1), 0.2 - 0.01 * i as f64);
        }
        assert_eq!(lag.lag(), None);
        // A steady turn 1.5 s behind its command.
        let mut lag = CourseLag::default();
        for i in 0..300 {
            let t = i as f64 * 0.1;
            let course = 0.15 * t;
            lag.commanded(course + 0.15 * 1.5);
            lag.observe(VehicleTime(t), course);
        }
        let l = lag.lag().unwrap();
        assert!((l - 1.5).abs() < 0.05, "{l}");
        // Non-finite input is passed over.
        lag.observe(VehicleTime(f64::NAN), 0.0);
        lag.commanded(f64::INFINITY);
        assert!((lag.lag().unwrap() - l).abs() < 1e-12);
    }
}
