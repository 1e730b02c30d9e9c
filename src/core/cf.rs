//! Coordination functions: what each arrival time would cost a UAV.
//!
//! A path of length `L` and exposure `I` flown at constant speed `v` arrives after
//! `theta = L / v` and costs `J = (1 - kappa) c_threat I / v + kappa c_fuel v L`; in `theta` that is
//!
//! ```text
//! phi(theta) = a theta + b / theta,   a = (1 - kappa) c_threat I / L,   b = kappa c_fuel L^2
//! ```
//!
//! on `[L / v_hi, L / v_lo]`, where `[v_lo, v_hi]` are the speeds the smoother can fly the path
//! at. Each piece is convex. A UAV's coordination function is the lower envelope of its pieces;
//! the pieces themselves (not samples) go on the wire, so every teammate evaluates it exactly.

use serde::{Deserialize, Serialize};

/// The weights of the two cost terms.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct CostWeights {
    /// Weight of fuel against threat, in [0, 1].
    pub kappa: f64,
    /// Threat cost constant: `J_threat = c_threat * I / v`.
    pub c_threat: f64,
    /// Fuel cost constant: `J_fuel = c_fuel * v * L`.
    pub c_fuel: f64,
}

impl CostWeights {
    /// Cost of an edge or path of `length` and `exposure` flown at `speed`.
    pub fn cost(&self, length: f64, exposure: f64, speed: f64) -> f64 {
        self.threat_cost(exposure, speed) + self.fuel_cost(length, speed)
    }

    /// The threat term, weighted.
    pub fn threat_cost(&self, exposure: f64, speed: f64) -> f64 {
        let w = 1.0 - self.kappa;
        if w == 0.0 {
            0.0
        } else {
            w * self.c_threat * exposure / speed
        }
    }

    /// The fuel term, weighted.
    pub fn fuel_cost(&self, length: f64, speed: f64) -> f64 {
        self.kappa * self.c_fuel * speed * length
    }
}

/// One path's cost as a function of time to go: `a theta + b / theta` on `[theta_min, theta_max]`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Piece {
    pub theta_min: f64,
    pub theta_max: f64,
    pub a: f64,
    pub b: f64,
}

#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum CfError {
    #[error("piece {index}: {why}")]
    BadPiece { index: usize, why: &'static str },
}

impl Piece {
    /// The piece of a path flown at speeds in `[v_lo, v_hi]`; `None` when that range is empty.
    pub fn for_path(
        length: f64,
        exposure: f64,
        v_lo: f64,
        v_hi: f64,
        w: &CostWeights,
    ) -> Option<Piece> {
        if !(length > 0.0 && v_lo > 0.0 && v_hi >= v_lo && exposure >= 0.0) {
            return None;
        }
        let a = if w.kappa == 1.0 {
            0.0
        } else {
            (1.0 - w.kappa) * w.c_threat * exposure / length
        };
        let p = Piece {
            theta_min: length / v_hi,
            theta_max: length / v_lo,
            a,
            b: w.kappa * w.c_fuel * length * length,
        };
        p.check().ok().map(|_| p)
    }

    /// Cost at `theta` (the formula; the caller keeps to the domain).
    #[inline]
    pub fn cost(&self, theta: f64) -> f64 {
        self.a * theta + self.b / theta
    }

    #[inline]
    pub fn slope(&self, theta: f64) -> f64 {
        self.a - self.b / (theta * theta)
    }

    /// Where the unconstrained convex function is least: `sqrt(b / a)` (0 if b = 0, inf if a = 0).
    pub fn stationary(&self) -> f64 {
        if self.b == 0.0 {
            0.0
        } else if self.a == 0.0 {
            f64::INFINITY
        } else {
            (self.b / self.a).sqrt()
        }
    }

    /// The cheapest time to go on this piece.
    pub fn argmin(&self) -> f64 {
        self.stationary().clamp(self.theta_min, self.theta_max)
    }

    pub fn contains(&self, theta: f64) -> bool {
        theta >= self.theta_min && theta <= self.theta_max
    }

    fn check(&self) -> Result<(), &'static str> {
        let all = [self.theta_min, self.theta_max, self.a, self.b];
        if all.iter().any(|x| !x.is_finite()) {
            return Err("not finite");
        }
        if self.theta_min <= 0.0 {
            return Err("theta_min must be positive");
        }
        if self.theta_min > self.theta_max {
            return Err("theta_min above theta_max");
        }
        if self.a < 0.0 || self.b < 0.0 {
            return Err("a and b must be non-negative");
        }
        Ok(())
    }
}

