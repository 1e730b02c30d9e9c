//! The team, deterministic and fast: three SITL vehicles and three daemon cores stepped
//! together in simulated time over an in-memory team link (see `team_sim/harness.rs`), flying
//! the paper's missions to the agreed times; a pop-up threat and a lost teammate make the team
//! re-agree. Figures print with `--nocapture`.

#[path = "team_sim/harness.rs"]
mod harness;
#[path = "team_sim/missions.rs"]
mod missions;

use std::time::Instant;

use cotiming_core::geom::V2;
use cotiming_core::team::{Agreement, Members};
use cotiming_core::time::VehicleTime;
use harness::*;
use missions::*;

#[test]
fn the_paper_missions_fly_to_the_agreed_times() {
    for (name, loss) in [("simultaneous", 0.0), ("tight", 0.2), ("loose", 0.0)] {
        let wall = Instant::now();
        let (mut sim, sc) = paper_sim(name, Net::new(7, loss, 0.05, 0.02));
        let frames0: Vec<u64> = sim.seen.iter().map(|s| s.team_frames).collect();
        let bytes0: Vec<u64> = sim.seen.iter().map(|s| s.team_bytes).collect();
        let t_start = sim.t;
        sim.command(
            0,
            cotiming_mav::dialect::cotiming::MavCmd::MAV_CMD_MISSION_START,
        );
        assert!(
            sim.run_until(30.0, |s| agreements(s).len() == 3),
            "{name}: no agreement\n{}",
            sim.texts()
        );
        let took = sim.t - t_start;
        let a = same_agreement(&sim);
        assert_eq!(a.members, Members::range(1, 3));
        // The decision is the CM's on exactly the functions agreed on.
        let fs: Vec<&cotiming_core::team::wire::Function> = a.functions.iter().collect();
        assert_eq!(cotiming_core::team::wire::decide(&fs).unwrap(), a.decision);
        let sent: Vec<String> = (0..3)
            .map(|i| {
                format!(
                    "UAV {} {} frames {} B",
                    i + 1,
                    sim.seen[i].team_frames - frames0[i],
                    sim.seen[i].team_bytes - bytes0[i]
                )
            })
            .collect();
        println!(
            "{name} ({:.0}% loss): MISSION_START to agreement {took:.2} s (simulated); team link {}",
            loss * 100.0,
            sent.join(", ")
        );
        let flown = fly_to_the_end(&mut sim, &sc, name);
        println!(
            "{name}: Ts {:.2} s after the start, worst arrival error {:.2} s; {:.2} s of wall time",
            a.decision.ts - (EPOCH_US as f64 * 1e-6 + t_start),
            flown.errors.iter().fold(0.0f64, |m, e| m.max(e.abs())),
            wall.elapsed().as_secs_f64()
        );
    }
}

/// The smoothed plan UAV `i` flies now, sampled, as local points.
fn planned_track(sim: &Sim, i: usize) -> Vec<V2> {
    let f = sim.node(i).flight().pilot().latest().expect("a plan");
    let p = &f.plan.path;
    (0..=400)
        .map(|k| p.sample(p.duration() * k as f64 / 400.0).pos)
        .collect()
}

/// A point on UAV 2's planned track, from 60% of the way on, at least 1.2 km from every UAV
/// (its 150 m radius, two 160 m entry turns and the flight before the re-plan starts, with
/// room): a pop-up there can be kept out of by all. Closer, a UAV crosses its edge and says so
/// (`a_pop_up_too_close_to_turn_away_from_is_crossed_at_its_edge_and_said`).
fn avoidable_popup(sim: &Sim) -> V2 {
    let track = planned_track(sim, 1);
    let here: Vec<V2> = sim
        .vehicles
        .iter()
        .map(|v| V2::new(v.aircraft.state.pos.x, v.aircraft.state.pos.y))
        .collect();
    *track[(0.6 * track.len() as f64) as usize..]
        .iter()
        .find(|p| here.iter().all(|h| (*p - h).norm() >= 1200.0))
        .expect("a point of UAV 2's track 1.2 km from every UAV")
}

/// The paper's simultaneous mission, started and flown 40% of the way over `net`.
fn simultaneous_at_40_percent(net: Net) -> (Sim, cotiming::offline::scenario::Scenario) {
    let (mut sim, sc) = paper_sim("simultaneous", net);
    sim.command(
        0,
        cotiming_mav::dialect::cotiming::MavCmd::MAV_CMD_MISSION_START,
    );
    assert!(sim.run_until(30.0, |s| agreements(s).len() == 3));
    let dur = same_agreement(&sim).decision.ts - (EPOCH_US as f64 * 1e-6 + sim.t);
    sim.run_for(0.4 * dur);
    (sim, sc)
}

