//! Exposure of an entry turn (a circular arc), which has no closed form the planner trusts
//! near a threat: per threat, Gauss-Kronrod on the arc length, split at the threat's foot on the
//! arc so that a near threat's spike sits at a panel's end, refined until each panel's error
//! estimate is below `1e-14 / d^3` (`d` the threat's distance from the arc; the integral is of
//! order `1/d^3` when the foot is on the arc): a relative error of about 1e-12 from the few
//! dozen panels a spike needs.

use std::f64::consts::{FRAC_PI_2, TAU};

use super::ThreatField;
use crate::dts::EntryArc;
use crate::geom::heading_of;
use crate::quadrature::integrate_recursive;

/// Most halvings of a panel (a threat 1 mm from a 1 km arc needs about 25).
const DEPTH: u32 = 32;

impl ThreatField {
    /// Exposure `integral ds / |h - p(s)|^4` of the arc to all threats (m^-3); infinite when a
    /// threat lies on it.
    pub fn arc_exposure(&self, arc: &EntryArc) -> f64 {
        let len = arc.length();
        if !(len > 0.0 && len.is_finite()) {
            return 0.0;
        }
        let prim = arc.prim();
        let centre = arc.centre();
        let theta0 = arc.heading - arc.side * FRAC_PI_2;
        // The whole arc's GK15 nodes, shared by every threat: a threat farther from the arc
        // than its length is smooth on it, and one panel nearly always meets the tolerance.
        let nodes = crate::quadrature::gk15_nodes(0.0, len).map(|(s, wk, wg)| (prim.at(s), wk, wg));
        let mut total = 0.0;
        for &h in self.threats() {
            let d = arc.distance(h);
            if d == 0.0 {
                return f64::INFINITY;
            }
            if d > len {
                let tol = 1e-14 / (d * d * d);
                let (mut k, mut g) = (0.0, 0.0);
                for &(q, wk, wg) in &nodes {
                    let r2 = (h - q).norm_squared();
                    let f = 1.0 / (r2 * r2);
                    k += wk * f;
                    g += wg * f;
                }
                if (k - g).abs() <= tol {
                    total += k;
                    continue;
                }
            }
            let f = |s: f64| {
                let r2 = (h - prim.at(s)).norm_squared();
                1.0 / (r2 * r2)
            };
            let tol = 1e-14 / (d * d * d);
            let along = (arc.side * (heading_of(h - centre) - theta0)).rem_euclid(TAU);
            let foot = arc.radius * along;
            total += if along < arc.angle && foot > 0.0 && foot < len {
                integrate_recursive(&f, 0.0, foot, tol, DEPTH)
                    + integrate_recursive(&f, foot, len, tol, DEPTH)
            } else {
                integrate_recursive(&f, 0.0, len, tol, DEPTH)
            };
        }
        total
    }
}

#[cfg(test)]
mod tests {
    use crate::dts::EntryArc;
    use crate::exposure::{ThreatField, segment_exposure};
    use crate::geom::V2;
    use crate::testkit::oracle::integrate_adaptive;

    fn arc(angle: f64, side: f64) -> EntryArc {
        EntryArc {
            start: V2::new(100.0, -50.0),
            heading: 0.4,
            radius: 215.0,
            side,
            angle,
        }
    }

    /// Against the oracle's global adaptive integrator at 1e-14, one threat at a time, for
    /// threats far, near, just off the arc's ends and a millimetre from it.
    #[test]
    fn matches_adaptive_quadrature() {
        for side in [1.0, -1.0] {
            for angle in [0.3, 2.0, 4.5, 6.2] {
                let a = arc(angle, side);
                let p = a.prim();
                let mut threats = vec![
                    V2::new(3000.0, 2000.0),
                    a.centre(),
                    a.start - V2::new(40.0, 0.0),
                ];
                for (s, off) in [(0.5, 30.0), (0.25, 0.001), (0.9, -5.0), (1.0, 20.0)] {
                    let q = p.at(s * p.length);
                    let n = q - a.centre();
                    threats.push(q + n / n.norm() * off);
                }
                for h in threats {
                    let got = ThreatField::new(vec![h]).arc_exposure(&a);
                    let f = |s: f64| {
                        let r2 = (h - p.at(s)).norm_squared();
                        1.0 / (r2 * r2)
                    };
                    // The oracle, split finely so its spike is resolved wherever it is.
                    let k = 64;
                    let want: f64 = (0..k)
                        .map(|i| {
                            let (x0, x1) = (
                                p.length * i as f64 / k as f64,
                                p.length * (i + 1) as f64 / k as f64,
                            );
                            integrate_adaptive(&f, x0, x1, 1e-13)
                        })
                        .sum();
                    assert!(
                        ((got - want) / want).abs() < 1e-10,
                        "side {side} angle {angle} h {h:?}: {got} vs {want}"
                    );
                }
            }
        }
    }

    /// A very flat arc is nearly its chord (sagitta 0.5 mm at 500 m: a few parts in a million).
    #[test]
    fn a_flat_arc_is_its_chord() {
        let a = EntryArc {
            radius: 1e7,
            angle: 2e-5,
            ..arc(1.0, 1.0)
        };
        let h = vec![V2::new(400.0, 300.0), V2::new(-200.0, 500.0)];
        let got = ThreatField::new(h.clone()).arc_exposure(&a);
        let chord: f64 = h
            .iter()
            .map(|&t| segment_exposure(a.start, a.end(), t))
            .sum();
        assert!(((got - chord) / chord).abs() < 1e-5, "{got} vs {chord}");
    }

    #[test]
    fn a_threat_on_the_arc_is_infinite() {
        let a = arc(2.0, -1.0);
        assert_eq!(
            ThreatField::new(vec![a.start]).arc_exposure(&a),
            f64::INFINITY
        );
    }
}
