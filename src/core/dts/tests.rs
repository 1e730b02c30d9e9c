//! Tests of the smoother.

use super::*;
use proptest::prelude::*;

#[test]
fn beta_solves_g_over_the_whole_range() {
    for i in 1..=2000 {
        let alpha = PI * i as f64 / 2000.0;
        let b = corner_beta(alpha);
        let c4 = (0.25 * alpha).cos();
        assert!(
            b > 0.0 && b <= (c4 * c4).acos() + 1e-15,
            "alpha {alpha} beta {b}"
        );
        // Residual against the textbook form, scaled by its terms.
        let x = 0.5 * alpha;
        let r = 4.0 * (b + x).sin() - 2.0 * x.sin() - (alpha + 4.0 * b) * x.cos();
        assert!(r.abs() < 1e-13, "alpha {alpha}: g = {r}");
    }
    // A reversal: beta = pi/3 exactly at the end of the interval.
    assert!((corner_beta(PI) - PI / 3.0).abs() < 1e-12);
    // Tiny angles: the small-angle ratio.
    assert!((corner_beta(1e-6) / 1e-6 - 0.266_044_443).abs() < 1e-6);
}

#[test]
fn manoeuvre_closes_on_the_next_leg() {
    for &deg in &[1.0f64, 10.0, 45.0, 90.0, 135.0, 170.0, 179.9, 180.0] {
        for &side in &[1.0, -1.0] {
            let a = deg.to_radians() * side;
            let w = vec![
                V2::new(0.0, 0.0),
                V2::new(1000.0, 0.0),
                V2::new(1000.0, 0.0) + unit(a) * 1000.0,
            ];
            let route = Route::new(&w).unwrap();
            let path = route.smooth(25.0, 0.35).unwrap();
            let (dp, dh) = continuity_error(&path);
            assert!(dp < 1e-9 && dh < 1e-12, "{deg} deg: gap {dp} m, {dh} rad");
            let rel = (path.length() - route.length()).abs() / route.length();
            assert!(
                rel < 1e-12,
                "{deg}: length {} vs {}",
                path.length(),
                route.length()
            );
            let end = path.prims().last().unwrap().end();
            assert!((end - w[2]).norm() < 1e-9);
            // The S-turn swings out: its first arc turns away from the corner.
            assert_eq!(path.prims()[1].curvature.signum(), -side);
        }
    }
}

#[test]
fn short_legs_limit_the_speed() {
    // Two 90-degree corners 100 m apart: each takes R * reach(pi/2) of the middle leg.
    let w = [
        V2::new(0.0, 0.0),
        V2::new(1000.0, 0.0),
        V2::new(1000.0, 100.0),
        V2::new(0.0, 100.0),
    ];
    let route = Route::new(&w).unwrap();
    let c = 0.35;
    let vmax = route.max_speed(c);
    let expect = 100.0 * c / (2.0 * corner_reach(PI / 2.0));
    assert!((vmax - expect).abs() < 1e-9, "{vmax} vs {expect}");
    assert!(route.smooth(vmax * 0.999, c).is_ok());
    assert!(matches!(
        route.smooth(vmax * 1.01, c),
        Err(DtsError::LegTooShort { leg: 1, .. })
    ));
}

#[test]
fn entry_turn_starts_on_the_heading() {
    // Flying north, next waypoint due east: turn right via an entry point ahead.
    let start = V2::new(0.0, 0.0);
    let rest = [V2::new(0.0, 2000.0), V2::new(3000.0, 3000.0)];
    let r = 30.0 / 0.35;
    let route = Route::with_entry(start, 0.0, &rest, r).unwrap();
    assert_eq!(route.waypoints().len(), 4);
    let a = route.waypoints()[1];
    assert!(
        a.y.abs() < 1e-9 && a.x > 0.0,
        "entry point {a:?} must be ahead on the heading"
    );
    let path = route.smooth(20.0, 0.35).unwrap();
    let first = path.prims()[0];
    assert!((first.start - start).norm() < 1e-9 && first.heading.abs() < 1e-12);
    assert!((path.length() - route.length()).abs() < 1e-9 * route.length());
    // Already on course: no entry point.
    let straight = Route::with_entry(start, std::f64::consts::FRAC_PI_2, &rest, r).unwrap();
    assert_eq!(straight.waypoints().len(), 3);
}

