//! Airframe parameters for the 12-state model, read from a TOML file (see
//! `configs/airframes/aerosonde.toml`): another airframe is another file, not new code.

use serde::Deserialize;

/// A problem in an airframe file, located.
pub type AirframeError = cotiming_mav::located::Located;

#[allow(non_snake_case)]
#[derive(Debug, Clone, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct Mass {
    pub mass: f64,
    pub Jx: f64,
    pub Jy: f64,
    pub Jz: f64,
    pub Jxz: f64,
    pub gravity: f64,
}

#[allow(non_snake_case)]
#[derive(Debug, Clone, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct Geometry {
    pub S_wing: f64,
    pub b: f64,
    pub c: f64,
    pub S_prop: f64,
    pub rho: f64,
    pub e: f64,
}

#[allow(non_snake_case)]
#[derive(Debug, Clone, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct Longitudinal {
    pub C_L_0: f64,
    pub C_D_0: f64,
    pub C_m_0: f64,
    pub C_L_alpha: f64,
    pub C_D_alpha: f64,
    pub C_m_alpha: f64,
    pub C_L_q: f64,
    pub C_D_q: f64,
    pub C_m_q: f64,
    pub C_L_delta_e: f64,
    pub C_D_delta_e: f64,
    pub C_m_delta_e: f64,
    pub M: f64,
    pub alpha0: f64,
    pub epsilon: f64,
    pub C_D_p: f64,
}

#[allow(non_snake_case)]
#[derive(Debug, Clone, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct Lateral {
    pub C_Y_0: f64,
    pub C_ell_0: f64,
    pub C_n_0: f64,
    pub C_Y_beta: f64,
    pub C_ell_beta: f64,
    pub C_n_beta: f64,
    pub C_Y_p: f64,
    pub C_ell_p: f64,
    pub C_n_p: f64,
    pub C_Y_r: f64,
    pub C_ell_r: f64,
    pub C_n_r: f64,
    pub C_Y_delta_a: f64,
    pub C_ell_delta_a: f64,
    pub C_n_delta_a: f64,
    pub C_Y_delta_r: f64,
    pub C_ell_delta_r: f64,
    pub C_n_delta_r: f64,
}

#[allow(non_snake_case)]
#[derive(Debug, Clone, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct Propulsion {
    pub D_prop: f64,
    pub KV_rpm_per_volt: f64,
    pub R_motor: f64,
    pub i0: f64,
    pub ncells: f64,
    pub V_max: f64,
    pub C_Q2: f64,
    pub C_Q1: f64,
    pub C_Q0: f64,
    pub C_T2: f64,
    pub C_T1: f64,
    pub C_T0: f64,
}

/// Actuator and command limits.
#[derive(Debug, Clone, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct Limits {
    pub aileron_max_deg: f64,
    pub elevator_max_deg: f64,
    pub rudder_max_deg: f64,
    pub roll_cmd_max_deg: f64,
    pub pitch_cmd_max_deg: f64,
    pub altitude_hold_zone_m: f64,
    pub airspeed_min: f64,
    pub airspeed_max: f64,
}

#[derive(Debug, Clone, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
struct RawAirframe {
    mass: Mass,
    geometry: Geometry,
    longitudinal: Longitudinal,
    lateral: Lateral,
    propulsion: Propulsion,
    limits: Limits,
}

/// The inertia combinations of Beard & McLain eq. 3.13.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Gammas {
    pub g: f64,
    pub g1: f64,
    pub g2: f64,
    pub g3: f64,
    pub g4: f64,
    pub g5: f64,
    pub g6: f64,
    pub g7: f64,
    pub g8: f64,
}

/// A validated airframe with its derived constants.
#[derive(Debug, Clone, PartialEq)]
pub struct Airframe {
    pub mass: Mass,
    pub geometry: Geometry,
    pub lon: Longitudinal,
    pub lat: Lateral,
    pub prop: Propulsion,
    pub limits: Limits,
    pub gamma: Gammas,
    /// 1 / mass and 1 / Jy: the equations of motion multiply instead of divide.
    pub inv_mass: f64,
    pub inv_jy: f64,
    /// Induced drag factor 1 / (pi e AR), AR = b^2 / S.
    pub induced_drag: f64,
    /// e^{M alpha0}, the constant half of the lift blend's exponentials.
    pub exp_m_alpha0: f64,
    /// Motor torque and back-EMF constant (V s / rad).
    pub kq: f64,
    /// Propeller coefficients premultiplied by rho and powers of D (see `model::propeller`).
    pub prop_k: PropConstants,
}

/// `rho D^n C / (2 pi)^m` products of the propeller model, computed once.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PropConstants {
    pub q0: f64,
    pub q1: f64,
    pub q2: f64,
    pub t0: f64,
    pub t1: f64,
    pub t2: f64,
    /// Torque balance: kq^2 / R, kq V_max / R (per unit throttle), kq i0, 1 / (2 q0).
    pub b0: f64,
    pub c_throttle: f64,
    pub c0: f64,
    pub inv_2q0: f64,
}

/// The Aerosonde airframe, built into the binaries so the simulator runs without files.
pub const AEROSONDE: &str = include_str!("../../configs/airframes/aerosonde.toml");

impl Airframe {
    /// The built-in Aerosonde.
    pub fn aerosonde() -> Airframe {
        // The built-in text is checked by a test; a failure here is a build defect.
        Airframe::parse(AEROSONDE, "aerosonde.toml")
            .unwrap_or_else(|e| panic!("built-in airframe: {e}"))
    }

