//! Hot paths of the planning core: WPP (Voronoi + edge costs + k = 10 walks), the exact
//! Coordination Manager, and one step of the real-time trajectory generator.
//!
//! Targets (issue 2, this 2-core machine): WPP 0.3 / 5 / 80 ms at 100 / 1,000 / 10,000
//! threats; CM 2 ms at N = 100 and 50 ms at N = 1,000 UAVs of 20 pieces; a DTS step < 0.2 us.

use std::hint::black_box;
use std::time::Duration;

use criterion::{BenchmarkId, Criterion, criterion_group, criterion_main};

use cotiming_core::cf::{CoordinationFunction, CostWeights, Piece};
use cotiming_core::cm::{self, Member};
use cotiming_core::dts::Route;
use cotiming_core::exposure::segment_exposure;
use cotiming_core::geom::{Rect, V2};
use cotiming_core::testkit::oracle::random_points;
use cotiming_core::wpp::{Planner, SearchParams, Uav};

/// A small deterministic generator (SplitMix64) so every run benchmarks the same inputs.
struct Rng(u64);
impl Rng {
    fn next(&mut self) -> f64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        ((z ^ (z >> 31)) >> 11) as f64 / (1u64 << 53) as f64
    }
}

/// `m` threats at the paper's density (33 per 25 km^2), a UAV crossing the field corner to corner.
fn threat_field(m: usize) -> (Vec<V2>, Rect, Uav) {
    let side = 5000.0 * (m as f64 / 33.0).sqrt();
    let threats = random_points(m, side, m as u64);
    let area = Rect {
        min: V2::new(-0.05 * side, -0.05 * side),
        max: V2::new(1.05 * side, 1.05 * side),
    };
    let veh = Uav {
        start: V2::new(0.02 * side, 0.04 * side),
        heading: 0.5,
        target: V2::new(0.95 * side, 0.9 * side),
        v_min: 18.0,
        v_max: 30.0,
        turn_rate: 20f64.to_radians(),
    };
    (threats, area, veh)
}

const WEIGHTS: CostWeights = CostWeights {
    kappa: 0.5,
    c_threat: 3e9,
    c_fuel: 1e-4,
};

fn wpp(c: &mut Criterion) {
    let mut g = c.benchmark_group("wpp");
    g.sample_size(10).measurement_time(Duration::from_secs(4));
    let params = SearchParams {
        k: 10,
        weights: WEIGHTS,
        search_speed: None,
    };
    for m in [100usize, 1000, 10_000] {
        let (threats, area, veh) = threat_field(m);
        g.bench_with_input(BenchmarkId::from_parameter(m), &m, |b, _| {
            b.iter(|| {
                let mut p = Planner::new(black_box(&threats), area).expect("field");
                let walks = p.best_walks(&veh, &params).expect("walks");
                black_box(walks)
            })
        });
    }
    g.finish();
}

/// The flyable search (`Planner::plan`: walks, entry turns, short-leg merging, keep-out, area
/// and speed checks, with the default margin and room at the edge): 10 of issue 10's random
/// missions per iteration, and one UAV crossing a 1,000-threat field at the paper's density (as
/// `wpp/1000`, which ranks walks only).
fn wpp_flyable(c: &mut Criterion) {
    use cotiming_core::testkit::study;
    let mut g = c.benchmark_group("wpp_flyable");
    g.sample_size(10).measurement_time(Duration::from_secs(4));
    for (m, rate) in [(33usize, 20.0), (100, 8.0)] {
        let missions: Vec<_> = (0..10).map(|s| study::mission(m, rate, s)).collect();
        let id = format!("10_missions_{m}_threats_{rate}_deg_s");
        g.bench_function(id, |b| {
            b.iter(|| {
                for (field, area, veh) in &missions {
                    let mut p = study::planner(black_box(field), *area, veh).expect("field");
                    black_box(p.plan(veh, &study::params()).ok());
                }
            })
        });
    }
    let (threats, area, veh) = threat_field(1000);
    let params = SearchParams {
        k: 10,
        weights: WEIGHTS,
        search_speed: None,
    };
    g.bench_function("paper_density_1000", |b| {
        b.iter(|| {
            let mut p = study::planner(black_box(&threats), area, &veh).expect("field");
            black_box(p.plan(&veh, &params).expect("plan"))
        })
    });
    g.finish();
}

fn exposure(c: &mut Criterion) {
    let (threats, _, _) = threat_field(1000);
    let (a, b) = (V2::new(1200.0, 3400.0), V2::new(1650.0, 3100.0));
    c.bench_function("exposure/segment_x1000_threats", |bch| {
        bch.iter(|| {
            let s: f64 = threats
                .iter()
                .map(|&h| segment_exposure(black_box(a), black_box(b), h))
                .sum();
            black_box(s)
        })
    });
}

/// `n` UAVs of 20 pieces each, from paths of 6-9 km at 18-30 m/s, mixed timing.
fn team(n: usize) -> Vec<Member> {
    let mut r = Rng(1000 + n as u64);
    (0..n)
        .map(|i| {
            let pieces: Vec<Piece> = (0..20)
                .filter_map(|_| {
                    let len = 6000.0 + 3000.0 * r.next();
                    let exposure = 3e-8 + 2e-7 * r.next();
                    let v_hi = 24.0 + 6.0 * r.next();
                    Piece::for_path(len, exposure, 18.0, v_hi, &WEIGHTS)
                })
                .collect();
            let (delta, tau) = if i == 0 {
                (0.0, 0.0)
            } else {
                (
                    40.0 * r.next(),
                    if r.next() < 0.5 { 0.0 } else { 30.0 * r.next() },
                )
            };
            Member {
                id: i as u32 + 1,
                t0: 0.0,
                delta,
                tau,
                cf: CoordinationFunction::new(pieces).expect("pieces"),
            }
        })
        .collect()
}

fn cm_bench(c: &mut Criterion) {
    let mut g = c.benchmark_group("cm");
    g.sample_size(20).measurement_time(Duration::from_secs(4));
    for n in [3usize, 100, 1000] {
        let members = team(n);
        assert!(
            cm::solve(&members).is_ok(),
            "benchmark team {n} must be feasible"
        );
        g.bench_with_input(BenchmarkId::from_parameter(n), &n, |b, _| {
            b.iter(|| black_box(cm::solve(black_box(&members))))
        });
    }
    g.finish();
}

fn dts_step(c: &mut Criterion) {
    // A zig-zag flown mostly on arcs (sharp corners, short legs): the expensive case.
    let pts: Vec<V2> = (0..200)
        .map(|i| V2::new(400.0 * i as f64, if i % 2 == 0 { 0.0 } else { 300.0 }))
        .collect();
    let route = Route::new(&pts).expect("route");
    let rate = 20f64.to_radians();
    let v = route.max_speed(rate).min(25.0);
    let path = route.smooth(v, rate).expect("flyable");
    let fresh = path.generator();
    let mut gen_ = fresh.clone();
    c.bench_function("dts/generator_step_100hz", |b| {
        b.iter(|| {
            if gen_.reference().arrived {
                gen_ = fresh.clone();
            }
            black_box(gen_.step(black_box(0.01)))
        })
    });
}

criterion_group!(benches, wpp, wpp_flyable, exposure, cm_bench, dts_step);
criterion_main!(benches);