#[test]
fn generator_follows_the_exact_path() {
    let w = [
        V2::new(0.0, 0.0),
        V2::new(1200.0, 300.0),
        V2::new(1500.0, 1500.0),
        V2::new(600.0, 2200.0),
        V2::new(2000.0, 2600.0),
    ];
    let route = Route::with_entry(w[0], 2.5, &w[1..], 30.0 / 0.35).unwrap();
    let path = route.smooth(22.0, 0.35).unwrap();
    let mut g = path.generator();
    let dt: f64 = 0.01;
    let mut prev = g.reference();
    let mut flown = 0.0;
    let mut worst: f64 = 0.0;
    while g.reference().t < g.end_time() {
        let r = g.step(dt.min(g.end_time() - g.reference().t));
        flown += (r.pos - prev.pos).norm();
        worst = worst.max((r.pos - path.sample(r.t).pos).norm());
        assert!(r.turn_rate.abs() <= 0.35 * (1.0 + 1e-12));
        prev = r;
    }
    let end = g.reference();
    assert!((end.t - path.duration()).abs() < 1e-9);
    assert!((end.pos - w[4]).norm() < 0.1, "ends {:?}", end.pos);
    assert!(worst < 1e-6, "RK4 strays {worst} m from the exact arcs");
    // The chord sum of the 100 Hz samples matches the waypoint length to 1e-6.
    assert!(((flown - route.length()) / route.length()).abs() < 1e-6);
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(300))]

    /// Any route flown at a speed it allows keeps the waypoint length (exact arcs to 1e-9,
    /// RK4 at 100 Hz to 1e-6), respects |u| <= c, and ends within 0.1 m of the target.
    #[test]
    fn random_routes(
        pts in prop::collection::vec((-3000.0..3000.0f64, -3000.0..3000.0f64), 2..8),
        heading in -PI..PI, frac in 0.05..1.0f64, c in 0.1..0.6f64,
    ) {
        let rest: Vec<V2> = pts.iter().map(|&(x, y)| V2::new(x, y)).collect();
        let start = V2::new(0.0, 0.0);
        let route = match Route::with_entry(start, heading, &rest, 30.0 / c) {
            Ok(r) => r,
            Err(_) => return Ok(()),
        };
        let vmax = route.max_speed(c).min(30.0);
        prop_assume!(vmax > 10.0);
        let v = 10.0 + (vmax - 10.0) * frac;
        let path = route.smooth(v, c).unwrap();
        let l = route.length();
        prop_assert!(((path.length() - l) / l).abs() < 1e-9);
        let (dp, _) = continuity_error(&path);
        prop_assert!(dp < 1e-6);
        let mut g = path.generator();
        let mut prev = g.reference().pos;
        let mut flown = 0.0;
        let mut steps = 0;
        while g.reference().t < g.end_time() && steps < 10_000_000 {
            let r = g.step(0.01f64.min(g.end_time() - g.reference().t));
            prop_assert!(r.turn_rate.abs() <= c * (1.0 + 1e-12));
            flown += (r.pos - prev).norm();
            prev = r.pos;
            steps += 1;
        }
        prop_assert!((prev - *rest.last().unwrap()).norm() < 0.1);
        prop_assert!(((flown - l) / l).abs() < 1e-6);
    }

    /// At any speed up to `keep_out_speed`, no point of the smoothed path (sampled every
    /// metre along its exact arcs) is inside a keep-out disc; the discs are put next to the
    /// corners, where the manoeuvres swing out.
    #[test]
    fn keep_out_speed_keeps_the_path_out(
        pts in prop::collection::vec((-3000.0..3000.0f64, -3000.0..3000.0f64), 2..6),
        heading in -PI..PI, frac in 0.0..1.0f64, c in 0.1..0.6f64,
        discs in prop::collection::vec((0usize..6, -PI..PI, 0.0..400.0f64,
            0.0..200.0f64), 1..4),
    ) {
        let rest: Vec<V2> = pts.iter().map(|&(x, y)| V2::new(x, y)).collect();
        let route = match Route::with_entry(V2::zeros(), heading, &rest, 30.0 / c) {
            Ok(r) => r,
            Err(_) => return Ok(()),
        };
        let wp = route.waypoints();
        let discs: Vec<(V2, f64)> = discs
            .iter()
            .map(|&(j, dir, gap, r)| (wp[j % wp.len()] + crate::geom::unit(dir) * (r + gap), r))
            .collect();
        let vk = route.keep_out_speed(&discs, c);
        let vmax = route.max_speed(c).min(30.0).min(vk);
        prop_assume!(vmax > 5.0);
        let v = 5.0 + (vmax - 5.0) * frac;
        let path = route.smooth(v, c).unwrap();
        for prim in path.prims() {
            let n = (prim.length.ceil() as usize).max(1);
            for k in 0..=n {
                let p = prim.at(prim.length * k as f64 / n as f64);
                for &(h, r) in &discs {
                    prop_assert!((p - h).norm() >= r * (1.0 - 1e-12),
                        "at {v} m/s the path passes {} m from a disc of radius {r}",
                        (p - h).norm());
                }
            }
        }
    }
}
