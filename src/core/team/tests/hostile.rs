//! Frames an attacker (or a broken teammate) sends: each at most one frame's worth of harm.

use super::*;
use cotiming_mav::dialect::cotiming::COOP_REACH_DATA;

fn started(n: usize, seed: u64) -> Sim {
    let mut sim = Sim::new(offers(n), Net::new(seed, 0.0, 0.0, 0.005));
    sim.run_until(1.0);
    sim.start(0);
    sim.until_agreed(5.0).expect("agreed");
    sim
}

/// One COOP_FUNCTION with round 0xFFFFFFFF (or a mission far ahead), claiming a real member:
/// not followed, and the team re-agrees as ever after.
#[test]
fn a_forged_counter_cannot_wrap_the_team() {
    let mut sim = started(3, 21);
    let (m, r) = (sim.teams[0].mission(), sim.teams[0].round());
    for (mission, round) in [
        (m, u32::MAX),
        (m, r + MAX_STEP + 1),
        (u32::MAX, 1),
        (m.wrapping_add(5000), 1),
    ] {
        let f = Function::new(
            2,
            1002,
            mission,
            round,
            Members::range(1, 3),
            1_800_000_000_000_000,
            0,
            0.0,
            0.0,
            0,
            &[Piece {
                theta_min: 200.0,
                theta_max: 240.0,
                a: 0.05,
                b: 3e4,
            }],
        );
        for c in f.chunks() {
            sim.inject.push((sim.t, 0, 3, MavMessage::COOP_FUNCTION(c)));
        }
        let p = MavMessage::COOP_PEER(COOP_PEER_DATA {
            team_mission: mission,
            round,
            state: CoopPeerState::COOP_PEER_NOT_READY,
            incarnation: 1002,
            ..Default::default()
        });
        sim.inject.push((sim.t, 0, 2, p));
    }
    sim.run_until(sim.t + 0.5);
    assert_eq!(
        (sim.teams[0].mission(), sim.teams[0].round()),
        (m, r),
        "not followed"
    );
    let mut ev = Vec::new();
    sim.teams[1].new_round(WallTime(sim.t), &mut ev);
    sim.handle(1, ev);
    sim.until_agreed(3.0).expect("re-agrees");
    assert!(after(sim.common().unwrap().round, r));
    // A team that does count past 2^32 - 1 wraps and goes on.
    let mut sim = Sim::new(offers(3), Net::new(22, 0.0, 0.0, 0.005));
    for t in &mut sim.teams {
        t.highest_mission = u32::MAX - 1;
    }
    sim.run_until(1.0);
    sim.start(0);
    sim.until_agreed(5.0).expect("agreed");
    assert_eq!(sim.teams[0].mission(), u32::MAX);
    for t in &mut sim.teams {
        t.arrived = true;
    }
    sim.start(1);
    sim.until_agreed(5.0).expect("agreed after the wrap");
    assert_eq!(sim.teams[2].mission(), 1);
}

/// A forged heartbeat (and reach counts) once a second for an absent roster member: it is
/// left out for want of a function, and the team agrees without it, every member alike.
#[test]
fn a_ghost_does_not_block_agreement() {
    let n = 3;
    let mut sim = Sim::new(offers(n), Net::new(23, 0.0, 0.0, 0.005));
    for t in &mut sim.teams {
        t.set_roster(Members::range(1, 4));
    }
    let mut count = 1u8;
    for k in 0..20 {
        let at = 0.5 + k as f64 * 1.0;
        let mut heard = [0u8; 250];
        heard[3] = count;
        count = count.wrapping_add(4).max(1);
        for to in 0..n {
            sim.inject
                .push((at, to, 4, peer(0, 0, CoopPeerState::COOP_PEER_READY, 4444)));
            sim.inject
                .push((at, to, 4, MavMessage::COOP_REACH(COOP_REACH_DATA { heard })));
        }
    }
    sim.run_until(1.0);
    sim.start(0);
    let t = sim.until_agreed(10.0).expect("agreed without the ghost");
    let a = sim.common().unwrap();
    assert_eq!(a.members, Members::range(1, 3));
    assert!(t < FUNCTION_WAIT_S + 2.0, "{t}");
    eprintln!("ghost: agreed without it in {t:.2} s");
}

/// A member whose own function is invalid (NaN piece, or a time zero 1e5 s from its clock)
/// does not publish it: it abstains, and the team decides without it at every member alike.
#[test]
fn an_own_bad_function_is_not_published() {
    for bad in 0..2 {
        let mut sim = Sim::new(offers(3), Net::new(24, 0.0, 0.0, 0.005));
        if bad == 0 {
            sim.offers[1].pieces[0].theta_min = f64::NAN;
        } else {
            for t in &mut sim.teams {
                t.set_clock(VehicleTime(1.8e9), WallTime(0.0), 1.0);
            }
            sim.offers[1].t0_us += 200_000_000_000;
        }
        sim.run_until(1.0);
        sim.start(0);
        sim.until_agreed(3.0).expect("agreed");
        let a = sim.common().unwrap();
        assert!(a.function(2).unwrap().abstains());
        assert_eq!(a.decision.members.len(), 2);
        assert!(
            sim.notes[1]
                .iter()
                .any(|n| n.contains("own coordination function"))
        );
    }
}

