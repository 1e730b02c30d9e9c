//! The 12-state fixed-wing model of Beard & McLain (*Small Unmanned Aircraft*, ch. 3-4):
//! position (NED), body velocity, attitude (a unit quaternion internally), body rates;
//! gravity, aerodynamics with the sigmoid-blended lift and the nonlinear drag, the motor and
//! propeller model, wind. Pure functions of the state; time is the caller's.

use nalgebra::{Matrix3, Vector3};

use crate::airframe::Airframe;

pub type V3 = Vector3<f64>;

/// The aircraft state. `e` is the attitude quaternion (e0 scalar) rotating body to NED.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct State {
    /// North, east, down (m).
    pub pos: V3,
    /// Body-frame velocity u, v, w (m/s), relative to the ground.
    pub vel: V3,
    pub e: [f64; 4],
    /// Body rates p, q, r (rad/s).
    pub rates: V3,
}

/// Control surface deflections (rad) and throttle in [0, 1].
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Controls {
    pub elevator: f64,
    pub aileron: f64,
    pub rudder: f64,
    pub throttle: f64,
}

/// Air-relative quantities.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AirData {
    pub va: f64,
    pub alpha: f64,
    pub beta: f64,
    /// sin and cos of alpha, from the velocity components (no trigonometry needed).
    pub sin_alpha: f64,
    pub cos_alpha: f64,
    /// Air-relative velocity in the body frame.
    pub vel_air: V3,
}

/// Forces and moments in the body frame, with the propeller's thrust and torque.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Loads {
    pub force: V3,
    pub moment: V3,
    pub thrust: f64,
    pub torque: f64,
    pub air: AirData,
}

/// The time derivative of the state (quaternion as four numbers).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StateDot {
    pub pos: V3,
    pub vel: V3,
    pub e: [f64; 4],
    pub rates: V3,
}

impl State {
    /// Level flight at `airspeed` along `heading` (rad) at `altitude` above the origin.
    pub fn level(north: f64, east: f64, altitude: f64, heading: f64, airspeed: f64) -> State {
        State {
            pos: V3::new(north, east, -altitude),
            vel: V3::new(airspeed, 0.0, 0.0),
            e: euler_to_quaternion(0.0, 0.0, heading),
            rates: V3::zeros(),
        }
    }

    /// Rotation from body to NED.
    pub fn rotation(&self) -> Matrix3<f64> {
        rotation(&self.e)
    }

    /// Roll, pitch, yaw (rad).
    pub fn euler(&self) -> (f64, f64, f64) {
        quaternion_to_euler(&self.e)
    }

    /// Roll and pitch only (one transcendental fewer than `euler`).
    pub fn roll_pitch(&self) -> (f64, f64) {
        let [e0, e1, e2, e3] = self.e;
        let phi = (2.0 * (e0 * e1 + e2 * e3)).atan2(e0 * e0 + e3 * e3 - e1 * e1 - e2 * e2);
        let theta = (2.0 * (e0 * e2 - e1 * e3)).clamp(-1.0, 1.0).asin();
        (phi, theta)
    }

    /// Ground velocity in NED.
    pub fn vel_ned(&self) -> V3 {
        self.rotation() * self.vel
    }

    pub fn is_finite(&self) -> bool {
        self.pos
            .iter()
            .chain(self.vel.iter())
            .chain(self.rates.iter())
            .all(|x| x.is_finite())
            && self.e.iter().all(|x| x.is_finite())
    }
}

pub fn rotation(e: &[f64; 4]) -> Matrix3<f64> {
    let [e0, e1, e2, e3] = *e;
    Matrix3::new(
        e1 * e1 + e0 * e0 - e2 * e2 - e3 * e3,
        2.0 * (e1 * e2 - e3 * e0),
        2.0 * (e1 * e3 + e2 * e0),
        2.0 * (e1 * e2 + e3 * e0),
        e2 * e2 + e0 * e0 - e1 * e1 - e3 * e3,
        2.0 * (e2 * e3 - e1 * e0),
        2.0 * (e1 * e3 - e2 * e0),
        2.0 * (e2 * e3 + e1 * e0),
        e3 * e3 + e0 * e0 - e1 * e1 - e2 * e2,
    )
}

