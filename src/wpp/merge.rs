//! Short-leg handling: a Voronoi walk often has legs shorter than the length-matching
//! manoeuvres of the corners at their ends need at higher speeds (each corner takes
//! `R (alpha + 4 beta) / 2` of both its legs, `R = v / c`), so the walk as it stands can be flown
//! only over a sliver of the speed range. Where two neighbouring corners' manoeuvres overlap,
//! they are replaced by one corner where the outer legs meet (for corners turning the same way),
//! by their midpoint (an S-bend), or the corner next to an end of the route is dropped, as long
//! as every new leg stays out of the keep-outs and inside the operating area. Each step removes
//! a waypoint, so it ends; it stops when every leg holds its corners at the goal speed or no
//! step is allowed.
//!
//! The merged route is what is flown, costed and reported: its length and exposure are those of
//! its own legs, and its keep-out clearance is proven on it as on any route.

use crate::dts::corner_reach;
use crate::geom::{V2, cross, turn_angle};

/// Cross products below this (of unit vectors) count as parallel legs.
const PARALLEL: f64 = 1e-9;

/// The waypoints `pts` (start, [entry], vertices..., target) with short legs merged away for
/// flight up to `v_goal` at turn rate `c`. Waypoints before `first_free` (the start and an entry
/// point, whose corner has the fixed radius `fixed_radius`) and the last one (the target) are
/// kept; `clear(a, b)` says whether a new leg from `a` to `b` is allowed. Returns the number of
/// waypoints removed.
pub fn merge_short_legs(
    pts: &mut Vec<V2>,
    first_free: usize,
    fixed_radius: Option<f64>,
    v_goal: f64,
    c: f64,
    clear: impl Fn(V2, V2) -> bool,
) -> usize {
    let mut removed = 0;
    let r_goal = v_goal / c;
    loop {
        let n = pts.len();
        if n < 3 {
            return removed;
        }
        // What each interior waypoint's corner takes of its legs at the goal speed.
        let take = |pts: &[V2], j: usize| -> f64 {
            if j == 0 || j + 1 >= pts.len() {
                return 0.0;
            }
            let a = turn_angle(pts[j] - pts[j - 1], pts[j + 1] - pts[j]);
            let r = if j < first_free {
                fixed_radius.unwrap_or(r_goal)
            } else {
                r_goal
            };
            r * corner_reach(a)
        };
        // Legs too short at the goal speed, worst first.
        let mut short: Vec<(f64, usize)> = (0..n - 1)
            .filter_map(|i| {
                let len = (pts[i + 1] - pts[i]).norm();
                let need = take(pts, i) + take(pts, i + 1);
                (need > len * (1.0 + 1e-12)).then(|| (need / len.max(f64::MIN_POSITIVE), i))
            })
            .collect();
        if short.is_empty() {
            return removed;
        }
        short.sort_by(|a, b| b.0.total_cmp(&a.0).then(a.1.cmp(&b.1)));
        let free = |j: usize| j >= first_free && j + 1 < n;
        let mut applied = false;
        'legs: for &(_, i) in &short {
            let (a, b) = (i, i + 1);
            let mut tries: Vec<Step> = Vec::new();
            if free(a) && free(b) {
                tries.push(Step::Meet(a));
                tries.push(Step::Midpoint(a));
            }
            // Dropping the corner whose neighbour leg is the longer first.
            let mut drops: Vec<usize> = [a, b].into_iter().filter(|&j| free(j)).collect();
            drops.sort_by(|&x, &y| {
                let room = |j: usize| (pts[j + 1] - pts[j - 1]).norm();
                room(y).total_cmp(&room(x)).then(x.cmp(&y))
            });
            tries.extend(drops.into_iter().map(Step::Drop));
            for step in tries {
                if let Some(next) = step.apply(pts) {
                    let k = step.index();
                    let legs_ok = (k.saturating_sub(1)..(k + 1).min(next.len() - 1))
                        .all(|q| clear(next[q], next[q + 1]));
                    if legs_ok {
                        *pts = next;
                        removed += 1;
                        applied = true;
                        break 'legs;
                    }
                }
            }
        }
        if !applied {
            return removed;
        }
    }
}

