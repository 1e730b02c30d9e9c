//! Radar exposure of a straight edge: `I = integral over arc length of ds / |h - p(s)|^4`.
//!
//! The signal a radar at `h` receives back falls off as `1/d^4`, and the time spent at each
//! point is proportional to arc length, so the exposure of an edge is the arc-length integral
//! ([design](crate::design), section 2; the paper prints a normalised parameter but means this).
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

mod arc;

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
        // Foot strictly inside: the two halves add. With t = x / d the antiderivative is
        // (t / (1 + t^2) + atan t) / (2 d^3), and atan t1 + atan t2 = atan2(t1 + t2, 1 - t1 t2).
        if d == 0.0 {
            return f64::INFINITY;
        }
        let (t1, t2) = (-x1 / d, x2 / d);
        let rational = t1 / (1.0 + t1 * t1) + t2 / (1.0 + t2 * t2);
        return (rational + (t1 + t2).atan2(1.0 - t1 * t2)) / (2.0 * d * d * d);
    }
    // Same side (or the foot exactly at an end): mirror so that 0 <= p < q.
    let p = if x1 >= 0.0 { x1 } else { -x2 }.max(0.0);
    let q = p + len;
    if p == 0.0 && d == 0.0 {
        return f64::INFINITY; // the threat is an end point
    }
    // J = [(D - sin D) + (1 - cos S) sin D] / (2 d^3) (module docs). With rp, rq the distances
    // to the ends, sin D = d len / (rp rq), tan D = d len / (p q + d^2) and
    // 1 - cos S = d^2 [(p^2 + q^2 + d^2) / (rp rq + p q) + 1] / (rp rq), all without
    // cancellation; the d^3 cancels against both terms, so d = 0 is fine too.
    let d2 = d * d;
    let (rp2, rq2) = (p * p + d2, q * q + d2);
    let rpq = (rp2 * rq2).sqrt();
    let den = p * q + d2;
    let tan_d = d * len / den;
    // D / d, and D itself, without dividing by d.
    let atan_ratio = if tan_d < 1e-4 {
        1.0 - tan_d * tan_d / 3.0
    } else {
        tan_d.atan() / tan_d
    };
    let delta = tan_d * atan_ratio;
    let delta_over_d = atan_ratio * len / den;
    let first = if delta < 0.5 {
        let r = delta_over_d;
        0.5 * r * r * r * x_minus_sin_over_cube(delta * delta)
    } else {
        x_minus_sin(delta) / (2.0 * d2 * d)
    };
    let second = len * ((p * p + q * q + d2) / (rpq + p * q) + 1.0) / (2.0 * rp2 * rq2);
    first + second
}

/// `(x - sin x) / x^3` as a function of `y = x^2`, for |x| < 0.5.
fn x_minus_sin_over_cube(y: f64) -> f64 {
    // 1/3! - y/5! + y^2/7! - ...; at y = 0.25 the y^7 term is below 1e-17 relative.
    let mut term = 1.0 / 6.0;
    let mut sum = term;
    let mut k = 3.0;
    while k < 17.0 {
        term *= -y / ((k + 1.0) * (k + 2.0));
        sum += term;
        k += 2.0;
    }
    sum
}

