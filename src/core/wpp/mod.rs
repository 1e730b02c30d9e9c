//! Waypoint Path Planner: Voronoi graph of the threats, edge costs, k best walks, and the
//! flyable speed range of each walk.
//!
//! Edge cost ([design](crate::design), section 2), at the search speed `v_s` (by default the middle of the
//! UAV's speed range; configurable):
//!
//! ```text
//! J_e = (1 - kappa) c_threat I_e / v_s + kappa c_fuel v_s L_e
//! ```
//!
//! Walks are ranked by the sum of `J_e`. The exposure of an edge is a sum over every threat,
//! which is most of the planner's work on large fields; the search therefore runs on a cheap
//! lower bound of each edge's exposure and computes the exact sum only for edges of walks it
//! enumerates. Walks come out in nondecreasing lower-bound cost, so once the k-th best exact
//! cost found is below the next walk's lower bound, no walk not yet seen can be better: the
//! answer is exactly the one an all-exact search would give.

pub(crate) mod flyable;
pub mod merge;
pub mod voronoi;
pub mod walks;

use std::cmp::Ordering;

use crate::cf::{CostWeights, Piece};
use crate::dts::{DtsError, Path, Route};
use crate::exposure::ThreatField;
use crate::geom::{Rect, V2};
pub use flyable::APPROACH_S;
use flyable::{Entry, Flyable, Limits, entry_options, flyable_route};
use voronoi::{VoronoiError, VoronoiGraph};
use walks::{Cost, KWalks, WalkGraph};

/// Default candidate paths per UAV (`COOP_K`, a scenario's `k_paths`).
pub const DEFAULT_K_PATHS: usize = 10;
/// Default weight of fuel against threat (`COOP_KAPPA`).
pub const DEFAULT_KAPPA: f64 = 0.5;
/// Default threat cost constant (`J_threat = c_threat * I / v`, `COOP_C_THREAT`). With the fuel
/// constant below, on the chosen paths of the bundled paper missions the threat term is 0.5 to
/// 1 times the fuel term (a test keeps it within 10x either way), so neither dominates.
pub const DEFAULT_C_THREAT: f64 = 3.0e9;
/// Default fuel cost constant (`J_fuel = c_fuel * v * L`, `COOP_C_FUEL`).
pub const DEFAULT_C_FUEL: f64 = 1.0e-4;
/// Clearance the smoothed paths keep from the area's edges and the keep-outs, for tracking
/// error (m): the daemon's `COOP_MARGIN` default, and a scenario's `[planner] margin_m`.
pub const DEFAULT_MARGIN_M: f64 = 10.0;

/// One UAV as the planner sees it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Uav {
    pub start: V2,
    /// Current heading (rad, from north towards east).
    pub heading: f64,
    pub target: V2,
    pub v_min: f64,
    pub v_max: f64,
    /// Turn-rate limit `c` (rad/s).
    pub turn_rate: f64,
}

impl Uav {
    /// Radius of the entry turn: the widest the aircraft ever needs, flyable at any speed.
    pub fn entry_radius(&self) -> f64 {
        self.v_max / self.turn_rate
    }
}

/// How to search.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SearchParams {
    /// Candidate paths wanted.
    pub k: usize,
    pub weights: CostWeights,
    /// Speed at which edges are costed for the search; `None` for `(v_min + v_max) / 2`.
    pub search_speed: Option<f64>,
}

/// A candidate path: a piece of the UAV's coordination function.
#[derive(Debug, Clone, PartialEq)]
pub struct Candidate {
    /// The waypoint path flown (start, the entry point if any, graph vertices, target).
    pub route: Route,
    pub length: f64,
    /// Exposure `I` of the route (m^-3).
    pub exposure: f64,
    /// The route's cost at the search speed, by which candidates are ranked (the walk's cost
    /// when the route is the walk as it stands).
    pub search_cost: f64,
    /// Speeds at which the smoother can fly it, within the UAV's limits.
    pub v_lo: f64,
    pub v_hi: f64,
    pub piece: Piece,
}

impl Candidate {
    /// Step 3: this candidate smoothed for arrival `theta` after its start, at the speed that
    /// takes exactly that long (within the speeds the smoother can fly it at): that speed and
    /// the path.
    pub fn smooth_for(&self, theta: f64, turn_rate: f64) -> Result<(f64, Path), DtsError> {
        let speed = (self.length / theta).clamp(self.v_lo, self.v_hi);
        Ok((speed, self.route.smooth(speed, turn_rate)?))
    }
}

