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

/// The waypoints `pts` (start, the entry point if any, vertices..., target) with short legs merged away for
/// flight up to `v_goal` at turn rate `c`. Waypoints before `first_free` (the start and an entry
/// point, whose corner has the fixed radius `fixed_radius`) and the last one (the target) are
/// kept, and the last leg must also hold `end_straight` metres of straight flight before the
/// target (the tracker settles on the line there); `leg_cost(a, b)` is what a new leg from `a` to `b` costs, `None` when it is not allowed.
/// Of the allowed ways to remove a short leg the one whose new legs cost least over the legs
/// they replace is taken: the first allowed one would often cut past a threat the walk kept
/// away from (best candidates up to 15 times their walk's cost in 100-threat fields at 8 deg/s).
/// Returns the number of waypoints removed.
pub fn merge_short_legs(
    pts: &mut Vec<V2>,
    first_free: usize,
    fixed_radius: Option<f64>,
    v_goal: f64,
    c: f64,
    end_straight: f64,
    mut leg_cost: impl FnMut(V2, V2) -> Option<f64>,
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
        let takes: Vec<f64> = (0..n).map(|j| take(pts, j)).collect();
        // Legs too short at the goal speed, worst first.
        let mut short: Vec<(f64, usize)> = (0..n - 1)
            .filter_map(|i| {
                let len = (pts[i + 1] - pts[i]).norm();
                let end = if i + 2 == n { end_straight } else { 0.0 };
                let need = takes[i] + takes[i + 1] + end;
                (need > len * (1.0 + 1e-12)).then(|| (need / len.max(f64::MIN_POSITIVE), i))
            })
            .collect();
        if short.is_empty() {
            return removed;
        }
        short.sort_by(|a, b| b.0.total_cmp(&a.0).then(a.1.cmp(&b.1)));
        let free = |j: usize| j >= first_free && j + 1 < n;
        let mut applied = false;
        for &(_, i) in &short {
            let (a, b) = (i, i + 1);
            let mut tries: Vec<Step> = Vec::new();
            if free(a) && free(b) {
                tries.push(Step::Meet(a));
                tries.push(Step::Midpoint(a));
            }
            tries.extend([a, b].into_iter().filter(|&j| free(j)).map(Step::Drop));
            // The cheapest allowed step (ties: the order above).
            let mut best: Option<(f64, Vec<V2>)> = None;
            for step in tries {
                let Some(next) = step.apply(pts) else {
                    continue;
                };
                let new: Option<f64> = step.added().map(|q| leg_cost(next[q], next[q + 1])).sum();
                let Some(new) = new else { continue };
                let old: f64 = step
                    .replaced()
                    .map(|q| leg_cost(pts[q], pts[q + 1]).unwrap_or(f64::INFINITY))
                    .sum();
                let delta = new - old;
                if delta.is_nan() {
                    continue;
                }
                if best.as_ref().is_none_or(|(d, _)| delta < *d) {
                    best = Some((delta, next));
                }
            }
            if let Some((_, next)) = best {
                *pts = next;
                removed += 1;
                applied = true;
                break;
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

    /// The legs of the route before the step that the step replaces.
    fn replaced(self) -> std::ops::Range<usize> {
        match self {
            Step::Meet(j) | Step::Midpoint(j) => j - 1..j + 2,
            Step::Drop(j) => j - 1..j + 1,
        }
    }

    /// The legs of the route after the step that are new.
    fn added(self) -> std::ops::Range<usize> {
        match self {
            Step::Meet(j) | Step::Midpoint(j) => j - 1..j + 1,
            Step::Drop(j) => j - 1..j,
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
        let n = merge_short_legs(&mut pts, 1, None, 30.0, c, 0.0, |_, _| Some(0.0));
        assert_eq!(n, 1);
        assert_eq!(pts.len(), 3);
        assert!(
            (pts[1] - V2::new(1030.0, 0.0)).norm() < 1e-9,
            "{:?}",
            pts[1]
        );
        assert!(Route::new(&pts).unwrap().max_speed(c) >= 30.0);
    }

    /// Of the allowed steps the cheapest is taken: with a threat just past the corner where
    /// the outer legs would meet, the merge keeps its legs away from it.
    #[test]
    fn the_cheapest_step_is_taken() {
        let c = 20f64.to_radians();
        let pts0 = vec![
            V2::new(0.0, 0.0),
            V2::new(1000.0, 0.0),
            V2::new(1030.0, 40.0),
            V2::new(1030.0, 1000.0),
        ];
        let threat = V2::new(1040.0, -10.0);
        let near = |a: V2, b: V2| crate::geom::point_segment_distance(threat, a, b) < 30.0;
        let cost = |a: V2, b: V2| Some((b - a).norm() + if near(a, b) { 1e6 } else { 0.0 });
        let mut pts = pts0.clone();
        assert!(merge_short_legs(&mut pts, 1, None, 30.0, c, 0.0, cost) >= 1);
        assert!(pts.windows(2).all(|l| !near(l[0], l[1])), "{pts:?}");
        assert!(pts.iter().all(|p| (*p - V2::new(1030.0, 0.0)).norm() > 1.0));
        // Costed by length alone, dropping the first corner (1,991 m of legs) beats the
        // midpoint (1,995 m) and the meeting point (2,030 m).
        let mut pts = pts0.clone();
        merge_short_legs(&mut pts, 1, None, 30.0, c, 0.0, |a, b| Some((b - a).norm()));
        assert_eq!(pts, vec![pts0[0], pts0[2], pts0[3]]);
    }

    /// The last leg holds its corner and the straight before the target, or the corner goes.
    #[test]
    fn the_last_leg_keeps_a_straight_before_the_target() {
        let c = 20f64.to_radians();
        let pts0 = vec![
            V2::new(0.0, 0.0),
            V2::new(1000.0, 0.0),
            V2::new(1000.0, 300.0),
        ];
        let take = 30.0 / c * crate::dts::corner_reach(std::f64::consts::FRAC_PI_2);
        assert!(take < 300.0 && take + 250.0 > 300.0, "{take}");
        let mut pts = pts0.clone();
        assert_eq!(
            merge_short_legs(&mut pts, 1, None, 30.0, c, 0.0, |_, _| Some(0.0)),
            0
        );
        assert_eq!(pts, pts0);
        assert_eq!(
            merge_short_legs(&mut pts, 1, None, 30.0, c, 250.0, |_, _| Some(0.0)),
            1
        );
        assert_eq!(pts, vec![pts0[0], pts0[2]]);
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
        merge_short_legs(&mut pts, 1, None, 30.0, c, 0.0, |_, _| Some(0.0));
        assert!(Route::new(&pts).unwrap().max_speed(c) >= 30.0, "{pts:?}");
        let mut kept = pts0.clone();
        assert_eq!(
            merge_short_legs(&mut kept, 1, None, 30.0, c, 0.0, |_, _| None),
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
        merge_short_legs(&mut pts, 2, Some(1.5), 30.0, c, 0.0, |_, _| Some(0.0));
        assert_eq!((pts[0], pts[1], *pts.last().unwrap()), (s, e, t));
        assert!(pts.len() < 6);
    }
}
