//! Whether a walk can be flown, and how: the ways of leaving the start (entry turns either
//! side, or an entry point ahead), short legs merged, and the speeds at which the smoothed
//! route holds its corners, keeps out of the keep-outs, stays in the area and settles before
//! the target.

use crate::cf::CostWeights;
use crate::dts::Route;
use crate::geom::{Rect, V2};

use super::{Augmented, Planner, Uav, merge};

/// One way of leaving the start for a given first waypoint, with what its own part (the turn
/// and the straight to that waypoint) costs at the search speed.
#[derive(Debug, Clone, Copy)]
pub(crate) enum Entry {
    /// Turn at once (either side) onto the line to the first waypoint; the cost, and the
    /// turn's own exposure (kept for the candidate, so it is summed once).
    Arc(crate::dts::EntryArc, f64, f64),
    /// Fly on along the heading to an entry point and turn there (`None`: already on course).
    Point(Option<V2>, f64),
}

/// The entries to try for the first waypoint `next`, cheapest first: the entry turns to the
/// right and to the left that exist, and the entry point along the heading.
pub(crate) fn entry_options(
    me: &Planner,
    veh: &Uav,
    next: V2,
    vs: f64,
    w: CostWeights,
) -> Vec<Entry> {
    let r = veh.entry_radius();
    let mut out: Vec<Entry> = [1.0, -1.0]
        .into_iter()
        .filter_map(|side| {
            let arc = crate::dts::EntryArc::toward(veh.start, veh.heading, next, r, side)?;
            let turn = me.field.arc_exposure(&arc);
            let i = turn + me.field.exposure(arc.end(), next);
            let len = arc.length() + (next - arc.end()).norm();
            Some(Entry::Arc(arc, w.cost(len, i, vs), turn))
        })
        .collect();
    // Flying on first and turning later is sometimes the cheaper way (a threat inside both
    // turn circles), and the only one when the waypoint is inside both.
    if let Ok(p) = crate::dts::entry_point(veh.start, veh.heading, next, r) {
        let pts: Vec<V2> = [Some(veh.start), p, Some(next)]
            .into_iter()
            .flatten()
            .collect();
        let (len, i) = pts.windows(2).fold((0.0, 0.0), |(l, e), s| {
            (l + (s[1] - s[0]).norm(), e + me.field.exposure(s[0], s[1]))
        });
        out.push(Entry::Point(p, w.cost(len, i, vs)));
    }
    out.sort_by(|a, b| a.cost().total_cmp(&b.cost()));
    out
}

impl Entry {
    /// What the entry's own part costs at the search speed.
    pub(crate) fn cost(&self) -> f64 {
        match *self {
            Entry::Arc(_, c, _) | Entry::Point(_, c) => c,
        }
    }
}

/// The route a walk would be flown on, its highest flyable speed and whether short legs were
/// merged, or the speed it would allow (negative: not at all) when that is below `v_min`.
///
/// Each entry in `entries` is tried, cheapest first, and the first one that can be flown at
/// `v_min` is taken. With it the walk as it stands is taken when it can be flown up to `v_max`;
/// otherwise its short legs are merged for flight up to `v_max` ([`merge::merge_short_legs`], new
/// legs kept out of the keep-outs and inside the area) and the merged route is taken if it can
/// be flown faster.
pub(super) fn flyable_route(
    veh: &Uav,
    aug: &Augmented,
    vertices: &[u32],
    entries: &[Entry],
    limits: &Limits,
    keep_out_cache: &mut crate::dts::KeepOutCache,
    legs: &mut LegCosts,
) -> Result<Flyable, f64> {
    // The walk's points, with the exact start and target (they may have merged into a vertex
    // within the tolerance).
    let mut pts: Vec<V2> = vertices.iter().map(|&v| aug.points[v as usize]).collect();
    let n = pts.len();
    pts[0] = veh.start;
    pts[n - 1] = veh.target;
    let mut best_rejected = -1.0f64;
    // The walk merged for flight after an entry turn: the same for either side.
    let mut after_turn = None;
    for entry in entries {
        match flyable_with(
            veh,
            &pts,
            entry,
            limits,
            keep_out_cache,
            legs,
            &mut after_turn,
        ) {
            Ok(r) => return Ok(r),
            Err(v) => best_rejected = best_rejected.max(v),
        }
    }
    Err(best_rejected)
}

/// What the legs merging tries cost (`None`: not allowed), by their ends' bits. The walks of
/// one search share most of their merges, and each leg's exposure is an exact sum over the
/// field: without it the search at 100 threats and 8 deg/s took 12 times as long.
#[derive(Default)]
pub(super) struct LegCosts(std::collections::HashMap<[u64; 4], Option<f64>>);

/// What a flown route must keep to, and whether short legs may be merged.
pub(super) struct Limits<'a> {
    /// Keep-out discs, the margin included.
    pub(super) keep_out: &'a [(V2, f64)],
    /// Where the smoothed path must stay.
    pub(super) area: Rect,
    /// Short-leg merging on (always, but for the mutation test that shows what it does).
    pub(super) merging: bool,
    /// What a merged leg costs: the exposure field, the weights and the search speed.
    pub(super) field: &'a crate::exposure::ThreatField,
    pub(super) weights: CostWeights,
    pub(super) speed: f64,
}

/// A route that can be flown: up to `v_hi`, made by merging short legs or not, and the
/// exposure of its entry turn when already summed.
pub(super) struct Flyable {
    pub(super) route: Route,
    pub(super) v_hi: f64,
    pub(super) merged: bool,
    pub(super) arc_exposure: Option<f64>,
}