/// The operating area around `points` when none is given: their bounding box grown by a
/// tenth of its size, at least four turn radii `radius` and 100 m, so that corner manoeuvres
/// near the border stay in it.
pub fn area_around(points: impl IntoIterator<Item = V2>, radius: f64) -> Rect {
    let bb = Rect::bounding(points).unwrap_or(Rect {
        min: V2::zeros(),
        max: V2::zeros(),
    });
    let extent = bb.size().x.max(bb.size().y);
    bb.grow((0.1 * extent).max(4.0 * radius).max(100.0))
}

#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum WppError {
    #[error(transparent)]
    Voronoi(#[from] VoronoiError),
    #[error("vehicle: {0}")]
    BadVehicle(&'static str),
    #[error("search: {0}")]
    BadParams(&'static str),
    #[error("the {what} ({n:.1}, {e:.1}) is outside the operating area", n = .pos.x, e = .pos.y)]
    OutsideArea { what: &'static str, pos: V2 },
    #[error("threat {index} sits exactly on the {what}: the exposure of every path is infinite")]
    ThreatOnEndpoint { what: &'static str, index: usize },
    #[error("keep-out zone {index} is not a finite centre with a radius >= 0")]
    BadKeepOut { index: usize },
    #[error(
        "the {what} is inside keep-out zone {index} (radius {radius:.1} m, {distance:.1} m from its centre)"
    )]
    InsideKeepOut {
        what: &'static str,
        index: usize,
        radius: f64,
        distance: f64,
    },
    #[error("no walk joins start and target")]
    NoPath,
    #[error("none of the {tried} walks examined can be flown at v_min = {v_min} m/s or faster: {}",
        unflyable_why(*.best))]
    NoFlyablePath { tried: usize, best: f64, v_min: f64 },
}

/// A walk of the graph with its exact edge exposures and cost at the search speed.
#[derive(Debug, Clone, PartialEq)]
pub struct GraphWalk {
    pub points: Vec<V2>,
    pub exposures: Vec<f64>,
    pub cost: Cost,
}

fn unflyable_why(best: f64) -> String {
    if best < 0.0 {
        "the turn from the start heading onto them does not fit, or they pass through a \
         keep-out zone or out of the operating area"
            .to_string()
    } else {
        format!(
            "the best allows {best:.1} m/s (legs too short for the turns between them; \
             a higher turn-rate limit or a lower v_min helps)"
        )
    }
}

/// Statistics of one search, for logs and benchmarks.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct SearchStats {
    pub walks_enumerated: usize,
    pub exact_edges: usize,
    pub rejected_unflyable: usize,
    /// The highest speed any rejected walk could be flown at (negative: not at all).
    pub best_rejected_speed: f64,
    /// The search stopped at its walk cap before proving its k paths the best.
    pub truncated: bool,
}

/// The planner for one threat set and operating area, shared by every UAV planning against it
/// (edge exposures are computed once).
pub struct Planner {
    field: ThreatField,
    graph: VoronoiGraph,
    len: Vec<f64>,
    lower: Vec<f64>,
    /// Exact exposure per base edge, NaN until needed.
    exact: Vec<f64>,
    exact_count: usize,
    /// Hard keep-out discs `(centre, radius + margin)` no smoothed path may enter (a fence's
    /// exclusion circles); they do not change costs, only which walks, at which speeds, are
    /// offered.
    keep_out: Vec<(V2, f64)>,
    /// The operating area: the start and the target must be in it.
    area: Rect,
    /// Clearance kept from the area's edges and the keep-outs for tracking error (m).
    margin: f64,
    /// Short-leg merging ([`merge::merge_short_legs`]) on: always, but for the mutation test.
    merging: bool,
}

/// Most walks looked at in one search before giving up on finding k flyable ones.
const WALK_CAP: usize = 20_000;

/// Room kept between the graph and the area's edge, per metre of the widest corner radius:
/// a corner of up to 150 degrees there swings at most 0.605 radii past its legs' lines (a right
/// angle 0.187; a sharper one is slowed to what fits, exactly, [`Route::area_speed`]). On the
/// field study, 0.19 left the 10th-percentile speed share at 0.13-0.30 on 60 threats, 0.4 at
/// 0.28-0.71, 0.6 at 0.46-0.81.
pub const EDGE_ROOM: f64 = 0.6;

