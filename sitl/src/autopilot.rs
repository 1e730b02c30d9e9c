//! Successive-loop-closure autopilot (Beard & McLain ch. 6): roll from aileron, course from
//! roll with a turn feed-forward, a washout yaw damper, pitch from elevator, altitude from pitch
//! with a hold zone for large steps, airspeed from throttle.
//!
//! Every gain follows from the trim transfer-function coefficients by pole placement; what is
//! chosen is stated as bandwidths and damping ratios ([`Design`]). Gains that scale with
//! dynamic pressure are rescheduled with the measured airspeed.

use std::f64::consts::PI;

use nalgebra::{DMatrix, Matrix3};

use crate::airframe::Airframe;
use crate::model::{self, Controls, V3};
use crate::trim::{TransferFunctions, Trim};

/// The choices the gains are derived from.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Design {
    /// Roll bandwidth from aileron saturation: a roll error this large (rad) just saturates.
    pub roll_error_at_saturation: f64,
    pub zeta_roll: f64,
    /// Course bandwidth = roll bandwidth / this.
    pub course_separation: f64,
    pub zeta_course: f64,
    /// Wanted DC gain of the closed pitch loop (fixes the pitch bandwidth).
    pub pitch_dc_gain: f64,
    pub zeta_pitch: f64,
    /// Altitude bandwidth = pitch bandwidth / this.
    pub altitude_separation: f64,
    pub zeta_altitude: f64,
    /// Airspeed-from-throttle bandwidth (rad/s).
    pub omega_airspeed: f64,
    pub zeta_airspeed: f64,
    /// Washout pole of the yaw damper = Dutch-roll frequency / this.
    pub washout_separation: f64,
}

impl Default for Design {
    fn default() -> Self {
        Design {
            roll_error_at_saturation: 15f64.to_radians(),
            zeta_roll: 0.9,
            course_separation: 16.0,
            zeta_course: 1.0,
            pitch_dc_gain: 0.85,
            zeta_pitch: 0.707,
            altitude_separation: 25.0,
            zeta_altitude: 1.0,
            omega_airspeed: 1.2,
            zeta_airspeed: 1.5,
            washout_separation: 8.0,
        }
    }
}

/// Gains at the design airspeed `va`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Gains {
    pub va: f64,
    pub kp_roll: f64,
    pub kd_roll: f64,
    pub omega_course: f64,
    pub zeta_course: f64,
    pub kp_pitch: f64,
    pub kd_pitch: f64,
    pub pitch_dc: f64,
    pub omega_altitude: f64,
    pub zeta_altitude: f64,
    pub kp_airspeed: f64,
    pub ki_airspeed: f64,
    pub k_yaw: f64,
    pub washout: f64,
    pub trim: Controls,
    /// Pitch at trim: the altitude loop commands about it.
    pub trim_theta: f64,
}

/// Lateral linear model (v, p, r, phi) and its rudder column, by central differences.
fn lateral_model(af: &Airframe, t: &Trim) -> (DMatrix<f64>, Vec<f64>) {
    let (phi0, theta0, psi0) = t.state.euler();
    let x0 = [t.state.vel.y, t.state.rates.x, t.state.rates.z, phi0];
    let f = |x: &[f64; 4], rudder: f64| -> [f64; 4] {
        let mut s = t.state;
        s.vel.y = x[0];
        s.rates.x = x[1];
        s.rates.z = x[2];
        s.e = model::euler_to_quaternion(x[3], theta0, psi0);
        let u = Controls {
            rudder,
            ..t.controls
        };
        let l = model::loads(af, &s, &u, V3::zeros(), V3::zeros());
        let d = model::derivatives(af, &s, l.force, l.moment);
        let (sp, cp) = x[3].sin_cos();
        let phidot = s.rates.x + (s.rates.y * sp + s.rates.z * cp) * theta0.tan();
        [d.vel.y, d.rates.x, d.rates.z, phidot]
    };
    let mut a = DMatrix::zeros(4, 4);
    for k in 0..4 {
        let h = 1e-6 * x0[k].abs().max(1e-2);
        let (mut xp, mut xm) = (x0, x0);
        xp[k] += h;
        xm[k] -= h;
        let (fp, fm) = (f(&xp, t.controls.rudder), f(&xm, t.controls.rudder));
        for i in 0..4 {
            a[(i, k)] = (fp[i] - fm[i]) / (2.0 * h);
        }
    }
    let h = 1e-6;
    let (fp, fm) = (f(&x0, t.controls.rudder + h), f(&x0, t.controls.rudder - h));
    let b = (0..4).map(|i| (fp[i] - fm[i]) / (2.0 * h)).collect();
    (a, b)
}

