//! Dynamic Trajectory Smoother: a waypoint path at speed `v` becomes a flyable trajectory of
//! the unicycle `n' = v cos psi, e' = v sin psi, psi' = u, |u| <= c` with the same length, so the
//! arrival time the Coordination Manager chose still holds.
//!
//! A fillet inside a corner is shorter than the corner; the length-matching manoeuvre swings
//! out instead ([design](crate::design), section 2): a reverse arc of angle `beta`, the main arc
//! `alpha + 2 beta`, a reverse arc `beta`, all of radius `R`. It starts `l = R (alpha + 4 beta) / 2`
//! before the waypoint and ends `l` after it, and its length is exactly `2 l`. `beta` is the
//! single root of the scale-free
//!
//! ```text
//! g(beta) = 4 sin(beta + alpha/2) - 2 sin(alpha/2) - (alpha + 4 beta) cos(alpha/2)
//! ```
//!
//! Corners use `R = v / c` (the tightest turn at that speed); a corner needs `l` of each leg,
//! so a path is flyable only up to the speed at which neighbouring corners meet on the legs
//! between them: [`Route::max_speed`] tells the coordination function which speeds to offer.
//!
//! The aircraft's heading at the start is met by an entry turn (`entry`): an arc of fixed
//! radius, right or left, that leaves the start on its heading and ends pointing at the first
//! waypoint; or, when that waypoint is inside both turn circles, an entry point `A` ahead on
//! the heading where the length-matching manoeuvre turns onto the path. The radius is the
//! caller's (`v_max / c` keeps it flyable at every speed, so the route's geometry and length do
//! not depend on the speed flown).

use std::f64::consts::PI;

use crate::geom::{V2, cross, heading_of, polyline_length, turn_angle, unit, wrap_pi, x_minus_sin};

mod area;
mod entry;
mod path;
pub use entry::{EntryArc, entry_point};
pub use path::{Generator, Path, Prim, Reference, continuity_error};

/// Heading changes below this (rad) are flown straight through.
pub const STRAIGHT: f64 = 1e-9;

#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum DtsError {
    #[error("a route needs at least two distinct waypoints")]
    TooShort,
    #[error("waypoint {0} is not finite")]
    NotFinite(usize),
    #[error("speed {speed} m/s or turn rate {turn_rate} rad/s is not positive and finite")]
    BadLimits { speed: f64, turn_rate: f64 },
    #[error("leg {leg} is {available:.3} m but its corners need {needed:.3} m at {speed:.2} m/s")]
    LegTooShort {
        leg: usize,
        needed: f64,
        available: f64,
        speed: f64,
    },
    #[error("stored path: {0}")]
    BadStoredPath(&'static str),
}

/// `sin x - x cos x` without cancellation.
fn sin_minus_x_cos(x: f64) -> f64 {
    if x.abs() < 0.5 {
        // sum over n >= 1 of (-1)^(n+1) 2n x^(2n+1) / (2n+1)!
        let x2 = x * x;
        let mut pow = x * x2; // x^(2n+1)
        let mut fact = 6.0; // (2n+1)!
        let mut sum = 0.0;
        for n in 1..=9 {
            let sign = if n % 2 == 1 { 1.0 } else { -1.0 };
            sum += sign * 2.0 * n as f64 * pow / fact;
            pow *= x2;
            fact *= (2 * n + 2) as f64 * (2 * n + 3) as f64;
        }
        sum
    } else {
        x.sin() - x * x.cos()
    }
}

/// `g(beta)` written as three terms that do not cancel each other's digits for small angles.
fn g(alpha: f64, beta: f64) -> f64 {
    let x = 0.5 * alpha;
    let sh = (0.5 * beta).sin();
    -4.0 * x.cos() * x_minus_sin(beta) - 8.0 * x.sin() * sh * sh + 2.0 * sin_minus_x_cos(x)
}

fn g_prime(alpha: f64, beta: f64) -> f64 {
    let x = 0.5 * alpha;
    let sh = (0.5 * beta).sin();
    -8.0 * x.cos() * sh * sh - 4.0 * x.sin() * beta.sin()
}

