//! Dynamic Trajectory Smoother: a waypoint path at speed `v` becomes a flyable trajectory of
//! the unicycle `n' = v cos psi, e' = v sin psi, psi' = u, |u| <= c` with the same length, so the
//! arrival time the Coordination Manager chose still holds.
//!
//! A fillet inside a corner is shorter than the corner; the length-matching manoeuvre swings
//! out instead (DESIGN.md section 2): a reverse arc of angle `beta`, the main arc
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
//! The aircraft's heading at the start is a corner too: the route first flies along the
//! current heading to an entry point `A` and turns there onto the path with the same
//! manoeuvre, at a fixed radius chosen by the caller (`v_max / c` keeps it flyable at every
//! speed, so the route's geometry and length do not depend on the speed flown).

use std::f64::consts::PI;

use crate::geom::{V2, cross, heading_of, polyline_length, turn_angle, unit, wrap_pi, x_minus_sin};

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
pub fn corner_beta(alpha: f64) -> f64 {
    let alpha = alpha.abs().min(PI);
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

    pub fn waypoints(&self) -> &[V2] {
        &self.waypoints
    }

    pub fn length(&self) -> f64 {
        polyline_length(&self.waypoints)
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
        let mut prims = Vec::with_capacity(4 * n);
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

/// Where a UAV at `start` flying `heading` must turn, with a length-matching manoeuvre of
/// `radius`, to fly on towards `next`: the smallest `l >= 0` with `l = radius * reach(alpha(l))`,
/// `alpha(l)` being the heading change at `start + l * heading`. `None` when already on course.
pub fn entry_point(start: V2, heading: f64, next: V2, radius: f64) -> Result<Option<V2>, DtsError> {
    if !(radius.is_finite() && radius > 0.0 && heading.is_finite()) {
        return Err(DtsError::BadLimits {
            speed: radius,
            turn_rate: heading,
        });
    }
    if !(next.x.is_finite() && next.y.is_finite()) || next == start {
        return Err(DtsError::TooShort);
    }
    let h = unit(heading);
    let alpha_at = |l: f64| turn_angle(h, next - (start + h * l)).abs();
    if alpha_at(0.0) < STRAIGHT {
        return Ok(None);
    }
    // f(0) < 0, and f > 0 beyond radius * reach(pi). The first sign change on a coarse scan,
    // then bisection, finds the smallest root (f can cross more than once near `next`).
    let f = |l: f64| l - radius * corner_reach(alpha_at(l));
    let l_hi = radius * corner_reach(PI) * (1.0 + 1e-9) + 1e-9;
    let samples = 48;
    let mut a = 0.0;
    let mut b = l_hi;
    for i in 1..=samples {
        let l = l_hi * i as f64 / samples as f64;
        if f(l) >= 0.0 {
            b = l;
            break;
        }
        a = l;
    }
    for _ in 0..200 {
        let m = 0.5 * (a + b);
        if m <= a || m >= b {
            break;
        }
        if f(m) >= 0.0 {
            b = m;
        } else {
            a = m;
        }
    }
    Ok(Some(start + h * b))
}

/// One primitive of a smoothed path: a straight or an arc of constant curvature (1/m, positive
/// turning right, i.e. heading increasing).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Prim {
    pub start: V2,
    pub heading: f64,
    pub length: f64,
    pub curvature: f64,
}

impl Prim {
    /// Position after `s` metres along the primitive (exact).
    pub fn at(&self, s: f64) -> V2 {
        let k = self.curvature;
        if k == 0.0 {
            return self.start + unit(self.heading) * s;
        }
        // The chord: (2/k) sin(k s / 2) along the mid heading; no cancellation for small k s.
        let half = 0.5 * k * s;
        self.start + unit(self.heading + half) * (2.0 * half.sin() / k)
    }

    pub fn heading_at(&self, s: f64) -> f64 {
        self.heading + self.curvature * s
    }

    pub fn end(&self) -> V2 {
        self.at(self.length)
    }
}

/// The reference the tracker follows at one instant.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Reference {
    pub t: f64,
    pub pos: V2,
    /// Heading in (-pi, pi].
    pub heading: f64,
    pub speed: f64,
    /// Commanded turn rate `u` (rad/s), |u| <= c.
    pub turn_rate: f64,
    /// True once the trajectory's end (the target) has been passed.
    pub arrived: bool,
}

