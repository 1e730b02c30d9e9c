//! Hot paths of the onboard daemon (issue 4): planning from MISSION_START on the paper
//! scenario (the time to the first setpoint is this plus a few microseconds of IO), and one
//! tracker/commander step (reference, tracker, setpoint decision, and encoding the two
//! GUIDED_CHANGE commands).
//!
//! Targets: MISSION_START to first setpoint < 50 ms; tracker/commander < 1% of a core at 20x
//! speedup, that is under 500 us per 10 Hz measurement (200 measurements per wall second).
//!
//! The team (issue 8): one agreement of three members of ten pieces each, every message through
//! its MAVLink frame (what each daemon computes per round besides its own planning: the
//! functions decoded, the CM, the digest); and the wire layer alone (a function quantised,
//! chunked, encoded and reassembled).

use std::hint::black_box;
use std::time::Duration;

use criterion::{Criterion, criterion_group, criterion_main};

use cotiming::daemon::guidance::pilot::{Action, Flown, Pilot};
use cotiming::daemon::guidance::tracker::{Measured, TrackerConfig};
use cotiming::daemon::params::CoopParams;
use cotiming::daemon::planning;
use cotiming::daemon::planning::world::{Target, World};
use cotiming::offline::scenario::Scenario;
use cotiming_core::cf::Piece;
use cotiming_core::geom::{V2, unit};
use cotiming_core::team::wire::{Assembly, Function};
use cotiming_core::team::{Offer, agree_offline};
use cotiming_core::time::VehicleTime;
use cotiming_mav::dialect::cotiming::{COMMAND_INT_DATA, MavCmd, MavMessage};

/// UAV 1 of the paper's simultaneous mission, its 33 threats with 50 m keep-outs.
fn paper() -> (World, Measured, CoopParams) {
    let text = include_str!("../../configs/scenarios/simultaneous.toml");
    let sc = match Scenario::parse(text, "simultaneous.toml") {
        Ok(sc) => sc,
        Err(e) => panic!("{e}"),
    };
    let u = sc.uavs[0].vehicle;
    let world = World {
        target: Target {
            seq: 1,
            pos: u.target,
            alt: 100.0,
            alt_frame: cotiming_mav::dialect::cotiming::MavFrame::MAV_FRAME_GLOBAL_RELATIVE_ALT,
            radius: 30.0,
        },
        threats: sc.threats.clone(),
        keep_out: sc.threats.iter().map(|&h| (h, 50.0)).collect(),
        area: sc.area,
        ignored: Vec::new(),
    };
    let m = Measured {
        t: VehicleTime(1.8e9),
        pos: u.start,
        vel: unit(u.heading) * 25.0,
        yaw: u.heading,
        airspeed: 25.0,
    };
    let mut p = CoopParams::default();
    for (name, v) in [
        ("COOP_V_MIN", u.v_min),
        ("COOP_V_MAX", u.v_max),
        ("COOP_TURN_RATE", u.turn_rate.to_degrees()),
    ] {
        if let Err(e) = p.set(name, v as f32) {
            panic!("{e}");
        }
    }
    (world, m, p)
}

fn command(course_deg: f32) -> MavMessage {
    MavMessage::COMMAND_INT(COMMAND_INT_DATA {
        param2: course_deg,
        command: MavCmd::MAV_CMD_GUIDED_CHANGE_HEADING,
        target_system: 1,
        target_component: 1,
        ..Default::default()
    })
}

