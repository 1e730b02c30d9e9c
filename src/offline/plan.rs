//! Offline team planning: a scenario to each UAV's candidate paths, coordination function,
//! the team decision, and the smoothed trajectory each UAV would fly, in the same three steps
//! the daemons take in flight: candidates (WPP) and their coordination function, the team's
//! agreement on the functions as they would travel on the wire ([`cotiming_core::team`]), and the
//! assigned path smoothed (DTS) for its arrival.
//!
//! Times are seconds from the scenario start: every UAV plans at `t0 = 0`.

use serde::Serialize;

use crate::offline::scenario::{Scenario, Timing, UavSpec};
use cotiming_core::cf::Piece;
use cotiming_core::cm::{Assignment, CmError, Decision};
use cotiming_core::dts::{DtsError, Path};
use cotiming_core::geom::Rect;
use cotiming_core::team::{self, Offer};
use cotiming_core::time::VehicleTime;
use cotiming_core::wpp::{self, Candidate, Planner, SearchParams, SearchStats, WppError};

#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum TeamPlanError {
    #[error("{location}: the operating area: {source}")]
    Area { location: String, source: WppError },
    #[error("{location}: UAV {id}: {source}")]
    Uav {
        location: String,
        id: u8,
        source: WppError,
    },
    #[error("{location}: {source}")]
    Timing { location: String, source: CmError },
    #[error("{location}: UAV {id}: smoothing the chosen path: {source}")]
    Smooth {
        location: String,
        id: u8,
        source: DtsError,
    },
}

/// One UAV's part of the plan.
#[derive(Debug, Clone)]
pub struct UavPlan {
    pub spec: UavSpec,
    /// Candidate paths in cost order: the pieces of its coordination function.
    pub candidates: Vec<Candidate>,
    pub assignment: Assignment,
    /// Speed flown on the chosen path (m/s).
    pub speed: f64,
    /// The chosen path smoothed at that speed.
    pub path: Path,
    pub stats: SearchStats,
}

#[derive(Debug, Clone)]
pub struct TeamPlan {
    pub area: Rect,
    pub timing: Timing,
    pub decision: Decision,
    /// In the scenario's `[[uav]]` order.
    pub uavs: Vec<UavPlan>,
}

/// The operating area: the scenario's, or the bounding box of threats, starts and targets
/// grown by a tenth of its size and at least four of the widest turn radii, so that corner
/// manoeuvres near the border stay in it.
pub fn operating_area(sc: &Scenario) -> Rect {
    if let Some(a) = sc.area {
        return a;
    }
    let pts = sc.threats.iter().copied().chain(
        sc.uavs
            .iter()
            .flat_map(|u| [u.vehicle.start, u.vehicle.target]),
    );
    let radius = sc
        .uavs
        .iter()
        .map(|u| u.vehicle.entry_radius())
        .fold(0.0, f64::max);
    wpp::area_around(pts, radius)
}

/// Plans the whole team.
pub fn plan_team(sc: &Scenario) -> Result<TeamPlan, TeamPlanError> {
    let (area, found) = plan_candidates(sc)?;
    let offers: Vec<(u8, Offer)> = sc
        .uavs
        .iter()
        .zip(&found)
        .enumerate()
        .map(|(i, (u, (cands, _)))| {
            let pieces: Vec<Piece> = cands.iter().map(|c| c.piece).collect();
            let delta = sc.timing.delta[i] as f32;
            let tau = sc.timing.tau[i] as f32;
            (
                u.id,
                Offer::new(&pieces, VehicleTime(0.0), None, delta, tau),
            )
        })
        .collect();
    let agreement = team::agree_offline(&offers).map_err(|source| TeamPlanError::Timing {
        location: sc.timing_location(),
        source,
    })?;
    let decision = agreement.decision;
    let mut uavs = Vec::with_capacity(sc.uavs.len());
    for (i, (u, (cands, stats))) in sc.uavs.iter().zip(found).enumerate() {
        let Some(a) = decision
            .members
            .iter()
            .find(|a| a.id == u.id as u32)
            .copied()
        else {
            continue;
        };
        let c = &cands[a.piece];
        let (speed, path) = c
            .smooth_for(a.theta, u.vehicle.turn_rate)
            .map_err(|source| TeamPlanError::Smooth {
                location: sc.uav_location(i),
                id: u.id,
                source,
            })?;
        uavs.push(UavPlan {
            spec: *u,
            candidates: cands,
            assignment: a,
            speed,
            path,
            stats,
        });
    }
    Ok(TeamPlan {
        area,
        timing: sc.timing.clone(),
        decision,
        uavs,
    })
}