impl Planner {
    /// The planner for `threats` in `area`, smoothed paths kept inside it with no margin and
    /// the graph on the whole area (corners on its edge that swing out are not flown: give
    /// them room with [`Planner::with_margin`]).
    pub fn new(threats: &[V2], area: Rect) -> Result<Planner, WppError> {
        Planner::with_margin(threats, area, 0.0, 0.0)
    }

    /// The planner for `threats` in `area` with smoothed paths proven `margin` metres clear of
    /// its edges and of the keep-outs, and the graph `room` further in so that corners on its
    /// edge can swing out ([`EDGE_ROOM`] times the widest corner radius for right angles).
    pub fn with_margin(
        threats: &[V2],
        area: Rect,
        margin: f64,
        room: f64,
    ) -> Result<Planner, WppError> {
        if !(margin >= 0.0 && margin.is_finite() && room >= 0.0 && room.is_finite()) {
            return Err(WppError::BadParams(
                "margin and room must be finite and >= 0",
            ));
        }
        let graph_area = area.grow(-(margin + room));
        if !(graph_area.min.x < graph_area.max.x && graph_area.min.y < graph_area.max.y) {
            return Err(WppError::BadParams(
                "the area is too small for its margin and the corners' room",
            ));
        }
        let graph = VoronoiGraph::build(threats, graph_area)?;
        let field = ThreatField::new(threats.to_vec());
        let verts = graph.vertices();
        let mut len = Vec::with_capacity(graph.edges().len());
        let mut lower = Vec::with_capacity(graph.edges().len());
        for &[u, v] in graph.edges() {
            let (a, b) = (verts[u as usize], verts[v as usize]);
            len.push((b - a).norm());
            lower.push(field.exposure_lower_bound(a, b));
        }
        let exact = vec![f64::NAN; len.len()];
        Ok(Planner {
            field,
            graph,
            len,
            lower,
            exact,
            exact_count: 0,
            keep_out: Vec::new(),
            area,
            margin,
            merging: true,
        })
    }

    /// Turns short-leg merging off (or on again), only to show what it does: the field study's
    /// mutation test plans without it and must see its targets missed.
    pub fn set_short_leg_merging(&mut self, on: bool) {
        self.merging = on;
    }

    /// Where smoothed paths from `start` must stay: the area less the margin, or the whole
    /// area for a start already within the margin of its edge.
    fn inside(&self, start: V2) -> Rect {
        let inner = self.area.grow(-self.margin);
        if inner.contains(start) {
            inner
        } else {
            self.area
        }
    }

    /// Sets the keep-out discs `(centre, radius)` for the searches that follow.
    pub fn set_keep_out(&mut self, discs: Vec<(V2, f64)>) -> Result<(), WppError> {
        if let Some(index) = discs
            .iter()
            .position(|(c, r)| !(c.x.is_finite() && c.y.is_finite() && r.is_finite() && *r >= 0.0))
        {
            return Err(WppError::BadKeepOut { index });
        }
        self.keep_out = discs
            .into_iter()
            .map(|(c, r)| (c, r + self.margin))
            .collect();
        Ok(())
    }

    /// The operating area (the start and the target must be in it).
    pub fn area(&self) -> Rect {
        self.area
    }

    pub fn graph(&self) -> &VoronoiGraph {
        &self.graph
    }

    pub fn field(&self) -> &ThreatField {
        &self.field
    }

    fn exact_base(&mut self, e: usize) -> f64 {
        if self.exact[e].is_nan() {
            let [u, v] = self.graph.edges()[e];
            let verts = self.graph.vertices();
            self.exact[e] = self.field.exposure(verts[u as usize], verts[v as usize]);
            self.exact_count += 1;
        }
        self.exact[e]
    }

    /// Replaces every lower bound by the exact exposure: the search then never needs the
    /// stopping rule's guarantee (the reference the lazy search is tested against).
    #[cfg(test)]
    fn make_exact(&mut self) {
        for e in 0..self.len.len() {
            self.lower[e] = self.exact_base(e);
        }
    }