pub fn euler_to_quaternion(phi: f64, theta: f64, psi: f64) -> [f64; 4] {
    let (sp, cp) = (0.5 * phi).sin_cos();
    let (st, ct) = (0.5 * theta).sin_cos();
    let (ss, cs) = (0.5 * psi).sin_cos();
    [
        cs * ct * cp + ss * st * sp,
        cs * ct * sp - ss * st * cp,
        cs * st * cp + ss * ct * sp,
        ss * ct * cp - cs * st * sp,
    ]
}

pub fn quaternion_to_euler(e: &[f64; 4]) -> (f64, f64, f64) {
    let [e0, e1, e2, e3] = *e;
    let phi = (2.0 * (e0 * e1 + e2 * e3)).atan2(e0 * e0 + e3 * e3 - e1 * e1 - e2 * e2);
    let theta = (2.0 * (e0 * e2 - e1 * e3)).clamp(-1.0, 1.0).asin();
    let psi = (2.0 * (e0 * e3 + e1 * e2)).atan2(e0 * e0 + e1 * e1 - e2 * e2 - e3 * e3);
    (phi, theta, psi)
}

/// Air data from the state and the wind: `wind_ned` steady (NED), `gust_body` (body frame).
pub fn air_data(s: &State, wind_ned: V3, gust_body: V3) -> AirData {
    air_data_in(&s.rotation(), s, wind_ned, gust_body)
}

/// `air_data` with the body-to-NED rotation of `s` already known.
#[inline]
pub fn air_data_in(rot: &Matrix3<f64>, s: &State, wind_ned: V3, gust_body: V3) -> AirData {
    let wind_body = rot.tr_mul(&wind_ned) + gust_body;
    let vr = s.vel - wind_body;
    let va = vr.norm();
    let alpha = vr.z.atan2(vr.x);
    // As in the reference simulator: beta = asin(v_r / sqrt(u_r^2 + w_r^2)), kept in range.
    let uw = (vr.x * vr.x + vr.z * vr.z).sqrt();
    let inv_uw = 1.0 / uw;
    let (sin_alpha, cos_alpha) = if uw > 0.0 {
        (vr.z * inv_uw, vr.x * inv_uw)
    } else {
        (0.0, 1.0)
    };
    let beta = if uw > 0.0 {
        (vr.y * inv_uw).clamp(-1.0, 1.0).asin()
    } else if vr.y == 0.0 {
        0.0
    } else {
        vr.y.signum() * std::f64::consts::FRAC_PI_2
    };
    AirData {
        va,
        alpha,
        beta,
        sin_alpha,
        cos_alpha,
        vel_air: vr,
    }
}

/// Propeller thrust and torque (N, N m) at airspeed `va` and throttle `dt` (the book's
/// addendum: motor voltage `V_max dt`, shaft speed from the torque balance).
pub fn propeller(af: &Airframe, va: f64, dt: f64) -> (f64, f64) {
    let k = &af.prop_k;
    // The torque balance q0 w^2 + b w + c = 0, its coefficients' constant parts precomputed.
    let a = k.q0;
    let b = k.q1 * va + k.b0;
    let c = k.q2 * va * va - k.c_throttle * dt + k.c0;
    let disc = (b * b - 4.0 * a * c).max(0.0);
    let omega = (-b + disc.sqrt()) * k.inv_2q0;
    let thrust = k.t0 * omega * omega + k.t1 * va * omega + k.t2 * va * va;
    let torque = k.q0 * omega * omega + k.q1 * va * omega + k.q2 * va * va;
    (thrust, torque)
}

/// Lift coefficient with the sigmoid blend into flat-plate lift past the stall.
pub fn lift_coefficient(af: &Airframe, alpha: f64) -> f64 {
    let (sa, ca) = alpha.sin_cos();
    lift_coefficient_sc(af, alpha, sa, ca)
}