/// One UAV's candidate paths and the search's statistics.
pub type Found = (Vec<Candidate>, SearchStats);

/// Step 1 for every UAV: the operating area and each UAV's candidate paths (the WPP's), in
/// the scenario's order.
pub fn plan_candidates(sc: &Scenario) -> Result<(Rect, Vec<Found>), TeamPlanError> {
    let area = operating_area(sc);
    // Room at the graph's edge for the widest corner of the team.
    let room = cotiming_core::wpp::EDGE_ROOM
        * sc.uavs
            .iter()
            .map(|u| u.vehicle.entry_radius())
            .fold(0.0, f64::max);
    let mut planner =
        Planner::with_margin(&sc.threats, area, sc.planner.margin, room).map_err(|source| {
            TeamPlanError::Area {
                location: format!("{}:1:1", sc.file),
                source,
            }
        })?;
    let params = SearchParams {
        k: sc.planner.k_paths,
        weights: sc.planner.weights,
        search_speed: sc.planner.search_speed,
    };
    let mut found = Vec::with_capacity(sc.uavs.len());
    for (i, u) in sc.uavs.iter().enumerate() {
        let f = planner
            .plan(&u.vehicle, &params)
            .map_err(|source| TeamPlanError::Uav {
                location: sc.uav_location(i),
                id: u.id,
                source,
            })?;
        found.push(f);
    }
    Ok((area, found))
}

/// The trajectory sampled at `hz` from the path's exact arcs, as the daemon samples its
/// setpoints ([`Path::sample`]): rows of
/// `[t_s, north_m, east_m, heading_rad, speed_mps, turn_rate_radps]`, from the start to the
/// arrival (the last row is exactly at arrival).
pub fn trajectory(path: &Path, hz: f64) -> Vec<[f64; 6]> {
    let end = path.duration();
    let mut rows = Vec::with_capacity((end * hz) as usize + 2);
    let row =
        |r: cotiming_core::dts::Reference| [r.t, r.pos.x, r.pos.y, r.heading, r.speed, r.turn_rate];
    // Sample times are k / hz exactly (no drift from summing a step), then the arrival.
    let mut k = 0u64;
    loop {
        let t = (k as f64 / hz).min(end);
        rows.push(row(path.sample(t)));
        if t >= end {
            return rows;
        }
        k += 1;
    }
}

#[derive(Serialize)]
struct JsonPlan {
    team: JsonTeam,
    timing: JsonTiming,
    uavs: Vec<JsonUav>,
}

#[derive(Serialize)]
struct JsonTeam {
    ts_s: f64,
    cost: f64,
}

#[derive(Serialize)]
struct JsonTiming {
    delta_s: Vec<f64>,
    tau_s: Vec<f64>,
}

#[derive(Serialize)]
struct JsonUav {
    id: u8,
    arrival_s: f64,
    path: usize,
    speed_mps: f64,
    cost: f64,
    paths: Vec<JsonPath>,
    #[serde(skip_serializing_if = "Option::is_none")]
    trajectory: Option<Vec<[f64; 6]>>,
}

#[derive(Serialize)]
struct JsonPath {
    waypoints: Vec<[f64; 2]>,
    entry_turn: Option<JsonTurn>,
    length_m: f64,
    exposure: f64,
    theta_min_s: f64,
    theta_max_s: f64,
    a: f64,
    b: f64,
}