/// The reverse-arc angle `beta` of the length-matching manoeuvre for a heading change of
/// `alpha` in (0, pi] (absolute value), by safeguarded Newton on the strictly decreasing `g`.
///
/// The planner asks for the same corners again and again (every walk through a vertex turns
/// there by the same angle, and each is tried with up to three entries): answers are kept in
/// a small per-thread table keyed by the angle's bits, so a repeat costs a lookup and gives
/// the same bits as solving again.
pub fn corner_beta(alpha: f64) -> f64 {
    const SLOTS: usize = 1024;
    thread_local! {
        static SOLVED: std::cell::RefCell<Vec<(u64, f64)>> =
            std::cell::RefCell::new(vec![(u64::MAX, 0.0); SLOTS]);
    }
    let alpha = alpha.abs().min(PI);
    let key = alpha.to_bits();
    let slot = (key.wrapping_mul(0x9E37_79B9_7F4A_7C15) >> 54) as usize % SLOTS;
    if let Some(b) = SOLVED.with(|t| {
        let e = t.borrow()[slot];
        (e.0 == key).then_some(e.1)
    }) {
        return b;
    }
    let b = solve_beta(alpha);
    SOLVED.with(|t| t.borrow_mut()[slot] = (key, b));
    b
}

/// [`corner_beta`] solved, for `alpha` in [0, pi].
fn solve_beta(alpha: f64) -> f64 {
    if alpha < STRAIGHT {
        return 0.0;
    }
    let c4 = (0.25 * alpha).cos();
    let mut hi = (c4 * c4).acos();
    let mut lo = 0.0;
    // Small-angle solution of alpha^3/12 = alpha beta^2 + 2 beta^3 / 3 is beta ~ 0.26604 alpha.
    let mut b = (0.26604 * alpha).clamp(lo, hi);
    for _ in 0..100 {
        let gv = g(alpha, b);
        if gv > 0.0 {
            lo = b;
        } else if gv < 0.0 {
            hi = b;
        } else {
            return b;
        }
        let d = g_prime(alpha, b);
        let mut nb = if d < 0.0 { b - gv / d } else { f64::NAN };
        if !(nb > lo && nb < hi) {
            nb = 0.5 * (lo + hi);
        }
        if (nb - b).abs() <= 4.0 * f64::EPSILON * b.max(f64::MIN_POSITIVE) || hi - lo <= 0.0 {
            return nb;
        }
        b = nb;
    }
    b
}

/// How much of each adjacent leg a corner of heading change `alpha` takes, per metre of radius:
/// `(alpha + 4 beta) / 2`.
pub fn corner_reach(alpha: f64) -> f64 {
    let a = alpha.abs().min(PI);
    if a < STRAIGHT {
        0.0
    } else {
        0.5 * (a + 4.0 * corner_beta(a))
    }
}

/// A waypoint path as the smoother sees it: the waypoints and, per corner, either a fixed turn
/// radius or "the tightest at the speed flown" (`v / c`).
#[derive(Debug, Clone, PartialEq)]
pub struct Route {
    /// The entry turn the route begins with; the waypoints then start at its end, on the
    /// first leg's heading (no corner there).
    entry: Option<EntryArc>,
    waypoints: Vec<V2>,
    /// Per waypoint (only interior ones matter): `Some(R)` fixed radius, `None` for `v / c`.
    fixed_radius: Vec<Option<f64>>,
}

impl Route {
    /// A route through the waypoints, consecutive duplicates removed.
    pub fn new(waypoints: &[V2]) -> Result<Route, DtsError> {
        let mut pts: Vec<V2> = Vec::with_capacity(waypoints.len());
        for (i, &p) in waypoints.iter().enumerate() {
            if !(p.x.is_finite() && p.y.is_finite()) {
                return Err(DtsError::NotFinite(i));
            }
            if pts.last() != Some(&p) {
                pts.push(p);
            }
        }
        if pts.len() < 2 {
            return Err(DtsError::TooShort);
        }
        let n = pts.len();
        Ok(Route {
            entry: None,
            waypoints: pts,
            fixed_radius: vec![None; n],
        })
    }

    /// A route from `start`, flying `heading` now, through `rest`: when the first leg does not
    /// point along the heading, an entry waypoint is put ahead on the heading so that a
    /// length-matching turn of radius `entry_radius` there joins the path.
    pub fn with_entry(
        start: V2,
        heading: f64,
        rest: &[V2],
        entry_radius: f64,
    ) -> Result<Route, DtsError> {
        let first = *rest
            .iter()
            .find(|&&p| p != start)
            .ok_or(DtsError::TooShort)?;
        let entry = entry_point(start, heading, first, entry_radius)?;
        Route::with_entry_point(start, entry.map(|p| (p, entry_radius)), rest)
    }

