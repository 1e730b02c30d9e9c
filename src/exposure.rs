//! Radar exposure of a straight edge: `I = integral over arc length of ds / |h - p(s)|^4`.
//!
//! The signal a radar at `h` receives back falls off as `1/d^4`, and the time spent at each
//! point is proportional to arc length, so the exposure of an edge is the arc-length integral
//! (DESIGN.md section 2; the paper prints a normalised parameter but means this).
//!
//! With the edge on the x axis, the threat's foot at the origin and perpendicular distance `d`,
//! the integral is `J(x1, x2) = integral from x1 to x2 of dx / (x^2 + d^2)^2`. Its textbook
//! antiderivative `x / (2 d^2 (x^2 + d^2)) + atan(x / d) / (2 d^3)` is fine when the foot lies on
//! the edge (the two ends add), but when both ends lie on the same side of the foot and `d` is
//! small it subtracts two numbers of size `1/d^3` to get one of size `1/x^3`: a threat nearly in
//! line with the edge, outside it, loses every digit. Substituting `x = d cot(phi)` gives
//!
//! ```text
//! J = [ (D - sin D) + 2 sin^2(S / 2) sin D ] / (2 d^3),   D = phi1 - phi2,  S = phi1 + phi2
//! ```
//!
//! with `phi = atan(d / x)`. Both terms are non-negative, `D` comes from one `atan2` of exactly
//! formed quantities, and `D - sin D` uses its series when small: no cancellation anywhere.

use crate::geom::{V2, cross, x_minus_sin};

/// Exposure of the segment `a`-`b` to one threat at `h` (m^-3).
///
/// Infinite when the threat lies on the segment; zero for a zero-length segment.
pub fn segment_exposure(a: V2, b: V2, h: V2) -> f64 {
    let dv = b - a;
    let len = dv.norm();
    if len == 0.0 || !len.is_finite() {
        return 0.0;
    }
    let u = dv / len;
    let ra = h - a;
    let rb = h - b;
    // Integration variable x = s - s_foot: x1 at a, x2 at b. Each from its own endpoint so that
    // neither suffers from cancellation when the foot is near the other end.
    let x1 = -ra.dot(&u);
    let x2 = -rb.dot(&u);
    // Perpendicular distance from the nearer endpoint (smaller lever arm, smaller rounding).
    let d = if ra.norm_squared() <= rb.norm_squared() {
        cross(u, ra).abs()
    } else {
        cross(u, rb).abs()
    };
    line_integral(x1, x2, len, d)
}

/// `integral from x1 to x2 of dx / (x^2 + d^2)^2`, with `len = x2 - x1` given exactly.
fn line_integral(x1: f64, x2: f64, len: f64, d: f64) -> f64 {
    if x1 < 0.0 && x2 > 0.0 {
        // Foot strictly inside: the two halves add.
        if d == 0.0 {
            return f64::INFINITY;
        }
        return (half_line(x2, d) + half_line(-x1, d)) / (2.0 * d * d * d);
    }
    // Same side (or the foot exactly at an end): mirror so that 0 <= p < q.
    let (p, q) = if x1 >= 0.0 {
        (x1, x1 + len)
    } else {
        (-x2, -x2 + len)
    };
    let p = p.max(0.0);
    if d <= p * 1e-8 {
        // In line with the edge, outside it: integral of x^-4, with relative error (d/p)^2.
        if p == 0.0 {
            return f64::INFINITY;
        }
        return len * (p * p + p * q + q * q) / (3.0 * p * p * p * q * q * q);
    }
    let phi_p = d.atan2(p);
    let phi_q = d.atan2(q);
    let delta = (d * len).atan2(p * q + d * d);
    let half_s = 0.5 * (phi_p + phi_q);
    let sh = half_s.sin();
    (x_minus_sin(delta) + 2.0 * sh * sh * delta.sin()) / (2.0 * d * d * d)
}

/// `d^3` times the antiderivative's value at `x >= 0`, times two: `t / (1 + t^2) + atan(t)`, t = x/d.
fn half_line(x: f64, d: f64) -> f64 {
    let t = x / d;
    t / (1.0 + t * t) + t.atan()
}

/// The set of known threats, with the sums a planner needs over it.
///
/// The exact sum over all threats is what every number reported to a user is made of; a cheap
/// lower bound lets the walk search skip computing it for edges no good walk uses (see `wpp`).
#[derive(Debug, Clone, Default)]
pub struct ThreatField {
    threats: Vec<V2>,
}

