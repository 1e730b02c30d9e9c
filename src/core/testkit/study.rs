//! The field study behind the planner's flyability targets (issue 10): uniform random threat
//! fields in 5 km x 5 km, random starts, headings and targets, several turn-rate limits. For
//! each mission it records whether planning failed, how much of each candidate's speed range
//! can be flown, and how the best candidate's cost compares with the optimum over the same
//! clipped Voronoi graph when flyability is ignored (plain Dijkstra on exact edge costs).
//!
//! The same code feeds the test that asserts the targets (`tests/field_study.rs`, which prints
//! the README's table) and the criterion bench, so the table, the assertions and the timings
//! are about the same missions.

use crate::cf::CostWeights;
use crate::geom::{Rect, V2};
use crate::testkit::oracle::random_points;

use crate::wpp::{Planner, SearchParams, Uav, WppError};

/// Side of the square field (m).
pub const SIDE: f64 = 5000.0;
/// Start and target are at least this far apart (m), so every mission crosses the field.
pub const MIN_SEPARATION: f64 = 3000.0;

/// The paper's cost weights (the scenario defaults).
pub const WEIGHTS: CostWeights = CostWeights {
    kappa: 0.5,
    c_threat: 3.0e9,
    c_fuel: 1.0e-4,
};

/// Slowest turn rate of the study (deg/s): its turn circles are the widest.
const SLOWEST_DEG_S: f64 = 8.0;

/// One random mission: a field of `threats` threats, one UAV of the paper (18-30 m/s) with the
/// turn-rate limit `turn_rate_deg` (deg/s), start and target uniform in the field at least
/// [`MIN_SEPARATION`] apart, heading uniform. The same seed gives the same mission at every turn
/// rate. A start from which the aircraft cannot stay in the area less the margin (neither of
/// its turn circles at 8 deg/s and 30 m/s fits: close to the edge and heading out) is drawn
/// again, with the target and the heading: no path can keep it in, and a real one would
/// already be crossing the fence.
pub fn mission(threats: usize, turn_rate_deg: f64, seed: u64) -> (Vec<V2>, Rect, Uav) {
    let field = random_points(
        threats,
        SIDE,
        seed.wrapping_mul(7919).wrapping_add(threats as u64),
    );
    let area = Rect {
        min: V2::new(0.0, 0.0),
        max: V2::new(SIDE, SIDE),
    };
    let inner = area.grow(-crate::wpp::DEFAULT_MARGIN_M);
    for attempt in 0u64.. {
        let s = seed ^ (attempt << 48);
        // Endpoints from their own stream: draw pairs until they are far enough apart.
        let mut draw = 0u64;
        let (start, target) = loop {
            let p = random_points(2, SIDE, s ^ 0xA5A5_0000 ^ (draw << 32));
            draw += 1;
            if (p[1] - p[0]).norm() >= MIN_SEPARATION {
                break (p[0], p[1]);
            }
        };
        let h = random_points(1, 1.0, s ^ 0x5A5A);
        let heading = (2.0 * h[0].x - 1.0) * std::f64::consts::PI;
        let r = 30.0 / SLOWEST_DEG_S.to_radians();
        let side = crate::geom::unit(heading + std::f64::consts::FRAC_PI_2) * r;
        let fits = [start + side, start - side]
            .iter()
            .any(|&c| inner.contains(c - V2::new(r, r)) && inner.contains(c + V2::new(r, r)));
        if fits {
            let veh = Uav {
                start,
                heading,
                target,
                v_min: 18.0,
                v_max: 30.0,
                turn_rate: turn_rate_deg.to_radians(),
            };
            return (field, area, veh);
        }
    }
    unreachable!("some draw fits")
}

/// The search the study runs: k = 10 candidates, the paper's weights, the default search speed.
pub fn params() -> SearchParams {
    SearchParams {
        k: 10,
        weights: WEIGHTS,
        search_speed: None,
    }
}

/// The flyability-blind optimum: the cheapest walk from start to target over the planner's
/// clipped Voronoi graph, the start and the target joined to the corners of their own cells (and
/// to each other when they share one), every edge costed exactly at the search speed.
/// Independent of the planner's search: its own augmentation, exact exposures, Dijkstra. It
/// ignores the start heading too, so a threat just ahead of the start (inside the turn the
/// aircraft cannot avoid) makes any flyable path dearer than it by a large factor.
pub fn reference_cost(planner: &Planner, veh: &Uav, params: &SearchParams) -> Option<f64> {
    reference(planner, veh, params, false)
}

