//! Reliability on the in-process team (`team_sim/harness.rs`), in simulated time: lossy
//! autopilot links, a lossy team link, repeated and flooded commands. Each test asserts the
//! figure the README claims and prints it (`--nocapture`).

#[path = "team_sim/harness.rs"]
mod harness;
#[path = "team_sim/missions.rs"]
mod missions;

use cotiming_mav::dialect::cotiming::{COOP_FUNCTION_DATA, MavCmd, MavResult};
use harness::*;
use mavlink_core::MessageData as _;
use missions::*;

/// The paper's simultaneous mission, its fence uploaded, with every autopilot link losing
/// `ap_loss` of its frames each way; the time until every daemon has the mission and fence.
fn downloaded(seed: u64, ap_loss: f64) -> (Sim, f64) {
    let (mut sim, _) = paper_uploaded("simultaneous", Net::new(seed, 0.0, 0.0, 0.0));
    sim.set_autopilot_loss(seed, ap_loss);
    let t0 = sim.t;
    let done = sim.run_until(60.0, |s| {
        s.nodes
            .iter()
            .flatten()
            .all(|n| n.flight().world().is_some_and(|w| w.keep_out.len() == 33))
    });
    assert!(
        done,
        "seed {seed}, {ap_loss} loss: no download\n{}",
        sim.texts()
    );
    let took = sim.t - t0;
    (sim, took)
}

fn worlds(sim: &Sim) -> Vec<String> {
    sim.nodes
        .iter()
        .flatten()
        .map(|n| format!("{:?}", n.flight().world()))
        .collect()
}

fn quantiles(mut v: Vec<f64>) -> (f64, f64, f64) {
    v.sort_by(f64::total_cmp);
    (v[0], v[v.len() / 2], v[v.len() - 1])
}

/// The daemons' downloads through a lossy autopilot link complete, exactly (the same world as
/// over a clean link), and fast: the issue measured 3.6-15.7 s at 20% loss (1.2 s lossless)
/// before list requests backed off from 0.5 s and failed downloads resumed.
#[test]
fn downloads_through_a_lossy_autopilot_link_complete_exactly() {
    let (clean, lossless) = downloaded(1, 0.0);
    let reference = worlds(&clean);
    for (loss, runs, worst_allowed) in [(0.2, 34, 8.0), (0.4, 6, 60.0)] {
        let mut took = Vec::new();
        let mut dropped = 0;
        for seed in 1..=runs {
            let (sim, t) = downloaded(seed, loss);
            assert_eq!(
                worlds(&sim),
                reference,
                "seed {seed}, {loss} loss: not the same world"
            );
            took.push(t);
            if std::env::var("FAULTS_VERBOSE").is_ok() {
                println!("seed {seed} loss {loss}: {t:.2} s");
            }
            dropped += sim.ap_dropped;
        }
        let (lo, median, hi) = quantiles(took);
        println!(
            "downloads at {:.0}% loss each way ({runs} runs x 3 daemons, {dropped} frames dropped): \
             {lo:.1} / {median:.1} / {hi:.1} s (min / median / max); lossless {lossless:.1} s",
            loss * 100.0
        );
        assert!(
            hi <= worst_allowed,
            "{loss} loss: {hi:.1} s, over {worst_allowed} s"
        );
    }
}

fn start_count(sim: &Sim, i: usize, result: MavResult) -> usize {
    sim.seen[i]
        .acks
        .iter()
        .filter(|(_, c, r)| *c == MavCmd::MAV_CMD_MISSION_START && *r == result)
        .count()
}

