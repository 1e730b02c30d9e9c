//! Coordination Manager: the team-optimal arrival time, exactly.
//!
//! UAV `i` must arrive at `T_i` with `Ts + delta_i <= T_i <= Ts + delta_i + tau_i`; its cost is its
//! coordination function at `theta_i = T_i - t0_i` (`t0_i` being when its plan was made). The team
//! objective is `F(Ts) = sum_i g_i(Ts)` with `g_i(Ts) = min over its window of phi_i`.
//!
//! The paper minimises by checking left ends of pieces, which is right only when every piece
//! increases in `theta`; with a fuel term pieces are convex with an interior minimum and the
//! optimum can sit anywhere. Here `g_i` is written exactly as the minimum of three kinds of
//! terms, each convex on an interval of `Ts` (see `terms`):
//!
//! * `L`: the window's left end on an increasing branch of a piece, `phi_p(Ts + s_i)`;
//! * `R`: the window's right end on a decreasing branch, `phi_p(Ts + s_i + tau_i)`;
//! * `K`: a piece's own cheapest point inside the window, a constant;
//!
//! (`s_i = delta_i - t0_i`). Any other point of the window is beaten by one of these, so the
//! minimum of the terms is `g_i`. An `L` increases, an `R` decreases and a `K` is flat, so any two
//! cross at most once: their crossings are found by bisection. Between the sorted union of all
//! breakpoints every `g_i` is a single convex term, `F` is convex, and its minimum is an end or
//! the root of `F'` (bisection). The global minimum is the least of these candidates.
//!
//! Every UAV runs this on the same set of functions and must get the same bits: the members are
//! put in system-id order first and nothing depends on hash order or arrival order.

use std::cmp::Ordering;

use crate::cf::CoordinationFunction;

/// One UAV's input to the team decision.
#[derive(Debug, Clone, PartialEq)]
pub struct Member {
    /// MAVLink system id; the canonical order.
    pub id: u32,
    /// When its coordination function was made (absolute, s); `theta` counts from here.
    pub t0: f64,
    /// Window opening after the team's `Ts` (s).
    pub delta: f64,
    /// Window width (s), zero for an exact time.
    pub tau: f64,
    pub cf: CoordinationFunction,
}

/// What the team decision asks of one UAV.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Assignment {
    pub id: u32,
    /// Absolute arrival time (s).
    pub arrival: f64,
    /// Time to go from `t0` (s).
    pub theta: f64,
    /// Index of the chosen piece (path) in its coordination function.
    pub piece: usize,
    pub cost: f64,
}

/// The team decision.
#[derive(Debug, Clone, PartialEq)]
pub struct Decision {
    /// Opening of the first window (absolute, s).
    pub ts: f64,
    pub cost: f64,
    /// In system-id order.
    pub members: Vec<Assignment>,
}

/// One UAV's feasible arrivals, for an infeasibility report.
#[derive(Debug, Clone, PartialEq)]
pub struct Reach {
    pub id: u32,
    /// Absolute arrival intervals it can fly.
    pub arrivals: Vec<(f64, f64)>,
    pub delta: f64,
    pub tau: f64,
}

#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum CmError {
    #[error("no UAVs to coordinate")]
    Empty,
    #[error("system id {0} appears twice")]
    DuplicateId(u32),
    #[error("UAV {id}: {why}")]
    BadMember { id: u32, why: &'static str },
    #[error("timing constraints cannot be met by UAVs {}: {}", ids(.conflict), describe(.conflict))]
    Infeasible { conflict: Vec<Reach> },
    #[error(
        "the earliest Ts allowed ({ts_min:.1}) is after the latest the team can make ({latest:.1})"
    )]
    TooEarly { ts_min: f64, latest: f64 },
    #[error("the earliest Ts allowed is not a finite time")]
    BadBound,
}

fn ids(c: &[Reach]) -> String {
    c.iter()
        .map(|r| r.id.to_string())
        .collect::<Vec<_>>()
        .join(", ")
}

fn describe(c: &[Reach]) -> String {
    c.iter()
        .map(|r| {
            let iv: Vec<String> = r
                .arrivals
                .iter()
                .map(|(a, b)| format!("[{a:.1}, {b:.1}]"))
                .collect();
            let iv = if iv.is_empty() {
                "nowhere".to_string()
            } else {
                iv.join(" u ")
            };
            format!(
                "UAV {} arrives in {iv} s, window Ts+{:.1}..Ts+{:.1}",
                r.id,
                r.delta,
                r.delta + r.tau
            )
        })
        .collect::<Vec<_>>()
        .join("; ")
}

