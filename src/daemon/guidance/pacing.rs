//! Pacing: where on its smoothed path the aircraft is, and the one airspeed that brings it to
//! the path's end at the planned time in the estimated wind.
//!
//! Why not a reference point moving at the plan's ground speed: in wind a constant ground
//! speed needs the airspeed to swing by twice the wind in every turn (12 m/s in a U-turn in
//! 6 m/s of wind, within 18 s at 10 deg/s), faster than a real autopilot's energy controller
//! changes airspeed (ArduPlane's TECS slows by about 0.5 m/s^2). The aircraft then runs ahead
//! in every downwind turn, and a turn flown wide and cut short adds to it; near the end there
//! is no time left to take it back (3.3 s early on ArduPlane SITL in 6 m/s of wind). Pacing
//! asks for a constant airspeed instead, the one for which the rest of the path, leg by leg
//! with the wind on each heading, takes exactly the time left; the ground speed varies with
//! the heading as it naturally does, and what the aircraft gains or loses anywhere is spread
//! over the rest of the flight. Progress is measured from the nearest point of the path, so a
//! turn cut short is distance really saved. Pure and exact on the primitives (lines and arcs).

use cotiming_core::dts::{Path, Prim};
use cotiming_core::geom::{V2, cross, unit, wrap_pi};

/// Arcs are cut into pieces of at most this turn for the time-to-go integral (rad): the
/// midpoint rule then errs by under 1e-4 of the time.
const PIECE_TURN: f64 = 0.05;
/// Bisection steps for the airspeed (the bracket shrinks to 1e-9 of itself).
const BISECTIONS: usize = 30;

/// One piece of the path for the time-to-go integral: where it ends (arc length, m), its
/// length and its direction (the heading at its middle).
#[derive(Debug, Clone, Copy, PartialEq)]
struct Piece {
    s_end: f64,
    ds: f64,
    dir: V2,
}

/// The nearest point of the path to the aircraft.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Projection {
    /// Arc length from the path's start (m).
    pub s: f64,
    pub pos: V2,
    /// Path heading there (rad).
    pub heading: f64,
    /// Path curvature there (1/m, positive turning right).
    pub curvature: f64,
}

/// A path prepared for pacing.
#[derive(Debug, Clone, PartialEq)]
pub struct Pacing {
    prims: Vec<Prim>,
    /// Arc length at the start of each primitive.
    cum: Vec<f64>,
    pieces: Vec<Piece>,
    length: f64,
    /// The plan's time for the whole path (s) and its ground speed (m/s).
    duration: f64,
    speed: f64,
}

/// Ground speed along `dir` (a unit vector) at true airspeed `va` in `wind`: the air vector
/// crabs so the ground track is `dir`. `None` when the wind across is stronger than the
/// airspeed or the track cannot be made good forwards.
pub fn ground_speed(dir: V2, va: f64, wind: V2) -> Option<f64> {
    let side = cross(dir, wind);
    let sq = va * va - side * side;
    if sq < 0.0 {
        return None;
    }
    let g = dir.dot(&wind) + sq.sqrt();
    (g > 0.5).then_some(g)
}

impl Pacing {
    pub fn new(path: &Path) -> Pacing {
        let prims = path.prims().to_vec();
        let mut cum = Vec::with_capacity(prims.len());
        let mut pieces = Vec::new();
        let mut s = 0.0;
        for p in &prims {
            cum.push(s);
            let n = ((p.curvature * p.length).abs() / PIECE_TURN)
                .ceil()
                .max(1.0) as usize;
            let ds = p.length / n as f64;
            for i in 0..n {
                let mid = p.heading_at((i as f64 + 0.5) * ds);
                pieces.push(Piece {
                    s_end: s + (i as f64 + 1.0) * ds,
                    ds,
                    dir: unit(mid),
                });
            }
            s += p.length;
        }
        Pacing {
            prims,
            cum,
            pieces,
            length: s,
            duration: path.duration(),
            speed: path.speed(),
        }
    }

    pub fn length(&self) -> f64 {
        self.length
    }

    pub fn duration(&self) -> f64 {
        self.duration
    }

    /// The plan's ground speed (m/s).
    pub fn speed(&self) -> f64 {
        self.speed
    }