/// A start repeated (a ground station re-sending after a lost ACK) or flooded (1,000 a second)
/// while the mission is in flight changes nothing: every start is answered ACCEPTED, the
/// agreement keeps its round and its Ts to the bit, and the "already in progress" text goes
/// out once, with the copies counted, not 1,000 times.
#[test]
fn a_repeated_or_flooded_mission_start_changes_nothing() {
    let (mut sim, sc) = paper_sim("tight", Net::new(3, 0.4, 0.05, 0.02));
    sim.set_autopilot_loss(3, 0.2);
    start_and_agree(&mut sim, "start");
    sim.run_for(5.0);
    let first = same_agreement(&sim);
    // Repeats to the member that started it and to another one.
    for i in [0, 0, 0, 1] {
        sim.command(i, MavCmd::MAV_CMD_MISSION_START);
        sim.run_for(0.5);
    }
    // The flood: ten a step, 1,000 a second for 2 s.
    for _ in 0..200 {
        for _ in 0..10 {
            sim.command(0, MavCmd::MAV_CMD_MISSION_START);
        }
        sim.step();
    }
    sim.run_for(6.0);
    let after = same_agreement(&sim);
    assert_eq!(
        (after.mission, after.round, after.decision.ts.to_bits()),
        (first.mission, first.round, first.decision.ts.to_bits()),
        "the agreement moved\n{}",
        sim.texts()
    );
    // Every answer is ACCEPTED (a fifth are lost on the way back, as the link loses them).
    let accepted = start_count(&sim, 0, MavResult::MAV_RESULT_ACCEPTED);
    let answers = sim.seen[0]
        .acks
        .iter()
        .filter(|(_, c, _)| *c == MavCmd::MAV_CMD_MISSION_START)
        .count();
    assert_eq!(accepted, answers);
    assert!(accepted > 2004 * 7 / 10, "{accepted} of 2,004 answered");
    let said = |i: usize, what: &str| {
        sim.seen[i]
            .texts
            .iter()
            .filter(|(_, t)| t.contains(what))
            .count()
    };
    let in_progress = said(0, "already in progress");
    assert!(
        (1..=3).contains(&in_progress),
        "said {in_progress} times\n{}",
        sim.texts()
    );
    assert_eq!(said(0, "repeated"), in_progress - 1);
    println!(
        "2,004 repeated starts: Ts unchanged (round {}), {in_progress} texts said",
        after.round
    );
    let flown = fly_to_the_end(&mut sim, &sc, "tight after the flood");
    assert_eq!(flown.errors.len(), 3);
}

/// At 30% loss on the team link the team agrees within 3 s of the last coordination function
/// sent, every member on the same Ts, and arrives on time.
#[test]
fn at_30_percent_team_loss_the_team_agrees_within_3_s_and_arrives_on_time() {
    for (seed, name) in [(11, "simultaneous"), (12, "tight"), (13, "loose")] {
        let (mut sim, sc) = paper_sim(name, Net::new(seed, 0.3, 0.05, 0.02));
        let t_start = sim.t;
        start_and_agree(&mut sim, name);
        let agreed_at = sim.t;
        let a = same_agreement(&sim);
        // When each member first sent its function for the agreed round (after the start).
        let last_function = (0..3)
            .filter_map(|i| {
                sim.seen[i]
                    .team_sent
                    .iter()
                    .find(|(t, id, _)| *t >= t_start && *id == COOP_FUNCTION_DATA::ID)
                    .map(|(t, _, _)| *t)
            })
            .fold(f64::NEG_INFINITY, f64::max);
        let lag = agreed_at - last_function;
        println!(
            "{name} at 30% team loss: agreed (round {}) {lag:.2} s after the last function was first sent, {:.2} s after the start",
            a.round,
            agreed_at - t_start
        );
        assert!(lag < 3.0, "{name}: {lag:.2} s\n{}", sim.texts());
        fly_to_the_end(&mut sim, &sc, name);
    }
}

