//! Slow, obviously-right reference implementations that the tests hold the fast code against.
//!
//! Nothing in the planner calls these; they are public so that integration tests and
//! benchmarks can use the same references as the unit tests.

/// `n` points uniform in the square [0, side]^2, the same for the same seed (SplitMix64).
pub fn random_points(n: usize, side: f64, seed: u64) -> Vec<crate::geom::V2> {
    let mut state = seed;
    let mut next = move || {
        state = state.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = state;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        ((z ^ (z >> 31)) >> 11) as f64 / (1u64 << 53) as f64
    };
    (0..n)
        .map(|_| crate::geom::V2::new(side * next(), side * next()))
        .collect()
}

use crate::quadrature::gk15;

/// Integral of `f` over [a, b] to a relative tolerance, by global adaptive refinement:
/// the panel with the largest error estimate is bisected until the summed estimate is below
/// the tolerance (or 200,000 panels). `f` must be finite on [a, b]; split at singular points.
pub fn integrate_adaptive(f: &dyn Fn(f64) -> f64, a: f64, b: f64, rel_tol: f64) -> f64 {
    use std::cmp::Ordering;
    use std::collections::BinaryHeap;
    struct Panel {
        err: f64,
        a: f64,
        b: f64,
        val: f64,
    }
    impl PartialEq for Panel {
        fn eq(&self, o: &Self) -> bool {
            self.err.total_cmp(&o.err) == Ordering::Equal
        }
    }
    impl Eq for Panel {}
    impl PartialOrd for Panel {
        fn partial_cmp(&self, o: &Self) -> Option<Ordering> {
            Some(self.cmp(o))
        }
    }
    impl Ord for Panel {
        fn cmp(&self, o: &Self) -> Ordering {
            self.err.total_cmp(&o.err)
        }
    }
    if a == b {
        return 0.0;
    }
    let (v, e) = gk15(f, a, b);
    let mut heap = BinaryHeap::new();
    heap.push(Panel {
        err: e,
        a,
        b,
        val: v,
    });
    let (mut total, mut total_err) = (v, e);
    let mut panels = 1usize;
    let mut done = Vec::new();
    while total_err > rel_tol * total.abs() && panels < 200_000 {
        let Some(p) = heap.pop() else { break };
        let m = 0.5 * (p.a + p.b);
        if m <= p.a || m >= p.b {
            // Cannot split further in floating point; keep the panel as it is.
            total_err -= p.err;
            done.push(p.val);
            continue;
        }
        let (v1, e1) = gk15(f, p.a, m);
        let (v2, e2) = gk15(f, m, p.b);
        total += v1 + v2 - p.val;
        total_err += e1 + e2 - p.err;
        heap.push(Panel {
            err: e1,
            a: p.a,
            b: m,
            val: v1,
        });
        heap.push(Panel {
            err: e2,
            a: m,
            b: p.b,
            val: v2,
        });
        panels += 1;
    }
    // Re-add from the panels left so the running sum's rounding does not leak into the answer.
    let mut vals: Vec<f64> = heap.into_iter().map(|p| p.val).chain(done).collect();
    vals.sort_by(|x, y| x.abs().total_cmp(&y.abs()));
    let _ = total;
    vals.iter().sum()
}