/// A closed interval of the envelope on which one piece is the cheapest.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Segment {
    pub lo: f64,
    pub hi: f64,
    pub piece: usize,
}

/// A UAV's coordination function: its pieces and their lower envelope.
#[derive(Debug, Clone, PartialEq)]
pub struct CoordinationFunction {
    pieces: Vec<Piece>,
    envelope: Vec<Segment>,
}

impl CoordinationFunction {
    pub fn new(pieces: Vec<Piece>) -> Result<Self, CfError> {
        for (index, p) in pieces.iter().enumerate() {
            p.check().map_err(|why| CfError::BadPiece { index, why })?;
        }
        let envelope = lower_envelope(&pieces);
        Ok(CoordinationFunction { pieces, envelope })
    }

    pub fn pieces(&self) -> &[Piece] {
        &self.pieces
    }

    /// Sorted by `lo`; consecutive segments may share an end point (the function's value there
    /// is the lower of the two) and point segments (`lo == hi`) mark isolated cheaper values.
    pub fn envelope(&self) -> &[Segment] {
        &self.envelope
    }

    pub fn is_empty(&self) -> bool {
        self.pieces.is_empty()
    }

    /// `min over pieces containing theta` of their cost, with the cheapest piece (lowest index
    /// among equals); `None` outside every piece.
    pub fn eval(&self, theta: f64) -> Option<(f64, usize)> {
        let mut best: Option<(f64, usize)> = None;
        for (i, p) in self.pieces.iter().enumerate() {
            if p.contains(theta) {
                let c = p.cost(theta);
                if best.is_none_or(|(bc, _)| c < bc) {
                    best = Some((c, i));
                }
            }
        }
        best
    }

    /// Which path realises arrival after `theta` most cheaply (the paper's pseudo-inverse).
    pub fn pseudo_inverse(&self, theta: f64) -> Option<usize> {
        self.eval(theta).map(|(_, i)| i)
    }

    /// The arrival times this UAV can fly, as disjoint sorted closed intervals.
    pub fn domain(&self) -> Vec<(f64, f64)> {
        let mut iv: Vec<(f64, f64)> = self
            .pieces
            .iter()
            .map(|p| (p.theta_min, p.theta_max))
            .collect();
        iv.sort_by(|x, y| x.0.total_cmp(&y.0));
        let mut out: Vec<(f64, f64)> = Vec::new();
        for (lo, hi) in iv {
            match out.last_mut() {
                Some(last) if lo <= last.1 => last.1 = last.1.max(hi),
                _ => out.push((lo, hi)),
            }
        }
        out
    }
}

