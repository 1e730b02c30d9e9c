//! One simulation step (model + wind + autopilot at 100 Hz). Target (issue 3): one vehicle at
//! least 50,000x real time on one core, i.e. a step under 0.2 us.

use std::hint::black_box;

use criterion::{Criterion, criterion_group, criterion_main};

use cotiming_sitl::airframe::Airframe;
use cotiming_sitl::autopilot::Design;
use cotiming_sitl::model::{State, V3};
use cotiming_sitl::sim::Aircraft;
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

criterion_group!(benches, step);
criterion_main!(benches);