/// A smoothed path flown at constant speed: exact arcs, for sampling at any time.
#[derive(Debug, Clone, PartialEq)]
pub struct Path {
    prims: Vec<Prim>,
    /// Arc length at the start of each primitive.
    cum: Vec<f64>,
    length: f64,
    speed: f64,
    turn_rate: f64,
}

impl Path {
    fn new(prims: Vec<Prim>, speed: f64, turn_rate: f64) -> Path {
        let mut cum = Vec::with_capacity(prims.len());
        let mut s = 0.0;
        for p in &prims {
            cum.push(s);
            s += p.length;
        }
        Path {
            prims,
            cum,
            length: s,
            speed,
            turn_rate,
        }
    }

    pub fn prims(&self) -> &[Prim] {
        &self.prims
    }

    /// A path rebuilt from primitives stored earlier (a plan kept over a restart), checked:
    /// finite, each primitive starting where the last ended (1 mm), turns within the limit.
    pub fn from_prims(prims: Vec<Prim>, speed: f64, turn_rate: f64) -> Result<Path, DtsError> {
        if !(speed.is_finite() && speed > 0.0 && turn_rate.is_finite() && turn_rate > 0.0) {
            return Err(DtsError::BadLimits { speed, turn_rate });
        }
        if prims.is_empty() {
            return Err(DtsError::BadStoredPath("no primitives"));
        }
        for (i, p) in prims.iter().enumerate() {
            let all = [p.start.x, p.start.y, p.heading, p.length, p.curvature];
            if !all.iter().all(|x| x.is_finite()) || p.length <= 0.0 {
                return Err(DtsError::BadStoredPath(
                    "a primitive is not finite or not positive",
                ));
            }
            if p.curvature.abs() * speed > turn_rate * (1.0 + 1e-9) {
                return Err(DtsError::BadStoredPath(
                    "a turn is tighter than the turn-rate limit",
                ));
            }
            if i > 0 && (prims[i - 1].end() - p.start).norm() > 1e-3 {
                return Err(DtsError::BadStoredPath("primitives do not join"));
            }
        }
        Ok(Path::new(prims, speed, turn_rate))
    }

    pub fn turn_rate(&self) -> f64 {
        self.turn_rate
    }

    pub fn length(&self) -> f64 {
        self.length
    }

    pub fn speed(&self) -> f64 {
        self.speed
    }

    /// Time to fly it.
    pub fn duration(&self) -> f64 {
        self.length / self.speed
    }

    /// Exact state `t` seconds after the start (beyond the end: straight on, `arrived`).
    pub fn sample(&self, t: f64) -> Reference {
        let s = (self.speed * t).max(0.0);
        let arrived = s >= self.length;
        let i = match self.cum.binary_search_by(|c| c.total_cmp(&s)) {
            Ok(i) => i,
            Err(i) => i.saturating_sub(1),
        };
        let (pos, heading, u) = match self.prims.get(i) {
            Some(p) if !arrived => (
                p.at(s - self.cum[i]),
                p.heading_at(s - self.cum[i]),
                p.curvature * self.speed,
            ),
            _ => match self.prims.last() {
                Some(p) => {
                    let h = p.heading_at(p.length);
                    (p.end() + unit(h) * (s - self.length), h, 0.0)
                }
                None => (V2::zeros(), 0.0, 0.0),
            },
        };
        Reference {
            t,
            pos,
            heading: wrap_pi(heading),
            speed: self.speed,
            turn_rate: u,
            arrived,
        }
    }

    /// The real-time generator for this path, starting at time 0.
    pub fn generator(&self) -> Generator {
        let mut schedule = Vec::with_capacity(self.prims.len());
        let mut t = 0.0;
        for p in &self.prims {
            t += p.length / self.speed;
            schedule.push((t, p.curvature * self.speed));
        }
        let (pos, heading) = match self.prims.first() {
            Some(p) => (p.start, p.heading),
            None => (V2::zeros(), 0.0),
        };
        Generator {
            schedule,
            speed: self.speed,
            turn_rate: self.turn_rate,
            pos,
            heading,
            t: 0.0,
            idx: 0,
        }
    }
}

