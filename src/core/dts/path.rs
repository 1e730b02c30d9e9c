//! The smoothed path as it is flown: primitives (straights and exact arcs), the reference at
//! any instant, and the paper's real-time generator (the unicycle integrated by RK4) that
//! flies the same primitives.

use super::*;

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
    pub(super) fn new(prims: Vec<Prim>, speed: f64, turn_rate: f64) -> Path {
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