    /// The nearest point to `p` among arc lengths in `[lo, hi]` (exact on lines and arcs).
    pub fn project(&self, p: V2, lo: f64, hi: f64) -> Projection {
        let (lo, hi) = (lo.max(0.0), hi.min(self.length).max(lo.max(0.0)));
        let mut best: Option<(f64, Projection)> = None;
        for (i, prim) in self.prims.iter().enumerate() {
            let c0 = self.cum[i];
            let (a, b) = ((lo - c0).max(0.0), (hi - c0).min(prim.length));
            if a > b {
                continue;
            }
            let mut consider = |s: f64| {
                let q = prim.at(s);
                let d = (q - p).norm_squared();
                if best.as_ref().is_none_or(|(bd, _)| d < *bd) {
                    best = Some((
                        d,
                        Projection {
                            s: c0 + s,
                            pos: q,
                            heading: wrap_pi(prim.heading_at(s)),
                            curvature: prim.curvature,
                        },
                    ));
                }
            };
            consider(a);
            consider(b);
            let k = prim.curvature;
            if k == 0.0 {
                consider((p - prim.start).dot(&unit(prim.heading)).clamp(a, b));
            } else {
                // On an arc the radius to the nearest point points at `p`: the angle from
                // the centre, unwrapped about the middle of the range.
                let centre = prim.start + unit(prim.heading + std::f64::consts::FRAC_PI_2) / k;
                let angle = |v: V2| v.y.atan2(v.x);
                let phi0 = angle(prim.start - centre);
                let m = 0.5 * (a + b);
                let s = m + wrap_pi(angle(p - centre) - phi0 - k * m) / k;
                if s.is_finite() {
                    consider(s.clamp(a, b));
                }
            }
        }
        best.map(|(_, pr)| pr).unwrap_or(Projection {
            s: 0.0,
            pos: p,
            heading: 0.0,
            curvature: 0.0,
        })
    }

    /// The path's heading at arc length `s` (clamped to the path; rad).
    pub fn heading_at(&self, s: f64) -> f64 {
        let s = s.clamp(0.0, self.length);
        let i = self.cum.partition_point(|&c| c <= s).saturating_sub(1);
        match self.prims.get(i) {
            Some(p) => wrap_pi(p.heading_at((s - self.cum[i]).min(p.length))),
            None => 0.0,
        }
    }

    /// Time (s) from arc length `s` to the end at true airspeed `va` in `wind`; infinite when
    /// some heading cannot be made good.
    pub fn time_to_go(&self, s: f64, va: f64, wind: V2) -> f64 {
        let s = s.clamp(0.0, self.length);
        let first = self.pieces.partition_point(|p| p.s_end <= s);
        let mut t = 0.0;
        for (j, p) in self.pieces[first..].iter().enumerate() {
            let ds = if j == 0 { p.s_end - s } else { p.ds };
            match ground_speed(p.dir, va, wind) {
                Some(g) => t += ds / g,
                None => return f64::INFINITY,
            }
        }
        t
    }

    /// The constant true airspeed within `[lo, hi]` that flies from `s` to the end in `t`
    /// seconds: the fastest when even it is late, the slowest when even it is early.
    pub fn airspeed_for(&self, s: f64, t: f64, wind: V2, lo: f64, hi: f64) -> f64 {
        if !(lo.is_finite() && hi.is_finite() && lo <= hi && t.is_finite()) {
            return hi;
        }
        if t <= 0.0 || self.time_to_go(s, hi, wind) >= t {
            return hi;
        }
        if self.time_to_go(s, lo, wind) <= t {
            return lo;
        }
        let (mut a, mut b) = (lo, hi);
        for _ in 0..BISECTIONS {
            let m = 0.5 * (a + b);
            if self.time_to_go(s, m, wind) > t {
                a = m;
            } else {
                b = m;
            }
        }
        0.5 * (a + b)
    }