impl ThreatField {
    pub fn new(threats: Vec<V2>) -> Self {
        ThreatField { threats }
    }

    pub fn threats(&self) -> &[V2] {
        &self.threats
    }

    pub fn len(&self) -> usize {
        self.threats.len()
    }

    pub fn is_empty(&self) -> bool {
        self.threats.is_empty()
    }

    /// Exposure of the segment to all threats.
    pub fn exposure(&self, a: V2, b: V2) -> f64 {
        self.threats
            .iter()
            .map(|&h| segment_exposure(a, b, h))
            .sum()
    }

    /// A value never above `exposure(a, b)`.
    pub fn exposure_lower_bound(&self, a: V2, b: V2) -> f64 {
        self.exposure(a, b)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::oracle::integrate_adaptive;
    use proptest::prelude::*;

    /// Adaptive quadrature of the definition, split at the foot of the perpendicular.
    fn quadrature(a: V2, b: V2, h: V2) -> f64 {
        let dv = b - a;
        let len = dv.norm();
        let u = dv / len;
        let f = |s: f64| {
            let r2 = (h - (a + u * s)).norm_squared();
            1.0 / (r2 * r2)
        };
        let foot = (h - a).dot(&u);
        if foot > 0.0 && foot < len {
            integrate_adaptive(&f, 0.0, foot, 1e-14) + integrate_adaptive(&f, foot, len, 1e-14)
        } else {
            integrate_adaptive(&f, 0.0, len, 1e-14)
        }
    }

    fn rel(a: f64, b: f64) -> f64 {
        (a - b).abs() / b.abs().max(f64::MIN_POSITIVE)
    }

    #[test]
    fn perpendicular_bisector_closed_form() {
        // Threat at distance d above the midpoint of an edge of length 2: 2 * integral_0^1.
        let d: f64 = 0.7;
        let exact = (1.0 / (d * d * (1.0 + d * d)) + (1.0 / d).atan() / (d * d * d)) * 1.0;
        let got = segment_exposure(V2::new(-1.0, 0.0), V2::new(1.0, 0.0), V2::new(0.0, d));
        assert!(rel(got, exact) < 1e-14, "{got} vs {exact}");
    }

    #[test]
    fn collinear_outside_is_exact() {
        // Threat on the line, 1 m before the start of a 1 m edge: integral_1^2 x^-4 = 7/24.
        let got = segment_exposure(V2::new(1.0, 0.0), V2::new(2.0, 0.0), V2::new(0.0, 0.0));
        assert!(rel(got, 7.0 / 24.0) < 1e-15);
        // Reversed edge, same value.
        let back = segment_exposure(V2::new(2.0, 0.0), V2::new(1.0, 0.0), V2::new(0.0, 0.0));
        assert!(rel(back, 7.0 / 24.0) < 1e-15);
    }

    #[test]
    fn nearly_collinear_outside_keeps_its_digits() {
        // The textbook formula loses everything here; the limit is 7/24 with O(d^2) correction.
        for &d in &[1e-3, 1e-5, 1e-7, 1e-9, 1e-12] {
            let a = V2::new(1.0, 0.0);
            let b = V2::new(2.0, 0.0);
            let h = V2::new(0.0, d);
            let got = segment_exposure(a, b, h);
            let q = quadrature(a, b, h);
            assert!(rel(got, q) < 1e-12, "d={d}: {got} vs quadrature {q}");
        }
    }

    #[test]
    fn threat_on_edge_is_infinite() {
        let e = segment_exposure(V2::new(0.0, 0.0), V2::new(10.0, 0.0), V2::new(3.0, 0.0));
        assert_eq!(e, f64::INFINITY);
        let at_end = segment_exposure(V2::new(0.0, 0.0), V2::new(10.0, 0.0), V2::new(10.0, 0.0));
        assert_eq!(at_end, f64::INFINITY);
    }

    #[test]
    fn zero_length_segment_has_no_exposure() {
        let p = V2::new(3.0, 4.0);
        assert_eq!(segment_exposure(p, p, V2::new(0.0, 0.0)), 0.0);
    }

    #[test]
    fn threat_near_the_end_inside_and_outside() {
        let a = V2::new(0.0, 0.0);
        let b = V2::new(1000.0, 0.0);
        for &dx in &[-1e-6, -1e-3, 0.0, 1e-3, 1e-6] {
            for &dy in &[1e-4, 0.1, 10.0] {
                let h = V2::new(1000.0 + dx, dy);
                let got = segment_exposure(a, b, h);
                let q = quadrature(a, b, h);
                assert!(rel(got, q) < 1e-9, "dx={dx} dy={dy}: {got} vs {q}");
            }
        }
    }

    #[test]
    fn x_minus_sin_matches_direct_where_direct_is_accurate() {
        for &x in &[0.49, 0.3, 0.1] {
            let direct: f64 = x - f64::sin(x);
            assert!(rel(x_minus_sin(x), direct) < 1e-13);
        }
        assert!(rel(x_minus_sin(1e-5), 1e-15 / 6.0) < 1e-9);
        assert!(rel(x_minus_sin(0.5), 0.5 - 0.5f64.sin()) < 1e-14);
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(600))]