/// The flyability-blind optimum once the start heading is honoured: [`reference_cost`] with the
/// start joined instead to the corners of its own cell and of the cells next to it (the vertices
/// the planner joins it to) by the cheapest way of leaving it on its heading (an entry turn at
/// the entry radius either side, or flying on to an entry point, then straight: the planner's
/// own entry options). The corners after it are still ignored. A threat inside the turn the
/// aircraft cannot avoid costs this reference too, so the best candidate over it measures what
/// the planner loses at its corners, apart from what the start heading costs.
pub fn heading_reference_cost(planner: &Planner, veh: &Uav, params: &SearchParams) -> Option<f64> {
    reference(planner, veh, params, true)
}

/// Dijkstra over the planner's clipped graph, every edge costed exactly at the search speed,
/// the target joined straight to its own cell's corners; the start joined straight to its own
/// cell's corners or, `heading`, to its own and the neighbouring cells' by its cheapest entry.
fn reference(planner: &Planner, veh: &Uav, params: &SearchParams, heading: bool) -> Option<f64> {
    let g = planner.graph();
    let field = planner.field();
    let vs = params.search_speed.unwrap_or(0.5 * (veh.v_min + veh.v_max));
    let cost = |a: V2, b: V2| {
        params
            .weights
            .cost((b - a).norm(), field.exposure(a, b), vs)
    };
    let entry = |next: V2| {
        crate::wpp::flyable::entry_options(planner, veh, next, vs, params.weights)
            .first()
            .map(|e| e.cost())
    };
    let verts = g.vertices();
    let mut edges: Vec<([u32; 2], f64)> = g
        .edges()
        .iter()
        .map(|&[u, v]| ([u, v], cost(verts[u as usize], verts[v as usize])))
        .collect();
    let n = verts.len() as u32;
    let (s, t) = (n, n + 1);
    let own = g.cell_of(veh.start);
    let same_cell = own == g.cell_of(veh.target);
    if heading {
        let mut near: Vec<u32> = g.cell(own).to_vec();
        for c in g.neighbours(own) {
            near.extend_from_slice(g.cell(c));
        }
        near.sort_unstable();
        near.dedup();
        for v in near {
            if let Some(c) = entry(verts[v as usize]) {
                edges.push(([s, v], c));
            }
        }
        if let Some(c) = entry(veh.target).filter(|_| same_cell) {
            edges.push(([s, t], c));
        }
    } else {
        for &v in g.cell(own) {
            edges.push(([s, v], cost(veh.start, verts[v as usize])));
        }
        if same_cell {
            edges.push(([s, t], cost(veh.start, veh.target)));
        }
    }
    for &v in g.cell(g.cell_of(veh.target)) {
        edges.push(([t, v], cost(veh.target, verts[v as usize])));
    }
    crate::testkit::oracle::dijkstra(verts.len() + 2, &edges, s, t)
}

/// What one mission gave.
#[derive(Debug, Clone, PartialEq)]
pub struct Outcome {
    /// The planner's error, when it could not plan.
    pub failed: Option<WppError>,
    /// Per candidate: the share of `[v_min, v_max]` it can be flown over.
    pub shares: Vec<f64>,
    /// Best candidate's cost over the flyability-blind optimum.
    pub cost_ratio: f64,
    /// Best candidate's cost over the same optimum with the start heading honoured
    /// ([`heading_reference_cost`]).
    pub heading_ratio: f64,
    /// The search stopped at its walk cap.
    pub truncated: bool,
}

impl Outcome {
    fn failed(e: WppError) -> Outcome {
        Outcome {
            failed: Some(e),
            shares: Vec::new(),
            cost_ratio: f64::NAN,
            heading_ratio: f64::NAN,
            truncated: false,
        }
    }
}

/// The planner a mission is planned with: the default margin, room for the vehicle's
/// corners at the graph's edge.
pub fn planner(field: &[V2], area: Rect, veh: &Uav) -> Result<Planner, WppError> {
    Planner::with_margin(
        field,
        area,
        crate::wpp::DEFAULT_MARGIN_M,
        crate::wpp::EDGE_ROOM * veh.entry_radius(),
    )
}

/// Plans one mission and measures it.
pub fn run(threats: usize, turn_rate_deg: f64, seed: u64) -> Outcome {
    run_with(threats, turn_rate_deg, seed, true)
}

