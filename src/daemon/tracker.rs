//! The tracker: the smoother's reference at the vehicle's current time against the measured
//! position and velocity, turned into a course and an airspeed for the autopilot.
//!
//! Along-track error (ahead of or behind the reference) changes the ground speed asked for;
//! cross-track error bends the course towards the path (a vector field that approaches at
//! up to `approach` and is tangent on it); a wind estimate (ground velocity minus air velocity,
//! low-passed; the autopilot's own estimate instead when it sends one) turns the ground
//! velocity wanted into an airspeed, so wind does not become arrival-time error. Airspeeds are
//! true inside and equivalent (EAS) on the way out, as autopilots take them. Pure: time comes
//! with the measurement.

use crate::dts::Reference;
use crate::geom::{V2, unit, wrap_pi};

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
    /// Course lead for the autopilot's course lag (s): the reference's turn rate times this
    /// is added to the course.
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
    /// Vehicle time (s).
    pub t: f64,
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
    last_t: f64,
    /// EAS per unit of TAS now, and the autopilot's wind estimate if it sends one.
    eas_per_tas: f64,
    autopilot_wind: Option<V2>,
}

impl Tracker {
    pub fn new(cfg: TrackerConfig) -> Tracker {
        Tracker {
            cfg,
            wind: None,
            last_t: f64::NAN,
            eas_per_tas: 1.0,
            autopilot_wind: None,
        }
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

    /// The setpoint for reference `r` (at the measurement's time).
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
        let course = r.heading + r.turn_rate * c.lead + offset;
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
    use crate::dts::Route;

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
                let side = crate::geom::cross(u, wind);
                let gs = u.dot(&wind) + (airspeed * airspeed - side * side).sqrt();
                let vel = u * gs;
                let air = vel - wind;
                let m = Measured {
                    t,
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
}
