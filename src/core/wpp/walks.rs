//! The k cheapest walks from start to target, edges usable both ways, no immediate reversal.
//!
//! The paper's "Eppstein with edges both ways and no back-tracking" is the k shortest paths
//! problem (repeated vertices allowed) on the directed line graph: one node per directed edge
//! `u->v`, an arc to every `v->w` over a different edge, weighted by that edge's cost. The
//! target is terminal (a walk ends on arrival). We solve it with the Recursive Enumeration
//! Algorithm of Jimenez & Marzal (1999), which answers exactly the same problem as Eppstein's
//! but lazily: after one Dijkstra, each further walk costs a few heap operations, so the
//! planner can ask for "one more" until its stopping rule holds.
//!
//! Costs are compared lexicographically as (cost, length): ties in cost, including a problem
//! whose cost is identically zero, fall back to length, and every cycle has positive length,
//! which REA needs to terminate.

use std::cmp::{Ordering, Reverse};
use std::collections::BinaryHeap;
use std::ops::Add;

/// An edge or walk cost: compared by `cost`, then by `length`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Cost {
    pub cost: f64,
    pub length: f64,
}

impl Cost {
    pub const ZERO: Cost = Cost {
        cost: 0.0,
        length: 0.0,
    };

    pub fn new(cost: f64, length: f64) -> Self {
        Cost { cost, length }
    }

    pub fn total_cmp(&self, other: &Cost) -> Ordering {
        self.cost
            .total_cmp(&other.cost)
            .then(self.length.total_cmp(&other.length))
    }

    pub fn is_finite(&self) -> bool {
        self.cost.is_finite() && self.length.is_finite()
    }
}

impl Add for Cost {
    type Output = Cost;
    fn add(self, o: Cost) -> Cost {
        Cost {
            cost: self.cost + o.cost,
            length: self.length + o.length,
        }
    }
}

/// `Cost` with a total order, for heaps.
#[derive(Debug, Clone, Copy)]
struct Key(Cost);
impl PartialEq for Key {
    fn eq(&self, o: &Self) -> bool {
        self.0.total_cmp(&o.0) == Ordering::Equal
    }
}
impl Eq for Key {}
impl PartialOrd for Key {
    fn partial_cmp(&self, o: &Self) -> Option<Ordering> {
        Some(self.cmp(o))
    }
}
impl Ord for Key {
    fn cmp(&self, o: &Self) -> Ordering {
        self.0.total_cmp(&o.0)
    }
}

/// An undirected graph with edge costs, as the walk search needs it.
///
/// Edge ids are the indices of the input slice; edges with a non-finite cost or a loop are
/// kept out of the adjacency (unusable) but keep their ids.
#[derive(Debug, Clone)]
pub struct WalkGraph {
    ends: Vec<[u32; 2]>,
    cost: Vec<Cost>,
    /// CSR: directed edges leaving vertex v are `out[first[v]..first[v + 1]]`.
    first: Vec<u32>,
    out: Vec<u32>,
}

impl WalkGraph {
    pub fn new(vertices: usize, edges: &[([u32; 2], Cost)]) -> Self {
        let mut degree = vec![0u32; vertices + 1];
        let usable = |&([a, b], c): &([u32; 2], Cost)| {
            a != b && (a as usize) < vertices && (b as usize) < vertices && c.is_finite()
        };
        for e in edges.iter().filter(|e| usable(e)) {
            degree[e.0[0] as usize] += 1;
            degree[e.0[1] as usize] += 1;
        }
        let mut first = vec![0u32; vertices + 1];
        for v in 0..vertices {
            first[v + 1] = first[v] + degree[v];
        }
        let mut fill = first.clone();
        let mut out = vec![0u32; first[vertices] as usize];
        for (i, e) in edges.iter().enumerate() {
            if usable(e) {
                let [a, b] = e.0;
                out[fill[a as usize] as usize] = 2 * i as u32;
                fill[a as usize] += 1;
                out[fill[b as usize] as usize] = 2 * i as u32 + 1;
                fill[b as usize] += 1;
            }
        }
        WalkGraph {
            ends: edges.iter().map(|e| e.0).collect(),
            cost: edges.iter().map(|e| e.1).collect(),
            first,
            out,
        }
    }