/// One way to remove a waypoint round a short leg.
#[derive(Debug, Clone, Copy)]
enum Step {
    /// Waypoints `j` and `j + 1` by the point where the legs before and after them meet.
    Meet(usize),
    /// Waypoints `j` and `j + 1` by their midpoint.
    Midpoint(usize),
    /// Waypoint `j` dropped: its neighbours joined directly.
    Drop(usize),
}

impl Step {
    fn apply(self, pts: &[V2]) -> Option<Vec<V2>> {
        let mut out = pts.to_vec();
        match self {
            Step::Meet(j) => {
                let u1 = (pts[j] - pts[j - 1]).normalize();
                let u2 = (pts[j + 2] - pts[j + 1]).normalize();
                let d = pts[j + 1] - pts[j];
                let k = cross(u1, u2);
                if k.abs() < PARALLEL {
                    return None;
                }
                let t = cross(d, u2) / k;
                let s = cross(u1, d) / k;
                if !(t > 0.0 && s > 0.0) {
                    return None;
                }
                let x = pts[j] + u1 * t;
                if !(x.x.is_finite() && x.y.is_finite()) {
                    return None;
                }
                out[j] = x;
                out.remove(j + 1);
            }
            Step::Midpoint(j) => {
                out[j] = 0.5 * (pts[j] + pts[j + 1]);
                out.remove(j + 1);
            }
            Step::Drop(j) => {
                out.remove(j);
            }
        }
        // A new waypoint on top of a neighbour would make a zero leg.
        if out.windows(2).any(|w| w[0] == w[1]) {
            return None;
        }
        Some(out)
    }

    /// The index of the waypoint whose legs changed (the new legs are the ones touching it,
    /// before and after).
    fn index(self) -> usize {
        match self {
            Step::Meet(j) | Step::Midpoint(j) | Step::Drop(j) => j,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::dts::Route;

    /// Two right-angle corners 40 m apart turning the same way: one 180-degree-free corner
    /// where the outer legs meet replaces them and the route flies at 30 m/s.
    #[test]
    fn two_close_corners_meet_at_one() {
        let c = 20f64.to_radians();
        let mut pts = vec![
            V2::new(0.0, 0.0),
            V2::new(1000.0, 0.0),
            V2::new(1030.0, 40.0),
            V2::new(1030.0, 1000.0),
        ];
        let before = Route::new(&pts).unwrap().max_speed(c);
        assert!(before < 18.0, "{before}");
        let n = merge_short_legs(&mut pts, 1, None, 30.0, c, |_, _| true);
        assert_eq!(n, 1);
        assert_eq!(pts.len(), 3);
        assert!(
            (pts[1] - V2::new(1030.0, 0.0)).norm() < 1e-9,
            "{:?}",
            pts[1]
        );
        assert!(Route::new(&pts).unwrap().max_speed(c) >= 30.0);
    }

    /// An S-bend (corners turning opposite ways) becomes its midpoint; a leg refused by
    /// `clear` is not used.
    #[test]
    fn s_bends_take_the_midpoint_and_refused_legs_are_not_used() {
        let c = 20f64.to_radians();
        let pts0 = vec![
            V2::new(0.0, 0.0),
            V2::new(1000.0, 0.0),
            V2::new(1040.0, 30.0),
            V2::new(2000.0, 30.0),
        ];
        let mut pts = pts0.clone();
        merge_short_legs(&mut pts, 1, None, 30.0, c, |_, _| true);
        assert!(Route::new(&pts).unwrap().max_speed(c) >= 30.0, "{pts:?}");
        let mut kept = pts0.clone();
        assert_eq!(
            merge_short_legs(&mut kept, 1, None, 30.0, c, |_, _| false),
            0
        );
        assert_eq!(kept, pts0);
    }

    /// The start, a fixed entry corner and the target are never moved.
    #[test]
    fn fixed_waypoints_stay() {
        let c = 20f64.to_radians();
        let mut pts = vec![
            V2::new(0.0, 0.0),
            V2::new(300.0, 0.0),
            V2::new(320.0, 20.0),
            V2::new(340.0, 0.0),
            V2::new(360.0, 20.0),
            V2::new(2000.0, 20.0),
        ];
        let (s, e, t) = (pts[0], pts[1], pts[5]);
        merge_short_legs(&mut pts, 2, Some(1.5), 30.0, c, |_, _| true);
        assert_eq!((pts[0], pts[1], *pts.last().unwrap()), (s, e, t));
        assert!(pts.len() < 6);
    }
}