/// Gauss-Legendre rules used for distant threats: (points, non-negative abscissae, weights),
/// as published to 16 digits (the tests check them against the rules' exactness).
#[allow(clippy::excessive_precision)]
const GL: [(usize, &[f64], &[f64]); 7] = [
    (1, &[0.0], &[2.0]),
    (2, &[0.577_350_269_189_625_8], &[1.0]),
    (
        3,
        &[0.0, 0.774_596_669_241_483_4],
        &[0.888_888_888_888_888_9, 0.555_555_555_555_555_6],
    ),
    (
        4,
        &[0.339_981_043_584_856_3, 0.861_136_311_594_052_6],
        &[0.652_145_154_862_546_1, 0.347_854_845_137_453_9],
    ),
    (
        6,
        &[
            0.238_619_186_083_196_9,
            0.661_209_386_466_264_5,
            0.932_469_514_203_152_1,
        ],
        &[
            0.467_913_934_572_691_0,
            0.360_761_573_048_138_6,
            0.171_324_492_379_170_3,
        ],
    ),
    (
        8,
        &[
            0.183_434_642_495_649_8,
            0.525_532_409_916_329_0,
            0.796_666_477_413_626_7,
            0.960_289_856_497_536_3,
        ],
        &[
            0.362_683_783_378_362_0,
            0.313_706_645_877_887_3,
            0.222_381_034_453_374_5,
            0.101_228_536_290_376_3,
        ],
    ),
    (
        12,
        &[
            0.125_233_408_511_468_9,
            0.367_831_498_998_180_2,
            0.587_317_954_286_617_4,
            0.769_902_674_194_304_7,
            0.904_117_256_370_474_9,
            0.981_560_634_246_719_3,
        ],
        &[
            0.249_147_045_813_402_8,
            0.233_492_536_538_354_8,
            0.203_167_426_723_065_9,
            0.160_078_328_543_346_2,
            0.106_939_325_995_318_4,
            0.047_175_336_386_511_8,
        ],
    ),
];

/// For rule `GL[i]`, the distance from the edge's midpoint, in half-lengths, beyond which its
/// relative error on one threat is below 1e-12. From the Gauss quadrature bound for integrands
/// analytic in a Bernstein ellipse E_rho with |f| <= M there (Trefethen 2008, Thm 4.5: an
/// (n+1)-point rule errs by at most 64 M rho^(-2n) / (15 (rho^2 - 1))), the ellipse chosen per
/// distance to minimise it; `gl_error_bound` recomputes it in the tests.
const GL_FROM: [f64; 7] = [4.93e6, 2419.0, 175.0, 45.7, 11.63, 5.81, 2.90];

/// Index into `GL` of the cheapest rule accurate at normalised distance `z`, if any.
#[inline]
fn gl_rule(z: f64) -> Option<usize> {
    GL_FROM.iter().position(|&from| z >= from)
}

/// `gl_rule` of `sqrt(z2)`, without the square root.
#[inline]
fn gl_rule2(z2: f64) -> Option<usize> {
    GL_FROM.iter().position(|&from| z2 >= from * from)
}

/// `gl_sum` for one threat.
#[inline]
fn gl_one(rule: usize, m: V2, u: V2, half: f64, h: V2) -> f64 {
    let (_, nodes, weights) = GL[rule];
    let mut total = 0.0;
    for (&x, &w) in nodes.iter().zip(weights) {
        let off = u * (half * x);
        let r1 = (m + off - h).norm_squared();
        let mut s = 1.0 / (r1 * r1);
        if x != 0.0 {
            let r2 = (m - off - h).norm_squared();
            s += 1.0 / (r2 * r2);
        }
        total += w * s;
    }
    total
}

/// Largest points per subtree leaf.
const LEAF: usize = 16;
/// Subtrees at least this many of their sizes away are bounded as one cluster (lower bound).
const OPEN: f64 = 1.0;

#[derive(Debug, Clone, Copy)]
struct Node {
    lo: V2,
    hi: V2,
    centroid: V2,
    /// Mean of |h - centroid|^2 over its threats.
    spread2: f64,
    start: u32,
    end: u32,
    /// Children are `first..first + count` in the node array; `count == 0` for a leaf.
    first: u32,
    count: u32,
}

/// Distance from `p` to the axis-aligned box [lo, hi].
#[inline]
fn box_distance(p: V2, lo: V2, hi: V2) -> f64 {
    let dx = (lo.x - p.x).max(p.x - hi.x).max(0.0);
    let dy = (lo.y - p.y).max(p.y - hi.y).max(0.0);
    (dx * dx + dy * dy).sqrt()
}

/// The set of known threats, with the sums a planner needs over it.
///
/// The threats are kept in a quadtree. The exact exposure of an edge sums every threat: by the
/// closed form within 2.9 half-lengths of the edge's midpoint, and beyond by Gauss-Legendre
/// quadrature whose order is chosen per subtree from a proven error bound (below 1e-12 relative
/// for each threat, so for the sum). The lower bound replaces distant subtrees by one cluster
/// term from Jensen's inequality: `1/x^2` is convex, so the mean of `1/|p - h|^4` over the edge
/// and the cluster is at least one over the square of the mean squared distance,
/// `|m - c|^2 + spread^2 + L^2 / 12` (midpoint m, centroid c). It is cheap, and tight enough for
/// the walk search to need the exact sum only on the few edges it actually looks at.
#[derive(Debug, Clone, Default)]
pub struct ThreatField {
    threats: Vec<V2>,
    /// Threat coordinates in tree order.
    xs: Vec<f64>,
    ys: Vec<f64>,
    nodes: Vec<Node>,
}