    pub fn vertex_count(&self) -> usize {
        self.first.len() - 1
    }

    fn out(&self, v: u32) -> &[u32] {
        &self.out[self.first[v as usize] as usize..self.first[v as usize + 1] as usize]
    }

    /// Tail and head of a directed edge id.
    fn tail(&self, d: u32) -> u32 {
        self.ends[(d >> 1) as usize][(d & 1) as usize]
    }
    fn head(&self, d: u32) -> u32 {
        self.ends[(d >> 1) as usize][1 - (d & 1) as usize]
    }
}

/// One walk: its vertices (start first, target last), undirected edge ids, and cost.
#[derive(Debug, Clone, PartialEq)]
pub struct Walk {
    pub vertices: Vec<u32>,
    pub edges: Vec<u32>,
    pub cost: Cost,
}

const NONE: u32 = u32::MAX;

#[derive(Debug, Clone, Copy)]
struct Rec {
    cost: Cost,
    pred: u32,
    /// Which path to `pred` (1-based) this one extends.
    pred_k: u32,
}

/// Walks in nondecreasing cost, one per `next()`.
pub struct KWalks<'g> {
    g: &'g WalkGraph,
    s: u32,
    t: u32,
    src: u32,
    sink: u32,
    /// The best path to each node (Dijkstra's tree); `cost.cost` infinite if unreachable.
    first: Vec<Rec>,
    /// Paths 2, 3, ... to each node, computed on demand.
    more: Vec<Vec<Rec>>,
    cand: Vec<BinaryHeap<Reverse<(Key, u32, u32)>>>,
    cand_init: Vec<bool>,
    extended: Vec<u32>,
    exhausted: Vec<bool>,
    on_stack: Vec<bool>,
    emitted: usize,
}

impl<'g> KWalks<'g> {
    pub fn new(g: &'g WalkGraph, s: u32, t: u32) -> Self {
        let m = g.ends.len() as u32;
        let nodes = 2 * m as usize + 2;
        let mut me = KWalks {
            g,
            s,
            t,
            src: 2 * m,
            sink: 2 * m + 1,
            first: Vec::new(),
            more: vec![Vec::new(); nodes],
            cand: (0..nodes).map(|_| BinaryHeap::new()).collect(),
            cand_init: vec![false; nodes],
            extended: vec![1; nodes],
            exhausted: vec![false; nodes],
            on_stack: vec![false; nodes],
            emitted: 0,
        };
        if (s as usize) < g.vertex_count() && (t as usize) < g.vertex_count() && s != t {
            me.dijkstra();
        } else {
            me.exhausted.iter_mut().for_each(|x| *x = true);
        }
        me
    }

    /// How many paths to `n` are known.
    #[inline]
    fn known(&self, n: u32) -> usize {
        let reachable = self
            .first
            .get(n as usize)
            .is_some_and(|r| r.cost.cost.is_finite());
        if reachable {
            1 + self.more[n as usize].len()
        } else {
            0
        }
    }

    /// The k-th (1-based) path to `n`, which must be known.
    #[inline]
    fn path(&self, n: u32, k: usize) -> Rec {
        if k == 1 {
            self.first[n as usize]
        } else {
            self.more[n as usize][k - 2]
        }
    }

    /// Weight of the arc into line-graph node `n`.
    fn w(&self, n: u32) -> Cost {
        if n == self.sink {
            Cost::ZERO
        } else {
            self.g.cost[(n >> 1) as usize]
        }
    }

    fn successors(&self, n: u32, f: &mut impl FnMut(u32)) {
        if n == self.src {
            self.g.out(self.s).iter().for_each(|&d| f(d));
        } else if n != self.sink {
            let v = self.g.head(n);
            if v == self.t {
                f(self.sink);
            } else {
                for &d in self.g.out(v) {
                    if d != (n ^ 1) {
                        f(d);
                    }
                }
            }
        }
    }