/// Every walk from `s` to `t` (no edge taken straight back, ending on first arrival at `t`)
/// whose cost is at most `bound`, by depth-first enumeration; at most `limit` of them.
/// Costs are summed along the walk from the start, as the fast search does.
///
/// A prefix is abandoned when its cost plus a lower bound on the rest (Dijkstra to `t` on the
/// undirected graph, a relaxation of the walk rules) exceeds `bound`. With an infinite bound
/// the caller asserts the walk set is finite; then no walk repeats a directed edge (it could be
/// pumped), so prefixes that do are abandoned.
pub fn walks_up_to(
    n: usize,
    edges: &[([u32; 2], crate::wpp::walks::Cost)],
    s: u32,
    t: u32,
    bound: crate::wpp::walks::Cost,
    limit: usize,
) -> Vec<(crate::wpp::walks::Cost, Vec<u32>)> {
    use crate::wpp::walks::Cost;
    use std::cmp::Ordering;
    let mut adj: Vec<Vec<(u32, usize)>> = vec![Vec::new(); n];
    for (i, &([a, b], c)) in edges.iter().enumerate() {
        if a != b && c.is_finite() && (a as usize) < n && (b as usize) < n {
            adj[a as usize].push((b, i));
            adj[b as usize].push((a, i));
        }
    }
    let mut out = Vec::new();
    if s == t || s as usize >= n || t as usize >= n {
        return out;
    }
    // Lower bound on the cost to go, by plain Bellman-Ford relaxation (obviously right).
    let inf = Cost::new(f64::INFINITY, f64::INFINITY);
    let mut rem = vec![inf; n];
    rem[t as usize] = Cost::ZERO;
    for _ in 0..n {
        for (v, nb) in adj.iter().enumerate() {
            for &(w, e) in nb {
                let c = rem[w as usize] + edges[e].1;
                if c.total_cmp(&rem[v]) == Ordering::Less {
                    rem[v] = c;
                }
            }
        }
    }
    let finite_set = !bound.is_finite();
    let mut used = std::collections::HashSet::new();
    let mut steps = 0usize;
    let mut path = vec![s];
    // Explicit stack of (vertex, edge taken into it, cost, next neighbour index).
    let mut stack: Vec<(u32, Option<usize>, Cost, usize)> = vec![(s, None, Cost::ZERO, 0)];
    while let Some(top) = stack.last_mut() {
        steps += 1;
        let (v, last, cost, next) = *top;
        if next >= adj[v as usize].len() || out.len() >= limit || steps > 50 * limit {
            stack.pop();
            path.pop();
            if let (Some(e), Some(prev)) = (last, stack.last()) {
                used.remove(&(e, prev.0));
            }
            continue;
        }
        top.3 += 1;
        let (w, e) = adj[v as usize][next];
        if Some(e) == last {
            continue;
        }
        let c = cost + edges[e].1;
        if (c + rem[w as usize]).total_cmp(&bound) == Ordering::Greater {
            continue;
        }
        if w == t {
            let mut p = path.clone();
            p.push(w);
            out.push((c, p));
            continue;
        }
        if finite_set && !used.insert((e, v)) {
            continue;
        }
        path.push(w);
        stack.push((w, Some(e), c, 0));
    }
    out
}

/// The team optimum by brute force: for every combination of one piece per UAV the team cost
/// is a sum of convex functions of `Ts` on an interval, minimised by golden-section search.
/// Returns `(Ts, cost)`, or `None` when no combination is feasible.
pub fn cm_brute_force(members: &[crate::cm::Member]) -> Option<(f64, f64)> {
    use crate::cf::Piece;
    let n = members.len();
    if n == 0 || members.iter().any(|m| m.cf.pieces().is_empty()) {
        return None;
    }
    // Cost of one piece for a window opening at ts: its cheapest point inside the window.
    let h = |p: &Piece, m: &crate::cm::Member, ts: f64| {
        let s = m.delta - m.t0;
        let lo = p.theta_min.max(ts + s);
        let hi = p.theta_max.min(ts + s + m.tau);
        p.cost(p.argmin().max(lo).min(hi))
    };
    let mut idx = vec![0usize; n];
    let mut best: Option<(f64, f64)> = None;
    loop {
        let (mut a, mut b) = (f64::NEG_INFINITY, f64::INFINITY);
        for (m, &k) in members.iter().zip(&idx) {
            let p = &m.cf.pieces()[k];
            let s = m.delta - m.t0;
            a = a.max(p.theta_min - s - m.tau);
            b = b.min(p.theta_max - s);
        }
        if a <= b {
            let f = |ts: f64| -> f64 {
                members
                    .iter()
                    .zip(&idx)
                    .map(|(m, &k)| h(&m.cf.pieces()[k], m, ts))
                    .sum()
            };
            let mut cand = vec![(f(a), a), (f(b), b)];
            let g = 0.5 * (5f64.sqrt() - 1.0);
            let (mut lo, mut hi) = (a, b);
            while hi - lo > 1e-13 * hi.abs().max(1.0) {
                let x1 = hi - g * (hi - lo);
                let x2 = lo + g * (hi - lo);
                let (f1, f2) = (f(x1), f(x2));
                cand.push((f1, x1));
                cand.push((f2, x2));
                if f1 <= f2 {
                    hi = x2;
                } else {
                    lo = x1;
                }
            }
            for (fv, x) in cand {
                if best.is_none_or(|(bf, _)| fv < bf) {
                    best = Some((fv, x));
                }
            }
        }
        // Next combination (odometer).
        let mut i = 0;
        loop {
            if i == n {
                return best.map(|(f, x)| (x, f));
            }
            idx[i] += 1;
            if idx[i] < members[i].cf.pieces().len() {
                break;
            }
            idx[i] = 0;
            i += 1;
        }
    }
}

