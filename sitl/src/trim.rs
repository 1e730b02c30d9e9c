//! Trim, the transfer-function coefficients of the linearised model, and its modes
//! (Beard & McLain ch. 5), computed from the airframe, not copied from tables.
//!
//! Trim solves the six force and moment balances exactly for angle of attack, bank and the
//! four controls, with zero sideslip (coordinated flight), for a given airspeed, flight-path
//! angle and turn radius, by Newton's method on a numerical Jacobian.

use nalgebra::{DMatrix, SMatrix, SVector};

use crate::airframe::Airframe;
use crate::model::{self, Controls, State, V3, euler_to_quaternion};

/// A trimmed flight condition.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Trim {
    pub va: f64,
    /// Flight-path angle (rad).
    pub gamma: f64,
    /// Turn radius (m), positive turning right; infinite for straight flight.
    pub radius: f64,
    pub alpha: f64,
    pub phi: f64,
    pub theta: f64,
    pub state: State,
    pub controls: Controls,
    /// Largest residual acceleration left (m/s^2 or rad/s^2).
    pub residual: f64,
}

#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum TrimError {
    #[error(
        "no trim at {va} m/s, flight path {gamma} rad, radius {radius} m (residual {residual:e})"
    )]
    NoTrim {
        va: f64,
        gamma: f64,
        radius: f64,
        residual: f64,
    },
}

type Z = SVector<f64, 6>;

/// The state and controls of a candidate trim `z = (alpha, phi, de, da, dr, dt)`.
fn assemble(z: &Z, va: f64, gamma: f64, radius: f64) -> (State, Controls, f64) {
    let (alpha, phi) = (z[0], z[1]);
    let a = alpha.cos();
    let b = phi.cos() * alpha.sin();
    // sin(gamma) = a sin(theta) - b cos(theta) for zero sideslip.
    let r = (a * a + b * b).sqrt();
    let theta = b.atan2(a) + (gamma.sin() / r).clamp(-1.0, 1.0).asin();
    let psi_dot = if radius.is_finite() {
        va * gamma.cos() / radius
    } else {
        0.0
    };
    let state = State {
        pos: V3::new(0.0, 0.0, -100.0),
        vel: V3::new(va * alpha.cos(), 0.0, va * alpha.sin()),
        e: euler_to_quaternion(phi, theta, 0.0),
        rates: V3::new(
            -psi_dot * theta.sin(),
            psi_dot * phi.sin() * theta.cos(),
            psi_dot * phi.cos() * theta.cos(),
        ),
    };
    let controls = Controls {
        elevator: z[2],
        aileron: z[3],
        rudder: z[4],
        throttle: z[5],
    };
    (state, controls, theta)
}

fn residual(af: &Airframe, z: &Z, va: f64, gamma: f64, radius: f64) -> Z {
    let (s, u, _) = assemble(z, va, gamma, radius);
    let l = model::loads(af, &s, &u, V3::zeros(), V3::zeros());
    let d = model::derivatives(af, &s, l.force, l.moment);
    Z::new(d.vel.x, d.vel.y, d.vel.z, d.rates.x, d.rates.y, d.rates.z)
}