    fn predecessors(&self, n: u32, f: &mut impl FnMut(u32)) {
        if n == self.src {
            return;
        }
        if n == self.sink {
            self.g.out(self.t).iter().for_each(|&o| f(o ^ 1));
            return;
        }
        let u = self.g.tail(n);
        if u == self.t {
            return; // walks end on arrival: nothing leaves the target
        }
        if u == self.s {
            f(self.src);
        }
        for &o in self.g.out(u) {
            if o != n {
                f(o ^ 1);
            }
        }
    }

    fn dijkstra(&mut self) {
        let nodes = self.more.len();
        let unreached = Rec {
            cost: Cost::new(f64::INFINITY, f64::INFINITY),
            pred: NONE,
            pred_k: 1,
        };
        let mut first = vec![unreached; nodes];
        let mut done = vec![false; nodes];
        // Non-negative floats order as their bit patterns: compare integers, not floats.
        let key = |c: Cost| ((c.cost + 0.0).to_bits(), (c.length + 0.0).to_bits());
        let mut heap = BinaryHeap::new();
        first[self.src as usize].cost = Cost::ZERO;
        heap.push(Reverse((key(Cost::ZERO), self.src)));
        while let Some(Reverse((_, n))) = heap.pop() {
            if done[n as usize] {
                continue;
            }
            done[n as usize] = true;
            let c = first[n as usize].cost;
            let mut relax = |m: u32| {
                if done[m as usize] {
                    return;
                }
                let nc = c + self.w(m);
                if nc.total_cmp(&first[m as usize].cost) == Ordering::Less {
                    first[m as usize] = Rec {
                        cost: nc,
                        pred: n,
                        pred_k: 1,
                    };
                    heap.push(Reverse((key(nc), m)));
                }
            };
            self.successors(n, &mut relax);
        }
        for (n, r) in first.iter().enumerate() {
            if !r.cost.cost.is_finite() {
                self.exhausted[n] = true;
            }
        }
        self.first = first;
    }

    fn init_candidates(&mut self, n: u32) {
        let tree = self.first[n as usize].pred;
        let wn = self.w(n);
        let mut found = Vec::new();
        self.predecessors(n, &mut |p| {
            if p != tree {
                found.push(p);
            }
        });
        for p in found {
            if self.known(p) >= 1 {
                let c = self.first[p as usize].cost + wn;
                self.cand[n as usize].push(Reverse((Key(c), p, 1)));
            }
        }
        self.cand_init[n as usize] = true;
    }

    /// Makes sure the k-th path (1-based) to `n0` is computed, if it exists.
    fn ensure(&mut self, n0: u32, k0: usize) -> bool {
        let mut stack: Vec<(u32, usize)> = vec![(n0, k0)];
        self.on_stack[n0 as usize] = true;
        while let Some(&(n, k)) = stack.last() {
            let ni = n as usize;
            if self.known(n) >= k || self.exhausted[ni] || n == self.src {
                if n == self.src && self.known(n) < k {
                    self.exhausted[ni] = true;
                }
                self.on_stack[ni] = false;
                stack.pop();
                continue;
            }
            if !self.cand_init[ni] {
                self.init_candidates(n);
            }
            if (self.extended[ni] as usize) < k {
                // The (k-1)-th path is pi^j(p) + n; its successor pi^(j+1)(p) + n is a candidate.
                let last = self.path(n, k - 1);
                let (p, j) = (last.pred, last.pred_k as usize);
                let pi = p as usize;
                if self.known(p) < j + 1 && !self.exhausted[pi] {
                    if self.on_stack[pi] {
                        // Only possible with a zero-cost cycle, which Cost rules out; stop safely.
                        debug_assert!(false, "REA recursion revisited node {p}");
                        self.exhausted[pi] = true;
                    } else {
                        self.on_stack[pi] = true;
                        stack.push((p, j + 1));
                        continue;
                    }
                }
                if self.known(p) > j {
                    let c = self.path(p, j + 1).cost + self.w(n);
                    self.cand[ni].push(Reverse((Key(c), p, j as u32 + 1)));
                }
                self.extended[ni] = k as u32;
            }
            match self.cand[ni].pop() {
                Some(Reverse((Key(cost), pred, pred_k))) => {
                    self.more[ni].push(Rec { cost, pred, pred_k })
                }
                None => self.exhausted[ni] = true,
            }
            self.on_stack[ni] = false;
            stack.pop();
        }
        self.known(n0) >= k0
    }