/// `lift_coefficient` with sin and cos of alpha known.
fn lift_coefficient_sc(af: &Airframe, alpha: f64, sa: f64, ca: f64) -> f64 {
    let l = &af.lon;
    // e^{-M(a - a0)} and e^{M(a + a0)} from one exponential.
    let ea = (l.M * alpha).exp();
    let e0 = af.exp_m_alpha0;
    let (ep, em) = (e0 / ea, ea * e0);
    let sigma = if ep.is_finite() && em.is_finite() {
        (1.0 + ep + em) / ((1.0 + ep) * (1.0 + em))
    } else {
        1.0 // deep in the stall one of the exponentials overflows: fully blended
    };
    let linear = l.C_L_0 + l.C_L_alpha * alpha;
    let plate = 2.0 * alpha.signum() * sa * sa * ca;
    (1.0 - sigma) * linear + sigma * plate
}

/// Drag coefficient: parasitic plus induced, `C_D_p + (C_L_0 + C_L_alpha alpha)^2 / (pi e AR)`.
pub fn drag_coefficient(af: &Airframe, alpha: f64) -> f64 {
    let l = &af.lon;
    let cl = l.C_L_0 + l.C_L_alpha * alpha;
    l.C_D_p + cl * cl * af.induced_drag
}

/// Forces and moments on the aircraft in the body frame, gravity included.
pub fn loads(af: &Airframe, s: &State, u: &Controls, wind_ned: V3, gust_body: V3) -> Loads {
    loads_in(af, s, u, air_data(s, wind_ned, gust_body))
}

/// `loads` with the air data already known.
#[inline]
pub fn loads_in(af: &Airframe, s: &State, u: &Controls, air: AirData) -> Loads {
    let g = &af.geometry;
    let (lon, lat) = (&af.lon, &af.lat);
    let m = af.mass.mass;
    let [e0, e1, e2, e3] = s.e;
    let grav = m
        * af.mass.gravity
        * V3::new(
            2.0 * (e1 * e3 - e2 * e0),
            2.0 * (e2 * e3 + e1 * e0),
            e3 * e3 + e0 * e0 - e1 * e1 - e2 * e2,
        );
    let (p, q, r) = (s.rates.x, s.rates.y, s.rates.z);
    let va = air.va;
    let (thrust, torque) = propeller(af, va, u.throttle);
    // At zero airspeed the rate terms b/(2 Va) are undefined; there is no dynamic pressure
    // either, so only gravity and the propeller act.
    let (mut force, mut moment) = (grav + V3::new(thrust, 0.0, 0.0), V3::new(-torque, 0.0, 0.0));
    if va > 1e-6 {
        let qbar = 0.5 * g.rho * va * va * g.S_wing;
        let (alpha, beta) = (air.alpha, air.beta);
        let (sa, ca) = (air.sin_alpha, air.cos_alpha);
        let half_inv_va = 0.5 / va;
        let cq = g.c * half_inv_va;
        let bq = g.b * half_inv_va;
        let f_lift = qbar
            * (lift_coefficient_sc(af, alpha, sa, ca)
                + lon.C_L_q * cq * q
                + lon.C_L_delta_e * u.elevator);
        let f_drag = qbar
            * (drag_coefficient(af, alpha) + lon.C_D_q * cq * q + lon.C_D_delta_e * u.elevator);
        let fy = qbar
            * (lat.C_Y_0
                + lat.C_Y_beta * beta
                + lat.C_Y_p * bq * p
                + lat.C_Y_r * bq * r
                + lat.C_Y_delta_a * u.aileron
                + lat.C_Y_delta_r * u.rudder);
        force += V3::new(-ca * f_drag + sa * f_lift, fy, -sa * f_drag - ca * f_lift);
        let l = qbar
            * g.b
            * (lat.C_ell_0
                + lat.C_ell_beta * beta
                + lat.C_ell_p * bq * p
                + lat.C_ell_r * bq * r
                + lat.C_ell_delta_a * u.aileron
                + lat.C_ell_delta_r * u.rudder);
        let mm = qbar
            * g.c
            * (lon.C_m_0
                + lon.C_m_alpha * alpha
                + lon.C_m_q * cq * q
                + lon.C_m_delta_e * u.elevator);
        let n = qbar
            * g.b
            * (lat.C_n_0
                + lat.C_n_beta * beta
                + lat.C_n_p * bq * p
                + lat.C_n_r * bq * r
                + lat.C_n_delta_a * u.aileron
                + lat.C_n_delta_r * u.rudder);
        moment += V3::new(l, mm, n);
    }
    Loads {
        force,
        moment,
        thrust,
        torque,
        air,
    }
}

