//! MAVLink 2 signing of the autopilot link, in simulated time (`team_sim/harness.rs`): the key
//! set on each autopilot (the SITL vehicle signs as ArduPilot does) and in each daemon's
//! `autopilot_signing_key`. Frames forged "from the autopilot" are then dropped and counted
//! before anything looks at them, the count reaches the ground station, and the team flies on;
//! on an unsigned link the same forged heartbeat takes the mission away (the control test, so
//! the first fails if the check is removed). A key set in one place only is said, not flown.
//! Each test prints its figures (`--nocapture`).

#[path = "team_sim/harness.rs"]
mod harness;
#[path = "team_sim/missions.rs"]
mod missions;

use cotiming_mav::dialect::cotiming::*;
use cotiming_mav::signing::Rejected;
use harness::*;
use missions::*;

const KEY: [u8; 32] = [0xA7; 32];
const FORGED: usize = 50;

/// What an attacker on the autopilot's network (or a radio in range) sends as UAV 1's
/// autopilot: heartbeats in MANUAL and a position 3 km from where it is.
fn forge_at_uav1(sim: &mut Sim) {
    for k in 0..FORGED {
        sim.inject(
            0,
            None,
            &MavMessage::HEARTBEAT(HEARTBEAT_DATA {
                custom_mode: 0, // MANUAL
                mavtype: MavType::MAV_TYPE_FIXED_WING,
                autopilot: MavAutopilot::MAV_AUTOPILOT_ARDUPILOTMEGA,
                base_mode: MavModeFlag::MAV_MODE_FLAG_CUSTOM_MODE_ENABLED,
                system_status: MavState::MAV_STATE_ACTIVE,
                mavlink_version: 3,
            }),
        );
        sim.inject(
            0,
            None,
            &MavMessage::GLOBAL_POSITION_INT(GLOBAL_POSITION_INT_DATA {
                time_boot_ms: (sim.t * 1e3) as u32 + k as u32,
                lat: ((harness::ORIGIN[0] + 0.03) * 1e7) as i32,
                lon: (harness::ORIGIN[1] * 1e7) as i32,
                alt: ((harness::ORIGIN[2] + 100.0) * 1e3) as i32,
                relative_alt: 100_000,
                ..Default::default()
            }),
        );
    }
}

#[test]
fn a_signed_autopilot_link_drops_forged_autopilot_frames_and_flies_on() {
    let (mut sim, sc) = paper_uploaded("simultaneous", Net::new(43, 0.0, 0.0, 0.01));
    sim.sign_autopilot_links(KEY);
    wait_ready(&mut sim);
    start_and_agree(&mut sim, "signed autopilot links");
    sim.run_for(30.0);
    for i in 0..3 {
        let s = sim
            .node(i)
            .autopilot_signing()
            .map(|s| (s.accepted, s.rejected));
        assert!(
            s.is_some_and(|(ok, r)| ok > 1_000 && r == Rejected::default()),
            "UAV {} daemon: {s:?}",
            i + 1
        );
        let v = sim.vehicles[i].signing().map(|s| (s.accepted, s.rejected));
        assert!(
            v.is_some_and(|(ok, r)| ok > 100 && r == Rejected::default()),
            "UAV {} autopilot: {v:?}",
            i + 1
        );
    }
    let before = same_agreement(&sim);
    let t_attack = sim.t;
    forge_at_uav1(&mut sim);
    let rejected = sim.node(0).autopilot_signing().map(|s| s.rejected);
    println!(
        "signed autopilot link: {} forged frames at UAV 1 -> rejected {rejected:?}",
        2 * FORGED
    );
    assert_eq!(
        rejected.map(|r| (r.unsigned, r.total())),
        Some((2 * FORGED as u64, 2 * FORGED as u64))
    );
    sim.run_for(cotiming_mav::signing::REPORT_EVERY_S + 1.0);
    let said = sim.said_since(0, t_attack, "autopilot link:");
    println!("UAV 1 said: {said:?}");
    assert!(
        said.iter().any(|t| t.contains(&format!(
            "{} frames rejected ({} unsigned)",
            2 * FORGED,
            2 * FORGED
        ))),
        "{said:?}"
    );
    assert!(sim.said_since(0, t_attack, "someone else").is_empty());
    let after = same_agreement(&sim);
    assert_eq!(
        (after.round, after.decision.ts.to_bits()),
        (before.round, before.decision.ts.to_bits()),
        "the forged frames moved the team"
    );
    let flown = fly_to_the_end(&mut sim, &sc, "signed autopilot links under attack");
    assert_eq!(flown.errors.len(), 3);
}

/// The control: the same forged frames on unsigned links take UAV 1's mission away.
#[test]
fn on_an_unsigned_autopilot_link_a_forged_heartbeat_pauses_the_mission() {
    let (mut sim, _) = paper_uploaded("simultaneous", Net::new(43, 0.0, 0.0, 0.01));
    wait_ready(&mut sim);
    start_and_agree(&mut sim, "unsigned autopilot links");
    sim.run_for(30.0);
    let t_attack = sim.t;
    forge_at_uav1(&mut sim);
    sim.run_for(1.0);
    let said = sim.said_since(0, t_attack, "someone else");
    println!("unsigned: UAV 1 said {said:?}");
    assert!(
        said.iter().any(|t| t.contains("mission paused")),
        "{}",
        sim.texts()
    );
}

/// The daemons have a key and the autopilots none: nothing is taken, and the daemon says why
/// (over the link: an autopilot without a key passes signed frames on).
#[test]
fn a_key_in_the_daemon_only_is_said_and_nothing_is_flown() {
    let (mut sim, _) = paper_uploaded("simultaneous", Net::new(43, 0.0, 0.0, 0.01));
    sim.sign_daemons_only(KEY);
    sim.run_for(cotiming_mav::signing::REPORT_EVERY_S + 2.0);
    for i in 0..3 {
        let n = sim.node(i);
        assert!(n.flight().world().is_none(), "UAV {} has a world", i + 1);
        let s = n
            .autopilot_signing()
            .map(|s| (s.accepted, s.rejected.unsigned));
        assert!(
            s.is_some_and(|(ok, unsigned)| ok == 0 && unsigned > 100),
            "UAV {}: {s:?}",
            i + 1
        );
        let said = sim.said_since(i, 0.0, "nothing from the autopilot is signed with this key");
        assert!(!said.is_empty(), "UAV {}: {}", i + 1, sim.texts());
        if i == 0 {
            println!("UAV 1 said: {said:?}");
        }
    }
}