/// [`flyable_route`] with one entry.
fn flyable_with(
    veh: &Uav,
    pts: &[V2],
    entry: &Entry,
    limits: &Limits,
    keep_out_cache: &mut crate::dts::KeepOutCache,
    legs: &mut LegCosts,
    after_turn: &mut Option<(Vec<V2>, usize)>,
) -> Result<Flyable, f64> {
    let (keep_out, area) = (limits.keep_out, limits.area);
    let (route, fixed) = match *entry {
        Entry::Arc(arc, _, _) => (
            Route::with_entry_arc(arc, &pts[1..]).map_err(|_| -1.0)?,
            None,
        ),
        Entry::Point(p, _) => {
            let fixed = p.map(|p| (p, veh.entry_radius()));
            (
                Route::with_entry_point(veh.start, fixed, &pts[1..]).map_err(|_| -1.0)?,
                fixed,
            )
        }
    };
    let speed = |r: &Route, cache: &mut crate::dts::KeepOutCache| {
        r.max_speed(veh.turn_rate)
            .min(r.area_speed(&area, veh.turn_rate))
            .min(r.keep_out_speed_cached(keep_out, veh.turn_rate, cache))
            .min(approach_speed(r, veh, fixed.is_some()))
            .min(veh.v_max)
    };
    let v_walk = speed(&route, keep_out_cache);
    let mut best = (route, v_walk, false);
    if v_walk < veh.v_max && limits.merging {
        let mut wp = best.0.waypoints().to_vec();
        // The start and an entry point stay; after an entry turn its end and the waypoint it
        // points at stay.
        let has_point = fixed.is_some_and(|(p, _)| wp.get(1) == Some(&p) && wp.len() > 2);
        let arc = best.0.entry_arc().copied();
        if arc.is_some() {
            // After an entry turn the first vertex may merge too: the legs are merged from the
            // start, and the turn is then made toward whatever vertex comes first.
            wp = pts.to_vec();
        }
        let first_free = if has_point { 2 } else { 1 };
        let leg_cost = |a: V2, b: V2| {
            let key = [a.x.to_bits(), a.y.to_bits(), b.x.to_bits(), b.y.to_bits()];
            *legs.0.entry(key).or_insert_with(|| {
                let clear = area.contains(a)
                    && area.contains(b)
                    && keep_out
                        .iter()
                        .all(|&(h, r)| crate::geom::point_segment_distance(h, a, b) >= r);
                clear.then(|| {
                    limits
                        .weights
                        .cost((b - a).norm(), limits.field.exposure(a, b), limits.speed)
                })
            })
        };
        let merge = |wp: &mut Vec<V2>| {
            merge::merge_short_legs(
                wp,
                first_free,
                fixed.map(|_| veh.entry_radius()),
                veh.v_max,
                veh.turn_rate,
                veh.v_max * APPROACH_S,
                leg_cost,
            )
        };
        let removed = match (arc, after_turn.as_ref()) {
            (Some(_), Some((merged, removed))) => {
                wp.clone_from(merged);
                *removed
            }
            (Some(_), None) => {
                let removed = merge(&mut wp);
                *after_turn = Some((wp.clone(), removed));
                removed
            }
            (None, _) => merge(&mut wp),
        };
        if removed > 0 {
            let merged = match arc {
                Some(arc) => crate::dts::EntryArc::toward(
                    veh.start,
                    veh.heading,
                    wp[1],
                    arc.radius,
                    arc.side,
                )
                .and_then(|a| Route::with_entry_arc(a, &wp[1..]).ok()),
                None => Route::with_entry_point(veh.start, fixed, &wp[first_free..]).ok(),
            };
            if let Some(merged) = merged {
                let v = speed(&merged, keep_out_cache);
                if v > v_walk {
                    best = (merged, v, true);
                }
            }
        }
    }
    let (route, v_hi, merged) = best;
    if v_hi < veh.v_min {
        return Err(v_hi);
    }
    // The entry turn's exposure is known when the route still begins with the option's turn.
    let arc_exposure = match *entry {
        Entry::Arc(a, _, turn) if route.entry_arc() == Some(&a) => Some(turn),
        _ => None,
    };
    Ok(Flyable {
        route,
        v_hi,
        merged,
        arc_exposure,
    })
}

/// Straight flight (s) the route keeps before the target after its last corner manoeuvre, so
/// that the tracker has settled on the line when it passes the target: a manoeuvre that ends
/// at the target itself is flown with the tracker still catching up (34 m off at 28 m/s in the
/// team simulation before this margin).
pub const APPROACH_S: f64 = 3.0;

/// The highest speed at which the last leg holds its corner's manoeuvre and [`APPROACH_S`]
/// of straight flight (`f64::INFINITY` when the route has no corner).
fn approach_speed(r: &Route, veh: &Uav, has_entry: bool) -> f64 {
    let wp = r.waypoints();
    let n = wp.len();
    if n < 3 {
        // After an entry turn straight onto the target, the straight is the approach.
        return match r.entry_arc() {
            Some(_) => (wp[n - 1] - wp[0]).norm() / APPROACH_S,
            None => f64::INFINITY,
        };
    }
    let len = (wp[n - 1] - wp[n - 2]).norm();
    let alpha = crate::geom::turn_angle(wp[n - 2] - wp[n - 3], wp[n - 1] - wp[n - 2]);
    let reach = crate::dts::corner_reach(alpha);
    if has_entry && n == 3 {
        // The last corner is the entry turn, of fixed radius.
        let room = len - veh.entry_radius() * reach;
        return if room < 0.0 { -1.0 } else { room / APPROACH_S };
    }
    len / (reach / veh.turn_rate + APPROACH_S)
}
