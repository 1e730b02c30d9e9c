//! The simulator's hot paths. Targets (issue 3): one vehicle with autopilot at least 50,000x
//! real time on one core (a 10 ms step under 0.2 us), 100 vehicles in one process at least
//! 300x (a step plus its share of telemetry under 0.33 us per vehicle).

use std::hint::black_box;

use criterion::{Criterion, criterion_group, criterion_main};

use cotiming_mav::frame;
use cotiming_mav::geodesy::Geodetic;
use cotiming_sitl::airframe::Airframe;
use cotiming_sitl::autopilot::Design;
use cotiming_sitl::model::{State, V3};
use cotiming_sitl::sim::Aircraft;
use cotiming_sitl::vehicle::{Start, Vehicle};
use cotiming_sitl::wind::{Dryden, Wind};

fn step(c: &mut Criterion) {
    let mk = |wind: Wind| {
        let mut a = Aircraft::new(
            Airframe::aerosonde(),
            State::level(0.0, 0.0, 100.0, 0.0, 25.0),
            wind,
            &Design::default(),
        )
        .expect("trim");
        a.commands.course = 1.0;
        a
    };
    let mut calm = mk(Wind::calm());
    c.bench_function("sitl/step_calm", |b| b.iter(|| black_box(&mut calm).step()));
    let mut gusty = mk(Wind::new(V3::new(3.0, 2.0, 0.0), Some(Dryden::LIGHT), 1));
    c.bench_function("sitl/step_light_turbulence", |b| {
        b.iter(|| black_box(&mut gusty).step())
    });
}

/// What a served vehicle costs per 0.1 s of simulated time: ten steps, the 10 Hz streams
/// (and every tenth time the 1 Hz ones) built and encoded as MAVLink 2 frames.
fn telemetry(c: &mut Criterion) {
    let origin = Geodetic::new(40.0, -111.0, 1400.0).expect("origin");
    let start = Start {
        north: 0.0,
        east: 0.0,
        altitude: 100.0,
        heading: 0.0,
        airspeed: 25.0,
    };
    let mut v = Vehicle::new(
        1,
        Airframe::aerosonde(),
        origin,
        start,
        Wind::calm(),
        &Design::default(),
        1_700_000_000_000_000,
        1.0,
    )
    .expect("trim");
    let mut seq = 0u8;
    c.bench_function("sitl/ten_steps_with_telemetry", |b| {
        b.iter(|| {
            let mut bytes = 0;
            for _ in 0..10 {
                v.step();
                for m in v.streams() {
                    seq = seq.wrapping_add(1);
                    bytes += frame::encode(1, 1, seq, &m).len();
                }
            }
            black_box(bytes)
        })
    });
    c.bench_function("sitl/position_geodetic", |b| {
        b.iter(|| black_box(black_box(&v).position()))
    });
}

criterion_group!(benches, step, telemetry);
criterion_main!(benches);