/// Trims the airframe at airspeed `va`, flight-path angle `gamma` and turn `radius`.
pub fn trim(af: &Airframe, va: f64, gamma: f64, radius: f64) -> Result<Trim, TrimError> {
    let fail = |residual: f64| TrimError::NoTrim {
        va,
        gamma,
        radius,
        residual,
    };
    if !(va > 0.0 && va.is_finite() && gamma.is_finite() && !radius.is_nan() && radius != 0.0) {
        return Err(fail(f64::INFINITY));
    }
    let bank = if radius.is_finite() {
        (va * va / (af.mass.gravity * radius)).atan()
    } else {
        0.0
    };
    let mut z = Z::new(0.05, bank, -0.1, 0.0, 0.0, 0.6);
    let mut f = residual(af, &z, va, gamma, radius);
    for _ in 0..60 {
        if f.amax() < 1e-11 {
            break;
        }
        let mut jac = SMatrix::<f64, 6, 6>::zeros();
        for k in 0..6 {
            let h = 1e-7 * z[k].abs().max(1e-3);
            let (mut zp, mut zm) = (z, z);
            zp[k] += h;
            zm[k] -= h;
            let col = (residual(af, &zp, va, gamma, radius) - residual(af, &zm, va, gamma, radius))
                / (2.0 * h);
            jac.set_column(k, &col);
        }
        let Some(step) = jac.lu().solve(&f) else {
            return Err(fail(f.amax()));
        };
        // Damped Newton: halve the step until the residual goes down.
        let mut t = 1.0;
        let mut accepted = false;
        for _ in 0..30 {
            let zn = z - step * t;
            let fnew = residual(af, &zn, va, gamma, radius);
            if fnew.norm() < f.norm() {
                z = zn;
                f = fnew;
                accepted = true;
                break;
            }
            t *= 0.5;
        }
        if !accepted {
            break;
        }
    }
    let res = f.amax();
    if res.is_nan() || res >= 1e-8 || !(0.0..=1.0).contains(&z[5]) {
        return Err(fail(res));
    }
    let (state, controls, theta) = assemble(&z, va, gamma, radius);
    Ok(Trim {
        va,
        gamma,
        radius,
        alpha: z[0],
        phi: z[1],
        theta,
        state,
        controls,
        residual: res,
    })
}

/// Coefficients of the transfer functions the autopilot is designed on (Beard & McLain 5.4).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TransferFunctions {
    pub a_phi1: f64,
    pub a_phi2: f64,
    pub a_beta1: f64,
    pub a_beta2: f64,
    pub a_theta1: f64,
    pub a_theta2: f64,
    pub a_theta3: f64,
    pub a_v1: f64,
    pub a_v2: f64,
    pub a_v3: f64,
}

pub fn transfer_functions(af: &Airframe, t: &Trim) -> TransferFunctions {
    let g = &af.geometry;
    let (lon, lat, gm) = (&af.lon, &af.lat, &af.gamma);
    let (rho, s, b, c, m) = (g.rho, g.S_wing, g.b, g.c, af.mass.mass);
    let va = t.va;
    let q_sb = 0.5 * rho * va * va * s * b;
    let c_pp = gm.g3 * lat.C_ell_p + gm.g4 * lat.C_n_p;
    let c_pda = gm.g3 * lat.C_ell_delta_a + gm.g4 * lat.C_n_delta_a;
    let k_theta = rho * va * va * c * s / (2.0 * af.mass.Jy);
    let de = t.controls.elevator;
    let dt = t.controls.throttle;
    let thrust = |v: f64, d: f64| model::propeller(af, v, d).0;
    let h = 1e-4;
    let dtdva = (thrust(va + h, dt) - thrust(va - h, dt)) / (2.0 * h);
    let dtddt = (thrust(va, dt + h) - thrust(va, dt - h)) / (2.0 * h);
    TransferFunctions {
        a_phi1: -q_sb * c_pp * b / (2.0 * va),
        a_phi2: q_sb * c_pda,
        a_beta1: -rho * va * s * lat.C_Y_beta / (2.0 * m),
        a_beta2: rho * va * s * lat.C_Y_delta_r / (2.0 * m),
        a_theta1: -k_theta * lon.C_m_q * c / (2.0 * va),
        a_theta2: -k_theta * lon.C_m_alpha,
        a_theta3: k_theta * lon.C_m_delta_e,
        a_v1: rho * va * s / m * (lon.C_D_0 + lon.C_D_alpha * t.alpha + lon.C_D_delta_e * de)
            - dtdva / m,
        a_v2: dtddt / m,
        a_v3: af.mass.gravity * (t.theta - t.alpha).cos(),
    }
}

/// An eigenvalue as (real, imaginary).
pub type Eigen = (f64, f64);

/// Euler-angle state `(pn, pe, pd, u, v, w, phi, theta, psi, p, q, r)` to the model's state.
fn from_euler(x: &[f64; 12]) -> State {
    State {
        pos: V3::new(x[0], x[1], x[2]),
        vel: V3::new(x[3], x[4], x[5]),
        e: euler_to_quaternion(x[6], x[7], x[8]),
        rates: V3::new(x[9], x[10], x[11]),
    }
}