    fn check(&self, veh: &Uav, params: &SearchParams) -> Result<(), WppError> {
        let finite = [
            veh.start.x,
            veh.start.y,
            veh.target.x,
            veh.target.y,
            veh.heading,
            veh.v_min,
            veh.v_max,
            veh.turn_rate,
        ];
        if finite.iter().any(|x| !x.is_finite()) {
            return Err(WppError::BadVehicle("every value must be finite"));
        }
        if !(veh.v_min > 0.0 && veh.v_min <= veh.v_max) {
            return Err(WppError::BadVehicle("need 0 < v_min <= v_max"));
        }
        if veh.turn_rate <= 0.0 {
            return Err(WppError::BadVehicle("turn rate must be positive"));
        }
        if veh.start == veh.target {
            return Err(WppError::BadVehicle("start and target coincide"));
        }
        let w = params.weights;
        if !(w.kappa >= 0.0 && w.kappa <= 1.0) {
            return Err(WppError::BadParams("kappa must be in [0, 1]"));
        }
        if !(w.c_threat >= 0.0 && w.c_threat.is_finite() && w.c_fuel >= 0.0 && w.c_fuel.is_finite())
        {
            return Err(WppError::BadParams(
                "cost constants must be finite and >= 0",
            ));
        }
        if let Some(v) = params.search_speed {
            if !(v > 0.0 && v.is_finite()) {
                return Err(WppError::BadParams("search speed must be positive"));
            }
        }
        for (what, pos) in [("start", veh.start), ("target", veh.target)] {
            if !self.area.contains(pos) {
                return Err(WppError::OutsideArea { what, pos });
            }
            if let Some(index) = self.field.threats().iter().position(|&h| h == pos) {
                return Err(WppError::ThreatOnEndpoint { what, index });
            }
            for (index, &(c, radius)) in self.keep_out.iter().enumerate() {
                let distance = (pos - c).norm();
                if distance <= radius {
                    return Err(WppError::InsideKeepOut {
                        what,
                        index,
                        radius,
                        distance,
                    });
                }
            }
        }
        Ok(())
    }

    /// The k best flyable candidate paths for `veh`, best first.
    pub fn plan(
        &mut self,
        veh: &Uav,
        params: &SearchParams,
    ) -> Result<(Vec<Candidate>, SearchStats), WppError> {
        let w = params.weights;
        let vs = params.search_speed.unwrap_or(0.5 * (veh.v_min + veh.v_max));
        // The entry depends only on a walk's first vertex: work it out once per vertex.
        let mut entries: std::collections::HashMap<u32, Vec<Entry>> = Default::default();
        let mut keep_out_cache = crate::dts::KeepOutCache::default();
        let mut leg_costs = flyable::LegCosts::default();
        self.search(
            veh,
            params,
            |me, aug, walk| {
                let first = walk.vertices[1];
                let options = entries.entry(first).or_insert_with(|| {
                    let next = if walk.vertices.len() == 2 {
                        veh.target
                    } else {
                        aug.points[first as usize]
                    };
                    entry_options(me, veh, next, vs, w)
                });
                let limits = Limits {
                    keep_out: &me.keep_out,
                    area: me.inside(veh.start),
                    merging: me.merging,
                    field: &me.field,
                    weights: w,
                    speed: vs,
                };
                flyable_route(
                    veh,
                    aug,
                    &walk.vertices,
                    options,
                    &limits,
                    &mut keep_out_cache,
                    &mut leg_costs,
                )
            },
            |me, _, walk, exposures, _cost, f: Flyable| {
                me.candidate(
                    veh,
                    f.route,
                    f.v_hi,
                    f.arc_exposure,
                    (!f.merged).then_some(walk.vertices.len()),
                    exposures,
                    vs,
                    w,
                )
            },
        )
        .map(|(mut c, stats)| {
            // Ranked by what is flown: a merged route may cost a little more or less than its
            // walk (stable, so equal costs keep the walks' order).
            c.sort_by(|a, b| a.search_cost.total_cmp(&b.search_cost));
            (c, stats)
        })
    }