/// An entry turn: from the first waypoint (the start), `angle_deg` (positive right) at
/// `radius_m`, ending at the second.
#[derive(Serialize)]
struct JsonTurn {
    radius_m: f64,
    angle_deg: f64,
}

/// The waypoints of a route as the JSON gives them: the start first, then (after the entry
/// turn, if any) the waypoints of its legs.
fn json_waypoints(r: &cotiming_core::dts::Route) -> Vec<[f64; 2]> {
    let mut w = Vec::with_capacity(r.waypoints().len() + 1);
    if r.entry_arc().is_some() {
        w.push(r.start());
    }
    w.extend_from_slice(r.waypoints());
    w.iter().map(|p| [p.x, p.y]).collect()
}

/// The plan as the documented JSON (`cotiming plan --json`).
pub fn to_json(plan: &TeamPlan, trajectory_hz: Option<f64>) -> String {
    let doc = JsonPlan {
        team: JsonTeam {
            ts_s: plan.decision.ts,
            cost: plan.decision.cost,
        },
        timing: JsonTiming {
            delta_s: plan.timing.delta.clone(),
            tau_s: plan.timing.tau.clone(),
        },
        uavs: plan
            .uavs
            .iter()
            .map(|u| JsonUav {
                id: u.spec.id,
                arrival_s: u.assignment.arrival,
                path: u.assignment.piece,
                speed_mps: u.speed,
                cost: u.assignment.cost,
                paths: u
                    .candidates
                    .iter()
                    .map(|c| JsonPath {
                        waypoints: json_waypoints(&c.route),
                        entry_turn: c.route.entry_arc().map(|a| JsonTurn {
                            radius_m: a.radius,
                            angle_deg: (a.side * a.angle).to_degrees(),
                        }),
                        length_m: c.length,
                        exposure: c.exposure,
                        theta_min_s: c.piece.theta_min,
                        theta_max_s: c.piece.theta_max,
                        a: c.piece.a,
                        b: c.piece.b,
                    })
                    .collect(),
                trajectory: trajectory_hz.map(|hz| trajectory(&u.path, hz)),
            })
            .collect(),
    };
    serde_json::to_string_pretty(&doc).unwrap_or_else(|e| format!("{{\"error\": \"{e}\"}}"))
}