fn daemon(c: &mut Criterion) {
    let (world, m, p) = paper();
    let mut g = c.benchmark_group("daemon");
    g.sample_size(20).measurement_time(Duration::from_secs(4));
    g.bench_function("plan_from_mission_start_paper_uav1", |b| {
        b.iter(|| planning::plan_alone(black_box(&world), &p, 1, black_box(&m), None))
    });
    let plan = match planning::plan_alone(&world, &p, 1, &m, None) {
        Ok(pl) => pl,
        Err(e) => panic!("{e}"),
    };
    let duration = plan.path.duration();
    let t0 = plan.t0;
    let path = plan.path.clone();
    let mut pilot = Pilot::new(TrackerConfig::default());
    pilot.fly(Flown {
        id: 1,
        plan,
        target: world.target.pos,
        radius: 30.0,
        hold: false,
    });
    let mut k = 0u64;
    g.bench_function("tracker_commander_step", |b| {
        b.iter(|| {
            // Measurements along the path, a little off it, 10 Hz.
            k += 1;
            let tau = (k as f64 * 0.1) % (0.9 * duration);
            let r = path.sample(tau);
            let meas = Measured {
                t: t0 + tau,
                pos: r.pos + V2::new(1.5, -2.0),
                vel: unit(r.heading) * r.speed,
                yaw: r.heading,
                airspeed: r.speed,
            };
            let mut bytes = 0;
            for a in pilot.on_measurement(&meas) {
                if let Action::Setpoint(sp) = a {
                    for msg in [
                        command(sp.course.to_degrees() as f32),
                        command(sp.airspeed as f32),
                    ] {
                        bytes += cotiming_mav::frame::encode(1, 191, 0, &msg).len();
                    }
                }
            }
            black_box(bytes)
        })
    });
    g.finish();
}

/// Ten pieces of a coordination function, their arrivals `shift` s later than the first UAV's.
fn ten_pieces(shift: f64) -> Vec<Piece> {
    (0..10)
        .map(|k| {
            let lo = 300.0 + 7.0 * k as f64 + shift;
            Piece {
                theta_min: lo,
                theta_max: lo + 90.0,
                a: 0.02 + 0.003 * k as f64,
                b: 2.0e5 + 1.0e4 * k as f64,
            }
        })
        .collect()
}

fn offers() -> Vec<(u8, Offer)> {
    (1..=3u8)
        .map(|id| {
            let pieces = ten_pieces(11.0 * id as f64);
            let offer =
                cotiming_core::team::Offer::new(&pieces, VehicleTime(1.8e9), None, 0.0, 0.0);
            (id, offer)
        })
        .collect()
}

fn team(c: &mut Criterion) {
    let mut g = c.benchmark_group("team");
    g.sample_size(30).measurement_time(Duration::from_secs(4));
    let o = offers();
    g.bench_function("agreement_3_members_10_pieces", |b| {
        b.iter(|| agree_offline(black_box(&o)))
    });
    // The CM on a 100-member team of 10-piece functions, as every member runs it once all
    // functions are in (issue target: under 5 ms).
    let roster = cotiming_core::team::Members::range(1, 100);
    let hundred: Vec<Function> = (1..=100u8)
        .map(|id| {
            let pieces = ten_pieces(0.7 * id as f64);
            Function::new(
                id,
                1,
                1,
                1,
                roster,
                1_800_000_000_000_000,
                0,
                0.0,
                0.0,
                0,
                &pieces,
            )
        })
        .collect();
    let refs: Vec<&Function> = hundred.iter().collect();
    assert!(cotiming_core::team::wire::decide(&refs).is_ok());
    g.bench_function("cm_decision_100_members_10_pieces", |b| {
        b.iter(|| cotiming_core::team::wire::decide(black_box(&refs)))
    });
    let f = Function::new(
        1,
        1,
        1,
        1,
        cotiming_core::team::Members::range(1, 3),
        o[0].1.t0_us,
        0,
        0.0,
        0.0,
        0,
        &o[0].1.pieces,
    );
    g.bench_function("function_10_pieces_through_the_wire", |b| {
        b.iter(|| {
            let mut asm: Option<Assembly> = None;
            for chunk in black_box(&f).chunks() {
                let bytes =
                    cotiming_mav::frame::encode(1, 191, 0, &MavMessage::COOP_FUNCTION(chunk));
                if let Some(Ok(frame)) = cotiming_mav::frame::frames(&bytes).into_iter().next() {
                    if let Ok(MavMessage::COOP_FUNCTION(back)) = frame.parse() {
                        match &mut asm {
                            None => asm = Assembly::new(&back).ok(),
                            Some(a) => {
                                let _ = a.add(&back);
                            }
                        }
                    }
                }
            }
            asm.and_then(|a| a.function())
        })
    });
    g.finish();
}

criterion_group!(benches, daemon, team);
criterion_main!(benches);