    /// The k cheapest walks of the graph for `veh`, best first, whether flyable or not (the
    /// graph search on its own, as benchmarked and as compared with brute force).
    pub fn best_walks(
        &mut self,
        veh: &Uav,
        params: &SearchParams,
    ) -> Result<(Vec<GraphWalk>, SearchStats), WppError> {
        self.search(
            veh,
            params,
            |_, _, _| Ok(()),
            |_, aug, walk, exposures, cost, ()| {
                Some(GraphWalk {
                    points: walk
                        .vertices
                        .iter()
                        .map(|&v| aug.points[v as usize])
                        .collect(),
                    exposures: exposures.to_vec(),
                    cost,
                })
            },
        )
    }

    /// Walks in exact-cost order (ties by vertex sequence). `pre` looks at a walk's geometry
    /// first and may reject it (with the best speed it would allow) before any exact sum is
    /// paid for; `accept` turns it into a result. The search stops once `k` accepted results are
    /// certainly the best.
    fn search<T, P>(
        &mut self,
        veh: &Uav,
        params: &SearchParams,
        mut pre: impl FnMut(&Self, &Augmented, &walks::Walk) -> Result<P, f64>,
        mut accept: impl FnMut(&Self, &Augmented, &walks::Walk, &[f64], Cost, P) -> Option<T>,
    ) -> Result<(Vec<T>, SearchStats), WppError> {
        self.check(veh, params)?;
        if params.k == 0 {
            return Err(WppError::BadParams("k must be at least 1"));
        }
        let vs = params.search_speed.unwrap_or(0.5 * (veh.v_min + veh.v_max));
        let w = params.weights;
        let aug = self.augment(veh);
        let cost_of = |len: f64, exposure: f64| Cost::new(w.cost(len, exposure, vs), len);
        let base = self.graph.edges().len();
        let mut edge_list: Vec<([u32; 2], Cost)> = Vec::with_capacity(base + aug.extra.len());
        for (e, &ends) in self.graph.edges().iter().enumerate() {
            let i = if self.exact[e].is_nan() {
                self.lower[e]
            } else {
                self.exact[e]
            };
            edge_list.push((ends, cost_of(self.len[e], i)));
        }
        for x in &aug.extra {
            edge_list.push((x.ends, cost_of(x.len, x.exposure)));
        }
        let graph = WalkGraph::new(aug.points.len(), &edge_list);
        let mut stats = SearchStats {
            best_rejected_speed: f64::NEG_INFINITY,
            ..SearchStats::default()
        };
        let before = self.exact_count;
        let mut found: Vec<(Cost, Vec<u32>, T)> = Vec::new();
        let mut any_walk = false;
        for walk in KWalks::new(&graph, aug.s, aug.t) {
            stats.walks_enumerated += 1;
            any_walk = true;
            if found.len() >= params.k
                && walk.cost.total_cmp(&found[params.k - 1].0) == Ordering::Greater
            {
                break;
            }
            if stats.walks_enumerated > WALK_CAP {
                stats.truncated = true;
                break;
            }
            let pre_ok = match pre(self, &aug, &walk) {
                Ok(p) => p,
                Err(speed) => {
                    stats.rejected_unflyable += 1;
                    stats.best_rejected_speed = stats.best_rejected_speed.max(speed);
                    continue;
                }
            };
            // Exact cost, summed along the walk from the start as the search sums.
            let mut exact = Cost::ZERO;
            let mut exposures = Vec::with_capacity(walk.edges.len());
            for &e in &walk.edges {
                let e = e as usize;
                let (len, i) = if e < base {
                    (self.len[e], self.exact_base(e))
                } else {
                    let x = &aug.extra[e - base];
                    (x.len, x.exposure)
                };
                exposures.push(i);
                exact = exact + cost_of(len, i);
            }
            if !exact.is_finite() {
                continue;
            }
            match accept(self, &aug, &walk, &exposures, exact, pre_ok) {
                Some(c) => {
                    let at = found
                        .binary_search_by(|(fc, fv, _)| {
                            fc.total_cmp(&exact).then_with(|| fv.cmp(&walk.vertices))
                        })
                        .unwrap_or_else(|i| i);
                    found.insert(at, (exact, walk.vertices, c));
                }
                None => stats.rejected_unflyable += 1,
            }
        }
        stats.exact_edges = self.exact_count - before;
        if found.is_empty() {
            return Err(if any_walk {
                WppError::NoFlyablePath {
                    tried: stats.walks_enumerated,
                    best: stats.best_rejected_speed,
                    v_min: veh.v_min,
                }
            } else {
                WppError::NoPath
            });
        }
        found.truncate(params.k);
        Ok((found.into_iter().map(|(_, _, c)| c).collect(), stats))
    }