/// Least damping ratio among the oscillatory eigenvalues of `m` (1 if none).
fn least_damping(m: &DMatrix<f64>) -> (f64, f64) {
    let mut worst = (1.0, 0.0);
    for c in m.complex_eigenvalues().iter() {
        if c.im.abs() > 1e-6 {
            let wn = (c.re * c.re + c.im * c.im).sqrt();
            let zeta = -c.re / wn;
            if zeta < worst.0 {
                worst = (zeta, wn);
            }
        }
    }
    worst
}

/// The yaw damper `rudder = -k (r - low-pass(r))`: the washout pole from the Dutch-roll
/// frequency, and the gain that maximises the closed loop's least damping ratio.
fn design_yaw_damper(af: &Airframe, t: &Trim, separation: f64) -> (f64, f64) {
    let (a, b) = lateral_model(af, t);
    let (_, omega_dr) = least_damping(&a);
    let p_wo = omega_dr / separation;
    // Closed loop over (v, p, r, phi, xi), xi' = p_wo (r - xi), rudder = -k (r - xi).
    let closed = |k: f64| {
        let mut m = DMatrix::zeros(5, 5);
        m.view_mut((0, 0), (4, 4)).copy_from(&a);
        for i in 0..4 {
            m[(i, 2)] -= k * b[i];
            m[(i, 4)] += k * b[i];
        }
        m[(4, 2)] = p_wo;
        m[(4, 4)] = -p_wo;
        m
    };
    // Largest real part of the real eigenvalues (the spiral, open loop): not to be made worse.
    let real_max = |m: &DMatrix<f64>| {
        m.complex_eigenvalues()
            .iter()
            .filter(|c| c.im.abs() <= 1e-6)
            .map(|c| c.re)
            .fold(f64::NEG_INFINITY, f64::max)
    };
    let spiral = real_max(&closed(0.0));
    let mut best = (0.0, least_damping(&closed(0.0)).0);
    for i in -400..=400 {
        let k = 0.005 * i as f64;
        let m = closed(k);
        if real_max(&m) > spiral + 1e-3 {
            continue;
        }
        let z = least_damping(&m).0;
        if z > best.1 + 1e-9 {
            best = (k, z);
        }
    }
    (best.0, p_wo)
}