/// How a term of `g_i` depends on `Ts`.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Form {
    /// `phi_piece(Ts + shift)`.
    Eval { piece: u32, shift: f64 },
    /// A fixed arrival `theta` (the piece's cheapest point) at a fixed cost.
    Const { piece: u32, theta: f64, value: f64 },
}

/// Tie preference among equal values: the earliest arrival (L, then K, then R) keeps plans
/// conservative and the choice canonical.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
enum Kind {
    Left,
    Flat,
    Right,
}

#[derive(Debug, Clone, Copy, PartialEq)]
struct Term {
    lo: f64,
    hi: f64,
    kind: Kind,
    form: Form,
}

/// One member, prepared: its coordination function as sorted single-term segments in `Ts`.
struct Prepared<'a> {
    m: &'a Member,
    segs: Vec<Term>,
}

impl Form {
    fn value(&self, cf: &CoordinationFunction, ts: f64) -> f64 {
        match *self {
            Form::Eval { piece, shift } => cf.pieces()[piece as usize].cost(ts + shift),
            Form::Const { value, .. } => value,
        }
    }
    fn slope(&self, cf: &CoordinationFunction, ts: f64) -> f64 {
        match *self {
            Form::Eval { piece, shift } => cf.pieces()[piece as usize].slope(ts + shift),
            Form::Const { .. } => 0.0,
        }
    }
}

/// The L, R and K terms of one member (module docs), as `Ts` intervals.
fn terms(m: &Member) -> Vec<Term> {
    let s = m.delta - m.t0;
    let tau = m.tau;
    let mut out = Vec::new();
    for seg in m.cf.envelope() {
        let p = m.cf.pieces()[seg.piece];
        let piece = seg.piece as u32;
        let st = p.stationary();
        let (lo, hi) = (seg.lo, seg.hi);
        let inc_lo = lo.max(st);
        if inc_lo <= hi {
            out.push(Term {
                lo: inc_lo - s,
                hi: hi - s,
                kind: Kind::Left,
                form: Form::Eval { piece, shift: s },
            });
        }
        let dec_hi = hi.min(st);
        if lo <= dec_hi {
            out.push(Term {
                lo: lo - s - tau,
                hi: dec_hi - s - tau,
                kind: Kind::Right,
                form: Form::Eval {
                    piece,
                    shift: s + tau,
                },
            });
        }
        if tau > 0.0 {
            let c = st.clamp(lo, hi);
            out.push(Term {
                lo: c - s - tau,
                hi: c - s,
                kind: Kind::Flat,
                form: Form::Const {
                    piece,
                    theta: c,
                    value: p.cost(c),
                },
            });
        }
    }
    out
}

/// Least of the given terms at `x`, ties to the earliest kind.
fn best_at(cf: &CoordinationFunction, terms: &[&Term], x: f64) -> Option<(f64, Term)> {
    let mut best: Option<(f64, Term)> = None;
    for t in terms {
        let v = t.form.value(cf, x);
        let better = match best {
            None => true,
            Some((bv, bt)) => v < bv || (v == bv && t.kind < bt.kind),
        };
        if better {
            best = Some((v, **t));
        }
    }
    best
}

/// Root of a function that changes sign once on [a, b] (values at a and b of opposite sign).
fn bisect(f: impl Fn(f64) -> f64, mut a: f64, mut b: f64) -> f64 {
    let fa = f(a);
    for _ in 0..200 {
        let m = 0.5 * (a + b);
        if m <= a || m >= b {
            break;
        }
        let fm = f(m);
        if (fm < 0.0) == (fa < 0.0) && fm != 0.0 {
            a = m;
        } else {
            b = m;
        }
    }
    0.5 * (a + b)
}

