//! Waypoint Path Planner: Voronoi graph of the threats, edge costs, k best walks, and the
//! flyable speed range of each walk.
//!
//! Edge cost (DESIGN.md section 2), at the search speed `v_s` (by default the middle of the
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

pub mod merge;
pub mod study;
pub mod voronoi;
pub mod walks;

use std::cmp::Ordering;

use crate::cf::{CostWeights, Piece};
use crate::dts::Route;
use crate::exposure::ThreatField;
use crate::geom::{Rect, V2};
use voronoi::{VoronoiError, VoronoiGraph};
use walks::{Cost, KWalks, WalkGraph};

/// One UAV as the planner sees it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Vehicle {
    pub start: V2,
    /// Current heading (rad, from north towards east).
    pub heading: f64,
    pub target: V2,
    pub v_min: f64,
    pub v_max: f64,
    /// Turn-rate limit `c` (rad/s).
    pub turn_rate: f64,
}

impl Vehicle {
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
        })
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

    fn check(&self, veh: &Vehicle, params: &SearchParams) -> Result<(), WppError> {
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
        veh: &Vehicle,
        params: &SearchParams,
    ) -> Result<(Vec<Candidate>, SearchStats), WppError> {
        let w = params.weights;
        let vs = params.search_speed.unwrap_or(0.5 * (veh.v_min + veh.v_max));
        // The entry depends only on a walk's first vertex: work it out once per vertex.
        let mut entries: std::collections::HashMap<u32, Vec<Entry>> = Default::default();
        let mut keep_out_cache = crate::dts::KeepOutCache::default();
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
                flyable_route(
                    veh,
                    aug,
                    &walk.vertices,
                    options,
                    &me.keep_out,
                    me.inside(veh.start),
                    &mut keep_out_cache,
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
        veh: &Vehicle,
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
        veh: &Vehicle,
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
        veh: &Vehicle,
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
    fn augment(&self, veh: &Vehicle) -> Augmented {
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

/// One way of leaving the start for a given first waypoint, with what its own part (the turn
/// and the straight to that waypoint) costs at the search speed.
#[derive(Debug, Clone, Copy)]
enum Entry {
    /// Turn at once (either side) onto the line to the first waypoint; the cost, and the
    /// turn's own exposure (kept for the candidate, so it is summed once).
    Arc(crate::dts::EntryArc, f64, f64),
    /// Fly on along the heading to an entry point and turn there (`None`: already on course).
    Point(Option<V2>, f64),
}

/// The entries to try for the first waypoint `next`, cheapest first: the entry turns to the
/// right and to the left that exist, and the entry point along the heading.
fn entry_options(me: &Planner, veh: &Vehicle, next: V2, vs: f64, w: CostWeights) -> Vec<Entry> {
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
    fn cost(&self) -> f64 {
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
fn flyable_route(
    veh: &Vehicle,
    aug: &Augmented,
    vertices: &[u32],
    entries: &[Entry],
    keep_out: &[(V2, f64)],
    area: Rect,
    keep_out_cache: &mut crate::dts::KeepOutCache,
) -> Result<Flyable, f64> {
    // The walk's points, with the exact start and target (they may have merged into a vertex
    // within the tolerance).
    let mut pts: Vec<V2> = vertices.iter().map(|&v| aug.points[v as usize]).collect();
    let n = pts.len();
    pts[0] = veh.start;
    pts[n - 1] = veh.target;
    let mut best_rejected = -1.0f64;
    for entry in entries {
        match flyable_with(veh, &pts, entry, keep_out, area, keep_out_cache) {
            Ok(r) => return Ok(r),
            Err(v) => best_rejected = best_rejected.max(v),
        }
    }
    Err(best_rejected)
}

/// A route that can be flown: up to `v_hi`, made by merging short legs or not, and the
/// exposure of its entry turn when already summed.
struct Flyable {
    route: Route,
    v_hi: f64,
    merged: bool,
    arc_exposure: Option<f64>,
}

/// [`flyable_route`] with one entry.
fn flyable_with(
    veh: &Vehicle,
    pts: &[V2],
    entry: &Entry,
    keep_out: &[(V2, f64)],
    area: Rect,
    keep_out_cache: &mut crate::dts::KeepOutCache,
) -> Result<Flyable, f64> {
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
    if v_walk < veh.v_max {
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
        let clear = |a: V2, b: V2| {
            area.contains(a)
                && area.contains(b)
                && keep_out
                    .iter()
                    .all(|&(h, r)| crate::geom::point_segment_distance(h, a, b) >= r)
        };
        let removed = merge::merge_short_legs(
            &mut wp,
            first_free,
            fixed.map(|_| veh.entry_radius()),
            veh.v_max,
            veh.turn_rate,
            clear,
        );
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
fn approach_speed(r: &Route, veh: &Vehicle, has_entry: bool) -> f64 {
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
mod tests {
    use super::*;

    fn weights() -> CostWeights {
        CostWeights {
            kappa: 0.5,
            c_threat: 1e9,
            c_fuel: 1e-4,
        }
    }

    fn vehicle(start: V2, target: V2) -> Vehicle {
        Vehicle {
            start,
            heading: 0.7,
            target,
            v_min: 18.0,
            v_max: 30.0,
            turn_rate: 20f64.to_radians(),
        }
    }

    fn area() -> Rect {
        Rect {
            min: V2::new(-500.0, -500.0),
            max: V2::new(5500.0, 5500.0),
        }
    }

    /// The planner for these tests' vehicles: room at the graph's edge for their corners.
    fn planner(threats: &[V2]) -> Planner {
        let room = EDGE_ROOM * vehicle(V2::zeros(), V2::zeros()).entry_radius();
        Planner::with_margin(threats, area(), 0.0, room).unwrap()
    }

    fn lattice(n: usize, seed: u64) -> Vec<V2> {
        crate::oracle::random_points(n, 5000.0, seed)
    }

    #[test]
    fn plans_k_flyable_paths_in_cost_order() {
        let threats = lattice(33, 7);
        let mut p = planner(&threats);
        let params = SearchParams {
            k: 10,
            weights: weights(),
            search_speed: None,
        };
        let (c, _) = p
            .plan(
                &vehicle(V2::new(100.0, 200.0), V2::new(4600.0, 4500.0)),
                &params,
            )
            .unwrap();
        assert_eq!(c.len(), 10);
        assert!(c.windows(2).all(|w| w[0].search_cost <= w[1].search_cost));
        for cand in &c {
            let wp = cand.route.waypoints();
            assert_eq!(cand.route.start(), V2::new(100.0, 200.0));
            assert_eq!(*wp.last().unwrap(), V2::new(4600.0, 4500.0));
            assert!(cand.v_hi >= cand.v_lo && cand.v_lo == 18.0);
            // The smoother flies it at both ends of its speed range.
            for v in [cand.v_lo, cand.v_hi] {
                let path = cand.route.smooth(v, 20f64.to_radians()).unwrap();
                assert!((path.length() - cand.length).abs() < 1e-9 * cand.length);
            }
            // Exposure is the exact sum along the route, its entry turn included.
            let turn = cand
                .route
                .entry_arc()
                .map_or(0.0, |a| p.field().arc_exposure(a));
            let direct: f64 = turn
                + wp.windows(2)
                    .map(|s| p.field().exposure(s[0], s[1]))
                    .sum::<f64>();
            assert!((direct - cand.exposure).abs() <= 1e-12 * direct);
        }
    }

    /// Keep-out discs round a few threats: every candidate, flown at either end of its speed
    /// range, stays out of them; the best path changes; a target inside one is an error.
    #[test]
    fn keep_out_discs_are_never_entered() {
        let threats = lattice(33, 7);
        let mut p = planner(&threats);
        let params = SearchParams {
            k: 10,
            weights: weights(),
            search_speed: None,
        };
        let veh = vehicle(V2::new(100.0, 200.0), V2::new(4600.0, 4500.0));
        let (free, _) = p.plan(&veh, &params).unwrap();
        // Discs on two corners of the free best path: it must go another way.
        let wp = free[0].route.waypoints();
        let discs = vec![(wp[3], 150.0), (wp[wp.len() - 3], 150.0)];
        p.set_keep_out(discs.clone()).unwrap();
        let (kept, _) = p.plan(&veh, &params).unwrap();
        assert_ne!(kept[0].route.waypoints(), free[0].route.waypoints());
        for cand in &kept {
            for v in [cand.v_lo, cand.v_hi] {
                let path = cand.route.smooth(v, veh.turn_rate).unwrap();
                for prim in path.prims() {
                    for k in 0..=100 {
                        let q = prim.at(prim.length * k as f64 / 100.0);
                        assert!(discs.iter().all(|&(h, r)| (q - h).norm() >= r));
                    }
                }
            }
        }
        let inside = vec![(veh.target + V2::new(30.0, 0.0), 50.0)];
        p.set_keep_out(inside).unwrap();
        assert!(matches!(
            p.plan(&veh, &params),
            Err(WppError::InsideKeepOut { what: "target", .. })
        ));
        assert!(p.set_keep_out(vec![(V2::zeros(), f64::NAN)]).is_err());
    }

    proptest::proptest! {
        #![proptest_config(proptest::prelude::ProptestConfig::with_cases(120))]

        /// The lazy search (lower bounds, exact sums on demand) returns exactly the walks an
        /// all-exact search returns: same vertices, same costs to the bit, same order.
        #[test]
        fn lazy_search_equals_all_exact(m in 0usize..120, seed in 0u64..10_000, k in 1usize..15,
                                        sx in 0.0..5000.0f64, sy in 0.0..5000.0f64,
                                        tx in 0.0..5000.0f64, ty in 0.0..5000.0f64) {
            let threats = lattice(m, seed);
            let veh = vehicle(V2::new(sx, sy), V2::new(tx, ty));
            proptest::prop_assume!((veh.target - veh.start).norm() > 1.0);
            proptest::prop_assume!(!threats.contains(&veh.start) && !threats.contains(&veh.target));
            let params = SearchParams { k, weights: weights(), search_speed: None };
            let mut lazy = planner(&threats);
            let mut eager = planner(&threats);
            eager.make_exact();
            let a = lazy.best_walks(&veh, &params).map(|r| r.0);
            let b = eager.best_walks(&veh, &params).map(|r| r.0);
            proptest::prop_assert_eq!(a, b);
        }
    }

    #[test]
    fn start_and_target_outside_the_threats_hull() {
        // Threats in the middle, start and target far out in unbounded (before clipping) cells.
        let threats: Vec<V2> = (0..6)
            .map(|i| V2::new(2000.0 + 150.0 * i as f64, 2500.0 + 90.0 * (i % 2) as f64))
            .collect();
        let mut p = planner(&threats);
        let params = SearchParams {
            k: 4,
            weights: weights(),
            search_speed: None,
        };
        let (c, _) = p
            .plan(
                &vehicle(V2::new(-400.0, -400.0), V2::new(5400.0, 5400.0)),
                &params,
            )
            .unwrap();
        assert_eq!(c.len(), 4);
    }

    #[test]
    fn degenerate_threat_sets_still_give_paths() {
        let params = SearchParams {
            k: 5,
            weights: weights(),
            search_speed: Some(25.0),
        };
        let veh = vehicle(V2::new(100.0, 200.0), V2::new(4600.0, 4500.0));
        let sets: Vec<Vec<V2>> = vec![
            vec![],
            vec![V2::new(2500.0, 2500.0)],
            vec![V2::new(2000.0, 2500.0), V2::new(3000.0, 2500.0)],
            (0..8)
                .map(|i| V2::new(600.0 * i as f64, 600.0 * i as f64 + 300.0))
                .collect(),
            vec![V2::new(2000.0, 2000.0); 5],
            // Co-circular: eight sites on a circle, one Voronoi vertex of degree eight.
            (0..8)
                .map(|i| {
                    let a = std::f64::consts::FRAC_PI_4 * i as f64;
                    V2::new(2500.0 + 800.0 * a.cos(), 2500.0 + 800.0 * a.sin())
                })
                .collect(),
            // A square lattice: every Voronoi vertex is degenerate.
            (0..25)
                .map(|i| {
                    V2::new(
                        500.0 + 1000.0 * (i / 5) as f64,
                        700.0 + 1000.0 * (i % 5) as f64,
                    )
                })
                .collect(),
        ];
        for t in sets {
            let mut p = planner(&t);
            let (c, _) = p
                .plan(&veh, &params)
                .unwrap_or_else(|e| panic!("{t:?}: {e}"));
            assert!(!c.is_empty());
        }
    }

    #[test]
    fn endpoint_problems_are_errors() {
        let threats = lattice(20, 3);
        let mut p = planner(&threats);
        let params = SearchParams {
            k: 3,
            weights: weights(),
            search_speed: None,
        };
        let on = vehicle(threats[4], V2::new(4600.0, 4500.0));
        assert_eq!(
            p.plan(&on, &params).unwrap_err(),
            WppError::ThreatOnEndpoint {
                what: "start",
                index: 4
            }
        );
        let out = vehicle(V2::new(-900.0, 0.0), V2::new(4600.0, 4500.0));
        assert!(matches!(
            p.plan(&out, &params),
            Err(WppError::OutsideArea { what: "start", .. })
        ));
        let mut bad = vehicle(V2::new(100.0, 200.0), V2::new(4600.0, 4500.0));
        bad.v_min = 40.0;
        assert!(matches!(
            p.plan(&bad, &params),
            Err(WppError::BadVehicle(_))
        ));
        bad.v_min = f64::NAN;
        assert!(matches!(
            p.plan(&bad, &params),
            Err(WppError::BadVehicle(_))
        ));
    }
}