/// The rigid-body equations of motion (Beard & McLain eq. 3.14-3.17, quaternion kinematics).
pub fn derivatives(af: &Airframe, s: &State, force: V3, moment: V3) -> StateDot {
    derivatives_held(af, s, &Held::new(af, force, moment))
}

/// The parts of the equations of motion that stay fixed while the loads are held over a step.
#[derive(Debug, Clone, Copy)]
pub struct Held {
    /// Force over mass.
    accel: V3,
    /// Moment terms of p', q', r': (G3 l + G4 n, m / Jy, G4 l + G8 n).
    torque: V3,
}

impl Held {
    pub fn new(af: &Airframe, force: V3, moment: V3) -> Held {
        let gm = &af.gamma;
        let (l, m, n) = (moment.x, moment.y, moment.z);
        Held {
            accel: force * af.inv_mass,
            torque: V3::new(gm.g3 * l + gm.g4 * n, m * af.inv_jy, gm.g4 * l + gm.g8 * n),
        }
    }
}

fn derivatives_held(af: &Airframe, s: &State, h: &Held) -> StateDot {
    let gm = &af.gamma;
    let (u, v, w) = (s.vel.x, s.vel.y, s.vel.z);
    let (p, q, r) = (s.rates.x, s.rates.y, s.rates.z);
    let [e0, e1, e2, e3] = s.e;
    // Body to NED: v + e0 t + qv x t with t = 2 qv x v (unit quaternion).
    let qv = V3::new(e1, e2, e3);
    let t = 2.0 * qv.cross(&s.vel);
    let pos = s.vel + e0 * t + qv.cross(&t);
    let vel = V3::new(r * v - q * w, p * w - r * u, q * u - p * v) + h.accel;
    let e = [
        0.5 * (-p * e1 - q * e2 - r * e3),
        0.5 * (p * e0 + r * e2 - q * e3),
        0.5 * (q * e0 - r * e1 + p * e3),
        0.5 * (r * e0 + q * e1 - p * e2),
    ];
    let rates = V3::new(
        gm.g1 * p * q - gm.g2 * q * r,
        gm.g5 * p * r - gm.g6 * (p * p - r * r),
        gm.g7 * p * q - gm.g1 * q * r,
    ) + h.torque;
    StateDot { pos, vel, e, rates }
}

/// The state without the position, flat (u v w, e0 e1 e2 e3, p q r): nothing in the
/// equations of motion depends on the position, so RK4 needs only these ten numbers per stage,
/// and as one array the stage updates compile to packed arithmetic.
type Dynamic = [f64; 10];

fn pack(s: &State) -> Dynamic {
    [
        s.vel.x, s.vel.y, s.vel.z, s.e[0], s.e[1], s.e[2], s.e[3], s.rates.x, s.rates.y, s.rates.z,
    ]
}