/// `g_i` as sorted closed segments each carried by one term; consecutive segments may share an
/// end point, point segments mark isolated values.
fn envelope(m: &Member) -> Vec<Term> {
    let all = terms(m);
    let cf = &m.cf;
    let mut xs: Vec<f64> = all.iter().flat_map(|t| [t.lo, t.hi]).collect();
    xs.sort_by(f64::total_cmp);
    xs.dedup();
    let mut segs: Vec<Term> = Vec::new();
    for w in xs.windows(2) {
        let (x0, x1) = (w[0], w[1]);
        let active: Vec<&Term> = all.iter().filter(|t| t.lo <= x0 && t.hi >= x1).collect();
        if active.is_empty() {
            continue;
        }
        // Candidates: one L, one R (segments of one kind never overlap), the least K.
        let left = active.iter().find(|t| t.kind == Kind::Left).copied();
        let right = active.iter().find(|t| t.kind == Kind::Right).copied();
        let flat = active
            .iter()
            .filter(|t| t.kind == Kind::Flat)
            .min_by(|a, b| a.form.value(cf, x0).total_cmp(&b.form.value(cf, x0)))
            .copied();
        let cands: Vec<&Term> = [left, flat, right].into_iter().flatten().collect();
        // Pairwise crossings: each difference is monotone, so at most one per pair.
        let mut cuts = vec![x0, x1];
        for i in 0..cands.len() {
            for j in i + 1..cands.len() {
                let d = |x: f64| cands[i].form.value(cf, x) - cands[j].form.value(cf, x);
                let (d0, d1) = (d(x0), d(x1));
                if (d0 < 0.0 && d1 > 0.0) || (d0 > 0.0 && d1 < 0.0) {
                    cuts.push(bisect(d, x0, x1));
                }
            }
        }
        cuts.sort_by(f64::total_cmp);
        cuts.dedup();
        for c in cuts.windows(2) {
            let (a, b) = (c[0], c[1]);
            if a >= b {
                continue;
            }
            if let Some((_, t)) = best_at(cf, &cands, 0.5 * (a + b)) {
                match segs.last_mut() {
                    Some(last) if last.hi == a && last.form == t.form && last.kind == t.kind => {
                        last.hi = b
                    }
                    _ => segs.push(Term { lo: a, hi: b, ..t }),
                }
            }
        }
    }
    // Degenerate terms (a single Ts) cover no gap; keep them as points.
    for t in &all {
        if t.lo == t.hi {
            segs.push(*t);
        }
    }
    segs.sort_by(|a, b| a.lo.total_cmp(&b.lo).then(a.hi.total_cmp(&b.hi)));
    segs
}

/// Domain of `g_i` in `Ts` as sorted disjoint intervals.
fn domain(segs: &[Term]) -> Vec<(f64, f64)> {
    let mut out: Vec<(f64, f64)> = Vec::new();
    for s in segs {
        match out.last_mut() {
            Some(last) if s.lo <= last.1 => last.1 = last.1.max(s.hi),
            _ => out.push((s.lo, s.hi)),
        }
    }
    out
}

fn intersect(a: &[(f64, f64)], b: &[(f64, f64)]) -> Vec<(f64, f64)> {
    let mut out = Vec::new();
    let (mut i, mut j) = (0, 0);
    while i < a.len() && j < b.len() {
        let lo = a[i].0.max(b[j].0);
        let hi = a[i].1.min(b[j].1);
        if lo <= hi {
            out.push((lo, hi));
        }
        if a[i].1 < b[j].1 {
            i += 1;
        } else {
            j += 1;
        }
    }
    out
}

fn validate(members: &[Member]) -> Result<Vec<&Member>, CmError> {
    if members.is_empty() {
        return Err(CmError::Empty);
    }
    let mut sorted: Vec<&Member> = members.iter().collect();
    sorted.sort_by_key(|m| m.id);
    for w in sorted.windows(2) {
        if w[0].id == w[1].id {
            return Err(CmError::DuplicateId(w[0].id));
        }
    }
    for m in &sorted {
        let bad = |why| CmError::BadMember { id: m.id, why };
        if !(m.t0.is_finite() && m.delta.is_finite() && m.tau.is_finite()) {
            return Err(bad("t0, delta and tau must be finite"));
        }
        if m.tau < 0.0 {
            return Err(bad("tau must not be negative"));
        }
    }
    Ok(sorted)
}

fn infeasible(prep: &[Prepared], domains: &[Vec<(f64, f64)>]) -> CmError {
    // A minimal conflicting subset: drop members while the rest still cannot meet.
    let mut keep: Vec<usize> = (0..prep.len()).collect();
    let meets = |set: &[usize]| {
        let mut acc: Option<Vec<(f64, f64)>> = None;
        for &i in set {
            acc = Some(match acc {
                None => domains[i].clone(),
                Some(a) => intersect(&a, &domains[i]),
            });
        }
        acc.is_none_or(|a| !a.is_empty())
    };
    let mut i = 0;
    while i < keep.len() {
        let mut without = keep.clone();
        without.remove(i);
        if !without.is_empty() && !meets(&without) {
            keep = without;
        } else {
            i += 1;
        }
    }
    let conflict = keep
        .iter()
        .map(|&i| {
            let m = prep[i].m;
            Reach {
                id: m.id,
                arrivals: m
                    .cf
                    .domain()
                    .iter()
                    .map(|(a, b)| (m.t0 + a, m.t0 + b))
                    .collect(),
                delta: m.delta,
                tau: m.tau,
            }
        })
        .collect();
    CmError::Infeasible { conflict }
}