    pub fn load(path: &std::path::Path) -> Result<Airframe, AirframeError> {
        let file = path.display().to_string();
        let text = std::fs::read_to_string(path)
            .map_err(|e| AirframeError::unreadable(&file, "airframe", &e))?;
        Airframe::parse(&text, &file)
    }

    pub fn parse(text: &str, file: &str) -> Result<Airframe, AirframeError> {
        let err = |offset: usize, msg: String| AirframeError::at(text, file, offset, msg);
        let raw: RawAirframe =
            toml::from_str(text).map_err(|e| AirframeError::toml(text, file, &e))?;
        let m = &raw.mass;
        let g = &raw.geometry;
        let all = [
            m.mass, m.Jx, m.Jy, m.Jz, m.Jxz, m.gravity, g.S_wing, g.b, g.c, g.S_prop, g.rho, g.e,
        ];
        if all.iter().any(|x| !x.is_finite()) {
            return Err(err(0, "mass and geometry values must be finite".into()));
        }
        let gamma0 = m.Jx * m.Jz - m.Jxz * m.Jxz;
        if !(m.mass > 0.0 && m.Jx > 0.0 && m.Jy > 0.0 && m.Jz > 0.0 && gamma0 > 0.0) {
            return Err(err(
                0,
                "need mass > 0, Jx, Jy, Jz > 0 and Jx Jz > Jxz^2".into(),
            ));
        }
        if !(g.S_wing > 0.0 && g.b > 0.0 && g.c > 0.0 && g.rho > 0.0 && g.e > 0.0) {
            return Err(err(0, "geometry values must be positive".into()));
        }
        let p = &raw.propulsion;
        if !(p.D_prop > 0.0
            && p.KV_rpm_per_volt > 0.0
            && p.R_motor > 0.0
            && p.V_max > 0.0
            && p.C_Q0 > 0.0)
        {
            return Err(err(
                0,
                "propulsion: D_prop, KV, R_motor, V_max and C_Q0 must be positive".into(),
            ));
        }
        let gm = Gammas {
            g: gamma0,
            g1: m.Jxz * (m.Jx - m.Jy + m.Jz) / gamma0,
            g2: (m.Jz * (m.Jz - m.Jy) + m.Jxz * m.Jxz) / gamma0,
            g3: m.Jz / gamma0,
            g4: m.Jxz / gamma0,
            g5: (m.Jz - m.Jx) / m.Jy,
            g6: m.Jxz / m.Jy,
            g7: ((m.Jx - m.Jy) * m.Jx + m.Jxz * m.Jxz) / gamma0,
            g8: m.Jx / gamma0,
        };
        let pi = std::f64::consts::PI;
        let kq = 60.0 / (2.0 * pi * p.KV_rpm_per_volt);
        let (rho, d) = (g.rho, p.D_prop);
        let q0 = rho * d.powi(5) * p.C_Q0 / (4.0 * pi * pi);
        let prop_k = PropConstants {
            q0,
            q1: rho * d.powi(4) * p.C_Q1 / (2.0 * pi),
            q2: rho * d.powi(3) * p.C_Q2,
            t0: rho * d.powi(4) * p.C_T0 / (4.0 * pi * pi),
            t1: rho * d.powi(3) * p.C_T1 / (2.0 * pi),
            t2: rho * d * d * p.C_T2,
            b0: kq * kq / p.R_motor,
            c_throttle: kq * p.V_max / p.R_motor,
            c0: kq * p.i0,
            inv_2q0: 1.0 / (2.0 * q0),
        };
        Ok(Airframe {
            prop_k,
            kq,
            inv_mass: 1.0 / raw.mass.mass,
            inv_jy: 1.0 / raw.mass.Jy,
            induced_drag: g.S_wing / (pi * g.e * g.b * g.b),
            exp_m_alpha0: (raw.longitudinal.M * raw.longitudinal.alpha0).exp(),
            mass: raw.mass,
            geometry: raw.geometry,
            lon: raw.longitudinal,
            lat: raw.lateral,
            prop: raw.propulsion,
            limits: raw.limits,
            gamma: gm,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn inertia_constants_match_the_reference() {
        let a = Airframe::aerosonde();
        let g = a.gamma;
        for (got, want) in [
            (g.g, 1.43562),
            (g.g1, 0.121472),
            (g.g2, 0.774655),
            (g.g3, 1.225252),
            (g.g4, 0.083866),
            (g.g5, 0.823436),
            (g.g6, 0.106079),
            (g.g7, -0.168263),
            (g.g8, 0.574245),
        ] {
            assert!((got - want).abs() < 5e-6, "{got} vs {want}");
        }
        assert!((a.kq - 0.065857).abs() < 1e-6);
    }

    #[test]
    fn bad_airframes_are_located_errors() {
        let e = Airframe::parse(
            &AEROSONDE.replace("mass = 11.0", "mass = 11.0\nmas = 3"),
            "a.toml",
        )
        .unwrap_err();
        assert!(e.msg.contains("mas"), "{e}");
        assert_eq!(e.line, 9);
        let e =
            Airframe::parse(&AEROSONDE.replace("Jy = 1.135", "Jy = -1.0"), "a.toml").unwrap_err();
        assert!(e.msg.contains("Jy"), "{e}");
    }
}