    fn reconstruct(&self, k: usize) -> Walk {
        let top = self.path(self.sink, k);
        let mut directed = Vec::new();
        let (mut n, mut kk) = (top.pred, top.pred_k as usize);
        while n != self.src {
            directed.push(n);
            let r = self.path(n, kk);
            n = r.pred;
            kk = r.pred_k as usize;
        }
        directed.reverse();
        let mut vertices = Vec::with_capacity(directed.len() + 1);
        vertices.push(self.s);
        vertices.extend(directed.iter().map(|&d| self.g.head(d)));
        Walk {
            vertices,
            edges: directed.iter().map(|&d| d >> 1).collect(),
            cost: top.cost,
        }
    }
}

impl Iterator for KWalks<'_> {
    type Item = Walk;
    fn next(&mut self) -> Option<Walk> {
        if self.exhausted[self.sink as usize] && self.known(self.sink) <= self.emitted {
            return None;
        }
        let k = self.emitted + 1;
        if !self.ensure(self.sink, k) {
            return None;
        }
        self.emitted = k;
        Some(self.reconstruct(k))
    }
}

/// Orders walks by cost, then by vertex sequence: the canonical order every caller sees.
pub fn walk_order(a: &Walk, b: &Walk) -> Ordering {
    a.cost
        .total_cmp(&b.cost)
        .then_with(|| a.vertices.cmp(&b.vertices))
}