impl ThreatField {
    pub fn new(threats: Vec<V2>) -> Self {
        let mut order: Vec<u32> = (0..threats.len() as u32).collect();
        let mut nodes = Vec::new();
        if !threats.is_empty() {
            nodes.push(Node {
                lo: V2::zeros(),
                hi: V2::zeros(),
                centroid: V2::zeros(),
                spread2: 0.0,
                start: 0,
                end: threats.len() as u32,
                first: 0,
                count: 0,
            });
            build(&threats, &mut order, &mut nodes, 0, 0);
        }
        let xs = order.iter().map(|&i| threats[i as usize].x).collect();
        let ys = order.iter().map(|&i| threats[i as usize].y).collect();
        ThreatField {
            threats,
            xs,
            ys,
            nodes,
        }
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

    /// Exposure of the segment to all threats (relative error below 1e-12 plus rounding).
    pub fn exposure(&self, a: V2, b: V2) -> f64 {
        let dv = b - a;
        let len = dv.norm();
        if self.nodes.is_empty() || len == 0.0 || !len.is_finite() {
            return 0.0;
        }
        let half = 0.5 * len;
        let inv_half = 1.0 / half;
        let m = (a + b) * 0.5;
        let u = dv / len;
        let mut acc = 0.0;
        let mut stack: Vec<u32> = Vec::with_capacity(64);
        stack.push(0);
        while let Some(i) = stack.pop() {
            let node = &self.nodes[i as usize];
            let range = node.start as usize..node.end as usize;
            if let Some(rule) = gl_rule(box_distance(m, node.lo, node.hi) * inv_half) {
                acc += half * gl_sum(rule, m, u, half, &self.xs[range.clone()], &self.ys[range]);
            } else if node.count == 0 {
                for j in range {
                    let h = V2::new(self.xs[j], self.ys[j]);
                    acc += match gl_rule2((h - m).norm_squared() * inv_half * inv_half) {
                        Some(rule) => half * gl_one(rule, m, u, half, h),
                        None => segment_exposure(a, b, h),
                    };
                }
            } else {
                stack.extend((node.first..node.first + node.count).rev());
            }
        }
        acc
    }

    /// A value never above `exposure(a, b)`, much cheaper to compute on large fields.
    pub fn exposure_lower_bound(&self, a: V2, b: V2) -> f64 {
        let dv = b - a;
        let len = dv.norm();
        if self.nodes.is_empty() || len == 0.0 || !len.is_finite() {
            return 0.0;
        }
        let m = (a + b) * 0.5;
        let l2_12 = len * len / 12.0;
        let near2 = 2.25 * len * len;
        let mut acc = 0.0;
        let mut stack: Vec<u32> = Vec::with_capacity(64);
        stack.push(0);
        while let Some(i) = stack.pop() {
            let node = &self.nodes[i as usize];
            let size = (node.hi - node.lo).amax();
            if box_distance(m, node.lo, node.hi) > OPEN * size {
                let n = (node.end - node.start) as f64;
                let msd = (m - node.centroid).norm_squared() + node.spread2 + l2_12;
                acc += len * n / (msd * msd);
            } else if node.count == 0 {
                let range = node.start as usize..node.end as usize;
                let (xs, ys) = (&self.xs[range.clone()], &self.ys[range]);
                // Jensen's bound for every threat (branch-free, four lanes), then the exact
                // closed form in place of it for the few near ones, where Jensen is loose.
                let mut lanes = [0.0f64; 4];
                let (cx, cy) = (xs.chunks_exact(4), ys.chunks_exact(4));
                let (rx, ry) = (cx.remainder(), cy.remainder());
                for (hx, hy) in cx.zip(cy) {
                    for k in 0..4 {
                        let (dx, dy) = (hx[k] - m.x, hy[k] - m.y);
                        let msd = dx * dx + dy * dy + l2_12;
                        lanes[k] += len / (msd * msd);
                    }
                }
                for (&hx, &hy) in rx.iter().zip(ry) {
                    let (dx, dy) = (hx - m.x, hy - m.y);
                    let msd = dx * dx + dy * dy + l2_12;
                    lanes[0] += len / (msd * msd);
                }
                acc += (lanes[0] + lanes[1]) + (lanes[2] + lanes[3]);
                for (&hx, &hy) in xs.iter().zip(ys) {
                    let (dx, dy) = (hx - m.x, hy - m.y);
                    let r2 = dx * dx + dy * dy;
                    if r2 <= near2 {
                        let msd = r2 + l2_12;
                        acc += segment_exposure(a, b, V2::new(hx, hy)) - len / (msd * msd);
                    }
                }
            } else {
                stack.extend((node.first..node.first + node.count).rev());
            }
        }
        // Margin for the rounding of both sums (each far below 1e-10 relative).
        acc * (1.0 - 1e-9)
    }
}

/// `integral over [-1, 1] of ds / |m + s half u - h|^4`, summed over the given threats, by rule `GL[rule]`.
#[inline]
fn gl_sum(rule: usize, m: V2, u: V2, half: f64, xs: &[f64], ys: &[f64]) -> f64 {
    let (_, nodes, weights) = GL[rule];
    let mut total = 0.0;
    for (&x, &w) in nodes.iter().zip(weights) {
        let pts = [m + u * (half * x), m - u * (half * x)];
        let count = if x == 0.0 { 1 } else { 2 };
        for p in pts.iter().take(count) {
            // Four independent partial sums so the loop pipelines (and vectorises).
            let mut s = [0.0f64; 4];
            let cx = xs.chunks_exact(4);
            let cy = ys.chunks_exact(4);
            let (rx, ry) = (cx.remainder(), cy.remainder());
            for (hx, hy) in cx.zip(cy) {
                for k in 0..4 {
                    let dx = p.x - hx[k];
                    let dy = p.y - hy[k];
                    let r2 = dx * dx + dy * dy;
                    s[k] += 1.0 / (r2 * r2);
                }
            }
            let mut tail = 0.0;
            for (&hx, &hy) in rx.iter().zip(ry) {
                let (dx, dy) = (p.x - hx, p.y - hy);
                let r2 = dx * dx + dy * dy;
                tail += 1.0 / (r2 * r2);
            }
            total += w * ((s[0] + s[1]) + (s[2] + s[3]) + tail);
        }
    }
    total
}

/// Builds the subtree of `nodes[at]` over `order[start..end]`, splitting at the box centre.
fn build(threats: &[V2], order: &mut [u32], nodes: &mut Vec<Node>, at: usize, depth: u32) {
    let (start, end) = (nodes[at].start as usize, nodes[at].end as usize);
    let pts = || order[start..end].iter().map(|&i| threats[i as usize]);
    let n = (end - start) as f64;
    let mut lo = V2::new(f64::INFINITY, f64::INFINITY);
    let mut hi = -lo;
    let mut sum = V2::zeros();
    for p in pts() {
        lo = lo.inf(&p);
        hi = hi.sup(&p);
        sum += p;
    }
    let c = sum / n;
    let spread2 = pts().map(|p| (p - c).norm_squared()).sum::<f64>() / n;
    nodes[at].lo = lo;
    nodes[at].hi = hi;
    nodes[at].centroid = c;
    nodes[at].spread2 = spread2;
    if end - start <= LEAF || depth >= 48 || lo == hi {
        return;
    }
    let mid = (lo + hi) * 0.5;
    let quad = |p: V2| (p.x > mid.x) as usize + 2 * (p.y > mid.y) as usize;
    let slice = &mut order[start..end];
    slice.sort_by_key(|&i| quad(threats[i as usize]));
    let mut bounds = [0usize; 5];
    for q in 0..4 {
        bounds[q + 1] = bounds[q]
            + slice
                .iter()
                .filter(|&&i| quad(threats[i as usize]) == q)
                .count();
    }
    let first = nodes.len() as u32;
    let mut count = 0;
    for q in 0..4 {
        if bounds[q + 1] > bounds[q] {
            nodes.push(Node {
                lo: V2::zeros(),
                hi: V2::zeros(),
                centroid: V2::zeros(),
                spread2: 0.0,
                start: (start + bounds[q]) as u32,
                end: (start + bounds[q + 1]) as u32,
                first: 0,
                count: 0,
            });
            count += 1;
        }
    }
    nodes[at].first = first;
    nodes[at].count = count;
    for c in 0..count {
        build(threats, order, nodes, (first + c) as usize, depth + 1);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::testkit::oracle::integrate_adaptive;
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

    #[test]
    fn gauss_legendre_rules_are_exact_to_degree_2n_minus_1() {
        for &(n, xs, ws) in &GL {
            let mut pts = Vec::new();
            for (&x, &w) in xs.iter().zip(ws) {
                pts.push((x, w));
                if x != 0.0 {
                    pts.push((-x, w));
                }
            }
            assert_eq!(pts.len(), n);
            for deg in 0..2 * n {
                let got: f64 = pts.iter().map(|&(x, w)| w * x.powi(deg as i32)).sum();
                let want = if deg % 2 == 1 {
                    0.0
                } else {
                    2.0 / (deg as f64 + 1.0)
                };
                assert!(
                    (got - want).abs() < 1e-14,
                    "n={n} degree {deg}: {got} vs {want}"
                );
            }
        }
    }

    /// The Gauss error bound for `1/|s - z|^4`-type integrands at normalised distance `z`,
    /// minimised over the Bernstein ellipse, relative to the integral.
    fn gl_error_bound(z: f64, n: usize) -> f64 {
        let rel = |a: f64| {
            let rho = a + (a * a - 1.0).sqrt();
            // n points: Trefethen's bound for an (n-1)+1 point rule.
            (32.0 / 15.0) * ((z + 1.0) / (z - a)).powi(4)
                / ((rho * rho - 1.0) * rho.powi(2 * (n as i32 - 1)))
        };
        (1..4000)
            .map(|i| rel(1.0 + (z - 1.0) * i as f64 / 4000.0))
            .fold(f64::INFINITY, f64::min)
    }

    #[test]
    fn quadrature_thresholds_keep_their_promise() {
        for (k, &(n, _, _)) in GL.iter().enumerate() {
            assert!(
                gl_error_bound(GL_FROM[k], n) <= 1e-12,
                "rule {n} at {}",
                GL_FROM[k]
            );
        }
        assert!(GL_FROM.windows(2).all(|w| w[0] > w[1]));
    }

    fn random_field(n: usize, seed: u64) -> Vec<V2> {
        crate::testkit::oracle::random_points(n, 3000.0, seed)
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

        /// The tree sum (closed form near, proven quadrature far) equals the plain sum of the
        /// closed form over every threat, and the lower bound is never above it.
        #[test]
        fn field_sum_and_lower_bound(
            n in 0usize..300, seed in 0u64..1000,
            ax in -500.0..3500.0f64, ay in -500.0..3500.0f64,
            len_exp in -2.0..3.6f64, dir in 0.0..6.3f64, on_threat in prop::bool::weighted(0.05),
        ) {
            let threats = random_field(n, seed);
            let f = ThreatField::new(threats.clone());
            let a = if on_threat && n > 0 { threats[0] + V2::new(0.5, 0.0) } else { V2::new(ax, ay) };
            let b = a + crate::geom::unit(dir) * 10f64.powf(len_exp);
            let plain: f64 = threats.iter().map(|&h| segment_exposure(a, b, h)).sum();
            let tree = f.exposure(a, b);
            let lb = f.exposure_lower_bound(a, b);
            if plain.is_finite() {
                prop_assert!(rel(tree, plain) < 1e-11 || (plain == 0.0 && tree == 0.0), "tree {} plain {}", tree, plain);
                prop_assert!(lb <= tree, "lower bound {} above {}", lb, tree);
                prop_assert!(lb >= 0.0);
            } else {
                prop_assert_eq!(tree, f64::INFINITY);
            }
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
