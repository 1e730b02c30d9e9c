use super::*;
use crate::cf::Piece;
use crate::testkit::oracle::cm_brute_force;
use proptest::prelude::*;

fn cf(pieces: &[(f64, f64, f64, f64)]) -> CoordinationFunction {
    CoordinationFunction::new(
        pieces
            .iter()
            .map(|&(lo, hi, a, b)| Piece {
                theta_min: lo,
                theta_max: hi,
                a,
                b,
            })
            .collect(),
    )
    .unwrap()
}

fn member(id: u32, delta: f64, tau: f64, pieces: &[(f64, f64, f64, f64)]) -> Member {
    Member {
        id,
        t0: 0.0,
        delta,
        tau,
        cf: cf(pieces),
    }
}

#[test]
fn simultaneous_threat_only_picks_a_left_end() {
    // Increasing pieces: the paper's rule holds; optimum at the latest left end, 10.
    let team = [
        member(1, 0.0, 0.0, &[(8.0, 20.0, 1.0, 0.0)]),
        member(2, 0.0, 0.0, &[(10.0, 30.0, 2.0, 0.0)]),
    ];
    let d = solve(&team).unwrap();
    assert_eq!(d.ts, 10.0);
    assert_eq!(d.cost, 30.0);
    assert!(d.members.iter().all(|m| m.arrival == 10.0));
}

#[test]
fn fuel_term_moves_the_optimum_off_the_left_ends() {
    // phi = theta + 400/theta has its minimum at 20, inside both ranges.
    let team = [
        member(1, 0.0, 0.0, &[(8.0, 40.0, 1.0, 400.0)]),
        member(2, 0.0, 0.0, &[(10.0, 40.0, 1.0, 400.0)]),
    ];
    let d = solve(&team).unwrap();
    assert!((d.ts - 20.0).abs() < 1e-9, "{}", d.ts);
    assert!((d.cost - 80.0).abs() < 1e-9);
}

#[test]
fn tight_and_loose_sequences() {
    let p = [(100.0, 200.0, 1.0, 0.0)];
    // Tight: T2 = Ts + 40 must be >= 100 too, so Ts = 100 (UAV 1 bounds it).
    let d = solve(&[member(1, 0.0, 0.0, &p), member(2, 40.0, 0.0, &p)]).unwrap();
    assert_eq!(d.ts, 100.0);
    assert_eq!(d.members[1].arrival, 140.0);
    // Loose: UAV 2 may arrive anywhere in [Ts + 40, Ts + 60]; with Ts = 100 it still cannot
    // beat 140, but UAV 1's window [Ts, Ts + 50] lets Ts go down to 50.
    let d = solve(&[member(1, 0.0, 50.0, &p), member(2, 40.0, 20.0, &p)]).unwrap();
    assert_eq!(d.members[0].arrival, 100.0);
    assert_eq!(d.members[1].arrival, 100.0);
    assert!(d.ts >= 50.0 && d.ts <= 60.0);
}

#[test]
fn infeasible_names_the_conflict() {
    let team = [
        member(1, 0.0, 0.0, &[(100.0, 150.0, 1.0, 0.0)]),
        member(2, 0.0, 0.0, &[(100.0, 300.0, 1.0, 0.0)]),
        member(3, 0.0, 0.0, &[(200.0, 250.0, 1.0, 0.0)]),
    ];
    match solve(&team) {
        Err(CmError::Infeasible { conflict }) => {
            let ids: Vec<u32> = conflict.iter().map(|r| r.id).collect();
            assert_eq!(ids, vec![1, 3]);
            let msg = CmError::Infeasible { conflict }.to_string();
            assert!(msg.contains("UAVs 1, 3"), "{msg}");
        }
        other => panic!("{other:?}"),
    }
    assert_eq!(solve(&[]), Err(CmError::Empty));
    let dup = [
        member(1, 0.0, 0.0, &[(1.0, 2.0, 1.0, 0.0)]),
        member(1, 0.0, 0.0, &[(1.0, 2.0, 1.0, 0.0)]),
    ];
    assert_eq!(solve(&dup), Err(CmError::DuplicateId(1)));
    let empty_cf = [member(1, 0.0, 0.0, &[])];
    assert!(matches!(solve(&empty_cf), Err(CmError::Infeasible { .. })));
}