    /// `with_entry` with the entry point already known (see [`entry_point`]).
    pub fn with_entry_point(
        start: V2,
        entry: Option<(V2, f64)>,
        rest: &[V2],
    ) -> Result<Route, DtsError> {
        let mut pts = vec![start];
        pts.extend_from_slice(rest);
        let mut route = Route::new(&pts)?;
        if let Some((p, radius)) = entry {
            if p != start && p != route.waypoints[1] {
                route.waypoints.insert(1, p);
                route.fixed_radius.insert(1, Some(radius));
            }
        }
        Ok(route)
    }

    /// A route that begins with the entry turn `arc` and then flies straight through `rest`
    /// (whose first point the turn must end pointing at, see [`EntryArc::toward`]).
    pub fn with_entry_arc(arc: EntryArc, rest: &[V2]) -> Result<Route, DtsError> {
        let mut pts = vec![arc.end()];
        pts.extend_from_slice(rest);
        let mut route = Route::new(&pts)?;
        route.entry = Some(arc);
        Ok(route)
    }

    /// The waypoints of the straight legs and corners: from the start, or from the end of the
    /// entry turn when the route has one ([`Route::entry_arc`]).
    pub fn waypoints(&self) -> &[V2] {
        &self.waypoints
    }

    pub fn entry_arc(&self) -> Option<&EntryArc> {
        self.entry.as_ref()
    }

    /// Where the route begins (the aircraft's position when it was planned).
    pub fn start(&self) -> V2 {
        self.entry.map_or(self.waypoints[0], |a| a.start)
    }

    /// The route as a polyline for display: the entry turn in steps of at most 5 degrees,
    /// then the waypoints.
    pub fn outline(&self) -> Vec<V2> {
        let mut out = self
            .entry
            .map_or_else(Vec::new, |a| a.points(5f64.to_radians()));
        out.pop();
        out.extend_from_slice(&self.waypoints);
        out
    }

    /// Length flown: the entry turn, if any, and the waypoint legs (the smoother matches it).
    pub fn length(&self) -> f64 {
        self.entry.map_or(0.0, |a| a.length()) + polyline_length(&self.waypoints)
    }