/// UAV 2's fence gains a keep-out of `radius` at `popup` (the paper's sites stay).
fn upload_popup(sim: &mut Sim, sc: &cotiming::offline::scenario::Scenario, popup: V2, radius: f64) {
    let area = (V2::zeros(), V2::new(5000.0, 5000.0));
    let mut threats: Vec<(V2, f64)> = sc.threats.iter().map(|&h| (h, KEEP_OUT_M)).collect();
    threats.push((popup, radius));
    let fence = sim.fence_items(area, &threats);
    sim.upload_fence(1, &fence);
}

/// Whether all three re-agree, past `first`'s round, within 30 s.
fn reagreed(sim: &mut Sim, first: &Agreement) -> bool {
    sim.run_until(30.0, |s| {
        let a = agreements(s);
        a.len() == 3
            && a.iter()
                .all(|x| x.round > first.round && x.digest == a[0].digest)
    })
}

/// How close UAV `i`'s plan comes to `p` (m).
fn closest(sim: &Sim, i: usize, p: V2) -> f64 {
    planned_track(sim, i)
        .iter()
        .map(|q| (q - p).norm())
        .fold(f64::INFINITY, f64::min)
}

/// A threat pops up on UAV 2's path ahead, in its fence only: it reports it, the whole team
/// re-agrees from where it is, every new plan keeps out of it, and all arrive on the new times.
#[test]
fn a_popup_threat_makes_the_team_re_agree_and_arrive_on_time() {
    // 40% of the way, a threat on UAV 2's path ahead.
    let (mut sim, sc) = simultaneous_at_40_percent(Net::new(11, 0.1, 0.0, 0.02));
    let first = same_agreement(&sim);
    let popup = avoidable_popup(&sim);
    let radius = 150.0;
    upload_popup(&mut sim, &sc, popup, radius);
    let t_up = sim.t;
    let before = traffic(&sim);
    assert!(
        reagreed(&mut sim, &first),
        "no re-agreement\n{}",
        sim.texts()
    );
    let again = same_agreement(&sim);
    println!(
        "pop-up threat: re-agreed (round {} -> {}) {:.2} s after the fence upload; Ts moved {:+.2} s; team link {} (heartbeats included)",
        first.round,
        again.round,
        sim.t - t_up,
        again.decision.ts - first.decision.ts,
        sent_since(&sim, &before)
    );
    assert!(
        sim.seen[0]
            .texts
            .iter()
            .any(|(_, t)| t.contains("reports 1 pop-up threat")),
        "{}",
        sim.texts()
    );
    for i in 0..3 {
        let clear = closest(&sim, i, popup);
        assert!(
            clear > radius,
            "UAV {}'s new plan passes {clear:.0} m from the pop-up\n{}",
            i + 1,
            sim.texts()
        );
    }
    fly_to_the_end(&mut sim, &sc, "pop-up");
}

/// A daemon dies mid-mission: the others notice within the silence time, re-agree at once and
/// arrive on their new times. Restarted from its files it resumes its plan and is re-admitted.
#[test]
fn a_lost_teammate_is_dropped_the_rest_re_agree_and_it_is_re_admitted() {
    let (mut sim, sc) = paper_sim("tight", Net::new(5, 0.0, 0.0, 0.01));
    sim.command(
        0,
        cotiming_mav::dialect::cotiming::MavCmd::MAV_CMD_MISSION_START,
    );
    assert!(sim.run_until(30.0, |s| agreements(s).len() == 3));
    let first = same_agreement(&sim);
    sim.run_for(60.0);
    sim.kill(2);
    let killed = sim.t;
    let before = traffic(&sim);
    assert!(
        sim.run_until(10.0, |s| {
            let a = agreements(s);
            a.len() == 2
                && a.iter()
                    .all(|x| x.members == Members::range(1, 2) && x.digest == a[0].digest)
        }),
        "no re-agreement without UAV 3\n{}",
        sim.texts()
    );
    let without = same_agreement(&sim);
    let took = sim.t - killed;
    println!(
        "UAV 3 killed: UAVs 1, 2 re-agreed (round {} -> {}) {took:.2} s after (silence {:.1} s); Ts moved {:+.2} s; team link {} (heartbeats of {took:.1} s included)",
        first.round,
        without.round,
        cotiming_core::team::SILENCE_S,
        without.decision.ts - first.decision.ts,
        sent_since(&sim, &before)
    );
    assert!(took < 3.0, "re-agreed {took:.2} s after the kill");
    // Back 20 s later from its state file.
    sim.run_for(20.0);
    sim.restart(2);
    assert!(
        sim.run_until(15.0, |s| {
            let a = agreements(s);
            a.len() == 3
                && a.iter()
                    .all(|x| x.members == Members::range(1, 3) && x.digest == a[0].digest)
        }),
        "UAV 3 not re-admitted\n{}",
        sim.texts()
    );
    assert!(
        sim.seen[2]
            .texts
            .iter()
            .any(|(_, t)| t.starts_with("resuming plan")),
        "{}",
        sim.texts()
    );
    fly_to_the_end(&mut sim, &sc, "re-admitted");
}