/// The plan as tables for a person.
pub fn to_text(sc: &Scenario, plan: &TeamPlan) -> String {
    use std::fmt::Write;
    let mut s = String::new();
    let d = &plan.decision;
    let _ = writeln!(
        s,
        "{}: {} UAVs, {} threats, {} timing",
        sc.file,
        plan.uavs.len(),
        sc.threats.len(),
        plan.timing.kind.as_str()
    );
    let a = plan.area;
    let _ = writeln!(
        s,
        "operating area n {:.0}..{:.0} m, e {:.0}..{:.0} m; kappa {}, c_threat {:e}, c_fuel {:e}",
        a.min.x,
        a.max.x,
        a.min.y,
        a.max.y,
        sc.planner.weights.kappa,
        sc.planner.weights.c_threat,
        sc.planner.weights.c_fuel
    );
    let _ = writeln!(s, "team: Ts = {:.2} s, cost {:.4}", d.ts, d.cost);
    for (i, u) in plan.uavs.iter().enumerate() {
        let asg = &u.assignment;
        let (lo, hi) = (
            d.ts + plan.timing.delta[i],
            d.ts + plan.timing.delta[i] + plan.timing.tau[i],
        );
        let _ = writeln!(
            s,
            "\nUAV {}: arrives {:.2} s (window {:.2}..{:.2}) on path {} at {:.2} m/s, cost {:.4}",
            u.spec.id, asg.arrival, lo, hi, asg.piece, u.speed, asg.cost
        );
        let vs = sc
            .planner
            .search_speed
            .unwrap_or(0.5 * (u.spec.vehicle.v_min + u.spec.vehicle.v_max));
        let _ = writeln!(
            s,
            "  edges costed at {vs:.2} m/s; walks examined {}, exact edge sums {}, unflyable {}",
            u.stats.walks_enumerated, u.stats.exact_edges, u.stats.rejected_unflyable
        );
        if u.stats.truncated {
            let _ = writeln!(
                s,
                "  note: the search stopped at its walk cap; these may not be the {} best paths",
                u.candidates.len()
            );
        }
        let _ = writeln!(
            s,
            "  {:>5} {:>9} {:>12} {:>6} {:>13} {:>17} {:>11} {:>11}",
            "path", "length m", "exposure", "wpts", "speeds m/s", "arrival s", "a", "b"
        );
        for (k, c) in u.candidates.iter().enumerate() {
            let mark = if k == asg.piece { "*" } else { " " };
            let _ = writeln!(
                s,
                "  {mark}{k:>4} {:>9.1} {:>12.4e} {:>6} {:>6.2}-{:<6.2} {:>8.2}-{:<8.2} {:>11.4e} {:>11.4e}",
                c.length,
                c.exposure,
                c.route.waypoints().len(),
                c.v_lo,
                c.v_hi,
                c.piece.theta_min,
                c.piece.theta_max,
                c.piece.a,
                c.piece.b
            );
        }
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;
    use cotiming_core::geom::V2;

    fn load(name: &str) -> Scenario {
        let path = format!(
            "{}/configs/scenarios/{name}.toml",
            env!("CARGO_MANIFEST_DIR")
        );
        Scenario::load(std::path::Path::new(&path)).unwrap()
    }

    #[test]
    fn paper_missions_plan_and_meet_their_timing() {
        for name in ["simultaneous", "tight", "loose"] {
            let sc = load(name);
            let plan = plan_team(&sc).unwrap_or_else(|e| panic!("{name}: {e}"));
            let ts = plan.decision.ts;
            for (i, u) in plan.uavs.iter().enumerate() {
                let lo = ts + sc.timing.delta[i];
                let hi = lo + sc.timing.tau[i];
                assert!(u.assignment.arrival >= lo - 1e-9 && u.assignment.arrival <= hi + 1e-9);
                // The smoothed path takes exactly the assigned time at the assigned speed.
                assert!((u.path.duration() - u.assignment.theta).abs() < 1e-6);
                assert!(
                    u.speed >= u.spec.vehicle.v_min - 1e-12
                        && u.speed <= u.spec.vehicle.v_max + 1e-12
                );
                assert_eq!(u.candidates.len(), sc.planner.k_paths);
                // As the README states: the chosen path over the whole speed range, every
                // candidate over at least half of it (all are over the whole today).
                let v = &u.spec.vehicle;
                let share =
                    |c: &cotiming_core::wpp::Candidate| (c.v_hi - c.v_lo) / (v.v_max - v.v_min);
                let chosen = &u.candidates[u.assignment.piece];
                assert!(share(chosen) > 1.0 - 1e-9, "{name} UAV {}", u.spec.id);
                assert!(
                    u.candidates.iter().all(|c| share(c) >= 0.5),
                    "{name} UAV {}",
                    u.spec.id
                );
            }
        }
    }

    #[test]
    fn neither_cost_term_dominates_on_the_paper_missions() {
        for name in ["simultaneous", "tight", "loose"] {
            let sc = load(name);
            let plan = plan_team(&sc).unwrap();
            let w = sc.planner.weights;
            for u in &plan.uavs {
                let c = &u.candidates[u.assignment.piece];
                let threat = w.threat_cost(c.exposure, u.speed);
                let fuel = w.fuel_cost(c.length, u.speed);
                let ratio = threat / fuel;
                // The README: 1.09 to 1.7 on every chosen path (measured 1.098-1.66).
                assert!(
                    (1.09..=1.7).contains(&ratio),
                    "{name} UAV {}: threat {threat:.3} vs fuel {fuel:.3} ({ratio:.4})",
                    u.spec.id
                );
            }
        }
    }

    #[test]
    fn trajectory_rows_run_from_start_to_arrival() {
        let sc = load("simultaneous");
        let plan = plan_team(&sc).unwrap();
        for u in &plan.uavs {
            let rows = trajectory(&u.path, 10.0);
            let first = rows[0];
            let last = rows[rows.len() - 1];
            assert_eq!(first[0], 0.0);
            assert!(
                (first[1] - u.spec.vehicle.start.x).abs() < 1e-9
                    && (first[2] - u.spec.vehicle.start.y).abs() < 1e-9
            );
            assert!((last[0] - u.assignment.theta).abs() < 1e-9);
            let end = V2::new(last[1], last[2]);
            // Sampled from the exact arcs, as the daemon flies them: on the target.
            assert!(
                (end - u.spec.vehicle.target).norm() < 1e-6,
                "ends {:.3} m from the target",
                (end - u.spec.vehicle.target).norm()
            );
            assert!(rows.windows(2).all(|w| w[1][0] > w[0][0]));
        }
    }

    fn random_scenario() -> impl proptest::strategy::Strategy<Value = Scenario> {
        use crate::offline::scenario::{Locations, PlannerConfig, TimingKind};
        use proptest::prelude::*;
        let point = || (0.0..5000.0f64, 0.0..5000.0f64).prop_map(|(n, e)| V2::new(n, e));
        let uav = (
            point(),
            -3.2..3.2f64,
            point(),
            12.0..25.0f64,
            0.0..15.0f64,
            8.0..40.0f64,
            0.0..60.0f64,
            0.0..40.0f64,
        );
        (
            prop::collection::vec(point(), 0..60),
            prop::collection::vec(uav, 1..5),
            0u8..3,
            1usize..8,
            0.0..1.0f64,
        )
            .prop_map(|(threats, uavs, kind, k, kappa)| {
                let n = uavs.len();
                let kind = [
                    TimingKind::Simultaneous,
                    TimingKind::Tight,
                    TimingKind::Loose,
                ][kind as usize];
                let mut delta = vec![0.0; n];
                let mut tau = vec![0.0; n];
                let specs = uavs
                    .iter()
                    .enumerate()
                    .map(|(i, &(start, heading, target, v_min, dv, rate, d, t))| {
                        // Whole 64ths of a second: the wire carries windows as f32.
                        if i > 0 && kind != TimingKind::Simultaneous {
                            delta[i] = (d * 64.0).round() / 64.0;
                        }
                        if kind == TimingKind::Loose {
                            tau[i] = (t * 64.0).round() / 64.0;
                        }
                        UavSpec {
                            id: i as u8 + 1,
                            vehicle: cotiming_core::wpp::Uav {
                                start,
                                heading,
                                target,
                                v_min,
                                v_max: v_min + dv,
                                turn_rate: rate.to_radians(),
                            },
                        }
                    })
                    .collect();
                let mut planner = PlannerConfig {
                    k_paths: k,
                    ..PlannerConfig::default()
                };
                planner.weights.kappa = kappa;
                Scenario {
                    file: "random.toml".into(),
                    planner,
                    timing: Timing { kind, delta, tau },
                    threats,
                    area: None,
                    uavs: specs,
                    warnings: vec![],
                    locations: Locations::default(),
                }
            })
    }

    /// The oracle for "timing constraints cannot be met": the Ts at which every UAV can arrive
    /// inside its window on some candidate, by intersecting interval sets. Each piece's
    /// arrival range `[theta_min, theta_max]` allows `Ts` in `[theta_min - delta - tau,
    /// theta_max - delta]`; ranges are grown by `grow` (s) on both sides. Whether any Ts is
    /// left.
    fn some_ts_fits(sc: &Scenario, grow: f64) -> bool {
        let Ok((_, found)) = plan_candidates(sc) else {
            return false;
        };
        let mut ts: Vec<(f64, f64)> = vec![(f64::NEG_INFINITY, f64::INFINITY)];
        for (i, (cands, _)) in found.iter().enumerate() {
            let (d, t) = (sc.timing.delta[i], sc.timing.tau[i]);
            let mine: Vec<(f64, f64)> = cands
                .iter()
                .map(|c| {
                    (
                        c.piece.theta_min - d - t - grow,
                        c.piece.theta_max - d + grow,
                    )
                })
                .collect();
            ts = ts
                .iter()
                .flat_map(|a| mine.iter().map(move |b| (a.0.max(b.0), a.1.min(b.1))))
                .filter(|r| r.0 <= r.1)
                .collect();
        }
        !ts.is_empty()
    }

    /// Random missions plan consistently, or fail with a located error, and a failure is
    /// justified: a timing failure only where the interval oracle finds no common Ts (with a
    /// millisecond to spare for the wire's f32 windows). About half the random teams cannot
    /// meet their windows; both outcomes must each be common, or the property tests little.
    #[test]
    fn random_missions() {
        use proptest::strategy::{Strategy, ValueTree};
        use proptest::test_runner::TestRunner;
        // A fixed seed: the same 150 missions on every run, so the counts below are stable.
        let mut runner = TestRunner::deterministic();
        let strategy = random_scenario();
        let (mut planned, mut timing, mut other) = (0, 0, 0);
        for _ in 0..150 {
            let sc = match strategy.new_tree(&mut runner) {
                Ok(t) => t.current(),
                Err(e) => panic!("{e}"),
            };
            match random_mission(&sc) {
                Ok(Outcome::Planned) => planned += 1,
                Ok(Outcome::Timing) => timing += 1,
                Ok(Outcome::Other) => other += 1,
                Err(e) => panic!("{e}\n{sc:?}"),
            }
        }
        println!(
            "random missions: {planned} planned, {timing} timing cannot be met, {other} other errors"
        );
        assert!(
            planned >= 40 && timing >= 20,
            "{planned} planned, {timing} infeasible"
        );
        assert_eq!(other, 0, "only timing may make a random mission fail");
    }

    enum Outcome {
        Planned,
        Timing,
        Other,
    }

    fn random_mission(sc: &Scenario) -> Result<Outcome, proptest::test_runner::TestCaseError> {
        use proptest::prop_assert;
        match plan_team(sc) {
            Ok(plan) => {
                let ts = plan.decision.ts;
                for (i, u) in plan.uavs.iter().enumerate() {
                    let lo = ts + sc.timing.delta[i];
                    prop_assert!(u.assignment.arrival >= lo - 1e-6);
                    prop_assert!(u.assignment.arrival <= lo + sc.timing.tau[i] + 1e-6);
                    prop_assert!(
                        u.speed >= u.spec.vehicle.v_min - 1e-9
                            && u.speed <= u.spec.vehicle.v_max + 1e-9
                    );
                    prop_assert!((u.path.duration() - u.assignment.theta).abs() < 1e-6);
                    for c in &u.candidates {
                        prop_assert!(
                            (c.piece.theta_min - c.length / c.v_hi).abs()
                                < 1e-9 * c.piece.theta_min
                        );
                        prop_assert!(
                            c.route.max_speed(u.spec.vehicle.turn_rate) >= c.v_hi * (1.0 - 1e-9)
                        );
                    }
                    let rows = trajectory(&u.path, 5.0);
                    let last = rows[rows.len() - 1];
                    prop_assert!((V2::new(last[1], last[2]) - u.spec.vehicle.target).norm() < 0.1);
                    prop_assert!(
                        rows.iter()
                            .all(|r| r[5].abs() <= u.spec.vehicle.turn_rate * (1.0 + 1e-12))
                    );
                }
                prop_assert!(
                    some_ts_fits(sc, 1e-3),
                    "planned, but the oracle finds no Ts"
                );
                Ok(Outcome::Planned)
            }
            Err(e) => {
                let msg = e.to_string();
                prop_assert!(msg.starts_with("random.toml:"), "{}", msg);
                if let TeamPlanError::Timing { .. } = e {
                    prop_assert!(!some_ts_fits(sc, -1e-3), "{msg}: the oracle finds a Ts");
                    Ok(Outcome::Timing)
                } else {
                    Ok(Outcome::Other)
                }
            }
        }
    }
}