/// The autopilot link lost for 10 s mid-flight (every frame dropped both ways): the daemon
/// says it (logged, and over the link when it is back), the autopilot flies the last
/// setpoints in GUIDED meanwhile, and on return the daemon tracks again and the team still
/// arrives on time.
#[test]
fn ten_seconds_without_the_autopilot_link_mid_flight() {
    let (mut sim, sc) = paper_sim("simultaneous", Net::new(21, 0.0, 0.0, 0.01));
    start_and_agree(&mut sim, "start");
    sim.run_for(60.0);
    let before = same_agreement(&sim);
    sim.set_autopilot_loss(21, 1.0);
    let cut = sim.t;
    sim.run_for(10.0);
    for v in &sim.vehicles {
        assert_eq!(v.mode(), 15, "UAV {} left GUIDED in the outage", v.sysid);
    }
    sim.set_autopilot_loss(21, 0.0);
    assert!(
        sim.run_until(10.0, |s| (0..3)
            .all(|i| s.seen[i].texts.iter().any(
                |(t, x)| *t > cut && x.starts_with("autopilot link back after")
            ))),
        "no word of the link coming back\n{}",
        sim.texts()
    );
    let back: Vec<String> = sim.seen[0]
        .texts
        .iter()
        .filter(|(t, x)| *t > cut && x.starts_with("autopilot link"))
        .map(|(_, x)| x.clone())
        .collect();
    println!("10 s outage: UAV 1 said {back:?}");
    let flown = fly_to_the_end(&mut sim, &sc, "after a 10 s autopilot-link outage");
    let after = same_agreement(&sim);
    println!(
        "after the outage: round {} -> {}, Ts moved {:+.2} s, worst arrival error {:.2} s",
        before.round,
        after.round,
        after.decision.ts - before.decision.ts,
        flown.errors.iter().fold(0.0f64, |m, e| m.max(e.abs()))
    );
}

/// The SITL restarted under a running daemon, mid-flight (vehicle 2: a new aircraft at its
/// start, boot time from 0, its lists empty, its streams at their defaults): the daemon notices
/// within two SYSTEM_TIMEs and says so (not as a clock jump), asks for its streams again, reads
/// the stores again and the team re-agrees from where the aircraft now is; the ground station
/// puts the mission and fence back, and the team arrives on time.
#[test]
fn a_sitl_restart_under_the_daemon_is_noticed_and_re_planned() {
    let (mut sim, sc) = paper_sim("simultaneous", Net::new(22, 0.0, 0.0, 0.01));
    start_and_agree(&mut sim, "start");
    sim.run_for(40.0);
    let before = same_agreement(&sim);
    let cut = sim.t;
    sim.restart_vehicle(1);
    let noticed = sim.run_until(5.0, |s| {
        s.seen[1]
            .texts
            .iter()
            .any(|(t, x)| *t >= cut && x.starts_with("autopilot restarted"))
    });
    assert!(noticed, "not noticed\n{}", sim.texts());
    let t_noticed = sim.t - cut;
    let agreed = sim.run_until(10.0, |s| {
        let a = agreements(s);
        a.len() == 3
            && a.iter()
                .all(|b| b.round > before.round && b.digest == a[0].digest)
    });
    assert!(agreed, "no re-agreement\n{}", sim.texts());
    let t_agreed = sim.t - cut;
    let said: Vec<String> = sim.seen[1]
        .texts
        .iter()
        .filter(|(t, _)| *t >= cut)
        .map(|(t, x)| format!("{:.1}: {x}", t - cut))
        .collect();
    println!(
        "SITL restart under UAV 2's daemon: noticed {t_noticed:.1} s after, re-agreed (round {} -> {}) {t_agreed:.1} s after; it said {said:?}",
        before.round,
        same_agreement(&sim).round
    );
    assert!(
        !said.iter().any(|x| x.contains("clock jumped")),
        "a restart is not a clock jump: {said:?}"
    );
    // The ground station puts the lists back, as after any autopilot restart.
    upload_lists(&mut sim, &sc, [1]);
    let flown = fly_to_the_end(&mut sim, &sc, "after a SITL restart");
    assert_eq!(flown.errors.len(), 3);
}