/// The active term of each member on an open interval, or at a point.
struct Cursor {
    next: Vec<usize>,
}

/// The team-optimal decision for the given members (any order; the result is the same).
pub fn solve(members: &[Member]) -> Result<Decision, CmError> {
    solve_with(members, true, None)
}

/// `solve` with `Ts >= ts_min` (the earliest start a mission allows), when given.
pub fn solve_bounded(members: &[Member], ts_min: Option<f64>) -> Result<Decision, CmError> {
    solve_with(members, true, ts_min)
}

/// `solve` with the block pruning on or off (off: every block is scanned; for tests).
fn solve_with(members: &[Member], prune: bool, ts_min: Option<f64>) -> Result<Decision, CmError> {
    let sorted = validate(members)?;
    let prep: Vec<Prepared> = sorted
        .iter()
        .map(|m| Prepared {
            m,
            segs: envelope(m),
        })
        .collect();
    let domains: Vec<Vec<(f64, f64)>> = prep.iter().map(|p| domain(&p.segs)).collect();
    let mut feasible = domains[0].clone();
    for d in &domains[1..] {
        feasible = intersect(&feasible, d);
    }
    if feasible.is_empty() {
        return Err(infeasible(&prep, &domains));
    }
    if let Some(lo) = ts_min {
        if !lo.is_finite() {
            return Err(CmError::BadBound);
        }
        let latest = feasible.last().map_or(f64::NEG_INFINITY, |iv| iv.1);
        feasible = intersect(&feasible, &[(lo, f64::INFINITY)]);
        if feasible.is_empty() {
            return Err(CmError::TooEarly { ts_min: lo, latest });
        }
    }
    // Candidate breakpoints: every segment end inside the feasible set.
    let inside = |x: f64| feasible.iter().any(|&(a, b)| x >= a && x <= b);
    let mut xs: Vec<f64> = prep
        .iter()
        .flat_map(|p| p.segs.iter().flat_map(|s| [s.lo, s.hi]))
        .chain(feasible.iter().flat_map(|&(a, b)| [a, b]))
        .filter(|&x| inside(x))
        .collect();
    xs.sort_by(f64::total_cmp);
    xs.dedup();

    // Branch and bound over blocks of consecutive breakpoints: a block's lower bound is the
    // sum of each member's least value on it (each term is convex, so its least value on an
    // interval is at an end or its stationary point). Blocks are scanned exactly in order of
    // their bounds until the next bound exceeds the best value found.
    let block = ((xs.len() as f64).sqrt() as usize).max(16);
    let reach: Vec<Vec<f64>> = prep
        .iter()
        .map(|p| {
            p.segs
                .iter()
                .scan(f64::NEG_INFINITY, |m, s| {
                    *m = m.max(s.hi);
                    Some(*m)
                })
                .collect()
        })
        .collect();
    let start_at = |i: usize, x: f64| reach[i].partition_point(|&h| h < x);
    let mut bounds: Vec<(f64, usize)> = Vec::new();
    for (b, k0) in (0..xs.len()).step_by(block).enumerate() {
        let (xa, xb) = (xs[k0], xs[(k0 + block).min(xs.len() - 1)]);
        let mut lb = 0.0;
        for (i, p) in prep.iter().enumerate() {
            let mut least = f64::INFINITY;
            for s in p.segs[start_at(i, xa)..].iter().take_while(|s| s.lo <= xb) {
                if s.hi >= xa {
                    least = least.min(term_min(&p.m.cf, s, s.lo.max(xa), s.hi.min(xb)));
                }
            }
            lb += least;
        }
        if lb.is_finite() {
            bounds.push((lb, b));
        }
    }
    bounds.sort_by(|x, y| x.0.total_cmp(&y.0).then(x.1.cmp(&y.1)));
    let mut best: Option<(f64, f64)> = None; // (F, Ts)
    let mut cur = Cursor {
        next: vec![0; prep.len()],
    };
    let mut active: Vec<Form> = Vec::with_capacity(prep.len());
    for &(lb, b) in &bounds {
        if let (Some((bf, _)), true) = (best, prune) {
            // Equal values are still scanned: the earliest Ts wins a tie.
            if lb > bf + 1e-12 * bf.abs() {
                break;
            }
        }
        let k0 = b * block;
        for (i, c) in cur.next.iter_mut().enumerate() {
            *c = start_at(i, xs[k0]);
        }
        scan_block(
            &prep,
            &feasible,
            &xs,
            k0,
            (k0 + block).min(xs.len()),
            &mut cur,
            &mut active,
            &mut best,
        );
    }
    let Some((_, ts)) = best else {
        return Err(infeasible(&prep, &domains));
    };
    // Each member's assignment at Ts*.
    let mut out = Vec::with_capacity(prep.len());
    let mut total = 0.0;
    for p in &prep {
        let containing: Vec<&Term> = p.segs.iter().filter(|s| s.lo <= ts && ts <= s.hi).collect();
        let Some((value, term)) = best_at(&p.m.cf, &containing, ts) else {
            return Err(infeasible(&prep, &domains));
        };
        let (piece, theta) = match term.form {
            Form::Eval { piece, shift } => {
                let pc = p.m.cf.pieces()[piece as usize];
                (piece, (ts + shift).clamp(pc.theta_min, pc.theta_max))
            }
            Form::Const { piece, theta, .. } => (piece, theta),
        };
        total += value;
        out.push(Assignment {
            id: p.m.id,
            arrival: p.m.t0 + theta,
            theta,
            piece: piece as usize,
            cost: value,
        });
    }
    Ok(Decision {
        ts,
        cost: total,
        members: out,
    })
}