    fn legs(&self) -> impl Iterator<Item = (V2, f64)> + '_ {
        self.waypoints.windows(2).map(|w| {
            let d = w[1] - w[0];
            let len = d.norm();
            (d / len, len)
        })
    }

    /// Per interior waypoint j (index j - 1): the signed heading change and the reach per metre.
    fn corners(&self) -> Vec<(f64, f64)> {
        let legs: Vec<(V2, f64)> = self.legs().collect();
        legs.windows(2)
            .map(|w| {
                let a = turn_angle(w[0].0, w[1].0);
                (a, corner_reach(a))
            })
            .collect()
    }

    /// What corner `j` (waypoint index) takes from each adjacent leg at `speed`.
    fn take(&self, j: usize, reach: f64, speed: f64, turn_rate: f64) -> f64 {
        match self.fixed_radius[j] {
            Some(r) => r * reach,
            None => speed / turn_rate * reach,
        }
    }

    /// The highest speed at which every leg holds its two corners (`f64::INFINITY` when no
    /// corner depends on speed; below zero when a fixed-radius corner does not fit at all).
    pub fn max_speed(&self, turn_rate: f64) -> f64 {
        let corners = self.corners();
        let legs: Vec<(V2, f64)> = self.legs().collect();
        let mut vmax = f64::INFINITY;
        for (i, &(_, len)) in legs.iter().enumerate() {
            // Corner at the leg's start is waypoint i (if interior), at its end waypoint i + 1.
            let mut fixed = 0.0;
            let mut per_speed = 0.0;
            for j in [i, i + 1] {
                if j == 0 || j == self.waypoints.len() - 1 {
                    continue;
                }
                let reach = corners[j - 1].1;
                match self.fixed_radius[j] {
                    Some(r) => fixed += r * reach,
                    None => per_speed += reach / turn_rate,
                }
            }
            let room = len - fixed;
            if room < -1e-9 * len {
                return -1.0;
            }
            if per_speed > 0.0 {
                vmax = vmax.min(room.max(0.0) / per_speed);
            }
        }
        vmax
    }

    /// The highest speed at which the smoothed route stays out of every keep-out disc
    /// `(centre, radius)`: `f64::INFINITY` when no corner depends on speed, below zero when a leg
    /// or a fixed-radius corner already enters one.
    ///
    /// Straights lie on the legs, so a leg that enters a disc rules the route out. A corner
    /// manoeuvre is as long as the corner it replaces (`2 l`, that is length matching), so none
    /// of it is farther than `2 l` from its waypoint: far discs are dismissed by that bound.
    /// Near ones are checked on the manoeuvre itself. Its shape scales with the radius about the
    /// waypoint, so every manoeuvre up to radius `R` lies in the fan of segments from the
    /// waypoint to the manoeuvre at `R`; the fan is checked on samples (with the sampling
    /// distance added to the clearance), and the largest clear `R` found by bisection.
    pub fn keep_out_speed(&self, keep_out: &[(V2, f64)], turn_rate: f64) -> f64 {
        self.keep_out_speed_cached(keep_out, turn_rate, &mut KeepOutCache::default())
    }

    /// `keep_out_speed` with the verdict on each leg and corner remembered in `cache`, for a
    /// search that looks at thousands of walks sharing their legs and corners (the cache belongs
    /// to one keep-out set).
    pub fn keep_out_speed_cached(
        &self,
        keep_out: &[(V2, f64)],
        turn_rate: f64,
        cache: &mut KeepOutCache,
    ) -> f64 {
        if keep_out.is_empty() {
            return f64::INFINITY;
        }
        if let Some(arc) = &self.entry {
            if keep_out.iter().any(|&(h, r)| arc.distance(h) < r) {
                return -1.0;
            }
        }
        let bits = |p: V2| [p.x.to_bits(), p.y.to_bits()];
        for w in self.waypoints.windows(2) {
            let [ax, ay] = bits(w[0]);
            let [bx, by] = bits(w[1]);
            let key = [ax, ay, bx, by, u64::MAX, u64::MAX, u64::MAX];
            let blocked = *cache.entry(key).or_insert_with(|| {
                let hit = keep_out
                    .iter()
                    .any(|&(h, r)| crate::geom::point_segment_distance(h, w[0], w[1]) < r);
                if hit { 1.0 } else { 0.0 }
            });
            if blocked != 0.0 {
                return -1.0;
            }
        }
        let corners = self.corners();
        let legs: Vec<(V2, f64)> = self.legs().collect();
        let n = self.waypoints.len();
        let mut vmax = f64::INFINITY;
        for j in 1..n - 1 {
            let (alpha, reach) = corners[j - 1];
            if reach == 0.0 {
                continue;
            }
            let [px, py] = bits(self.waypoints[j - 1]);
            let [wx, wy] = bits(self.waypoints[j]);
            let [nx, ny] = bits(self.waypoints[j + 1]);
            let fixed = self.fixed_radius[j];
            let key = [px, py, wx, wy, nx, ny, fixed.map_or(u64::MAX, f64::to_bits)];
            // The largest clear radius of this corner (negative: a fixed radius that is not).
            let clear_radius = *cache.entry(key).or_insert_with(|| {
                corner_clear_radius(
                    self.waypoints[j],
                    legs[j - 1],
                    legs[j].1,
                    alpha,
                    reach,
                    fixed,
                    keep_out,
                )
            });
            match fixed {
                Some(_) if clear_radius < 0.0 => return -1.0,
                Some(_) => {}
                None => vmax = vmax.min(clear_radius * turn_rate),
            }
        }
        vmax
    }

    /// The smoothed trajectory flown at `speed` with turn-rate limit `turn_rate` (rad/s).
    pub fn smooth(&self, speed: f64, turn_rate: f64) -> Result<Path, DtsError> {
        if !(speed.is_finite() && speed > 0.0 && turn_rate.is_finite() && turn_rate > 0.0) {
            return Err(DtsError::BadLimits { speed, turn_rate });
        }
        let legs: Vec<(V2, f64)> = self.legs().collect();
        let corners = self.corners();
        let n = self.waypoints.len();
        // take[j]: length consumed on each side of waypoint j.
        let mut take = vec![0.0; n];
        for j in 1..n - 1 {
            take[j] = self.take(j, corners[j - 1].1, speed, turn_rate);
        }
        for (i, &(_, len)) in legs.iter().enumerate() {
            let needed = take[i] + take[i + 1];
            if needed > len * (1.0 + 1e-9) {
                return Err(DtsError::LegTooShort {
                    leg: i,
                    needed,
                    available: len,
                    speed,
                });
            }
        }
        let mut prims = Vec::with_capacity(4 * n + 1);
        prims.extend(self.entry.map(|a| a.prim()));
        for (i, &(u, len)) in legs.iter().enumerate() {
            let w = self.waypoints[i];
            if i > 0 && take[i] > 0.0 {
                let (alpha, reach) = corners[i - 1];
                prims.extend(corner_prims(
                    w,
                    legs[i - 1].0,
                    alpha,
                    reach,
                    take[i] / reach,
                ));
            }
            let straight = (len - take[i] - take[i + 1]).max(0.0);
            if straight > 0.0 {
                prims.push(Prim {
                    start: w + u * take[i],
                    heading: heading_of(u),
                    length: straight,
                    curvature: 0.0,
                });
            }
        }
        Ok(Path::new(prims, speed, turn_rate))
    }
}