/// An autopilot that gives no ids for its stores (ArduPilot): the mission uploaded after the
/// daemons started is the one flown (MISSION_START reads the stores again: IN_PROGRESS, then
/// ACCEPTED), and a fence circle uploaded mid-flight is in the plans within 3 s.
#[test]
fn without_ids_new_missions_and_pop_up_threats_are_still_seen() {
    use cotiming_mav::dialect::cotiming::{MavCmd, MavResult};
    let sc = scenario("simultaneous");
    let common = paper_common(&sc);
    let mut sim = Sim::new(
        &sc,
        &common,
        &timing_params(&sc),
        Net::new(3, 0.0, 0.0, 0.01),
    );
    sim.without_ids();
    // The daemons start with empty stores; the mission and fence come later.
    sim.run_for(3.0);
    sim.upload_mission(sc.uavs[0].vehicle.target);
    let area = (V2::zeros(), V2::new(5000.0, 5000.0));
    let threats: Vec<(V2, f64)> = sc.threats.iter().map(|&h| (h, KEEP_OUT_M)).collect();
    let fence = sim.fence_items(area, &threats);
    for i in 0..3 {
        sim.upload_fence(i, &fence);
    }
    sim.run_for(0.5);
    sim.command(0, MavCmd::MAV_CMD_MISSION_START);
    assert!(
        sim.run_until(30.0, |s| agreements(s).len() == 3),
        "{}",
        sim.texts()
    );
    let acks: Vec<MavResult> = sim.seen[0]
        .acks
        .iter()
        .filter(|a| a.1 == MavCmd::MAV_CMD_MISSION_START)
        .map(|a| a.2)
        .collect();
    assert_eq!(
        acks,
        vec![
            MavResult::MAV_RESULT_IN_PROGRESS,
            MavResult::MAV_RESULT_ACCEPTED
        ]
    );
    for i in 0..3 {
        let t = sim.node(i).flight().world().unwrap().target.pos;
        assert!(
            (t - sc.uavs[0].vehicle.target).norm() < 1.0,
            "UAV {} flies to {t:?}",
            i + 1
        );
    }
    // Mid-flight, a threat on UAV 2's path in its fence only.
    sim.run_for(120.0);
    let popup = avoidable_popup(&sim);
    let mut threats2 = threats.clone();
    threats2.push((popup, 150.0));
    let fence2 = sim.fence_items(area, &threats2);
    let first = same_agreement(&sim);
    sim.upload_fence(1, &fence2);
    let t_up = sim.t;
    assert!(
        sim.run_until(10.0, |s| {
            let a = agreements(s);
            a.len() == 3
                && a.iter()
                    .all(|x| x.round > first.round && x.digest == a[0].digest)
        }),
        "{}",
        sim.texts()
    );
    let took = sim.t - t_up;
    println!(
        "without ids: fence circle uploaded mid-flight in every plan {took:.2} s later (simulated)"
    );
    assert!(took < 3.0, "{took:.2} s");
    for i in 0..3 {
        let clear = planned_track(&sim, i)
            .iter()
            .map(|p| (p - popup).norm())
            .fold(f64::INFINITY, f64::min);
        assert!(clear > 150.0, "UAV {}: {clear:.0} m", i + 1);
    }
    fly_to_the_end(&mut sim, &sc, "without ids");
}