/// The DTS as the paper runs it: the unicycle integrated by RK4 in real time, the turn-rate
/// input switching at the primitive boundaries. Steps are split at the switches, so the input
/// is constant over every RK4 stage and the only error is RK4's (far below a millimetre).
#[derive(Debug, Clone)]
pub struct Generator {
    /// (end time, turn rate) of each primitive.
    schedule: Vec<(f64, f64)>,
    speed: f64,
    turn_rate: f64,
    pos: V2,
    heading: f64,
    t: f64,
    idx: usize,
}

impl Generator {
    /// The time at which the path ends (the target is reached).
    pub fn end_time(&self) -> f64 {
        self.schedule.last().map_or(0.0, |s| s.0)
    }

    fn u(&self) -> f64 {
        self.schedule.get(self.idx).map_or(0.0, |s| s.1)
    }

    pub fn reference(&self) -> Reference {
        Reference {
            t: self.t,
            pos: self.pos,
            heading: wrap_pi(self.heading),
            speed: self.speed,
            turn_rate: self.u(),
            arrived: self.idx >= self.schedule.len(),
        }
    }

    /// One RK4 step of length `h` with constant input `u`.
    #[inline]
    fn rk4(&mut self, h: f64, u: f64) {
        let v = self.speed;
        if u == 0.0 {
            self.pos += unit(self.heading) * (v * h);
        } else {
            let (s0, c0) = self.heading.sin_cos();
            let (s1, c1) = (self.heading + 0.5 * h * u).sin_cos();
            let (s2, c2) = (self.heading + h * u).sin_cos();
            let k = h * v / 6.0;
            self.pos += V2::new(c0 + 4.0 * c1 + c2, s0 + 4.0 * s1 + s2) * k;
            self.heading += h * u;
        }
    }

    /// Advances the reference by `dt` seconds and returns it.
    pub fn step(&mut self, dt: f64) -> Reference {
        let target = self.t + dt.max(0.0);
        while self.t < target {
            let (end, u) = match self.schedule.get(self.idx) {
                Some(&(end, u)) => (end, u),
                None => (f64::INFINITY, 0.0),
            };
            let h = (target.min(end) - self.t).max(0.0);
            self.rk4(h, u);
            self.t += h;
            if self.t >= end {
                self.t = end;
                self.idx += 1;
            }
            if h == 0.0 && self.t < end {
                break;
            }
        }
        self.t = target;
        self.reference()
    }

    /// The turn-rate limit this generator respects.
    pub fn turn_rate_limit(&self) -> f64 {
        self.turn_rate
    }
}

/// Whether the heading at the end of one primitive meets the next (a check for tests).
pub fn continuity_error(path: &Path) -> (f64, f64) {
    let mut dp: f64 = 0.0;
    let mut dh: f64 = 0.0;
    for w in path.prims().windows(2) {
        dp = dp.max((w[0].end() - w[1].start).norm());
        dh = dh.max(wrap_pi(w[0].heading_at(w[0].length) - w[1].heading).abs());
    }
    (dp, dh)
}