/// Lower envelope of convex pieces on intervals, as closed segments.
fn lower_envelope(pieces: &[Piece]) -> Vec<Segment> {
    let mut xs: Vec<f64> = Vec::with_capacity(4 * pieces.len());
    for p in pieces {
        xs.push(p.theta_min);
        xs.push(p.theta_max);
    }
    // Two pieces cross where (a_p - a_q) theta^2 = b_q - b_p: at most once for theta > 0.
    for (i, p) in pieces.iter().enumerate() {
        for q in &pieces[i + 1..] {
            let lo = p.theta_min.max(q.theta_min);
            let hi = p.theta_max.min(q.theta_max);
            if lo >= hi {
                continue;
            }
            let da = p.a - q.a;
            let db = q.b - p.b;
            if da != 0.0 {
                let r = db / da;
                if r > 0.0 {
                    let x = r.sqrt();
                    if x > lo && x < hi {
                        xs.push(x);
                    }
                }
            }
        }
    }
    xs.sort_by(f64::total_cmp);
    xs.dedup();
    let mut segs: Vec<Segment> = Vec::new();
    for w in xs.windows(2) {
        let (lo, hi) = (w[0], w[1]);
        let mid = 0.5 * (lo + hi);
        let mut best: Option<(f64, usize)> = None;
        for (i, p) in pieces.iter().enumerate() {
            if p.theta_min <= lo && p.theta_max >= hi {
                let c = p.cost(mid);
                if best.is_none_or(|(bc, _)| c < bc) {
                    best = Some((c, i));
                }
            }
        }
        if let Some((_, piece)) = best {
            match segs.last_mut() {
                Some(last) if last.piece == piece && last.hi == lo => last.hi = hi,
                _ => segs.push(Segment { lo, hi, piece }),
            }
        }
    }
    // A piece of a single arrival time (flyable at one speed only) covers no gap.
    for (i, p) in pieces.iter().enumerate() {
        if p.theta_min == p.theta_max {
            segs.push(Segment {
                lo: p.theta_min,
                hi: p.theta_min,
                piece: i,
            });
        }
    }
    segs.sort_by(|x, y| x.lo.total_cmp(&y.lo).then(x.hi.total_cmp(&y.hi)));
    segs
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn piece(lo: f64, hi: f64, a: f64, b: f64) -> Piece {
        Piece {
            theta_min: lo,
            theta_max: hi,
            a,
            b,
        }
    }

    /// The envelope evaluated through its segments.
    fn via_envelope(cf: &CoordinationFunction, x: f64) -> Option<f64> {
        cf.envelope()
            .iter()
            .filter(|s| s.lo <= x && x <= s.hi)
            .map(|s| cf.pieces()[s.piece].cost(x))
            .min_by(f64::total_cmp)
    }

    #[test]
    fn piece_from_path_matches_the_cost_formula() {
        let w = CostWeights {
            kappa: 0.3,
            c_threat: 2e9,
            c_fuel: 1e-4,
        };
        let (len, exp) = (6000.0, 3e-7);
        let p = Piece::for_path(len, exp, 18.0, 30.0, &w).unwrap();
        for v in [18.0, 22.5, 30.0] {
            let theta = len / v;
            let direct = w.cost(len, exp, v);
            assert!((p.cost(theta) - direct).abs() < 1e-12 * direct);
        }
        assert_eq!(p.theta_min, 200.0);
        assert!(Piece::for_path(len, exp, 25.0, 20.0, &w).is_none());
    }

    #[test]
    fn envelope_switches_where_pieces_cross() {
        // Increasing piece vs decreasing piece on the same range: they cross at theta = 2.
        let cf =
            CoordinationFunction::new(vec![piece(1.0, 4.0, 1.0, 0.0), piece(1.0, 4.0, 0.0, 4.0)])
                .unwrap();
        let segs = cf.envelope();
        assert_eq!(segs.len(), 2);
        assert_eq!((segs[0].piece, segs[0].hi), (0, 2.0));
        assert_eq!((segs[1].piece, segs[1].lo), (1, 2.0));
        assert_eq!(cf.pseudo_inverse(1.5), Some(0));
        assert_eq!(cf.pseudo_inverse(3.0), Some(1));
        assert_eq!(cf.domain(), vec![(1.0, 4.0)]);
    }

    #[test]
    fn gaps_and_point_pieces() {
        let cf = CoordinationFunction::new(vec![
            piece(1.0, 2.0, 1.0, 0.0),
            piece(3.0, 3.0, 0.1, 0.0),
            piece(5.0, 6.0, 1.0, 0.0),
        ])
        .unwrap();
        assert_eq!(cf.eval(2.5), None);
        assert_eq!(cf.eval(3.0), Some((0.30000000000000004, 1)));
        assert_eq!(cf.domain(), vec![(1.0, 2.0), (3.0, 3.0), (5.0, 6.0)]);
        assert_eq!(via_envelope(&cf, 3.0), Some(0.30000000000000004));
    }

    #[test]
    fn bad_pieces_are_refused() {
        for p in [
            piece(f64::NAN, 1.0, 0.0, 0.0),
            piece(0.0, 1.0, 0.0, 0.0),
            piece(2.0, 1.0, 0.0, 0.0),
            piece(1.0, 2.0, -1.0, 0.0),
            piece(1.0, f64::INFINITY, 0.0, 0.0),
        ] {
            assert!(CoordinationFunction::new(vec![p]).is_err(), "{p:?}");
        }
    }

    proptest! {
        /// The envelope's segments give the same value as the minimum over all pieces.
        #[test]
        fn envelope_equals_pointwise_minimum(
            raw in prop::collection::vec((1.0..100.0f64, 0.0..50.0f64, 0.0..3.0f64, 0.0..3000.0f64), 1..12),
            probes in prop::collection::vec(0.5..160.0f64, 50),
        ) {
            let pieces: Vec<Piece> = raw.iter().map(|&(lo, w, a, b)| piece(lo, lo + w, a, b)).collect();
            let cf = CoordinationFunction::new(pieces.clone()).unwrap();
            for &x in probes.iter().chain(pieces.iter().flat_map(|p| [p.theta_min, p.theta_max]).collect::<Vec<_>>().iter()) {
                let direct = cf.eval(x).map(|(c, _)| c);
                let env = via_envelope(&cf, x);
                match (direct, env) {
                    (None, None) => {}
                    (Some(d), Some(e)) => prop_assert!((d - e).abs() <= 1e-12 * d.abs().max(1.0), "x {x}: {d} vs {e}"),
                    other => prop_assert!(false, "x {x}: {other:?}"),
                }
            }
        }
    }
}