    /// The candidate for a flyable route: made from a walk of `n` vertices as it stands (`Some(n)`:
    /// the exposures of the walk's inner edges are reused), or with short legs merged (`None`:
    /// every leg of the route is summed afresh). Its search cost is the route's own.
    #[allow(clippy::too_many_arguments)]
    fn candidate(
        &self,
        veh: &Uav,
        route: Route,
        v_hi: f64,
        arc_exposure: Option<f64>,
        walk_len: Option<usize>,
        exposures: &[f64],
        vs: f64,
        w: CostWeights,
    ) -> Option<Candidate> {
        let wp = route.waypoints();
        let mut exposure = match route.entry_arc() {
            Some(a) => arc_exposure.unwrap_or_else(|| self.field.arc_exposure(a)),
            None => 0.0,
        };
        match walk_len {
            // Graph edges strictly inside the walk are exact already; the first and the last
            // segments of the route are recomputed for the exact start, entry point and target.
            Some(n) => {
                let first_inner = wp.len() - (n - 1); // the walk's second vertex in the route
                for s in wp[..=first_inner].windows(2) {
                    exposure += self.field.exposure(s[0], s[1]);
                }
                if n >= 3 {
                    exposure += exposures[1..n - 2].iter().sum::<f64>();
                    exposure += self.field.exposure(wp[wp.len() - 2], wp[wp.len() - 1]);
                }
            }
            None => {
                for s in wp.windows(2) {
                    exposure += self.field.exposure(s[0], s[1]);
                }
            }
        }
        let search_cost = w.cost(route.length(), exposure, vs);
        let length = route.length();
        let piece = Piece::for_path(length, exposure, veh.v_min, v_hi, &w)?;
        Some(Candidate {
            route,
            length,
            exposure,
            search_cost,
            v_lo: veh.v_min,
            v_hi,
            piece,
        })
    }

    /// The base graph plus this vehicle's start and target, joined to the corners of their cells
    /// and of the cells next to them.
    fn augment(&self, veh: &Uav) -> Augmented {
        let g = &self.graph;
        let mut points: Vec<V2> = g.vertices().to_vec();
        let node = |p: V2, points: &mut Vec<V2>| match g.vertex_at(p) {
            Some(v) => v,
            None => {
                points.push(p);
                (points.len() - 1) as u32
            }
        };
        let s = node(veh.start, &mut points);
        let t = node(veh.target, &mut points);
        let mut extra: Vec<Extra> = Vec::new();
        let mut seen = std::collections::BTreeSet::new();
        for &(p, id) in &[(veh.start, s), (veh.target, t)] {
            // The corners of its own cell and of the cells next to it, each in a straight line
            // clear of the keep-outs (the area is convex and holds both ends): more ways to
            // leave the start on its heading, and to reach the target, than its own cell's.
            let own = g.cell_of(p);
            let mut near: Vec<u32> = g.cell(own).to_vec();
            for c in g.neighbours(own) {
                near.extend_from_slice(g.cell(c));
            }
            for v in near {
                let q = points[v as usize];
                let clear = self
                    .keep_out
                    .iter()
                    .all(|&(h, r)| crate::geom::point_segment_distance(h, p, q) >= r);
                if v != id && clear && seen.insert((id.min(v), id.max(v))) {
                    extra.push(Extra {
                        ends: [id, v],
                        len: (q - p).norm(),
                        exposure: self.field.exposure(p, q),
                    });
                }
            }
        }
        if g.cell_of(veh.start) == g.cell_of(veh.target) && seen.insert((s.min(t), s.max(t))) {
            extra.push(Extra {
                ends: [s, t],
                len: (veh.target - veh.start).norm(),
                exposure: self.field.exposure(veh.start, veh.target),
            });
        }
        Augmented {
            points,
            extra,
            s,
            t,
        }
    }
}

struct Extra {
    ends: [u32; 2],
    len: f64,
    exposure: f64,
}

struct Augmented {
    points: Vec<V2>,
    extra: Vec<Extra>,
    s: u32,
    t: u32,
}

#[cfg(test)]
mod tests;