/// Two daemons with system id 2: every member (not only the two) says so and the team
/// agrees without id 2 while it lasts, and with it once one stops.
#[test]
fn duplicate_ids_are_said_by_every_member() {
    let n = 4;
    let mut sim = Sim::new(offers(n), Net::new(25, 0.0, 0.0, 0.005));
    // Member index 3 is a second daemon with id 2 (another incarnation).
    sim.teams[3] = Team::new(2, Members::range(1, 3), 7777);
    sim.teams[3].set_ready(true);
    for t in &mut sim.teams {
        t.set_roster(Members::range(1, 3));
    }
    sim.run_until(2.0);
    sim.start(0);
    sim.run_until(6.0);
    for i in [0usize, 2] {
        assert!(
            sim.notes[i]
                .iter()
                .any(|s| s.contains("two daemons use system id 2")),
            "member {} said it: {:?}",
            i + 1,
            sim.notes[i]
        );
        let a = sim.agreed[i].last().expect("agreed without id 2");
        assert_eq!(a.members, "1,3".parse().unwrap());
    }
    assert!(
        sim.notes[1]
            .iter()
            .any(|s| s.contains("uses this UAV's system id"))
    );
    sim.down[3] = true;
    sim.until_agreed(8.0).expect("whole again");
    assert_eq!(sim.agreed[0].last().unwrap().members, Members::range(1, 3));
}

/// A flood of frames claiming a teammate (10 000 heartbeats, functions and WANTs in a second):
/// the team's traffic stays at its heartbeat rate, and it still agrees.
#[test]
fn a_flood_is_answered_at_the_heartbeat_rate() {
    let mut sim = started(3, 26);
    let (m, r) = (sim.teams[0].mission(), sim.teams[0].round());
    let sent0 = sim.net.sent[0];
    let t0 = sim.t;
    let digest = sim.teams[0].agreed().unwrap().digest;
    for k in 0..10_000 {
        let at = t0 + k as f64 * 1e-4;
        sim.inject
            .push((at, 0, 2, peer(m, r, CoopPeerState::COOP_PEER_ACTIVE, 1002)));
        sim.inject.push((
            at,
            0,
            2,
            MavMessage::COOP_WANT(cotiming_mav::dialect::cotiming::COOP_WANT_DATA {
                team_mission: m,
                round: r,
                digest,
            }),
        ));
    }
    sim.run_until(t0 + 1.0);
    let sent = sim.net.sent[0] - sent0;
    // Heartbeats (2 frames, up to 10 a second) and re-sends of its agreement (3 functions, 5 a second).
    assert!(sent <= 2 * 10 + 3 * 5 + 5, "{sent} frames in a second");
    let mut ev = Vec::new();
    sim.teams[0].new_round(WallTime(sim.t), &mut ev);
    sim.handle(0, ev);
    sim.until_agreed(3.0).expect("still agrees");
}

/// Clocks that disagree are said, once per teammate.
#[test]
fn teammates_clocks_that_disagree_are_said() {
    let mut a = Team::new(1, Members::range(1, 2), 1);
    a.set_clock(VehicleTime(1.8e9), WallTime(0.0), 1.0);
    let p = MavMessage::COOP_PEER(COOP_PEER_DATA {
        time_unix_usec: 1_800_000_010_000_000,
        incarnation: 2,
        ..Default::default()
    });
    let mut ev = Vec::new();
    a.receive(WallTime(0.0), 2, &p, &mut ev);
    a.receive(WallTime(0.1), 2, &p, &mut ev);
    let said = ev
        .iter()
        .filter(|e| matches!(e, Event::Note(s) if s.contains("clock is 10.0 s ahead")))
        .count();
    assert_eq!(said, 1);
}

/// A stranger's frames (not in the roster) are said once and change nothing.
#[test]
fn strangers_are_ignored() {
    let mut sim = started(3, 27);
    let (m, r) = (sim.teams[0].mission(), sim.teams[0].round());
    for k in 0..50 {
        sim.inject.push((
            sim.t + 0.01 * k as f64,
            0,
            77,
            peer(m + 1, r, CoopPeerState::COOP_PEER_ACTIVE, 77),
        ));
    }
    sim.run_until(sim.t + 1.0);
    assert_eq!((sim.teams[0].mission(), sim.teams[0].round()), (m, r));
    assert_eq!(
        sim.notes[0].iter().filter(|s| s.contains("UAV 77")).count(),
        1
    );
}

/// A stream of threat reports is announced (and forwarded) once each, in bounded memory.
#[test]
fn threat_reports_are_flooded_once_each_in_bounded_memory() {
    let mut a = Team::new(1, Members::range(1, 3), 1);
    let mut announced = 0;
    let mut forwarded = 0;
    for report in 1..=3000u32 {
        let c = wire::threat_chunks(
            2,
            1,
            report,
            &[Circle {
                lat_e7: 1,
                lon_e7: 2,
                radius: 30.0,
            }],
        );
        for _ in 0..2 {
            let mut ev = Vec::new();
            a.receive(
                WallTime(report as f64 * 0.01),
                3,
                &MavMessage::COOP_THREAT(c[0].clone()),
                &mut ev,
            );
            announced += ev
                .iter()
                .filter(|e| matches!(e, Event::Threats { from: 2, .. }))
                .count();
            forwarded += ev
                .iter()
                .filter(|e| matches!(e, Event::Send(_, MavMessage::COOP_THREAT(_))))
                .count();
        }
    }
    assert_eq!((announced, forwarded), (3000, 3000));
    assert!(a.threats_seen.len() <= MAX_THREAT_CHUNKS_SEEN);
}
