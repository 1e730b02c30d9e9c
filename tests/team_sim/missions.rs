//! The paper's missions on the in-process team (`harness.rs`): set up, agreed and flown to
//! the end with every UAV checked against its agreement. Shared by the team and fault tests.

#![allow(dead_code)]

use cotiming_core::geom::V2;
use cotiming_core::team::Agreement;
use cotiming_mav::dialect::cotiming::MavCmd;

use crate::harness::*;

/// The fence of the paper missions: the 5 km battle area and each radar site a 100 m keep-out.
pub const KEEP_OUT_M: f64 = 100.0;

/// The paper mission `name` set up, mission and fence uploaded to every vehicle, before any
/// step: nothing downloaded yet.
pub fn paper_uploaded(name: &str, net: Net) -> (Sim, cotiming::offline::scenario::Scenario) {
    let sc = scenario(name);
    let common = paper_common(&sc);
    let mut sim = Sim::new(&sc, &common, &timing_params(&sc), net);
    upload_lists(&mut sim, &sc, 0..sc.uavs.len());
    (sim, sc)
}

/// The COOP_* values every UAV of a paper mission shares: the scenario's, and as configs/team
/// 10 deg/s, which the Aerosonde's 30 degree bank holds at 28 m/s.
pub fn paper_common(sc: &cotiming::offline::scenario::Scenario) -> Vec<(&'static str, f64)> {
    let mut common = common_params(sc);
    common.push(("COOP_TURN_RATE", 10.0));
    common
}

/// The mission (to every vehicle) and, to `vehicles`, the fence of the paper missions: the
/// battle area and each radar site a [`KEEP_OUT_M`] keep-out.
pub fn upload_lists(
    sim: &mut Sim,
    sc: &cotiming::offline::scenario::Scenario,
    vehicles: impl IntoIterator<Item = usize>,
) {
    sim.upload_mission(sc.uavs[0].vehicle.target);
    let area = sc
        .area
        .map_or((V2::zeros(), V2::new(5000.0, 5000.0)), |a| (a.min, a.max));
    let threats: Vec<(V2, f64)> = sc.threats.iter().map(|&h| (h, KEEP_OUT_M)).collect();
    let fence = sim.fence_items(area, &threats);
    for i in vehicles {
        sim.upload_fence(i, &fence);
    }
}

/// [`paper_uploaded`], then run until every daemon has its world and sees the whole team.
pub fn paper_sim(name: &str, net: Net) -> (Sim, cotiming::offline::scenario::Scenario) {
    let (mut sim, sc) = paper_uploaded(name, net);
    wait_ready(&mut sim);
    (sim, sc)
}

/// Runs until every daemon has its world and sees the whole team (downloads and the team's
/// heartbeats).
pub fn wait_ready(sim: &mut Sim) {
    let synced = sim.run_until(10.0, |s| {
        s.nodes
            .iter()
            .flatten()
            .all(|n| n.flight().world().is_some())
            && (0..3).all(|i| {
                s.node(i).flight().team().view() == cotiming_core::team::Members::range(1, 3)
            })
    });
    assert!(synced, "not ready: {}", sim.texts());
}

pub fn agreements(sim: &Sim) -> Vec<Agreement> {
    sim.nodes
        .iter()
        .flatten()
        .filter_map(|n| n.flight().team().agreed().cloned())
        .collect()
}

/// Every live member flies the same agreement.
pub fn same_agreement(sim: &Sim) -> Agreement {
    let a = agreements(sim);
    assert_eq!(
        a.len(),
        sim.nodes.iter().flatten().count(),
        "{}",
        sim.texts()
    );
    for b in &a[1..] {
        assert_eq!(
            (b.mission, b.round, b.digest),
            (a[0].mission, a[0].round, a[0].digest)
        );
        assert_eq!(b.decision.ts.to_bits(), a[0].decision.ts.to_bits());
    }
    a[0].clone()
}

/// MISSION_START to UAV 1, then run until every live member has agreed on the same Ts.
pub fn start_and_agree(sim: &mut Sim, label: &str) {
    sim.command(0, MavCmd::MAV_CMD_MISSION_START);
    let agreed = sim.run_until(30.0, |s| {
        let a = agreements(s);
        a.len() == s.nodes.iter().flatten().count()
            && a.iter()
                .all(|b| b.decision.ts.to_bits() == a[0].decision.ts.to_bits())
    });
    assert!(agreed, "{label}: no agreement\n{}", sim.texts());
}

pub struct Flown {
    pub errors: Vec<f64>,
}

/// Team-link frames and bytes each UAV sent since `since` (a snapshot of `traffic`).
pub fn traffic(sim: &Sim) -> Vec<(u64, u64)> {
    sim.seen
        .iter()
        .map(|s| (s.team_frames, s.team_bytes))
        .collect()
}

pub fn sent_since(sim: &Sim, since: &[(u64, u64)]) -> String {
    traffic(sim)
        .iter()
        .zip(since)
        .enumerate()
        .map(|(i, (now, then))| {
            format!(
                "UAV {} {} frames {} B",
                i + 1,
                now.0 - then.0,
                now.1 - then.1
            )
        })
        .collect::<Vec<_>>()
        .join(", ")
}

/// Flies to the end and checks every UAV against the agreement it flew: inside its window,
/// through the target within its radius, within 1.0 s of its assigned arrival.
pub fn fly_to_the_end(
    sim: &mut Sim,
    sc: &cotiming::offline::scenario::Scenario,
    label: &str,
) -> Flown {
    assert!(
        sim.run_until(900.0, |s| s.all_arrived()),
        "{label}: no arrival\n{}",
        sim.texts()
    );
    let a = same_agreement(sim);
    let mut errors = Vec::new();
    for i in a.members.iter() {
        let k = i as usize - 1;
        let asg = a.assignment(i).expect("assigned");
        let lo = a.decision.ts + sc.timing.delta[k];
        let hi = lo + sc.timing.tau[k];
        assert!(
            asg.arrival >= lo - 1e-6 && asg.arrival <= hi + 1e-6,
            "{label} UAV {i}: window"
        );
        let (miss, at) = sim.seen[k].closest;
        let err = at - asg.arrival;
        println!(
            "{label}: UAV {i} assigned {:.2} s after Ts (window +{:.0}..+{:.0}), arrived {err:+.2} s, {miss:.1} m from the target",
            asg.arrival - a.decision.ts,
            sc.timing.delta[k],
            sc.timing.delta[k] + sc.timing.tau[k]
        );
        assert!(
            miss < 30.0,
            "{label} UAV {i}: {miss:.1} m from the target\n{}",
            sim.texts()
        );
        assert!(
            err.abs() < 1.0,
            "{label} UAV {i}: {err:+.2} s off\n{}",
            sim.texts()
        );
        errors.push(err);
    }
    // At the arrival each asked for LOITER (COOP_END 0) and circles the target.
    sim.run_for(60.0);
    for i in a.members.iter() {
        let v = &sim.vehicles[i as usize - 1];
        assert_eq!(
            v.mode(),
            12,
            "{label} UAV {i} after the arrival\n{}",
            sim.texts()
        );
        let p = v.aircraft.state.pos;
        let d = (V2::new(p.x, p.y) - sim.target).norm();
        assert!(
            d < 300.0,
            "{label} UAV {i} loiters {d:.0} m from the target"
        );
        let said = &sim.seen[i as usize - 1].texts;
        assert!(
            said.iter().any(|(_, t)| t == "after the arrival: LOITER"),
            "{}",
            sim.texts()
        );
    }
    Flown { errors }
}