#[test]
fn an_earliest_ts_bounds_the_decision() {
    // Unbounded the optimum is Ts = 20 (fuel); Ts >= 25 moves it to the bound, and a bound
    // past every window is an error saying so.
    let team = [
        member(1, 0.0, 0.0, &[(8.0, 40.0, 1.0, 400.0)]),
        member(2, 0.0, 0.0, &[(10.0, 40.0, 1.0, 400.0)]),
    ];
    assert!((solve_bounded(&team, None).unwrap().ts - 20.0).abs() < 1e-9);
    assert_eq!(solve_bounded(&team, Some(25.0)).unwrap().ts, 25.0);
    assert_eq!(
        solve_bounded(&team, Some(5.0)).unwrap(),
        solve(&team).unwrap()
    );
    assert!(matches!(
        solve_bounded(&team, Some(41.0)),
        Err(CmError::TooEarly { latest: 40.0, .. })
    ));
    assert_eq!(solve_bounded(&team, Some(f64::NAN)), Err(CmError::BadBound));
}

#[test]
fn plan_times_are_absolute() {
    // UAV 2 planned 30 s later: its theta counts from t0 = 30.
    let mut m2 = member(2, 0.0, 0.0, &[(50.0, 100.0, 1.0, 0.0)]);
    m2.t0 = 30.0;
    let d = solve(&[member(1, 0.0, 0.0, &[(60.0, 200.0, 1.0, 0.0)]), m2]).unwrap();
    assert_eq!(d.ts, 80.0);
    assert_eq!(d.members[1].theta, 50.0);
}

/// A random team: pieces around a common time scale so that most teams are feasible.
fn arb_team() -> impl Strategy<Value = Vec<Member>> {
    let piece = (
        150.0..260.0f64,
        5.0..120.0f64,
        0.0..2.0f64,
        prop::bool::ANY,
        0.0..4e4f64,
    );
    let uav = (
        prop::collection::vec(piece, 1..5),
        0.0..60.0f64,
        0.0..40.0f64,
        0u8..4,
        -20.0..20.0f64,
    );
    (prop::collection::vec(uav, 1..5), 0u8..4).prop_map(|(uavs, kind)| {
        uavs.into_iter()
            .enumerate()
            .map(|(i, (ps, delta, tau, mix, t0))| {
                let pieces: Vec<(f64, f64, f64, f64)> = ps
                    .into_iter()
                    .map(|(lo, w, a, fuel, b)| (lo, lo + w, a, if fuel { b } else { 0.0 }))
                    .collect();
                // kind: 0 simultaneous, 1 tight, 2 loose, 3 mixed
                let (d, t) = match kind {
                    0 => (0.0, 0.0),
                    1 => (if i == 0 { 0.0 } else { delta }, 0.0),
                    2 => (if i == 0 { 0.0 } else { delta }, tau),
                    _ => (
                        if i == 0 { 0.0 } else { delta },
                        if mix % 2 == 0 { 0.0 } else { tau },
                    ),
                };
                Member {
                    id: 10 - i as u32,
                    t0,
                    delta: d,
                    tau: t,
                    cf: cf(&pieces),
                }
            })
            .collect()
    })
}

/// Teams of `n` UAVs with up to `p` pieces, loosely or tightly sequenced, with fuel.
fn team_of(
    n: std::ops::Range<usize>,
    p: std::ops::Range<usize>,
) -> impl Strategy<Value = Vec<Member>> {
    let piece = (
        150.0..230.0f64,
        5.0..90.0f64,
        0.0..2.0f64,
        prop::bool::weighted(0.7),
        0.0..4e4f64,
    );
    let uav = (
        prop::collection::vec(piece, p),
        0.0..30.0f64,
        0.0..40.0f64,
        prop::bool::ANY,
    );
    prop::collection::vec(uav, n).prop_map(|uavs| {
        uavs.into_iter()
            .enumerate()
            .map(|(i, (ps, delta, tau, window))| {
                let pieces: Vec<(f64, f64, f64, f64)> = ps
                    .into_iter()
                    .map(|(lo, w, a, fuel, b)| (lo, lo + w, a, if fuel { b } else { 0.0 }))
                    .collect();
                let delta = if i == 0 { 0.0 } else { delta };
                Member {
                    id: 1 + i as u32,
                    t0: 0.0,
                    delta,
                    tau: if window { tau } else { 0.0 },
                    cf: cf(&pieces),
                }
            })
            .collect()
    })
}