pub fn design(af: &Airframe, t: &Trim, tf: &TransferFunctions, d: &Design) -> Gains {
    let lim = &af.limits;
    let da_max = lim.aileron_max_deg.to_radians();
    let kp_roll = da_max / d.roll_error_at_saturation * tf.a_phi2.signum();
    let omega_roll = (kp_roll * tf.a_phi2).abs().sqrt();
    let kd_roll = (2.0 * d.zeta_roll * omega_roll - tf.a_phi1) / tf.a_phi2;
    let kp_pitch = d.pitch_dc_gain / (1.0 - d.pitch_dc_gain) * tf.a_theta2 / tf.a_theta3;
    let omega_pitch = (tf.a_theta2 + kp_pitch * tf.a_theta3).abs().sqrt();
    let kd_pitch = (2.0 * d.zeta_pitch * omega_pitch - tf.a_theta1) / tf.a_theta3;
    let pitch_dc = kp_pitch * tf.a_theta3 / (tf.a_theta2 + kp_pitch * tf.a_theta3);
    let kp_airspeed = (2.0 * d.zeta_airspeed * d.omega_airspeed - tf.a_v1) / tf.a_v2;
    let ki_airspeed = d.omega_airspeed * d.omega_airspeed / tf.a_v2;
    let (k_yaw, washout) = design_yaw_damper(af, t, d.washout_separation);
    Gains {
        va: t.va,
        kp_roll,
        kd_roll,
        omega_course: omega_roll / d.course_separation,
        zeta_course: d.zeta_course,
        kp_pitch,
        kd_pitch,
        pitch_dc,
        omega_altitude: omega_pitch / d.altitude_separation,
        zeta_altitude: d.zeta_altitude,
        kp_airspeed,
        ki_airspeed,
        k_yaw,
        washout,
        trim: t.controls,
        trim_theta: t.theta,
    }
}

/// What the autopilot is asked to hold.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Commands {
    /// Course over ground (rad).
    pub course: f64,
    /// Feed-forward course rate (rad/s), for turns the commander knows about.
    pub course_rate: f64,
    /// Altitude above the origin (m).
    pub altitude: f64,
    pub airspeed: f64,
}

/// What the autopilot measures (here: the true state).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Measurement {
    pub phi: f64,
    pub theta: f64,
    pub course: f64,
    pub p: f64,
    pub q: f64,
    pub r: f64,
    pub altitude: f64,
    pub airspeed: f64,
    pub groundspeed: f64,
}

impl Measurement {
    pub fn of(s: &model::State, airspeed: f64) -> Measurement {
        Measurement::with_rotation(&s.rotation(), s, airspeed)
    }

    /// `of` with the body-to-NED rotation of `s` already known.
    #[inline]
    pub fn with_rotation(rot: &Matrix3<f64>, s: &model::State, airspeed: f64) -> Measurement {
        let (phi, theta) = s.roll_pitch();
        let v = rot * s.vel;
        Measurement {
            phi,
            theta,
            course: v.y.atan2(v.x),
            p: s.rates.x,
            q: s.rates.y,
            r: s.rates.z,
            altitude: -s.pos.z,
            airspeed,
            groundspeed: (v.x * v.x + v.y * v.y).sqrt(),
        }
    }
}

fn wrap(a: f64) -> f64 {
    if (-PI..=PI).contains(&a) {
        return a; // the usual case; rem_euclid is a library call
    }
    let mut r = a.rem_euclid(2.0 * PI);
    if r > PI {
        r -= 2.0 * PI;
    }
    r
}

/// The autopilot's state: integrators and the washout filter.
#[derive(Debug, Clone, PartialEq)]
pub struct Autopilot {
    pub gains: Gains,
    roll_max: f64,
    roll_limit_airframe: f64,
    pitch_max: f64,
    aileron_max: f64,
    elevator_max: f64,
    rudder_max: f64,
    hold_zone: f64,
    gravity: f64,
    course_int: f64,
    altitude_int: f64,
    airspeed_int: f64,
    washout_state: f64,
}

impl Autopilot {
    pub fn new(af: &Airframe, gains: Gains) -> Autopilot {
        let l = &af.limits;
        Autopilot {
            gains,
            roll_max: l.roll_cmd_max_deg.to_radians(),
            roll_limit_airframe: l.roll_cmd_max_deg.to_radians(),
            pitch_max: l.pitch_cmd_max_deg.to_radians(),
            aileron_max: l.aileron_max_deg.to_radians(),
            elevator_max: l.elevator_max_deg.to_radians(),
            rudder_max: l.rudder_max_deg.to_radians(),
            hold_zone: l.altitude_hold_zone_m,
            gravity: af.mass.gravity,
            course_int: 0.0,
            altitude_int: 0.0,
            airspeed_int: 0.0,
            washout_state: 0.0,
        }
    }