/// Verdicts on legs and corners against one keep-out set (see `Route::keep_out_speed_cached`).
pub type KeepOutCache = std::collections::HashMap<[u64; 7], f64>;

/// The largest radius up to which the manoeuvre at waypoint `w` (entered along `leg_in`, left
/// on a leg of `len_out`) stays clear of the discs: `INFINITY` when clear at any radius the legs
/// allow; for a fixed radius, that radius or -1.
fn corner_clear_radius(
    w: V2,
    leg_in: (V2, f64),
    len_out: f64,
    alpha: f64,
    reach: f64,
    fixed: Option<f64>,
    keep_out: &[(V2, f64)],
) -> f64 {
    let u_in = leg_in.0;
    // The radius at which the corner would no longer fit its legs anyway.
    let r_fit = leg_in.1.min(len_out) / reach;
    let top = fixed.unwrap_or(r_fit);
    let near: Vec<(V2, f64)> = keep_out
        .iter()
        .copied()
        .filter(|&(h, r)| (h - w).norm() - r < 2.0 * reach * top)
        .collect();
    if near.is_empty() {
        return fixed.unwrap_or(f64::INFINITY);
    }
    let clear = |radius: f64| fan_clear(w, u_in, alpha, reach, radius, &near);
    if let Some(radius) = fixed {
        return if clear(radius) { radius } else { -1.0 };
    }
    if clear(r_fit) {
        return f64::INFINITY;
    }
    // The far-disc bound is a clear radius already; bisect above it (to 0.1%).
    let sure = near
        .iter()
        .map(|&(h, r)| ((h - w).norm() - r) / (2.0 * reach))
        .fold(f64::INFINITY, f64::min)
        .max(0.0);
    let (mut lo, mut hi) = (sure.min(r_fit), r_fit);
    while hi - lo > 1e-3 * r_fit {
        let mid = 0.5 * (lo + hi);
        if clear(mid) {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    lo
}

/// The three arcs of the length-matching manoeuvre of `radius` at waypoint `w`, entered along
/// `u_in` with signed heading change `alpha` (`reach` = `corner_reach(alpha)`).
fn corner_prims(w: V2, u_in: V2, alpha: f64, reach: f64, radius: f64) -> Vec<Prim> {
    let beta = corner_beta(alpha);
    let side = alpha.signum();
    let mut p = w - u_in * (reach * radius);
    let mut psi = heading_of(u_in);
    let mut out = Vec::with_capacity(3);
    for (curv, ang) in [
        (-side, beta),
        (side, alpha.abs() + 2.0 * beta),
        (-side, beta),
    ] {
        let prim = Prim {
            start: p,
            heading: psi,
            length: radius * ang,
            curvature: curv / radius,
        };
        p = prim.at(prim.length);
        psi += curv * ang;
        if prim.length > 0.0 {
            out.push(prim);
        }
    }
    out
}

/// Whether every manoeuvre of radius up to `radius` at this corner stays out of the discs:
/// the fan of segments from `w` to samples of the manoeuvre at `radius`, each sample at most
/// `ds` metres of arc from the next, must clear every disc by `ds` more than its radius.
fn fan_clear(w: V2, u_in: V2, alpha: f64, reach: f64, radius: f64, discs: &[(V2, f64)]) -> bool {
    if radius <= 0.0 {
        return true;
    }
    let ds = (0.02 * radius).max(0.05);
    for prim in corner_prims(w, u_in, alpha, reach, radius) {
        let k = (prim.length / ds).ceil().max(1.0) as usize;
        for i in 0..=k {
            let q = prim.at(prim.length * i as f64 / k as f64);
            for &(h, r) in discs {
                if crate::geom::point_segment_distance(h, w, q) < r + ds {
                    return false;
                }
            }
        }
    }
    true
}

/// Signed distance of `p` to the left (negative) or right (positive) of the line a->b.
pub fn side_of(a: V2, b: V2, p: V2) -> f64 {
    cross(b - a, p - a) / (b - a).norm()
}

#[cfg(test)]
mod tests;