/// d/dt of the dynamic state, and the NED velocity (the position's derivative).
#[inline(always)]
fn dynamic_rates(af: &Airframe, x: &Dynamic, h: &Held) -> (Dynamic, V3) {
    let gm = &af.gamma;
    let [u, v, w, e0, e1, e2, e3, p, q, r] = *x;
    // Body to NED: v + e0 t + qv x t with t = 2 qv x v (unit quaternion).
    let (tx, ty, tz) = (
        2.0 * (e2 * w - e3 * v),
        2.0 * (e3 * u - e1 * w),
        2.0 * (e1 * v - e2 * u),
    );
    let ned = V3::new(
        u + e0 * tx + (e2 * tz - e3 * ty),
        v + e0 * ty + (e3 * tx - e1 * tz),
        w + e0 * tz + (e1 * ty - e2 * tx),
    );
    let d = [
        r * v - q * w + h.accel.x,
        p * w - r * u + h.accel.y,
        q * u - p * v + h.accel.z,
        0.5 * (-p * e1 - q * e2 - r * e3),
        0.5 * (p * e0 + r * e2 - q * e3),
        0.5 * (q * e0 - r * e1 + p * e3),
        0.5 * (r * e0 + q * e1 - p * e2),
        gm.g1 * p * q - gm.g2 * q * r + h.torque.x,
        gm.g5 * p * r - gm.g6 * (p * p - r * r) + h.torque.y,
        gm.g7 * p * q - gm.g1 * q * r + h.torque.z,
    ];
    (d, ned)
}

#[inline(always)]
fn axpy(x: &Dynamic, k: &Dynamic, h: f64) -> Dynamic {
    std::array::from_fn(|i| x[i] + h * k[i])
}