/// Least value of a segment's term on [a, b] (within the segment).
fn term_min(cf: &CoordinationFunction, s: &Term, a: f64, b: f64) -> f64 {
    match s.form {
        Form::Eval { piece, shift } => {
            let p = cf.pieces()[piece as usize];
            let x = (p.stationary() - shift).clamp(a, b.max(a));
            p.cost(x + shift)
        }
        Form::Const { value, .. } => value,
    }
}

fn consider(f: f64, x: f64, best: &mut Option<(f64, f64)>) {
    let better = match *best {
        None => true,
        Some((bf, bx)) => f < bf || (f == bf && x < bx),
    };
    if better && f.is_finite() {
        *best = Some((f, x));
    }
}

/// Exact minimum of `F` over the breakpoints `xs[k0..k1]` and the open intervals after them.
#[allow(clippy::too_many_arguments)]
fn scan_block(
    prep: &[Prepared],
    feasible: &[(f64, f64)],
    xs: &[f64],
    k0: usize,
    k1: usize,
    cur: &mut Cursor,
    active: &mut Vec<Form>,
    best: &mut Option<(f64, f64)>,
) {
    for k in k0..k1 {
        let x = xs[k];
        // Point value at x: each member's least segment containing x.
        if let Some(f) = point_value(prep, cur, x) {
            consider(f, x, best);
        }
        // The open interval to the next breakpoint.
        let Some(&x1) = xs.get(k + 1) else { break };
        if !feasible.iter().any(|&(a, b)| x >= a && x1 <= b) {
            continue;
        }
        active.clear();
        let mut all = true;
        for (i, p) in prep.iter().enumerate() {
            let found = p.segs[cur.next[i]..]
                .iter()
                .take_while(|s| s.lo <= x)
                .find(|s| s.hi >= x1 && s.lo < s.hi);
            match found {
                Some(s) => active.push(s.form),
                None => {
                    all = false;
                    break;
                }
            }
        }
        if !all {
            continue;
        }
        let slope = |t: f64| -> f64 {
            prep.iter()
                .zip(active.iter())
                .map(|(p, f)| f.slope(&p.m.cf, t))
                .sum()
        };
        let (d0, d1) = (slope(x), slope(x1));
        if d0 < 0.0 && d1 > 0.0 {
            let t = bisect(slope, x, x1);
            let f: f64 = prep
                .iter()
                .zip(active.iter())
                .map(|(p, f)| f.value(&p.m.cf, t))
                .sum();
            consider(f, t, best);
        }
    }
}

/// `F(x)` at a breakpoint, advancing the cursors past segments that end before `x`.
fn point_value(prep: &[Prepared], cur: &mut Cursor, x: f64) -> Option<f64> {
    let mut f = 0.0;
    for (i, p) in prep.iter().enumerate() {
        while cur.next[i] < p.segs.len() && p.segs[cur.next[i]].hi < x {
            cur.next[i] += 1;
        }
        let mut best: Option<f64> = None;
        for s in &p.segs[cur.next[i]..] {
            if s.lo > x {
                break;
            }
            if s.hi >= x {
                let v = s.form.value(&p.m.cf, x);
                if best.is_none_or(|b| v < b) {
                    best = Some(v);
                }
            }
        }
        f += best?;
    }
    Some(f)
}

/// Ordering used to compare decisions in tests and logs.
pub fn decision_order(a: &Decision, b: &Decision) -> Ordering {
    a.cost.total_cmp(&b.cost).then(a.ts.total_cmp(&b.ts))
}

#[cfg(test)]
mod tests;