/// A wind the airframe cannot fly every leg of the plan in (14 m/s against 20-28 m/s over
/// ground and 15-35 m/s of airspeed): coordination functions are built in still air, so the
/// plan is flown, but said to need airspeeds outside the limits, not found out as lateness. In
/// still air the same mission says nothing of the kind.
#[test]
fn a_wind_beyond_the_airframe_is_said_when_the_plan_is_flown() {
    use cotiming_sitl::model::V3;
    use cotiming_sitl::wind::Wind;
    let said = |sim: &Sim| -> Vec<String> {
        sim.seen
            .iter()
            .flat_map(|s| s.texts.iter())
            .filter(|(_, x)| x.contains("needs airspeeds"))
            .map(|(_, x)| x.clone())
            .collect()
    };
    let (mut calm, _) = paper_sim("simultaneous", Net::new(23, 0.0, 0.0, 0.01));
    start_and_agree(&mut calm, "calm");
    calm.run_for(5.0);
    assert!(said(&calm).is_empty(), "{:?}", said(&calm));
    let sc = scenario("simultaneous");
    let common = paper_common(&sc);
    let mut sim = Sim::new_in_wind(
        &sc,
        &common,
        &timing_params(&sc),
        Net::new(24, 0.0, 0.0, 0.01),
        |_| Wind::new(V3::new(-14.0, 0.0, 0.0), None, 1),
    );
    upload_lists(&mut sim, &sc, 0..3);
    wait_ready(&mut sim);
    // The wind estimate settles before the start.
    sim.run_for(10.0);
    start_and_agree(&mut sim, "14 m/s wind");
    sim.run_for(5.0);
    let warned = said(&sim);
    println!("14 m/s wind: {warned:?}");
    assert!(!warned.is_empty(), "{}", sim.texts());
}

/// One aircraft's autopilot link lost for 40 s (UAV 1, 90 s into the flight): it flies its
/// last course straight on, and when the link is back it is too far behind to make its time
/// in the speed range. It says so and the team re-agrees from where it really is, on a later
/// Ts, and every member arrives on time for that. (Outages of 10 and 20 s at any point, and
/// 40 s early on, are made up by the speed range: see the note's table.)
#[test]
fn a_long_outage_that_loses_the_time_makes_the_team_re_agree() {
    let (mut sim, sc) = paper_sim("simultaneous", Net::new(23, 0.0, 0.0, 0.01));
    start_and_agree(&mut sim, "start");
    sim.run_for(90.0);
    let before = same_agreement(&sim);
    let cut = sim.t;
    sim.cut_autopilot_link(0, true);
    sim.run_for(40.0);
    assert_eq!(
        sim.vehicles[0].mode(),
        15,
        "UAV 1 left GUIDED in the outage"
    );
    sim.cut_autopilot_link(0, false);
    let back = sim.t;
    let flown = fly_to_the_end(
        &mut sim,
        &sc,
        "after a 40 s outage of UAV 1's autopilot link",
    );
    let after = same_agreement(&sim);
    let said = |what: &str| {
        sim.seen[0]
            .texts
            .iter()
            .find(|(t, x)| *t > cut && x.contains(what))
            .map(|(t, x)| (*t, x.clone()))
    };
    let (t_back, _) = said("autopilot link back after").expect("the link's return said");
    let (t_behind, why) = said("behind the plan").expect("falling behind said");
    let (t_agreed, _) =
        said(&format!("team round {} agreed", after.round)).expect("the new round agreed");
    println!(
        "40 s outage of UAV 1: back said {:.1} s after the link returned, {why:?} {:.1} s after; round {} -> {} agreed {:.1} s after that; Ts moved {:+.2} s; worst arrival error {:.3} s",
        t_back - back,
        t_behind - t_back,
        before.round,
        after.round,
        t_agreed - t_behind,
        after.decision.ts - before.decision.ts,
        flown.errors.iter().fold(0.0f64, |m, e| m.max(e.abs()))
    );
    assert!(
        t_behind - t_back < 10.0,
        "noticed {:.1} s after the return",
        t_behind - t_back
    );
    assert!(after.round > before.round);
    assert!(
        after.decision.ts > before.decision.ts + 10.0,
        "the team waits for UAV 1"
    );
    assert!(
        t_agreed - t_behind < 3.0,
        "agreed {:.1} s after",
        t_agreed - t_behind
    );
}