/// One RK4 step of `dt` with the forces and moments held constant over it (as the reference
/// simulator does), the quaternion renormalised afterwards. The tests hold the textbook
/// version on [`State`] as its oracle.
#[inline]
pub fn step(af: &Airframe, s: &State, force: V3, moment: V3, dt: f64) -> State {
    let held = Held::new(af, force, moment);
    let x0 = pack(s);
    let (k1, n1) = dynamic_rates(af, &x0, &held);
    let (k2, n2) = dynamic_rates(af, &axpy(&x0, &k1, 0.5 * dt), &held);
    let (k3, n3) = dynamic_rates(af, &axpy(&x0, &k2, 0.5 * dt), &held);
    let (k4, n4) = dynamic_rates(af, &axpy(&x0, &k3, dt), &held);
    let h6 = dt / 6.0;
    let x: Dynamic =
        std::array::from_fn(|i| x0[i] + h6 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]));
    let mut e = [x[3], x[4], x[5], x[6]];
    let norm2 = e[0] * e[0] + e[1] * e[1] + e[2] * e[2] + e[3] * e[3];
    // A step drifts the norm by far less than 1e-6, where one Newton step for 1/sqrt (error
    // 3/8 (n^2 - 1)^2) renormalises without a square root and a division on the critical path.
    let k = if (norm2 - 1.0).abs() < 1e-6 {
        1.5 - 0.5 * norm2
    } else if norm2 > 0.0 {
        1.0 / norm2.sqrt()
    } else {
        1.0
    };
    e.iter_mut().for_each(|c| *c *= k);
    State {
        pos: s.pos + (n1 + 2.0 * n2 + 2.0 * n3 + n4) * h6,
        vel: V3::new(x[0], x[1], x[2]),
        e,
        rates: V3::new(x[7], x[8], x[9]),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn close(got: f64, want: f64, digits: f64) {
        let tol = 0.5 * 10f64.powf(-digits);
        assert!((got - want).abs() <= tol, "{got} vs {want} (+/- {tol})");
    }

    #[test]
    fn rigid_body_derivative_matches_reference_case_1() {
        let af = Airframe::aerosonde();
        let s = State {
            pos: V3::new(5.0, 2.0, -20.0),
            vel: V3::new(5.0, 0.0, 0.0),
            e: [1.0, 0.0, 0.0, 0.0],
            rates: V3::new(1.0, 0.5, 0.0),
        };
        let d = derivatives(&af, &s, V3::new(10.0, 5.0, 0.0), V3::new(0.0, 14.0, 0.0));
        close(d.pos.x, 5.0, 8.0);
        close(d.pos.y, 0.0, 8.0);
        close(d.pos.z, 0.0, 8.0);
        close(d.vel.x, 0.90909091, 8.0);
        close(d.vel.y, 0.45454545, 8.0);
        close(d.vel.z, 2.5, 8.0);
        close(d.e[0], 0.0, 8.0);
        close(d.e[1], 0.5, 8.0);
        close(d.e[2], 0.25, 8.0);
        close(d.e[3], 0.0, 8.0);
        close(d.rates.x, 0.06073576, 6.0);
        close(d.rates.y, 12.22872247, 5.0);
        close(d.rates.z, -0.08413156, 6.0);
    }

    /// Chapter 4 case 1: the default state, pd = -100, u = 25, level, no wind.
    fn case_1() -> (Airframe, State, Controls) {
        let af = Airframe::aerosonde();
        let s = State {
            pos: V3::new(0.0, 0.0, -100.0),
            vel: V3::new(25.0, 0.0, 0.0),
            e: [1.0, 0.0, 0.0, 0.0],
            rates: V3::zeros(),
        };
        let u = Controls {
            elevator: -0.2,
            aileron: 0.0,
            rudder: 0.005,
            throttle: 0.5,
        };
        (af, s, u)
    }

    #[test]
    fn propeller_matches_reference() {
        let (af, _, u) = case_1();
        let (t, q) = propeller(&af, 25.0, u.throttle);
        close(t, -12.43072534597213, 12.0);
        close(q, -0.49879620097737787, 12.0);
    }

    #[test]
    fn forces_and_moments_match_reference() {
        let (af, s, u) = case_1();
        let l = loads(&af, &s, &u, V3::zeros(), V3::zeros());
        close(l.force.x, -12.109717001006562, 11.0);
        close(l.force.y, 0.20707328125, 11.0);
        close(l.force.z, 63.44373750624077, 11.0);
        close(l.moment.x, 0.5063701133123779, 11.0);
        close(l.moment.y, 8.75643373378125, 11.0);
        close(l.moment.z, -0.21774997963125006, 11.0);
        let d = derivatives(&af, &s, l.force, l.moment);
        close(d.vel.x, -1.1008833637, 10.0);
        close(d.vel.z, 5.7676125006, 10.0);
        close(d.rates.x, 0.6021690004, 10.0);
        close(d.rates.y, 7.7149195892, 10.0);
        close(d.rates.z, -0.0825746629, 10.0);
    }

    #[test]
    fn euler_round_trip() {
        for &(phi, theta, psi) in &[(0.1, -0.2, 2.5), (-1.0, 0.7, -3.0), (0.0, 0.0, 0.0)] {
            let e = euler_to_quaternion(phi, theta, psi);
            let (a, b, c) = quaternion_to_euler(&e);
            assert!(
                (a - phi).abs() < 1e-12 && (b - theta).abs() < 1e-12 && (c - psi).abs() < 1e-12
            );
        }
    }

    #[test]
    fn deep_stall_and_zero_airspeed_stay_finite() {
        let af = Airframe::aerosonde();
        assert!(lift_coefficient(&af, 40.0).is_finite());
        let s = State {
            pos: V3::zeros(),
            vel: V3::zeros(),
            e: [1.0, 0.0, 0.0, 0.0],
            rates: V3::new(0.3, 0.0, 0.0),
        };
        let l = loads(&af, &s, &Controls::default(), V3::zeros(), V3::zeros());
        assert!(l.force.iter().all(|x| x.is_finite()));
    }

    /// The textbook RK4 on the whole state through the public equations of motion, with the
    /// quaternion renormalised exactly: the oracle for the flat, position-free `step`.
    fn reference_step(af: &Airframe, s: &State, force: V3, moment: V3, dt: f64) -> State {
        let f = |x: &State| derivatives(af, x, force, moment);
        let add = |x: &State, d: &StateDot, h: f64| State {
            pos: x.pos + d.pos * h,
            vel: x.vel + d.vel * h,
            e: std::array::from_fn(|i| x.e[i] + d.e[i] * h),
            rates: x.rates + d.rates * h,
        };
        let k1 = f(s);
        let k2 = f(&add(s, &k1, 0.5 * dt));
        let k3 = f(&add(s, &k2, 0.5 * dt));
        let k4 = f(&add(s, &k3, dt));
        let sum = StateDot {
            pos: k1.pos + 2.0 * k2.pos + 2.0 * k3.pos + k4.pos,
            vel: k1.vel + 2.0 * k2.vel + 2.0 * k3.vel + k4.vel,
            e: std::array::from_fn(|i| k1.e[i] + 2.0 * k2.e[i] + 2.0 * k3.e[i] + k4.e[i]),
            rates: k1.rates + 2.0 * k2.rates + 2.0 * k3.rates + k4.rates,
        };
        let mut out = add(s, &sum, dt / 6.0);
        let n = out.e.iter().map(|x| x * x).sum::<f64>().sqrt();
        out.e.iter_mut().for_each(|x| *x /= n);
        out
    }

    proptest::proptest! {
        /// The fast step agrees with the textbook one on random states, loads and steps,
        /// including attitudes far from level and fast rotation.
        #[test]
        fn step_matches_the_textbook_rk4(
            pos in proptest::array::uniform3(-1e4..1e4f64),
            vel in proptest::array::uniform3(-40.0..40.0f64),
            euler in proptest::array::uniform3(-3.0..3.0f64),
            rates in proptest::array::uniform3(-3.0..3.0f64),
            force in proptest::array::uniform3(-500.0..500.0f64),
            moment in proptest::array::uniform3(-50.0..50.0f64),
            dt in 1e-4..0.05f64,
        ) {
            let af = Airframe::aerosonde();
            let s = State {
                pos: V3::from(pos),
                vel: V3::from(vel),
                e: euler_to_quaternion(euler[0], euler[1].clamp(-1.5, 1.5), euler[2]),
                rates: V3::from(rates),
            };
            let (f, m) = (V3::from(force), V3::from(moment));
            let got = step(&af, &s, f, m, dt);
            let want = reference_step(&af, &s, f, m, dt);
            let scale = |a: V3| 1e-12 * (1.0 + a.norm());
            proptest::prop_assert!((got.pos - want.pos).norm() <= scale(want.pos));
            proptest::prop_assert!((got.vel - want.vel).norm() <= scale(want.vel));
            proptest::prop_assert!((got.rates - want.rates).norm() <= scale(want.rates));
            for i in 0..4 {
                proptest::prop_assert!((got.e[i] - want.e[i]).abs() <= 1e-12, "{got:?} vs {want:?}");
            }
        }
    }

    /// Exact-arc flight: with the loads that hold body velocity and yaw rate constant (side
    /// force m r V, pitch moment cancelling the gyroscopic term), the aircraft flies a circle
    /// of radius V / r. Ten seconds of 10 ms steps stay on it to a micrometre.
    #[test]
    fn held_turn_flies_the_exact_circle() {
        let af = Airframe::aerosonde();
        let (va, r, psi0) = (25.0, 0.2, 0.7);
        let mut s = State::level(100.0, -50.0, 200.0, psi0, va);
        s.rates = V3::new(0.0, 0.0, r);
        let force = V3::new(0.0, af.mass.mass * r * va, 0.0);
        let moment = V3::new(0.0, -af.gamma.g6 * r * r * af.mass.Jy, 0.0);
        for _ in 0..1000 {
            s = step(&af, &s, force, moment, 0.01);
        }
        let t: f64 = 10.0;
        let rad = va / r;
        let (sp, cp) = psi0.sin_cos();
        let (a, b) = (rad * (r * t).sin(), rad * (1.0 - (r * t).cos()));
        let want = V3::new(100.0 + a * cp - b * sp, -50.0 + a * sp + b * cp, -200.0);
        assert!(
            (s.pos - want).norm() < 1e-6,
            "{} m off the arc",
            (s.pos - want).norm()
        );
        let (phi, theta, psi) = s.euler();
        let dpsi = (psi - (psi0 + r * t)).rem_euclid(2.0 * std::f64::consts::PI);
        assert!(phi.abs() < 1e-12 && theta.abs() < 1e-12, "{phi} {theta}");
        assert!(
            dpsi.min(2.0 * std::f64::consts::PI - dpsi) < 1e-9,
            "yaw off by {dpsi}"
        );
        assert!((s.vel - V3::new(va, 0.0, 0.0)).norm() < 1e-9);
    }
}
