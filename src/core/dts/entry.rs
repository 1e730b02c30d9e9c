//! How a route begins: the aircraft is at `start` flying `heading`, and the path's first leg
//! points elsewhere.
//!
//! The preferred entry is an **entry turn** ([`EntryArc`]): turn at once, right or left, on a
//! circle of fixed radius until the heading points at the first waypoint, then fly straight.
//! A fixed radius of `v_max / c` is flyable at every speed, so the route's geometry and length
//! do not depend on the speed the coordination manager picks. It needs the first waypoint
//! outside the turn circle on that side; when it is inside both circles (a waypoint close
//! beside or behind the aircraft) the older **entry point** is used: fly on along the heading
//! to a point `A` and turn there with the length-matching manoeuvre ([`entry_point`]).

use std::f64::consts::{FRAC_PI_2, PI, TAU};

use super::{DtsError, Prim, STRAIGHT, corner_reach};
use crate::geom::{V2, heading_of, turn_angle, unit};

/// An entry turn: from `start` on `heading`, an arc of `radius` turning `angle` (rad, in
/// `(0, 2 pi)`) to the right (`side` = 1, heading increasing) or the left (`side` = -1).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EntryArc {
    pub start: V2,
    pub heading: f64,
    pub radius: f64,
    pub side: f64,
    pub angle: f64,
}

impl EntryArc {
    /// The turn from `start` on `heading`, on `side`, that leaves the circle of `radius`
    /// heading straight for `next`. `None` when `next` is on or inside that circle (it cannot be
    /// reached by turning first) or when the heading already points at it.
    pub fn toward(start: V2, heading: f64, next: V2, radius: f64, side: f64) -> Option<EntryArc> {
        if !(radius.is_finite() && radius > 0.0 && heading.is_finite()) {
            return None;
        }
        let centre = start + unit(heading + side * FRAC_PI_2) * radius;
        let d = next - centre;
        let dist = d.norm();
        let straight = (dist * dist - radius * radius).max(0.0).sqrt();
        if dist.is_nan() || dist <= radius || straight <= 0.0 {
            return None;
        }
        // Heading on leaving the circle: the line to `next` is tangent there.
        let chi = heading_of(d) + side * radius.atan2(straight);
        let mut angle = (side * (chi - heading)).rem_euclid(TAU);
        if angle > TAU - STRAIGHT {
            angle = 0.0;
        }
        if angle < STRAIGHT {
            return None;
        }
        Some(EntryArc {
            start,
            heading,
            radius,
            side,
            angle,
        })
    }

    pub fn centre(&self) -> V2 {
        self.start + unit(self.heading + self.side * FRAC_PI_2) * self.radius
    }

    pub fn length(&self) -> f64 {
        self.radius * self.angle
    }

    /// Heading at the end of the turn.
    pub fn end_heading(&self) -> f64 {
        self.heading + self.side * self.angle
    }

    pub fn end(&self) -> V2 {
        self.prim().end()
    }

    /// The turn as a smoothed-path primitive.
    pub fn prim(&self) -> Prim {
        Prim {
            start: self.start,
            heading: self.heading,
            length: self.length(),
            curvature: self.side / self.radius,
        }
    }

    /// Distance from `q` to the nearest point of the arc.
    pub fn distance(&self, q: V2) -> f64 {
        let c = self.centre();
        let r = q - c;
        let rho = r.norm();
        // Radial angle of the start is heading - side * pi/2; the arc sweeps `angle` on `side`.
        let theta0 = self.heading - self.side * FRAC_PI_2;
        let along = (self.side * (heading_of(r) - theta0)).rem_euclid(TAU);
        if rho > 0.0 && along <= self.angle {
            (rho - self.radius).abs()
        } else {
            (q - self.start).norm().min((q - self.end()).norm())
        }
    }

    /// Points on the arc at most `step` radians apart, both ends included (for display and
    /// for checks that sample).
    pub fn points(&self, step: f64) -> Vec<V2> {
        let k = (self.angle / step.max(1e-3)).ceil().max(1.0) as usize;
        let p = self.prim();
        (0..=k)
            .map(|i| p.at(p.length * i as f64 / k as f64))
            .collect()
    }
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