    /// Limits the commanded bank to `limit` (rad), within the airframe's roll command limit.
    pub fn set_roll_limit(&mut self, limit: f64) {
        self.roll_max = limit.clamp(0.0, self.roll_limit_airframe);
    }

    pub fn roll_limit(&self) -> f64 {
        self.roll_max
    }

    /// One update of all loops over `dt` seconds.
    #[inline]
    pub fn update(&mut self, cmd: &Commands, m: &Measurement, dt: f64) -> Controls {
        let g = self.gains;
        // Gains that scale with dynamic pressure follow the measured airspeed.
        let va = m.airspeed.max(0.5 * g.va);
        let q_ratio = (g.va / va).powi(2);
        let vg = m.groundspeed.max(1.0);

        // Course -> roll: PI with feed-forward, integrating only while unsaturated.
        let e_chi = wrap(cmd.course - m.course);
        let vg_g = vg / self.gravity;
        let kp_chi = 2.0 * g.zeta_course * g.omega_course * vg_g;
        let ki_chi = g.omega_course * g.omega_course * vg_g;
        let ff = if cmd.course_rate == 0.0 {
            0.0
        } else {
            (vg_g * cmd.course_rate).atan()
        };
        let raw = ff + kp_chi * e_chi + ki_chi * self.course_int;
        let phi_c = raw.clamp(-self.roll_max, self.roll_max);
        if raw == phi_c || (raw > phi_c) != (e_chi > 0.0) {
            self.course_int += e_chi * dt;
        }

        // Roll -> aileron: PD on the bank error, about the trim aileron.
        let aileron = (g.trim.aileron + q_ratio * (g.kp_roll * (phi_c - m.phi) - g.kd_roll * m.p))
            .clamp(-self.aileron_max, self.aileron_max);

        // Yaw damper: rudder against the high-passed yaw rate.
        let hp = m.r - self.washout_state;
        self.washout_state += g.washout * hp * dt;
        let rudder =
            (g.trim.rudder - q_ratio * g.k_yaw * hp).clamp(-self.rudder_max, self.rudder_max);

        // Altitude -> pitch: PI within a hold zone around the current altitude, so a large step
        // becomes a steady climb at the pitch limit instead of integrator wind-up.
        let e_h = (cmd.altitude - m.altitude).clamp(-self.hold_zone, self.hold_zone);
        let inv_k_h = 1.0 / (g.pitch_dc * va);
        let kp_h = 2.0 * g.zeta_altitude * g.omega_altitude * inv_k_h;
        let ki_h = g.omega_altitude * g.omega_altitude * inv_k_h;
        let raw = g.trim_theta + kp_h * e_h + ki_h * self.altitude_int;
        let theta_c = raw.clamp(-self.pitch_max, self.pitch_max);
        if (cmd.altitude - m.altitude).abs() < self.hold_zone
            && (raw == theta_c || (raw > theta_c) != (e_h > 0.0))
        {
            self.altitude_int += e_h * dt;
        }

        // Pitch -> elevator: PD about the trim elevator.
        let elevator = (g.trim.elevator
            + q_ratio * (g.kp_pitch * (theta_c - m.theta) - g.kd_pitch * m.q))
            .clamp(-self.elevator_max, self.elevator_max);

        // Airspeed -> throttle: PI about the trim throttle, integrating only while unsaturated.
        let e_v = cmd.airspeed - m.airspeed;
        let raw = g.trim.throttle + g.kp_airspeed * e_v + g.ki_airspeed * self.airspeed_int;
        let throttle = raw.clamp(0.0, 1.0);
        if raw == throttle || (raw > throttle) != (e_v > 0.0) {
            self.airspeed_int += e_v * dt;
        }

        Controls {
            elevator,
            aileron,
            rudder,
            throttle,
        }
    }
}