/// A forged far-future position report changes nothing: from another socket it is not even
/// read; through the autopilot's own address (as a router forwards a GCS's frame) the clock
/// guard takes it for a clock fault, not for the end of the mission.
#[test]
fn forged_position_reports_change_nothing() {
    use cotiming::daemon::guidance::pilot::Progress;
    use cotiming_mav::dialect::cotiming::{GLOBAL_POSITION_INT_DATA, MavCmd, MavMessage};
    let (mut sim, sc) = paper_sim("simultaneous", Net::new(1, 0.0, 0.0, 0.01));
    sim.command(0, MavCmd::MAV_CMD_MISSION_START);
    assert!(sim.run_until(30.0, |s| agreements(s).len() == 3));
    sim.run_for(30.0);
    let before = same_agreement(&sim);
    let forged = |boot_ms| {
        MavMessage::GLOBAL_POSITION_INT(GLOBAL_POSITION_INT_DATA {
            time_boot_ms: boot_ms,
            lat: 402_000_000,
            lon: -1_116_000_000,
            ..Default::default()
        })
    };
    let stranger = Some(std::net::SocketAddr::from(([127, 0, 0, 1], 5555)));
    for boot_ms in [u32::MAX, 1_000_000_000] {
        sim.inject(1, stranger, &forged(boot_ms));
        sim.inject(1, None, &forged(boot_ms));
        sim.run_for(1.0);
    }
    assert!(matches!(
        sim.node(1).flight().pilot().progress(),
        Progress::Flying
    ));
    assert!(
        sim.seen[1]
            .texts
            .iter()
            .any(|(_, t)| t.starts_with("vehicle clock jumped")),
        "{}",
        sim.texts()
    );
    assert!(!sim.seen[1].texts.iter().any(|(_, t)| t.contains("missed")));
    let after = same_agreement(&sim);
    assert_eq!((after.round, after.digest), (before.round, before.digest));
    fly_to_the_end(&mut sim, &sc, "forged frames");
}

/// In 6 m/s of wind with light turbulence: the autopilot's own wind estimate (WIND) and true
/// airspeed from EAS at altitude keep every arrival within 1.0 s.
#[test]
fn in_six_metres_a_second_of_wind_the_team_still_arrives_on_time() {
    use cotiming_sitl::model::V3;
    use cotiming_sitl::wind::{Dryden, Wind};
    let sc = scenario("tight");
    let common = paper_common(&sc);
    let mut sim = Sim::new_in_wind(
        &sc,
        &common,
        &timing_params(&sc),
        Net::new(9, 0.0, 0.0, 0.01),
        |i| Wind::new(V3::new(3.0, -5.2, 0.0), Some(Dryden::LIGHT), 40 + i as u64),
    );
    upload_lists(&mut sim, &sc, 0..3);
    assert!(sim.run_until(10.0, |s| {
        (0..3).all(|i| s.node(i).flight().team().view() == Members::range(1, 3))
    }));
    sim.command(
        0,
        cotiming_mav::dialect::cotiming::MavCmd::MAV_CMD_MISSION_START,
    );
    assert!(
        sim.run_until(30.0, |s| agreements(s).len() == 3),
        "{}",
        sim.texts()
    );
    let flown = fly_to_the_end(&mut sim, &sc, "6 m/s wind");
    println!(
        "6 m/s wind, light turbulence: worst arrival error {:.2} s",
        flown.errors.iter().fold(0.0f64, |m, e| m.max(e.abs()))
    );
}