/// The cheapest cost from `s` to `t` over an undirected graph with non-negative edge costs, by
/// textbook Dijkstra with a binary heap (`None` when `t` cannot be reached): the flyability-blind
/// optimum the planner's best flyable path is measured against.
pub fn dijkstra(n: usize, edges: &[([u32; 2], f64)], s: u32, t: u32) -> Option<f64> {
    use std::cmp::Reverse;
    use std::collections::BinaryHeap;
    let mut adj: Vec<Vec<(usize, f64)>> = vec![Vec::new(); n];
    for &([a, b], c) in edges {
        let (a, b) = (a as usize, b as usize);
        if a < n && b < n && c.is_finite() && c >= 0.0 {
            adj[a].push((b, c));
            adj[b].push((a, c));
        }
    }
    let (s, t) = (s as usize, t as usize);
    if s >= n || t >= n {
        return None;
    }
    let mut dist = vec![f64::INFINITY; n];
    dist[s] = 0.0;
    // Costs are >= 0, so their bit patterns order as the values do.
    let mut heap = BinaryHeap::from([Reverse((0u64, s))]);
    while let Some(Reverse((bits, v))) = heap.pop() {
        let d = f64::from_bits(bits);
        if d > dist[v] {
            continue;
        }
        if v == t {
            return Some(d);
        }
        for &(w, c) in &adj[v] {
            let nd = d + c;
            if nd < dist[w] {
                dist[w] = nd;
                heap.push(Reverse((nd.to_bits(), w)));
            }
        }
    }
    None
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn kronrod_is_exact_for_polynomials() {
        // The 15-point Kronrod rule integrates degree 22 exactly, the 7-point Gauss rule 13.
        let (k, _) = gk15(&|x: f64| x.powi(22), -1.0, 1.0);
        assert!((k - 2.0 / 23.0).abs() < 1e-15);
        let (k, e) = gk15(&|x: f64| x.powi(12) + 3.0 * x.powi(7), -1.0, 1.0);
        assert!((k - 2.0 / 13.0).abs() < 1e-15 && e < 1e-14);
    }

    #[test]
    fn adaptive_handles_a_spike_at_an_end() {
        // integral_0^1 dx / (x^2 + e^2)^2 with e = 1e-6: the spike sits at x = 0.
        let e: f64 = 1e-6;
        let f = |x: f64| 1.0 / ((x * x + e * e) * (x * x + e * e));
        let exact = 1.0 / (2.0 * e * e * (1.0 + e * e)) + (1.0 / e).atan() / (2.0 * e * e * e);
        let got = integrate_adaptive(&f, 0.0, 1.0, 1e-14);
        assert!(((got - exact) / exact).abs() < 1e-11, "{got} vs {exact}");
    }

    #[test]
    fn dijkstra_takes_the_cheaper_detour() {
        // 0-1 direct costs 5; 0-2-3-1 costs 1 + 1 + 1; vertex 4 is unreachable.
        let e = [([0, 1], 5.0), ([0, 2], 1.0), ([2, 3], 1.0), ([3, 1], 1.0)];
        assert_eq!(dijkstra(5, &e, 0, 1), Some(3.0));
        assert_eq!(dijkstra(5, &e, 1, 0), Some(3.0));
        assert_eq!(dijkstra(5, &e, 0, 4), None);
        assert_eq!(dijkstra(5, &e, 0, 0), Some(0.0));
    }
}