/// The k cheapest walks from `s` to `t` in canonical order (ties at the k-th cost broken by
/// vertex sequence, so the answer does not depend on the search's internal order).
pub fn k_shortest_walks(g: &WalkGraph, s: u32, t: u32, k: usize) -> Vec<Walk> {
    let mut out: Vec<Walk> = Vec::new();
    if k == 0 {
        return out;
    }
    for w in KWalks::new(g, s, t) {
        if out.len() >= k && w.cost.total_cmp(&out[k - 1].cost) == Ordering::Greater {
            break;
        }
        out.push(w);
    }
    out.sort_by(walk_order);
    out.truncate(k);
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::testkit::oracle::walks_up_to;
    use proptest::prelude::*;

    fn c(x: f64) -> Cost {
        Cost::new(x, 1.0)
    }

    #[test]
    fn square_with_diagonal() {
        // 0-1-3 and 0-2-3 and 0-3 directly.
        let edges = [
            ([0, 1], c(1.0)),
            ([1, 3], c(1.0)),
            ([0, 2], c(1.5)),
            ([2, 3], c(1.5)),
            ([0, 3], c(2.5)),
        ];
        let g = WalkGraph::new(4, &edges);
        let w = k_shortest_walks(&g, 0, 3, 3);
        let seqs: Vec<Vec<u32>> = w.iter().map(|w| w.vertices.clone()).collect();
        assert_eq!(seqs, vec![vec![0, 1, 3], vec![0, 3], vec![0, 2, 3]]);
        assert_eq!(w[1].cost, Cost::new(2.5, 1.0));
    }

    #[test]
    fn no_immediate_reversal_but_cycles_allowed() {
        // A path 0-1-2 with a triangle 1-3-4-1 hanging off 1: the second walk goes round it.
        let edges = [
            ([0, 1], c(1.0)),
            ([1, 2], c(1.0)),
            ([1, 3], c(1.0)),
            ([3, 4], c(1.0)),
            ([4, 1], c(1.0)),
        ];
        let g = WalkGraph::new(5, &edges);
        let w = k_shortest_walks(&g, 0, 2, 3);
        assert_eq!(w[0].vertices, vec![0, 1, 2]);
        // Both directions round the triangle, cost 5 each, ordered by vertex sequence.
        assert_eq!(w[1].vertices, vec![0, 1, 3, 4, 1, 2]);
        assert_eq!(w[2].vertices, vec![0, 1, 4, 3, 1, 2]);
        // Never 0-1-0-...: the only way back to 0 is the edge just used.
        assert!(
            w.iter()
                .all(|w| w.vertices.windows(3).all(|x| x[0] != x[2]))
        );
    }

    #[test]
    fn target_ends_the_walk() {
        // 0-1 (target 1), 1-2, 2-0: a walk may not pass through 1 and come back.
        let edges = [([0, 1], c(1.0)), ([1, 2], c(1.0)), ([2, 0], c(1.0))];
        let g = WalkGraph::new(3, &edges);
        let w: Vec<Walk> = KWalks::new(&g, 0, 1).collect();
        let seqs: Vec<Vec<u32>> = w.iter().map(|w| w.vertices.clone()).collect();
        assert_eq!(seqs, vec![vec![0, 1], vec![0, 2, 1]]);
    }

    #[test]
    fn unreachable_and_unusable() {
        let edges = [
            ([0, 1], c(1.0)),
            ([2, 3], c(1.0)),
            ([1, 2], c(f64::INFINITY)),
        ];
        let g = WalkGraph::new(4, &edges);
        assert!(k_shortest_walks(&g, 0, 3, 5).is_empty());
        assert!(k_shortest_walks(&g, 0, 0, 5).is_empty());
        assert!(k_shortest_walks(&g, 0, 9, 5).is_empty());
    }

    #[test]
    fn zero_cost_edges_rank_by_length() {
        let edges = [
            ([0, 1], Cost::new(0.0, 2.0)),
            ([1, 2], Cost::new(0.0, 2.0)),
            ([0, 2], Cost::new(0.0, 3.0)),
        ];
        let g = WalkGraph::new(3, &edges);
        let w = k_shortest_walks(&g, 0, 2, 2);
        assert_eq!(w[0].vertices, vec![0, 2]);
        assert_eq!(w[1].vertices, vec![0, 1, 2]);
    }

    /// Vertex count, edges, start, target, k.
    type Case = (usize, Vec<([u32; 2], Cost)>, u32, u32, usize);

    fn arb_graph() -> impl Strategy<Value = Case> {
        (3usize..8).prop_flat_map(|n| {
            let edge = (
                0..n as u32,
                0..n as u32,
                1u32..6,
                prop::bool::weighted(0.15),
            );
            (
                Just(n),
                prop::collection::vec(edge, 2..14),
                0..n as u32,
                0..n as u32,
                1usize..12,
            )
                .prop_map(|(n, es, s, t, k)| {
                    let mut seen = std::collections::BTreeSet::new();
                    let edges = es
                        .into_iter()
                        .filter(|(a, b, _, _)| a != b && seen.insert((*a.min(b), *a.max(b))))
                        // Small integer costs make exact ties common, which is the hard case.
                        .map(|(a, b, w, zero)| {
                            ([a, b], Cost::new(if zero { 0.0 } else { w as f64 }, 1.0))
                        })
                        .collect();
                    (n, edges, s, t, k)
                })
        })
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(400))]

        /// Same walks, same costs, same order as enumerating every walk by brute force.
        #[test]
        fn matches_brute_force((n, edges, s, t, k) in arb_graph()) {
            prop_assume!(s != t);
            let g = WalkGraph::new(n, &edges);
            let got = k_shortest_walks(&g, s, t, k);
            let bound = if got.len() == k { got[k - 1].cost } else {
                Cost::new(f64::INFINITY, f64::INFINITY)
            };
            // With fewer than k walks there are finitely many: the brute force lists them all.
            let mut all = walks_up_to(n, &edges, s, t, bound, 200_000);
            all.sort_by(|a, b| a.0.total_cmp(&b.0).then_with(|| a.1.cmp(&b.1)));
            all.truncate(k);
            let want: Vec<(Cost, Vec<u32>)> = all;
            let have: Vec<(Cost, Vec<u32>)> =
                got.iter().map(|w| (w.cost, w.vertices.clone())).collect();
            prop_assert_eq!(have, want);
            // The lazy iterator never goes down in cost.
            let costs: Vec<Cost> = KWalks::new(&g, s, t).take(3 * k).map(|w| w.cost).collect();
            prop_assert!(costs.windows(2).all(|x| x[0].total_cmp(&x[1]) != Ordering::Greater));
        }
    }
}