        /// The closed form agrees with adaptive quadrature to 1e-9 relative everywhere,
        /// including threats almost in line with the edge.
        #[test]
        fn closed_form_matches_quadrature(
            ax in -5000.0..5000.0f64, ay in -5000.0..5000.0f64,
            bx in -5000.0..5000.0f64, by in -5000.0..5000.0f64,
            t in -3.0..4.0f64, lateral_exp in -9.0..3.5f64, side in prop::bool::ANY,
        ) {
            let a = V2::new(ax, ay);
            let b = V2::new(bx, by);
            prop_assume!((b - a).norm() > 1.0);
            let u = (b - a).normalize();
            let n = V2::new(-u.y, u.x);
            let lateral = 10f64.powf(lateral_exp) * if side { 1.0 } else { -1.0 };
            let h = a + (b - a) * t + n * lateral;
            // Rounding in forming h moves it by ~eps*|h|; the integral near the edge goes as
            // 1/d^3, so keep to inputs where that perturbation is below the tolerance. The
            // axis-aligned property below covers tiny distances exactly.
            let len = (b - a).norm();
            prop_assume!(crate::geom::point_segment_distance(h, a, b) >= 1e-5 * len);
            let got = segment_exposure(a, b, h);
            let q = quadrature(a, b, h);
            prop_assert!(rel(got, q) < 1e-9, "got {} quadrature {}", got, q);
        }

        /// Threats a hair off an axis-aligned edge (where the geometry is exact in floating
        /// point), inside and outside its span.
        #[test]
        fn tiny_distances_on_an_exact_edge(
            len in 1.0..8000.0f64, t in -2.0..3.0f64, d_exp in -12.0..2.0f64,
        ) {
            let a = V2::new(0.0, 0.0);
            let b = V2::new(len, 0.0);
            let h = V2::new(t * len, 10f64.powf(d_exp));
            let got = segment_exposure(a, b, h);
            // The definition in the foot-relative variable x = s - h.x, so that samples near a
            // spike of width d are not rounded to the grid of s.
            let d2 = h.y * h.y;
            let f = |x: f64| 1.0 / ((x * x + d2) * (x * x + d2));
            let (x1, x2) = (-h.x, len - h.x);
            let q = if x1 < 0.0 && x2 > 0.0 {
                integrate_adaptive(&f, x1, 0.0, 1e-14) + integrate_adaptive(&f, 0.0, x2, 1e-14)
            } else {
                integrate_adaptive(&f, x1, x2, 1e-14)
            };
            prop_assert!(rel(got, q) < 1e-9, "got {} quadrature {}", got, q);
        }

        /// Direction does not matter and splitting an edge adds up.
        #[test]
        fn symmetric_and_additive(
            ax in -100.0..100.0f64, ay in -100.0..100.0f64,
            bx in -100.0..100.0f64, by in -100.0..100.0f64,
            hx in -100.0..100.0f64, hy in -100.0..100.0f64, s in 0.05..0.95f64,
        ) {
            let (a, b, h) = (V2::new(ax, ay), V2::new(bx, by), V2::new(hx, hy));
            prop_assume!((b - a).norm() > 1e-3);
            let m = a + (b - a) * s;
            prop_assume!(crate::geom::point_segment_distance(h, a, b) > 1e-3);
            let whole = segment_exposure(a, b, h);
            let back = segment_exposure(b, a, h);
            let parts = segment_exposure(a, m, h) + segment_exposure(m, b, h);
            prop_assert!(rel(back, whole) < 1e-12);
            prop_assert!(rel(parts, whole) < 1e-11);
        }
    }
}
