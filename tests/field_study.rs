//! Issue 10's targets on random fields (see `cotiming_core::testkit::study`): 33, 60 and 100 threats in
//! 5 km x 5 km, random starts, headings and targets, turn-rate limits 8, 12 and 20 deg/s.
//! Prints the README's table: `cargo test --release --test field_study -- --nocapture`.

use cotiming_core::testkit::study;

const MISSIONS: u64 = 40;
const FIELDS: [usize; 3] = [33, 60, 100];
const RATES: [f64; 3] = [8.0, 12.0, 20.0];

/// Every mission plans; the candidates' speed ranges and the best cost against the
/// flyability-blind optimum, per cell, are within the bounds the README states.
#[test]
fn random_fields_plan_flyable_near_optimal_paths() {
    println!(
        "| threats | turn rate (deg/s) | failures | median share | 10th pct share | median cost ratio | 90th pct cost ratio | worst cost ratio | median / 90th pct ratio, heading honoured |"
    );
    println!("|---|---|---|---|---|---|---|---|---|");
    let mut problems = Vec::new();
    for m in FIELDS {
        for rate in RATES {
            let out: Vec<_> = (0..MISSIONS).map(|s| study::run(m, rate, s)).collect();
            let s = study::summarise(&out);
            println!(
                "| {m} | {rate} | {}/{} | {:.2} | {:.2} | {:.3} | {:.2} | {:.0} | {:.3} / {:.2} |",
                s.failures,
                s.missions,
                s.median_share,
                s.p10_share,
                s.median_ratio,
                s.p90_ratio,
                s.worst_ratio,
                s.median_heading_ratio,
                s.p90_heading_ratio
            );
            for (seed, o) in out.iter().enumerate() {
                if let Some(e) = &o.failed {
                    problems.push(format!("{m} threats, {rate} deg/s, seed {seed}: {e}"));
                }
            }
            // The README's claims: issue 10's shares (0.8 median, 0.5 10th percentile); its 1.10
            // cost ratio for the median mission once the start heading is honoured, but on 100
            // threats at 8 deg/s (1.6); against the heading-blind reference only a median within
            // 2.1 (see the README for which cells fall short and why).
            if s.median_share < 0.8 {
                problems.push(format!("{m}/{rate}: median share {}", s.median_share));
            }
            if s.p10_share < 0.5 {
                problems.push(format!("{m}/{rate}: 10th percentile share {}", s.p10_share));
            }
            if s.median_ratio > 2.1 {
                problems.push(format!("{m}/{rate}: median cost ratio {}", s.median_ratio));
            }
            let bound = if (m, rate) == (100, 8.0) { 1.6 } else { 1.10 };
            if s.median_heading_ratio > bound {
                problems.push(format!(
                    "{m}/{rate}: median cost ratio, heading honoured, {}",
                    s.median_heading_ratio
                ));
            }
        }
    }
    assert!(problems.is_empty(), "{problems:#?}");
}

/// The mutation test: without short-leg merging the study misses what the test above asserts
/// (by hand before: 121 of 360 missions failed, median shares fell to 0.05), so that test can
/// fail. One cell, 20 missions, to keep it quick.
#[test]
fn without_short_leg_merging_the_study_fails() {
    let out: Vec<_> = (0..20)
        .map(|s| study::run_with(60, 8.0, s, false))
        .collect();
    let s = study::summarise(&out);
    println!(
        "merging off, 60 threats at 8 deg/s: {} of {} fail, median share {:.2}, 10th pct {:.2}",
        s.failures, s.missions, s.median_share, s.p10_share
    );
    assert!(
        s.failures > 0 || s.median_share < 0.8 || s.p10_share < 0.5,
        "{s:?}"
    );
}

/// Every offered piece is flyable over its whole speed range: the smoothed path at both ends
/// of it has the candidate's length, begins at the start on the start heading, ends on the
/// target, never turns faster than the limit and never enters a keep-out (odd seeds put a
/// 120 m keep-out round every third threat not near the start or the target) nor comes
/// within the margin of one, and stays inside the area less the margin.
#[test]
fn every_offered_piece_is_flown_as_offered() {
    for m in FIELDS {
        for rate in RATES {
            for seed in 0..8 {
                let (field, area, veh) = study::mission(m, rate, seed);
                let mut p = study::planner(&field, area, &veh).unwrap();
                let margin = cotiming_core::wpp::DEFAULT_MARGIN_M;
                let inner = area.grow(-margin * (1.0 - 1e-9));
                let discs: Vec<(cotiming_core::geom::V2, f64)> = if seed % 2 == 1 {
                    let far = |h: cotiming_core::geom::V2| {
                        (h - veh.start).norm() > 400.0 && (h - veh.target).norm() > 400.0
                    };
                    field
                        .iter()
                        .step_by(3)
                        .filter(|&&h| far(h))
                        .map(|&h| (h, 120.0))
                        .collect()
                } else {
                    Vec::new()
                };
                p.set_keep_out(discs.clone()).unwrap();
                let (cands, _) = p.plan(&veh, &study::params()).unwrap();
                for c in &cands {
                    assert!(c.v_lo >= veh.v_min && c.v_hi <= veh.v_max && c.v_lo <= c.v_hi);
                    for v in [c.v_lo, c.v_hi] {
                        let path = c.route.smooth(v, veh.turn_rate).unwrap();
                        let what = format!("{m}/{rate}/{seed} at {v}");
                        assert!((path.length() - c.length).abs() < 1e-9 * c.length, "{what}");
                        let first = path.prims()[0];
                        assert!((first.start - veh.start).norm() < 1e-9, "{what}");
                        let dh = cotiming_mav::geodesy::wrap_pi(first.heading - veh.heading);
                        assert!(dh.abs() < 1e-9, "{what}: starts on {dh} off the heading");
                        let last = path.prims()[path.prims().len() - 1];
                        assert!((last.end() - veh.target).norm() < 1e-6, "{what}");
                        for pr in path.prims() {
                            assert!(
                                pr.curvature.abs() * v <= veh.turn_rate * (1.0 + 1e-9),
                                "{what}"
                            );
                            for k in 0..=200 {
                                let q = pr.at(pr.length * k as f64 / 200.0);
                                for &(h, r) in &discs {
                                    let d = (q - h).norm();
                                    assert!(
                                        d >= (r + margin) * (1.0 - 1e-9),
                                        "{what}: {d} m from a keep-out of {r} m and the {margin} m margin"
                                    );
                                }
                            }
                            // Inside the area less the margin, exactly (the arc's extremes).
                            let b = pr.bounds();
                            assert!(
                                inner.contains(b.min) && inner.contains(b.max),
                                "{what}: {b:?} leaves {area:?} less {margin} m"
                            );
                        }
                        let (gap, kink) = cotiming_core::dts::continuity_error(&path);
                        assert!(
                            gap < 1e-6 && kink < 1e-9,
                            "{what}: gap {gap} m, kink {kink} rad"
                        );
                    }
                }
            }
        }
    }
}
