use super::*;

fn weights() -> CostWeights {
    CostWeights {
        kappa: 0.5,
        c_threat: 1e9,
        c_fuel: 1e-4,
    }
}

fn vehicle(start: V2, target: V2) -> Uav {
    Uav {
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
    crate::testkit::oracle::random_points(n, 5000.0, seed)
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