    /// Seconds ahead of the plan at arc length `s`, `tau` seconds into it: the time left
    /// minus the time the rest takes at the airspeed that flies the whole path in its planned
    /// time (in still air exactly `(s - speed tau) / speed`).
    pub fn ahead(&self, s: f64, tau: f64, wind: V2, lo: f64, hi: f64) -> f64 {
        let v0 = self.airspeed_for(0.0, self.duration, wind, lo, hi);
        let rest = self.time_to_go(s, v0, wind);
        if rest.is_finite() {
            (self.duration - tau) - rest
        } else {
            (s - self.speed * tau) / self.speed
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use cotiming_core::dts::Route;
    use proptest::prelude::*;

    fn path() -> Path {
        Route::new(&[
            V2::new(0.0, 0.0),
            V2::new(1000.0, 0.0),
            V2::new(1000.0, 1000.0),
            V2::new(0.0, 400.0),
        ])
        .unwrap()
        .smooth(20.0, 10f64.to_radians())
        .unwrap()
    }

    #[test]
    fn still_air_time_to_go_is_distance_over_speed() {
        let p = path();
        let pc = Pacing::new(&p);
        assert!((pc.length() - p.length()).abs() < 1e-9);
        for s in [0.0, 10.0, 700.0, 1500.0, p.length()] {
            let t = pc.time_to_go(s, 20.0, V2::zeros());
            assert!((t - (p.length() - s) / 20.0).abs() < 1e-9, "{s}: {t}");
        }
        // The airspeed for the plan's own time is the plan's speed, and on schedule is 0 ahead.
        let va = pc.airspeed_for(0.0, p.duration(), V2::zeros(), 10.0, 30.0);
        assert!((va - 20.0).abs() < 1e-6, "{va}");
        let a = pc.ahead(500.0, 500.0 / 20.0 - 2.0, V2::zeros(), 10.0, 30.0);
        assert!((a - 2.0).abs() < 1e-6, "{a}");
    }

    /// Against a fine numerical integral of 1/ground speed along the sampled path.
    #[test]
    fn time_to_go_in_wind_matches_quadrature() {
        let p = path();
        let pc = Pacing::new(&p);
        let wind = V2::new(-4.0, 5.0);
        let n = 200_000;
        let ds = p.length() / n as f64;
        let mut t = 0.0;
        for i in 0..n {
            let r = p.sample((i as f64 + 0.5) * ds / p.speed());
            t += ds / ground_speed(unit(r.heading), 22.0, wind).unwrap();
        }
        let got = pc.time_to_go(0.0, 22.0, wind);
        assert!((got - t).abs() < 1e-4 * t, "{got} vs {t}");
        // Wind costs time on a path that comes back on itself.
        assert!(got > p.length() / 22.0);
        // Too little airspeed for the crosswind: cannot be flown.
        assert_eq!(pc.time_to_go(0.0, 4.0, V2::new(0.0, 6.0)), f64::INFINITY);
    }

    #[test]
    fn airspeed_saturates_and_inverts_time_to_go() {
        let pc = Pacing::new(&path());
        let wind = V2::new(3.0, -2.0);
        let t = pc.time_to_go(300.0, 19.0, wind);
        let va = pc.airspeed_for(300.0, t, wind, 12.0, 28.0);
        assert!((va - 19.0).abs() < 1e-6, "{va}");
        assert_eq!(pc.airspeed_for(300.0, 1.0, wind, 12.0, 28.0), 28.0);
        assert_eq!(pc.airspeed_for(300.0, 1e6, wind, 12.0, 28.0), 12.0);
        assert_eq!(pc.airspeed_for(300.0, f64::NAN, wind, 12.0, 28.0), 28.0);
    }

    proptest! {
        /// The projection is the nearest of dense samples (to a millimetre), within its range.
        #[test]
        fn projection_is_nearest(x in -300.0..1300.0f64, y in -300.0..1300.0f64,
                                 lo in 0.0..2500.0f64, span in 0.0..2500.0f64) {
            let p = path();
            let pc = Pacing::new(&p);
            let q = V2::new(x, y);
            let hi = (lo + span).min(p.length());
            let lo = lo.min(hi);
            let pr = pc.project(q, lo, hi);
            prop_assert!(pr.s >= lo - 1e-9 && pr.s <= hi + 1e-9);
            let r = p.sample(pr.s / p.speed());
            prop_assert!((r.pos - pr.pos).norm() < 1e-6);
            prop_assert!(wrap_pi(r.heading - pr.heading).abs() < 1e-9);
            prop_assert!(wrap_pi(r.heading - pc.heading_at(pr.s)).abs() < 1e-9);
            let d = (pr.pos - q).norm();
            let n = 4000;
            for i in 0..=n {
                let s = lo + (hi - lo) * i as f64 / n as f64;
                let o = p.sample(s / p.speed()).pos;
                prop_assert!(d <= (o - q).norm() + 1e-3, "s {} is nearer than {}", s, pr.s);
            }
        }
    }
}