/// UAV 2's clock is 30 s slow when the team agrees (the time it booted with), so it would
/// arrive 30 s after the others; 60 s into the flight GPS time corrects it (a jump of +30 s
/// that holds). The daemon ignores the first reports at the new time (a forged or wrapped one
/// looks the same), then takes the new time as the clock, says so, holds its course and the
/// team re-agrees: all three arrive together by the true clock. No "missed" on the way.
#[test]
fn a_clock_jump_that_holds_is_taken_and_the_team_re_agrees() {
    let (mut sim, sc) = paper_sim("simultaneous", Net::new(24, 0.0, 0.0, 0.01));
    sim.set_vehicle_clock(1, -30.0);
    sim.run_for(5.0);
    start_and_agree(&mut sim, "start");
    sim.run_for(60.0);
    let before = same_agreement(&sim);
    let cut = sim.t;
    sim.set_vehicle_clock(1, 0.0);
    let after_jump = |s: &Sim, what: &str| {
        s.seen[1]
            .texts
            .iter()
            .find(|(t, x)| *t > cut && x.contains(what))
            .map(|(t, x)| (*t - cut, x.clone()))
    };
    assert!(
        sim.run_until(10.0, |s| after_jump(s, "and held: taken as the clock now")
            .is_some()),
        "the jump not taken\n{}",
        sim.texts()
    );
    let flown = fly_to_the_end(&mut sim, &sc, "after UAV 2's clock jumped +30 s");
    let after = same_agreement(&sim);
    let (t_first, first) = after_jump(&sim, "vehicle clock jumped by").expect("the jump said");
    let (t_held, held) = after_jump(&sim, "and held").expect("held");
    let (t_agreed, _) =
        after_jump(&sim, &format!("team round {} agreed", after.round)).expect("re-agreed");
    println!(
        "UAV 2's clock +30 s: {first:?} at +{t_first:.1} s, {held:?} at +{t_held:.1} s, round {} -> {} \
         agreed at +{t_agreed:.1} s; Ts moved {:+.2} s; arrivals {:?} s",
        before.round,
        after.round,
        after.decision.ts - before.decision.ts,
        flown.errors
    );
    assert!(first.contains("by +30."), "{first}");
    assert!(after.round > before.round);
    assert!(
        !sim.seen
            .iter()
            .any(|s| s.texts.iter().any(|(_, x)| x.contains("missed"))),
        "{}",
        sim.texts()
    );
}

/// The README's table of autopilot-link outages: UAV 1's link lost for 10, 20, 40 and 60 s
/// at 30, 60 and 90 s into the flight; every case must still arrive on time (asserted), and
/// the rounds it took are printed. Ignored: 12 flights, about 15 s
/// (`cargo test --release --test faults_sim -- --ignored --nocapture outages`).
#[test]
#[ignore]
fn outages_of_every_length_still_arrive_on_time() {
    for secs in [10.0, 20.0, 40.0, 60.0] {
        for at in [30.0, 60.0, 90.0] {
            let (mut sim, sc) = paper_sim("simultaneous", Net::new(23, 0.0, 0.0, 0.01));
            start_and_agree(&mut sim, "start");
            sim.run_for(at);
            let before = same_agreement(&sim);
            sim.cut_autopilot_link(0, true);
            sim.run_for(secs);
            sim.cut_autopilot_link(0, false);
            let label = format!("UAV 1 without its autopilot link for {secs} s, {at} s in");
            let flown = fly_to_the_end(&mut sim, &sc, &label);
            let after = same_agreement(&sim);
            println!(
                "outage {secs:.0} s at {at:.0} s: round {} -> {}, Ts {:+.2} s, worst arrival error {:.3} s",
                before.round,
                after.round,
                after.decision.ts - before.decision.ts,
                flown.errors.iter().fold(0.0f64, |m, e| m.max(e.abs()))
            );
        }
    }
}
