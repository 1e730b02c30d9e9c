//! Wind: a steady wind (NED) plus Dryden gusts (body axes), seeded and reproducible.
//!
//! The Dryden filters (low altitude, Beard & McLain 4.4) are driven by white noise. With a
//! two-sided spectral density of 1 their outputs have variance sigma^2 / pi, so the noise is
//! given density pi: the gusts' standard deviations are then the model's sigmas. It is scaled
//! with the step (variance pi / dt), so the gust strength does not depend on the simulation
//! step; the first-order filter is discretised exactly, the second-order ones by RK4 with the
//! input held over the step.

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};

use crate::model::V3;

/// Dryden turbulence parameters.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Dryden {
    pub lu: f64,
    pub lv: f64,
    pub lw: f64,
    pub sigma_u: f64,
    pub sigma_v: f64,
    pub sigma_w: f64,
}

impl Dryden {
    /// Low altitude, light turbulence.
    pub const LIGHT: Dryden = Dryden {
        lu: 200.0,
        lv: 200.0,
        lw: 50.0,
        sigma_u: 1.06,
        sigma_v: 1.06,
        sigma_w: 0.7,
    };
    /// Low altitude, moderate turbulence.
    pub const MODERATE: Dryden = Dryden {
        lu: 200.0,
        lv: 200.0,
        lw: 50.0,
        sigma_u: 2.12,
        sigma_v: 2.12,
        sigma_w: 1.4,
    };
}

/// The wind acting on one vehicle.
#[derive(Debug, Clone)]
pub struct Wind {
    pub steady_ned: V3,
    pub gusts: Option<Dryden>,
    rng: ChaCha8Rng,
    xu: f64,
    xv: [f64; 2],
    xw: [f64; 2],
}

/// RK4 step of x1' = x2, x2' = -a^2 x1 - 2 a x2 + w, with w held.
fn second_order(x: [f64; 2], a: f64, w: f64, dt: f64) -> [f64; 2] {
    let f = |x: [f64; 2]| [x[1], -a * a * x[0] - 2.0 * a * x[1] + w];
    let add = |x: [f64; 2], k: [f64; 2], h: f64| [x[0] + h * k[0], x[1] + h * k[1]];
    let k1 = f(x);
    let k2 = f(add(x, k1, 0.5 * dt));
    let k3 = f(add(x, k2, 0.5 * dt));
    let k4 = f(add(x, k3, dt));
    [
        x[0] + dt / 6.0 * (k1[0] + 2.0 * k2[0] + 2.0 * k3[0] + k4[0]),
        x[1] + dt / 6.0 * (k1[1] + 2.0 * k2[1] + 2.0 * k3[1] + k4[1]),
    ]
}

impl Wind {
    pub fn calm() -> Wind {
        Wind::new(V3::zeros(), None, 0)
    }

    pub fn new(steady_ned: V3, gusts: Option<Dryden>, seed: u64) -> Wind {
        Wind {
            steady_ned,
            gusts,
            rng: ChaCha8Rng::seed_from_u64(seed),
            xu: 0.0,
            xv: [0.0; 2],
            xw: [0.0; 2],
        }
    }

    /// Advances the gust filters by `dt` at airspeed `va`; returns the gust in body axes.
    pub fn step(&mut self, va: f64, dt: f64) -> V3 {
        let Some(d) = self.gusts else {
            return V3::zeros();
        };
        if !(dt > 0.0 && dt.is_finite()) {
            return self.gust(va);
        }
        let va = va.max(1.0);
        let scale = (std::f64::consts::PI / dt).sqrt();
        let mut n = || -> f64 { StandardNormal.sample(&mut self.rng) };
        let (wu, wv, ww) = (n() * scale, n() * scale, n() * scale);
        // u: H = sigma sqrt(2 Va / (pi L)) / (s + Va / L), exact for a held input.
        let a = va / d.lu;
        let phi = (-a * dt).exp();
        self.xu = phi * self.xu + (1.0 - phi) / a * wu;
        self.xv = second_order(self.xv, va / d.lv, wv, dt);
        self.xw = second_order(self.xw, va / d.lw, ww, dt);
        self.gust(va)
    }

    /// The current gust (body axes) from the filter states.
    fn gust(&self, va: f64) -> V3 {
        let Some(d) = self.gusts else {
            return V3::zeros();
        };
        let va = va.max(1.0);
        let pi = std::f64::consts::PI;
        let sv = va.sqrt();
        let ku = d.sigma_u * (2.0 / (pi * d.lu)).sqrt() * sv;
        let out2 = |x: [f64; 2], l: f64, sigma: f64| {
            // H = sigma sqrt(3 Va / (pi L)) (s + Va / (sqrt(3) L)) / (s + Va / L)^2
            let k = sigma * (3.0 / (pi * l)).sqrt() * sv;
            k * (x[1] + va / (3f64.sqrt() * l) * x[0])
        };
        V3::new(
            ku * self.xu,
            out2(self.xv, d.lv, d.sigma_v),
            out2(self.xw, d.lw, d.sigma_w),
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn stats(dt: f64, seconds: f64, seed: u64) -> V3 {
        let mut w = Wind::new(V3::zeros(), Some(Dryden::LIGHT), seed);
        let n = (seconds / dt) as usize;
        let mut sum2 = V3::zeros();
        for _ in 0..n {
            let g = w.step(25.0, dt);
            sum2 += g.component_mul(&g);
        }
        (sum2 / n as f64).map(f64::sqrt)
    }

    #[test]
    fn gust_strength_matches_sigma_and_does_not_depend_on_the_step() {
        // Long runs: the standard deviations converge to the Dryden sigmas.
        let coarse = stats(0.01, 40_000.0, 1);
        let fine = stats(0.002, 20_000.0, 2);
        for (got, want) in [
            (coarse.x, 1.06),
            (coarse.y, 1.06),
            (coarse.z, 0.7),
            (fine.x, 1.06),
            (fine.y, 1.06),
            (fine.z, 0.7),
        ] {
            assert!((got - want).abs() < 0.08 * want, "{got} vs {want}");
        }
    }

    #[test]
    fn same_seed_same_gusts() {
        let mut a = Wind::new(V3::zeros(), Some(Dryden::LIGHT), 7);
        let mut b = Wind::new(V3::zeros(), Some(Dryden::LIGHT), 7);
        for _ in 0..1000 {
            assert_eq!(a.step(25.0, 0.01), b.step(25.0, 0.01));
        }
        assert_eq!(Wind::calm().step(25.0, 0.01), V3::zeros());
    }
}