fn arb_big_team() -> impl Strategy<Value = Vec<Member>> {
    team_of(5..40, 1..9)
}

fn arb_medium_team() -> impl Strategy<Value = Vec<Member>> {
    team_of(5..8, 1..4)
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(1500))]

    /// The exact CM finds the brute-force optimum over every combination of pieces, and its
    /// answer is consistent: windows met, costs add up.
    #[test]
    fn matches_brute_force(team in arb_team()) {
        let brute = cm_brute_force(&team);
        match (solve(&team), brute) {
            (Ok(d), Some((_, bf))) => {
                prop_assert!(d.cost <= bf * (1.0 + 1e-9) + 1e-9, "cm {} > brute {}", d.cost, bf);
                prop_assert!(d.cost >= bf * (1.0 - 1e-9) - 1e-9, "cm {} < brute {}", d.cost, bf);
                let mut sum = 0.0;
                for a in &d.members {
                    let m = team.iter().find(|m| m.id == a.id).unwrap();
                    let lo = d.ts + m.delta;
                    prop_assert!(a.arrival >= lo - 1e-9 && a.arrival <= lo + m.tau + 1e-9);
                    let p = m.cf.pieces()[a.piece];
                    prop_assert!(p.contains(a.theta));
                    prop_assert!((p.cost(a.theta) - a.cost).abs() <= 1e-9 * a.cost.max(1.0));
                    sum += a.cost;
                }
                prop_assert!((sum - d.cost).abs() <= 1e-9 * d.cost.max(1.0));
            }
            (Err(CmError::Infeasible { .. }), None) => {}
            (got, want) => prop_assert!(false, "cm {:?} brute {:?}", got, want),
        }
    }

    /// Pruned and unpruned sweeps agree to the bit on teams spanning many blocks.
    #[test]
    fn pruning_changes_nothing(team in arb_big_team()) {
        let (a, b) = (solve_with(&team, true, None), solve_with(&team, false, None));
        match (a, b) {
            (Ok(a), Ok(b)) => {
                prop_assert_eq!(a.ts.to_bits(), b.ts.to_bits());
                prop_assert_eq!(a.cost.to_bits(), b.cost.to_bits());
            }
            (a, b) => prop_assert_eq!(a, b),
        }
    }

    /// Brute force on teams large enough for several blocks of breakpoints.
    #[test]
    fn matches_brute_force_on_medium_teams(team in arb_medium_team()) {
        match (solve(&team), cm_brute_force(&team)) {
            (Ok(d), Some((_, bf))) => {
                prop_assert!((d.cost - bf).abs() <= 1e-9 * bf.abs().max(1.0), "cm {} brute {}", d.cost, bf);
            }
            (Err(CmError::Infeasible { .. }), None) => {}
            (got, want) => prop_assert!(false, "cm {:?} brute {:?}", got, want),
        }
    }

    /// Same bits whatever the order the functions arrived in.
    #[test]
    fn order_does_not_matter(team in arb_team(), seed in 0u64..1000) {
        let mut shuffled = team.clone();
        let n = shuffled.len();
        for i in 0..n {
            let j = ((seed.wrapping_mul(6364136223846793005).wrapping_add(i as u64)) % n as u64) as usize;
            shuffled.swap(i, j);
        }
        let (a, b) = (solve(&team), solve(&shuffled));
        match (a, b) {
            (Ok(a), Ok(b)) => {
                prop_assert_eq!(a.ts.to_bits(), b.ts.to_bits());
                prop_assert_eq!(a.cost.to_bits(), b.cost.to_bits());
                prop_assert_eq!(a.members, b.members);
            }
            (a, b) => prop_assert_eq!(a, b),
        }
    }
}