/// A threat pops up 230 m ahead of UAV 1, closer than it can turn away from (its entry turn
/// is 160 m in radius): it says so at CRITICAL and plans across the zone's edge, the least
/// exposed way, instead of keeping the old plan through its middle; the team re-agrees and
/// arrives on time.
#[test]
fn a_pop_up_too_close_to_turn_away_from_is_crossed_at_its_edge_and_said() {
    let (mut sim, sc) = simultaneous_at_40_percent(Net::new(12, 0.0, 0.0, 0.02));
    let first = same_agreement(&sim);
    let f = sim
        .node(0)
        .flight()
        .pilot()
        .latest()
        .expect("a plan")
        .clone();
    let now = VehicleTime(EPOCH_US as f64 * 1e-6 + sim.t);
    // Where the re-plan will start (the round's lead ahead), then 230 m further on.
    let lead = cotiming::daemon::flight::REPLAN_LEAD_S;
    let from = f.plan.path.sample(now - f.plan.t0 + lead);
    let popup = from.pos + cotiming_core::geom::unit(from.heading) * 230.0;
    let through = closest(&sim, 0, popup);
    let radius = 150.0;
    upload_popup(&mut sim, &sc, popup, radius);
    assert!(
        reagreed(&mut sim, &first),
        "no re-agreement\n{}",
        sim.texts()
    );
    let said = sim.seen[0]
        .texts
        .iter()
        .filter(|(_, t)| t.contains("too close to turn away from"))
        .count();
    assert!(said > 0, "not said\n{}", sim.texts());
    let clear: Vec<f64> = (0..3).map(|i| closest(&sim, i, popup)).collect();
    println!(
        "pop-up 230 m ahead of UAV 1: the old plan passed {through:.0} m from its centre, the new one {:.0} m (zone radius {radius:.0} m); UAVs 2 and 3 {:.0} and {:.0} m",
        clear[0], clear[1], clear[2]
    );
    // The old plan entered the zone; the new one crosses its edge as far out as turning at
    // once at the entry radius allows: a 160 m turn from 230 m short of the centre passes it
    // at sqrt(230^2 + 160^2) - 160 = 120 m, of which the planner keeps 98%.
    assert!(through < radius, "the old plan passed {through:.0} m away");
    let bound = 0.98 * ((230.0f64.powi(2) + 160.0f64.powi(2)).sqrt() - 160.0);
    assert!(
        clear[0] >= bound - 1.0,
        "UAV 1 passes {:.0} m from the centre",
        clear[0]
    );
    for (i, c) in clear.iter().enumerate().skip(1) {
        assert!(*c > radius, "UAV {} passes {c:.0} m from the pop-up", i + 1);
    }
    fly_to_the_end(&mut sim, &sc, "pop-up ahead");
}

/// Through a one-way link (UAV 1 never hears UAV 2) and a relay-only pair (UAVs 1 and 3 hear
/// each other only through UAV 2), with the daemons' wall clock 20 times slower than the
/// simulation's (as the scripted tests' SITL at --speedup 20): the team agrees on everyone and
/// every UAV arrives on its agreed time.
#[test]
fn through_a_one_way_link_or_a_relay_the_team_agrees_and_arrives_at_speedup_20() {
    for (label, cuts) in [
        ("one-way 2->1", vec![(0usize, 1usize)]),
        ("relay-only 1-3", vec![(0, 2), (2, 0)]),
    ] {
        let (mut sim, sc) = paper_uploaded("simultaneous", Net::new(51, 0.0, 0.0, 0.01));
        sim.speedup = 20.0;
        sim.net.cut = cuts.into_iter().collect();
        wait_ready(&mut sim);
        let t0 = sim.t;
        start_and_agree(&mut sim, label);
        let a = same_agreement(&sim);
        assert_eq!(a.members, Members::range(1, 3), "{label}");
        println!(
            "{label}: agreed in {:.1} s of flight ({:.2} s of daemon wall time), round {}",
            sim.t - t0,
            (sim.t - t0) / 20.0,
            a.round
        );
        let flown = fly_to_the_end(&mut sim, &sc, label);
        assert_eq!(flown.errors.len(), 3);
    }
}

/// An unsigned team link (`insecure = true`, the harness's default) is said to the ground
/// station at start and every minute, by every daemon; a signed one never is.
#[test]
fn an_unsigned_team_link_is_said_at_start_and_every_minute() {
    let (mut sim, _) = paper_sim("simultaneous", Net::new(52, 0.0, 0.0, 0.01));
    sim.run_for(125.0 - sim.t);
    for i in 0..3 {
        let at: Vec<f64> = sim.seen[i]
            .texts
            .iter()
            .filter(|(_, x)| x.contains("team link UNSIGNED"))
            .map(|(t, _)| *t)
            .collect();
        println!("UAV {}: unsigned said at {at:?}", i + 1);
        assert_eq!(at.len(), 3, "UAV {}: said at {at:?}", i + 1);
        assert!(at[0] < 5.0 && (at[1] - at[0] - 60.0).abs() < 1.0, "{at:?}");
    }
    let (mut sim, _) = paper_uploaded("simultaneous", Net::new(53, 0.0, 0.0, 0.01));
    sim.sign_team([0x42; 32]);
    sim.run_for(70.0);
    assert!(
        sim.said_since(0, 0.0, "UNSIGNED").is_empty(),
        "{}",
        sim.texts()
    );
}
