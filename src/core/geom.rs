//! Plane geometry in the local frame: `x` is north, `y` is east, metres.
//!
//! Headings are measured from north towards east, so a unit vector of heading
//! `psi` is `(cos psi, sin psi)` and the unicycle `n' = v cos psi, e' = v sin psi`
//! of the DTS needs no sign juggling. A positive `cross(a, b)` means `b` lies
//! clockwise of `a` seen from above (a right turn, heading increasing).

/// A point or vector in the local north/east frame, metres.
pub type V2 = nalgebra::Vector2<f64>;

/// z-component of the 3-D cross product: positive when turning right from `a` to `b`.
#[inline]
pub fn cross(a: V2, b: V2) -> f64 {
    a.x * b.y - a.y * b.x
}

/// Heading (rad, from north towards east) of a direction vector.
#[inline]
pub fn heading_of(d: V2) -> f64 {
    d.y.atan2(d.x)
}

/// Unit vector of a heading.
#[inline]
pub fn unit(heading: f64) -> V2 {
    let (s, c) = heading.sin_cos();
    V2::new(c, s)
}

/// Wraps an angle to (-pi, pi] (the MAVLink edge's, where headings come and go in degrees).
pub use cotiming_mav::geodesy::wrap_pi;

/// Signed turn angle from direction `a` to direction `b`, in (-pi, pi]; positive is a right turn.
#[inline]
pub fn turn_angle(a: V2, b: V2) -> f64 {
    cross(a, b).atan2(a.dot(&b))
}

/// Length of a polyline.
pub fn polyline_length(pts: &[V2]) -> f64 {
    pts.windows(2).map(|w| (w[1] - w[0]).norm()).sum()
}

/// Distance from point `p` to the segment `a`-`b`.
pub fn point_segment_distance(p: V2, a: V2, b: V2) -> f64 {
    let d = b - a;
    let l2 = d.norm_squared();
    if l2 == 0.0 {
        return (p - a).norm();
    }
    let t = ((p - a).dot(&d) / l2).clamp(0.0, 1.0);
    (p - (a + d * t)).norm()
}

/// `x - sin x` without cancellation for small `x`.
pub fn x_minus_sin(x: f64) -> f64 {
    if x.abs() < 0.5 {
        // Alternating series x^3/3! - x^5/5! + ...; at |x| = 0.5 the x^17 term is 1e-17 relative.
        let x2 = x * x;
        let mut term = x * x2 / 6.0;
        let mut sum = term;
        let mut k = 3.0;
        while k < 17.0 {
            term *= -x2 / ((k + 1.0) * (k + 2.0));
            sum += term;
            k += 2.0;
        }
        sum
    } else {
        x - x.sin()
    }
}

/// An axis-aligned rectangle, the operating area.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Rect {
    pub min: V2,
    pub max: V2,
}

impl Rect {
    /// Smallest rectangle holding every point, or `None` for no points.
    pub fn bounding(points: impl IntoIterator<Item = V2>) -> Option<Rect> {
        let mut it = points.into_iter();
        let first = it.next()?;
        let mut r = Rect {
            min: first,
            max: first,
        };
        for p in it {
            r.min = r.min.inf(&p);
            r.max = r.max.sup(&p);
        }
        Some(r)
    }

    pub fn grow(&self, margin: f64) -> Rect {
        let m = V2::new(margin, margin);
        Rect {
            min: self.min - m,
            max: self.max + m,
        }
    }

    pub fn contains(&self, p: V2) -> bool {
        p.x >= self.min.x && p.x <= self.max.x && p.y >= self.min.y && p.y <= self.max.y
    }

    pub fn size(&self) -> V2 {
        self.max - self.min
    }

    pub fn diagonal(&self) -> f64 {
        self.size().norm()
    }

    /// Corners in the order that makes a positive-area polygon in (north, east) coordinates.
    pub fn corners(&self) -> [V2; 4] {
        [
            self.min,
            V2::new(self.max.x, self.min.y),
            self.max,
            V2::new(self.min.x, self.max.y),
        ]
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::PI;

    #[test]
    fn turn_angle_sign_is_right_positive() {
        let north = unit(0.0);
        let east = unit(PI / 2.0);
        assert!((turn_angle(north, east) - PI / 2.0).abs() < 1e-15);
        assert!((turn_angle(east, north) + PI / 2.0).abs() < 1e-15);
        assert!((turn_angle(north, -north).abs() - PI).abs() < 1e-15);
    }

    #[test]
    fn wrap_pi_range() {
        for k in -20..20 {
            let a = k as f64 * 0.7;
            let w = wrap_pi(a);
            assert!(w > -PI - 1e-12 && w <= PI + 1e-12);
            assert!(((a - w) / (2.0 * PI)).round() * 2.0 * PI - (a - w) < 1e-9);
        }
        assert_eq!(wrap_pi(PI), PI);
        assert_eq!(wrap_pi(-PI), PI);
    }

    #[test]
    fn segment_distance() {
        let a = V2::new(0.0, 0.0);
        let b = V2::new(10.0, 0.0);
        assert_eq!(point_segment_distance(V2::new(5.0, 3.0), a, b), 3.0);
        assert_eq!(point_segment_distance(V2::new(-4.0, 3.0), a, b), 5.0);
        assert_eq!(point_segment_distance(V2::new(1.0, 1.0), a, a), 2f64.sqrt());
    }
}