/// The nonlinear dynamics in Euler-angle coordinates, for linearisation.
fn f_euler(af: &Airframe, x: &[f64; 12], u: &Controls) -> [f64; 12] {
    let s = from_euler(x);
    let l = model::loads(af, &s, u, V3::zeros(), V3::zeros());
    let d = model::derivatives(af, &s, l.force, l.moment);
    let (phi, theta) = (x[6], x[7]);
    let (p, q, r) = (x[9], x[10], x[11]);
    let (sp, cp) = phi.sin_cos();
    let (st, ct) = theta.sin_cos();
    [
        d.pos.x,
        d.pos.y,
        d.pos.z,
        d.vel.x,
        d.vel.y,
        d.vel.z,
        p + q * sp * st / ct + r * cp * st / ct,
        q * cp - r * sp,
        (q * sp + r * cp) / ct,
        d.rates.x,
        d.rates.y,
        d.rates.z,
    ]
}

/// Eigenvalues (re, im) of the linearised dynamics at a trim, split into the longitudinal
/// (u, w, q, theta, h) and lateral (v, p, r, phi, psi) subsystems, each sorted by real part.
pub fn modes(af: &Airframe, t: &Trim) -> (Vec<Eigen>, Vec<Eigen>) {
    let (phi, theta, psi) = t.state.euler();
    let s = t.state;
    let x0 = [
        s.pos.x, s.pos.y, s.pos.z, s.vel.x, s.vel.y, s.vel.z, phi, theta, psi, s.rates.x,
        s.rates.y, s.rates.z,
    ];
    let mut a = DMatrix::<f64>::zeros(12, 12);
    for k in 0..12 {
        let h = 1e-6 * x0[k].abs().max(1e-2);
        let (mut xp, mut xm) = (x0, x0);
        xp[k] += h;
        xm[k] -= h;
        let (fp, fm) = (f_euler(af, &xp, &t.controls), f_euler(af, &xm, &t.controls));
        for i in 0..12 {
            a[(i, k)] = (fp[i] - fm[i]) / (2.0 * h);
        }
    }
    let sub = |idx: &[usize]| {
        let m = DMatrix::from_fn(idx.len(), idx.len(), |i, j| a[(idx[i], idx[j])]);
        let mut ev: Vec<(f64, f64)> = m
            .complex_eigenvalues()
            .iter()
            .map(|c| (c.re, c.im))
            .collect();
        ev.sort_by(|x, y| x.0.total_cmp(&y.0).then(x.1.total_cmp(&y.1)));
        ev
    };
    // Longitudinal: u, w, q, theta, pd; lateral: v, p, r, phi, psi.
    (sub(&[3, 5, 10, 7, 2]), sub(&[4, 9, 11, 6, 8]))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// `got` equals `want` to `digits` significant digits.
    fn sig(got: f64, want: f64, digits: i32) {
        let mag = want.abs().log10().floor();
        let tol = 0.5 * 10f64.powf(mag - digits as f64 + 1.0);
        assert!((got - want).abs() <= tol, "{got} vs {want} (+/- {tol})");
    }

    /// Relative agreement to `digits` significant digits (|got - want| <= 0.5e-(digits-1) |want|).
    fn rel(got: f64, want: f64, digits: i32) {
        let tol = 0.5 * 10f64.powi(1 - digits) * want.abs();
        assert!((got - want).abs() <= tol, "{got} vs {want} (+/- {tol})");
    }

    #[test]
    fn wings_level_trim_at_25_matches_reference() {
        let af = Airframe::aerosonde();
        let t = trim(&af, 25.0, 0.0, f64::INFINITY).unwrap();
        // The reference trim is the output of an optimiser stopped early: at its printed point
        // this same model (which reproduces the reference's forces to 1e-11) still accelerates
        // by 1e-2 m/s^2, and the exact solution of the reference's own least-squares problem is
        // alpha = 0.050107. We agree with the printed alpha, elevator and throttle to three
        // significant digits, and solve the balance to 1e-11.
        rel(t.alpha, 0.050011, 3);
        rel(t.theta, 0.050011, 3);
        rel(t.controls.elevator, -0.124778, 3);
        rel(t.controls.throttle, 0.676752, 4);
        rel(t.state.vel.x, 24.968743, 6);
        rel(t.state.vel.z, 1.249755, 3);
        rel(t.controls.aileron, 0.001836, 3);
        rel(t.controls.rudder, -0.000303, 1);
        assert!(t.phi.abs() < 1e-3, "bank {}", t.phi);
        assert!(t.residual < 1e-9);
    }

    #[test]
    fn transfer_function_coefficients_match_reference() {
        let af = Airframe::aerosonde();
        let t = trim(&af, 25.0, 0.0, f64::INFINITY).unwrap();
        let tf = transfer_functions(&af, &t);
        sig(tf.a_phi1, 22.62885, 6);
        sig(tf.a_phi2, 130.88368, 7);
        sig(tf.a_theta1, 5.29474, 6);
        sig(tf.a_theta2, 99.94742, 7);
        sig(tf.a_theta3, -36.11239, 7);
        sig(tf.a_v1, 0.28171, 4);
        sig(tf.a_v3, 9.81, 3);
        // a_V2 = (dT/d delta_t) / m. The reference takes a one-sided difference of 0.01 in
        // throttle, which the curvature of the propeller curve biases by 0.9%; its definition
        // reproduces the printed value exactly, ours is the derivative itself.
        let fwd = (model::propeller(&af, 25.0, 0.676752 + 0.01).0
            - model::propeller(&af, 25.0, 0.676752).0)
            / 0.01
            / af.mass.mass;
        sig(fwd, 8.20722, 6);
        let h = 1e-6;
        let exact = (model::propeller(&af, 25.0, t.controls.throttle + h).0
            - model::propeller(&af, 25.0, t.controls.throttle - h).0)
            / (2.0 * h)
            / af.mass.mass;
        assert!(
            (tf.a_v2 - exact).abs() < 1e-6 && (tf.a_v2 - 8.1375).abs() < 1e-3,
            "{}",
            tf.a_v2
        );
    }

    #[test]
    fn coordinated_turn_of_150_m() {
        let af = Airframe::aerosonde();
        let t = trim(&af, 25.0, 0.0, 150.0).unwrap();
        assert!(
            (t.phi.to_degrees() - 23.4).abs() < 0.5,
            "bank {}",
            t.phi.to_degrees()
        );
        assert!((t.controls.elevator - -0.157).abs() < 0.01);
        assert!((t.controls.throttle - 0.678).abs() < 0.01);
    }

    #[test]
    fn climbing_trim_needs_more_throttle() {
        let af = Airframe::aerosonde();
        let level = trim(&af, 25.0, 0.0, f64::INFINITY).unwrap();
        let climb = trim(&af, 25.0, 3f64.to_radians(), f64::INFINITY).unwrap();
        assert!(climb.controls.throttle > level.controls.throttle);
        assert!((climb.theta - climb.alpha - 3f64.to_radians()).abs() < 1e-6);
        assert!(
            trim(&af, 25.0, 1.2, f64::INFINITY).is_err(),
            "a 69 degree climb cannot trim"
        );
    }

    #[test]
    fn linear_modes_match_reference() {
        let af = Airframe::aerosonde();
        let t = trim(&af, 25.0, 0.0, f64::INFINITY).unwrap();
        let (lon, lat) = modes(&af, &t);
        let has = |ev: &[Eigen], re: f64, im: f64, tol: f64| {
            ev.iter()
                .any(|&(r, i)| (r - re).abs() < tol && (i - im).abs() < tol)
        };
        assert!(has(&lon, -4.88, 9.87, 0.05), "short period in {lon:?}");
        assert!(has(&lon, -0.104, 0.489, 0.01), "phugoid in {lon:?}");
        assert!(has(&lat, -22.44, 0.0, 0.05), "roll in {lat:?}");
        assert!(has(&lat, -1.14, 4.66, 0.05), "Dutch roll in {lat:?}");
        assert!(has(&lat, 0.089, 0.0, 0.01), "spiral in {lat:?}");
    }
}