/// [`run`], with short-leg merging on or off (off: the mutation test).
pub fn run_with(threats: usize, turn_rate_deg: f64, seed: u64, merging: bool) -> Outcome {
    let (field, area, veh) = mission(threats, turn_rate_deg, seed);
    let params = params();
    let mut planner = match planner(&field, area, &veh) {
        Ok(p) => p,
        Err(e) => return Outcome::failed(e),
    };
    planner.set_short_leg_merging(merging);
    let reference = reference_cost(&planner, &veh, &params).unwrap_or(f64::NAN);
    let heading_reference = heading_reference_cost(&planner, &veh, &params).unwrap_or(f64::NAN);
    match planner.plan(&veh, &params) {
        Ok((cands, stats)) => Outcome {
            failed: None,
            shares: cands
                .iter()
                .map(|c| (c.v_hi - c.v_lo) / (veh.v_max - veh.v_min))
                .collect(),
            cost_ratio: cands[0].search_cost / reference,
            heading_ratio: cands[0].search_cost / heading_reference,
            truncated: stats.truncated,
        },
        Err(e) => Outcome::failed(e),
    }
}

/// One cell of the table: a field size and a turn rate over many missions.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Summary {
    pub missions: usize,
    pub failures: usize,
    pub truncated: usize,
    /// Median and 10th percentile of the candidates' speed-range shares.
    pub median_share: f64,
    pub p10_share: f64,
    pub median_ratio: f64,
    pub p90_ratio: f64,
    pub worst_ratio: f64,
    /// Median and 90th percentile of the ratios to the heading-honest reference.
    pub median_heading_ratio: f64,
    pub p90_heading_ratio: f64,
}

/// The `q`-quantile (nearest rank) of sorted values; NaN when there are none.
fn quantile(sorted: &[f64], q: f64) -> f64 {
    if sorted.is_empty() {
        return f64::NAN;
    }
    let i = ((q * sorted.len() as f64).ceil() as usize).clamp(1, sorted.len()) - 1;
    sorted[i]
}

pub fn summarise(outcomes: &[Outcome]) -> Summary {
    let mut shares: Vec<f64> = outcomes.iter().flat_map(|o| o.shares.clone()).collect();
    shares.sort_by(f64::total_cmp);
    // One ratio of every mission that planned, sorted.
    let sorted = |ratio: fn(&Outcome) -> f64| {
        let mut v: Vec<f64> = outcomes
            .iter()
            .filter(|o| o.failed.is_none())
            .map(ratio)
            .collect();
        v.sort_by(f64::total_cmp);
        v
    };
    let ratios = sorted(|o| o.cost_ratio);
    let heading = sorted(|o| o.heading_ratio);
    Summary {
        missions: outcomes.len(),
        failures: outcomes.iter().filter(|o| o.failed.is_some()).count(),
        truncated: outcomes.iter().filter(|o| o.truncated).count(),
        median_share: quantile(&shares, 0.5),
        p10_share: quantile(&shares, 0.1),
        median_ratio: quantile(&ratios, 0.5),
        p90_ratio: quantile(&ratios, 0.9),
        worst_ratio: ratios.last().copied().unwrap_or(f64::NAN),
        median_heading_ratio: quantile(&heading, 0.5),
        p90_heading_ratio: quantile(&heading, 0.9),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn missions_are_reproducible_and_cross_the_field() {
        for seed in 0..50 {
            let (f, area, v) = mission(33, 8.0, seed);
            assert_eq!(mission(33, 8.0, seed), (f.clone(), area, v));
            assert_eq!(f.len(), 33);
            assert!((v.target - v.start).norm() >= MIN_SEPARATION);
            assert!(area.contains(v.start) && area.contains(v.target));
            assert!(v.heading.abs() <= std::f64::consts::PI);
        }
    }

    #[test]
    fn the_planner_graph_holds_the_reference_graph() {
        // The planner joins the endpoints to more vertices than the reference does, so its
        // cheapest walk (best_walks ranks walks exactly) is never dearer than the reference;
        // with nothing but threats far from both ends it is the same walk in most fields.
        let mut same = 0;
        for seed in 0..10 {
            let (f, area, v) = mission(60, 12.0, seed);
            let mut p = planner(&f, area, &v).unwrap();
            let r = reference_cost(&p, &v, &params()).unwrap();
            let (w, _) = p
                .best_walks(&v, &SearchParams { k: 1, ..params() })
                .unwrap();
            assert!(
                w[0].cost.cost <= r * (1.0 + 1e-9),
                "{} vs {r}",
                w[0].cost.cost
            );
            same += usize::from((w[0].cost.cost - r).abs() <= 1e-9 * r);
        }
        assert!(same >= 3, "{same} of 10");
    }

    #[test]
    fn quantiles_are_nearest_rank() {
        let v = [1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0, 8.0, 9.0, 10.0];
        assert_eq!(quantile(&v, 0.1), 1.0);
        assert_eq!(quantile(&v, 0.5), 5.0);
        assert_eq!(quantile(&v, 1.0), 10.0);
        assert!(quantile(&[], 0.5).is_nan());
    }
}
