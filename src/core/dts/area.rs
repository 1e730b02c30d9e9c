//! Keeping the smoothed path inside the operating area, proven as keep-outs are proven: from
//! the exact extent of each arc, not from samples.
//!
//! The legs lie between waypoints inside the (convex) area, so only the corner manoeuvres and
//! the entry turn can leave it. A manoeuvre's shape scales with its radius about its waypoint
//! `w`: at radius `rho` it is `w + rho S` for a fixed shape `S` per corner, so its bounding box
//! is `w + rho box(S)` and the largest radius that keeps it in a rectangle follows side by side,
//! exactly; every smaller radius (every lower speed) stays in too, the area being convex and
//! holding `w`.

use super::{Prim, Route, corner_prims};
use crate::geom::{Rect, V2};

impl Prim {
    /// The exact bounding box of the primitive: its ends and, on an arc, the points where its
    /// heading is a multiple of 90 degrees (the extremes north, east, south and west).
    pub fn bounds(&self) -> Rect {
        let (a, b) = (self.start, self.end());
        let mut r = Rect {
            min: a.inf(&b),
            max: a.sup(&b),
        };
        let k = self.curvature;
        if k != 0.0 && self.length > 0.0 {
            let quarter = std::f64::consts::FRAC_PI_2;
            let (h0, h1) = (self.heading, self.heading + k * self.length);
            let (lo, hi) = (h0.min(h1), h0.max(h1));
            let mut m = (lo / quarter).ceil();
            while m * quarter <= hi {
                let s = ((m * quarter - h0) / k).clamp(0.0, self.length);
                let p = self.at(s);
                r.min = r.min.inf(&p);
                r.max = r.max.sup(&p);
                m += 1.0;
            }
        }
        r
    }
}

/// The largest `rho` with `w + rho shape` inside `area` (`INFINITY` if the shape never leaves
/// it; negative if `w` itself is outside).
fn largest_radius(w: V2, shape: Rect, area: &Rect) -> f64 {
    let mut rho = f64::INFINITY;
    for (lo, hi, wc, smin, smax) in [
        (area.min.x, area.max.x, w.x, shape.min.x, shape.max.x),
        (area.min.y, area.max.y, w.y, shape.min.y, shape.max.y),
    ] {
        if wc < lo || wc > hi {
            return -1.0;
        }
        if smax > 0.0 {
            rho = rho.min((hi - wc) / smax);
        }
        if smin < 0.0 {
            rho = rho.min((wc - lo) / -smin);
        }
    }
    rho
}

impl Route {
    /// The highest speed at which the smoothed route stays inside `area`: `f64::INFINITY` when
    /// no speed takes it out, below zero when its entry turn, a fixed-radius corner or a
    /// waypoint is outside already.
    pub fn area_speed(&self, area: &Rect, turn_rate: f64) -> f64 {
        if let Some(a) = &self.entry {
            let b = a.prim().bounds();
            if !(area.contains(b.min) && area.contains(b.max)) {
                return -1.0;
            }
        }
        if !self.waypoints.iter().all(|&p| area.contains(p)) {
            return -1.0;
        }
        let corners = self.corners();
        let legs: Vec<(V2, f64)> = self.legs().collect();
        let mut vmax = f64::INFINITY;
        for j in 1..self.waypoints.len() - 1 {
            let (alpha, reach) = corners[j - 1];
            if reach == 0.0 {
                continue;
            }
            let shape = corner_prims(V2::zeros(), legs[j - 1].0, alpha, reach, 1.0)
                .iter()
                .map(Prim::bounds)
                .reduce(|a, b| Rect {
                    min: a.min.inf(&b.min),
                    max: a.max.sup(&b.max),
                });
            let Some(shape) = shape else { continue };
            let rho = largest_radius(self.waypoints[j], shape, area);
            match self.fixed_radius[j] {
                Some(r) if r > rho => return -1.0,
                Some(_) => {}
                None => vmax = vmax.min(rho * turn_rate),
            }
        }
        vmax
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    /// The box of many samples, for comparison.
    fn sampled(p: &Prim) -> Rect {
        Rect::bounding((0..=20_000).map(|i| p.at(p.length * i as f64 / 20_000.0))).unwrap()
    }

    proptest! {
        #[test]
        fn arc_bounds_are_exact(h in -7.0f64..7.0, k in -0.1f64..0.1, len in 0.0f64..300.0) {
            let p = Prim { start: V2::new(10.0, -5.0), heading: h, length: len, curvature: k };
            let (b, s) = (p.bounds(), sampled(&p));
            // The samples are inside the box and reach it (to the sampling's chord error).
            let tol = 1e-9 + (len / 2e4).powi(2) * k.abs() / 8.0;
            prop_assert!(b.grow(1e-9).contains(s.min) && b.grow(1e-9).contains(s.max));
            prop_assert!((b.min - s.min).abs().max() <= tol && (b.max - s.max).abs().max() <= tol,
                "{b:?} vs {s:?}");
        }

        /// At the speed `area_speed` gives, and below it, the smoothed route is inside the
        /// area; a little above it, it is not.
        #[test]
        fn area_speed_is_the_highest_speed_inside(
            e in 5.0f64..300.0, turn in 0.3f64..3.1, left in any::<bool>()
        ) {
            // A leg east past a point `e` from the north (right turn) or south (left turn)
            // edge, where the corner swings out, then the turn.
            let w = V2::new(1000.0, 1000.0);
            let (area, a) = if left {
                (Rect { min: V2::new(1000.0 - e, 0.0), max: V2::new(3000.0, 2000.0) }, -turn)
            } else {
                (Rect { min: V2::new(-1000.0, 0.0), max: V2::new(1000.0 + e, 2000.0) }, turn)
            };
            let out = w + crate::geom::unit(std::f64::consts::FRAC_PI_2 + a) * 900.0;
            let r = Route::new(&[V2::new(1000.0, 100.0), w, out]).unwrap();
            let c = 0.2;
            let v = r.area_speed(&area, c);
            let inside = |v: f64| {
                let path = r.smooth(v, c).unwrap();
                path.prims().iter().all(|p| {
                    let b = p.bounds();
                    area.grow(1e-6).contains(b.min) && area.grow(1e-6).contains(b.max)
                })
            };
            let fits = r.max_speed(c);
            prop_assume!(v > 0.0 && v.is_finite() && 1.01 * v < fits);
            prop_assert!(inside(v) && inside(0.5 * v));
            prop_assert!(!inside(v * 1.01), "v {v}");
        }
    }

    #[test]
    fn an_entry_turn_or_waypoint_outside_rules_the_route_out() {
        let area = Rect {
            min: V2::new(0.0, 0.0),
            max: V2::new(1000.0, 1000.0),
        };
        let r = Route::new(&[V2::new(500.0, 500.0), V2::new(500.0, 1200.0)]).unwrap();
        assert!(r.area_speed(&area, 0.2) < 0.0);
        let arc = super::super::EntryArc::toward(
            V2::new(500.0, 950.0),
            1.0,
            V2::new(500.0, 100.0),
            100.0,
            1.0,
        )
        .unwrap();
        let r = Route::with_entry_arc(arc, &[V2::new(500.0, 100.0)]).unwrap();
        assert!(r.area_speed(&area, 0.2) < 0.0);
        let r = Route::new(&[V2::new(500.0, 500.0), V2::new(500.0, 900.0)]).unwrap();
        assert_eq!(r.area_speed(&area, 0.2), f64::INFINITY);
    }
}