/// Signed distance of `p` to the left (negative) or right (positive) of the line a->b.
pub fn side_of(a: V2, b: V2, p: V2) -> f64 {
    cross(b - a, p - a) / (b - a).norm()
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    #[test]
    fn beta_solves_g_over_the_whole_range() {
        for i in 1..=2000 {
            let alpha = PI * i as f64 / 2000.0;
            let b = corner_beta(alpha);
            let c4 = (0.25 * alpha).cos();
            assert!(
                b > 0.0 && b <= (c4 * c4).acos() + 1e-15,
                "alpha {alpha} beta {b}"
            );
            // Residual against the textbook form, scaled by its terms.
            let x = 0.5 * alpha;
            let r = 4.0 * (b + x).sin() - 2.0 * x.sin() - (alpha + 4.0 * b) * x.cos();
            assert!(r.abs() < 1e-13, "alpha {alpha}: g = {r}");
        }
        // A reversal: beta = pi/3 exactly at the end of the interval.
        assert!((corner_beta(PI) - PI / 3.0).abs() < 1e-12);
        // Tiny angles: the small-angle ratio.
        assert!((corner_beta(1e-6) / 1e-6 - 0.266_044_443).abs() < 1e-6);
    }

    #[test]
    fn manoeuvre_closes_on_the_next_leg() {
        for &deg in &[1.0f64, 10.0, 45.0, 90.0, 135.0, 170.0, 179.9, 180.0] {
            for &side in &[1.0, -1.0] {
                let a = deg.to_radians() * side;
                let w = vec![
                    V2::new(0.0, 0.0),
                    V2::new(1000.0, 0.0),
                    V2::new(1000.0, 0.0) + unit(a) * 1000.0,
                ];
                let route = Route::new(&w).unwrap();
                let path = route.smooth(25.0, 0.35).unwrap();
                let (dp, dh) = continuity_error(&path);
                assert!(dp < 1e-9 && dh < 1e-12, "{deg} deg: gap {dp} m, {dh} rad");
                let rel = (path.length() - route.length()).abs() / route.length();
                assert!(
                    rel < 1e-12,
                    "{deg}: length {} vs {}",
                    path.length(),
                    route.length()
                );
                let end = path.prims().last().unwrap().end();
                assert!((end - w[2]).norm() < 1e-9);
                // The S-turn swings out: its first arc turns away from the corner.
                assert_eq!(path.prims()[1].curvature.signum(), -side);
            }
        }
    }

    #[test]
    fn short_legs_limit_the_speed() {
        // Two 90-degree corners 100 m apart: each takes R * reach(pi/2) of the middle leg.
        let w = [
            V2::new(0.0, 0.0),
            V2::new(1000.0, 0.0),
            V2::new(1000.0, 100.0),
            V2::new(0.0, 100.0),
        ];
        let route = Route::new(&w).unwrap();
        let c = 0.35;
        let vmax = route.max_speed(c);
        let expect = 100.0 * c / (2.0 * corner_reach(PI / 2.0));
        assert!((vmax - expect).abs() < 1e-9, "{vmax} vs {expect}");
        assert!(route.smooth(vmax * 0.999, c).is_ok());
        assert!(matches!(
            route.smooth(vmax * 1.01, c),
            Err(DtsError::LegTooShort { leg: 1, .. })
        ));
    }

    #[test]
    fn entry_turn_starts_on_the_heading() {
        // Flying north, next waypoint due east: turn right via an entry point ahead.
        let start = V2::new(0.0, 0.0);
        let rest = [V2::new(0.0, 2000.0), V2::new(3000.0, 3000.0)];
        let r = 30.0 / 0.35;
        let route = Route::with_entry(start, 0.0, &rest, r).unwrap();
        assert_eq!(route.waypoints().len(), 4);
        let a = route.waypoints()[1];
        assert!(
            a.y.abs() < 1e-9 && a.x > 0.0,
            "entry point {a:?} must be ahead on the heading"
        );
        let path = route.smooth(20.0, 0.35).unwrap();
        let first = path.prims()[0];
        assert!((first.start - start).norm() < 1e-9 && first.heading.abs() < 1e-12);
        assert!((path.length() - route.length()).abs() < 1e-9 * route.length());
        // Already on course: no entry point.
        let straight = Route::with_entry(start, std::f64::consts::FRAC_PI_2, &rest, r).unwrap();
        assert_eq!(straight.waypoints().len(), 3);
    }

    #[test]
    fn generator_follows_the_exact_path() {
        let w = [
            V2::new(0.0, 0.0),
            V2::new(1200.0, 300.0),
            V2::new(1500.0, 1500.0),
            V2::new(600.0, 2200.0),
            V2::new(2000.0, 2600.0),
        ];
        let route = Route::with_entry(w[0], 2.5, &w[1..], 30.0 / 0.35).unwrap();
        let path = route.smooth(22.0, 0.35).unwrap();
        let mut g = path.generator();
        let dt: f64 = 0.01;
        let mut prev = g.reference();
        let mut flown = 0.0;
        let mut worst: f64 = 0.0;
        while g.reference().t < g.end_time() {
            let r = g.step(dt.min(g.end_time() - g.reference().t));
            flown += (r.pos - prev.pos).norm();
            worst = worst.max((r.pos - path.sample(r.t).pos).norm());
            assert!(r.turn_rate.abs() <= 0.35 * (1.0 + 1e-12));
            prev = r;
        }
        let end = g.reference();
        assert!((end.t - path.duration()).abs() < 1e-9);
        assert!((end.pos - w[4]).norm() < 0.1, "ends {:?}", end.pos);
        assert!(worst < 1e-6, "RK4 strays {worst} m from the exact arcs");
        // The chord sum of the 100 Hz samples matches the waypoint length to 1e-6.
        assert!(((flown - route.length()) / route.length()).abs() < 1e-6);
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(300))]

        /// Any route flown at a speed it allows keeps the waypoint length (exact arcs to 1e-9,
        /// RK4 at 100 Hz to 1e-6), respects |u| <= c, and ends within 0.1 m of the target.
        #[test]
        fn random_routes(
            pts in prop::collection::vec((-3000.0..3000.0f64, -3000.0..3000.0f64), 2..8),
            heading in -PI..PI, frac in 0.05..1.0f64, c in 0.1..0.6f64,
        ) {
            let rest: Vec<V2> = pts.iter().map(|&(x, y)| V2::new(x, y)).collect();
            let start = V2::new(0.0, 0.0);
            let route = match Route::with_entry(start, heading, &rest, 30.0 / c) {
                Ok(r) => r,
                Err(_) => return Ok(()),
            };
            let vmax = route.max_speed(c).min(30.0);
            prop_assume!(vmax > 10.0);
            let v = 10.0 + (vmax - 10.0) * frac;
            let path = route.smooth(v, c).unwrap();
            let l = route.length();
            prop_assert!(((path.length() - l) / l).abs() < 1e-9);
            let (dp, _) = continuity_error(&path);
            prop_assert!(dp < 1e-6);
            let mut g = path.generator();
            let mut prev = g.reference().pos;
            let mut flown = 0.0;
            let mut steps = 0;
            while g.reference().t < g.end_time() && steps < 10_000_000 {
                let r = g.step(0.01f64.min(g.end_time() - g.reference().t));
                prop_assert!(r.turn_rate.abs() <= c * (1.0 + 1e-12));
                flown += (r.pos - prev).norm();
                prev = r.pos;
                steps += 1;
            }
            prop_assert!((prev - *rest.last().unwrap()).norm() < 0.1);
            prop_assert!(((flown - l) / l).abs() < 1e-6);
        }

        /// At any speed up to `keep_out_speed`, no point of the smoothed path (sampled every
        /// metre along its exact arcs) is inside a keep-out disc; the discs are put next to the
        /// corners, where the manoeuvres swing out.
        #[test]
        fn keep_out_speed_keeps_the_path_out(
            pts in prop::collection::vec((-3000.0..3000.0f64, -3000.0..3000.0f64), 2..6),
            heading in -PI..PI, frac in 0.0..1.0f64, c in 0.1..0.6f64,
            discs in prop::collection::vec((0usize..6, -PI..PI, 0.0..400.0f64,
                0.0..200.0f64), 1..4),
        ) {
            let rest: Vec<V2> = pts.iter().map(|&(x, y)| V2::new(x, y)).collect();
            let route = match Route::with_entry(V2::zeros(), heading, &rest, 30.0 / c) {
                Ok(r) => r,
                Err(_) => return Ok(()),
            };
            let wp = route.waypoints();
            let discs: Vec<(V2, f64)> = discs
                .iter()
                .map(|&(j, dir, gap, r)| (wp[j % wp.len()] + crate::geom::unit(dir) * (r + gap), r))
                .collect();
            let vk = route.keep_out_speed(&discs, c);
            let vmax = route.max_speed(c).min(30.0).min(vk);
            prop_assume!(vmax > 5.0);
            let v = 5.0 + (vmax - 5.0) * frac;
            let path = route.smooth(v, c).unwrap();
            for prim in path.prims() {
                let n = (prim.length.ceil() as usize).max(1);
                for k in 0..=n {
                    let p = prim.at(prim.length * k as f64 / n as f64);
                    for &(h, r) in &discs {
                        prop_assert!((p - h).norm() >= r * (1.0 - 1e-12),
                            "at {v} m/s the path passes {} m from a disc of radius {r}",
                            (p - h).norm());
                    }
                }
            }
        }
    }
}
