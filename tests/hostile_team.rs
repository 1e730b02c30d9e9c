//! Hostile input on the team link, in simulated time (`team_sim/harness.rs`): an attacker on
//! the network forges, replays and floods team messages at a UAV in flight. With MAVLink 2
//! signing on, every such frame is rejected and counted, the counts reach the ground station
//! and the team flies on undisturbed; without it, the messages a planner could never have sent
//! are refused, a forged round is survived, and a flood leaves the tracker's rate alone. Each
//! test prints its figures (`--nocapture`).

#[path = "team_sim/harness.rs"]
mod harness;
#[path = "team_sim/missions.rs"]
mod missions;

use std::net::SocketAddr;

use cotiming_core::team::wire::{self, Circle};
use cotiming_core::team::{Agreement, PEER_PERIOD_S};
use cotiming_mav::dialect::cotiming::*;
use cotiming_mav::frame;
use cotiming_mav::signing::{Key, Rejected, Signing};
use harness::*;
use missions::*;

const KEY: [u8; 32] = [0x5A; 32];

/// Where the attacker sends from: not a teammate's socket.
fn attacker() -> SocketAddr {
    SocketAddr::from(([10, 0, 0, 66], 14_600))
}

/// UAV 2's team socket as the harness numbers them (`harness::addr(1)`).
fn uav2() -> SocketAddr {
    SocketAddr::from(([127, 0, 0, 1], 14_602))
}

/// A function "from UAV 2" for the next round that UAV 2 never published (its agreed one,
/// 1 s later): taken, it pulls the member into a new round on functions the others do not
/// hold, so votes differ.
fn forged_round(a: &Agreement) -> MavMessage {
    let f = a.function(2).expect("UAV 2 in the agreement");
    let mut g = f.clone();
    g.round = a.round + 1;
    g.incarnation = 0xBAD;
    g.t0_us += 1_000_000;
    MavMessage::COOP_FUNCTION(g.chunks().remove(0))
}

/// A threat report "from UAV 2": a 300 m disc at `p` (local north, east m).
fn threat_at(sim: &Sim, a: &Agreement, p: (f64, f64)) -> MavMessage {
    let g = sim.frame.to_geodetic([p.0, p.1, 0.0]);
    let circle = Circle {
        lat_e7: (g.lat_deg * 1e7).round() as i32,
        lon_e7: (g.lon_deg * 1e7).round() as i32,
        radius: 300.0,
    };
    MavMessage::COOP_THREAT(wire::threat_chunks(2, a.mission, 77, &[circle]).remove(0))
}

fn same_round(a: &Agreement, b: &Agreement) -> bool {
    (a.mission, a.round, a.digest, a.decision.ts.to_bits())
        == (b.mission, b.round, b.digest, b.decision.ts.to_bits())
}

/// Signed team: forged (unsigned, or signed with another key) and replayed frames at UAV 1 in
/// flight are rejected and counted by reason, the count is said to the ground station, the
/// agreement is untouched and the team arrives on time. The same forged frames on an unsigned
/// link do move the team (the next test), so this one fails if the check is removed.
#[test]
fn a_signed_team_rejects_forged_and_replayed_frames_and_flies_on() {
    let (mut sim, sc) = paper_uploaded("simultaneous", Net::new(41, 0.0, 0.0, 0.01));
    sim.sign_team(KEY);
    wait_ready(&mut sim);
    sim.tap = Some(Vec::new());
    start_and_agree(&mut sim, "signed");
    sim.run_for(30.0);
    let before = same_agreement(&sim);
    let t_attack = sim.t;
    // What UAV 2 sent UAV 1 so far, as a listener captured it: all delivered by now.
    let captured: Vec<Vec<u8>> = sim
        .tap
        .take()
        .unwrap_or_default()
        .into_iter()
        .filter(|(t, from, to, _)| (*from, *to) == (1, 0) && *t < t_attack - 0.1)
        .map(|(_, _, _, b)| b)
        .collect();
    assert!(captured.len() > 100, "{} frames captured", captured.len());
    let base = sim.node(0).team_signing().map(|s| s.rejected);
    assert_eq!(base, Some(Rejected::default()), "{}", sim.texts());
    // 1. Forged, unsigned: a function for a new round and a threat on the team's path.
    let forged = [
        forged_round(&before),
        threat_at(&sim, &before, (2500.0, 2500.0)),
    ];
    for m in &forged {
        sim.deliver_team(0, attacker(), &frame::encode(2, 191, 0, m));
    }
    // 2. The same, signed with a key that is not the team's.
    let mut wrong = Signing::new(Key::from_bytes([0x33; 32]), 1, EPOCH_US as f64 * 1e-6);
    for m in &forged {
        let bytes = wrong.sign(sim.t, &frame::encode(2, 191, 0, m));
        sim.deliver_team(0, attacker(), &bytes);
    }
    // 3. Every captured frame of UAV 2's, replayed from UAV 2's own address.
    for b in &captured {
        sim.deliver_team(0, uav2(), b);
    }
    let rejected = sim.node(0).team_signing().map(|s| s.rejected);
    println!(
        "signed team link: {} forged unsigned, {} forged with another key, {} replayed -> rejected {rejected:?}",
        forged.len(),
        forged.len(),
        captured.len()
    );
    assert_eq!(
        rejected,
        Some(Rejected {
            unsigned: 2,
            bad_signature: 2,
            replayed: captured.len() as u64,
            stale: 0,
        })
    );
    // Said to the ground station within the report period.
    sim.run_for(cotiming_mav::signing::REPORT_EVERY_S + 1.0);
    let said = sim.said_since(0, t_attack, "team link:");
    println!("UAV 1 said: {said:?}");
    assert!(
        said.iter().any(|t| t.contains(&format!(
            "{} frames rejected (2 unsigned, 2 bad signature, {} replayed)",
            4 + captured.len(),
            captured.len()
        ))),
        "{said:?}"
    );
    let after = same_agreement(&sim);
    assert!(same_round(&before, &after), "the attack moved the team");
    for i in 1..3 {
        let s = sim.node(i).team_signing().map(|s| (s.accepted, s.rejected));
        assert!(
            s.is_some_and(|(ok, r)| ok > 100 && r == Rejected::default()),
            "UAV {}: {s:?}",
            i + 1
        );
    }
    let flown = fly_to_the_end(&mut sim, &sc, "signed team under attack");
    assert_eq!(flown.errors.len(), 3);
}

/// Unsigned team (`insecure = true`): a forged function for a new round pulls the team into
/// re-agreeing (said as "decided on other functions"), and
/// it re-agrees and arrives on time; a threat reported 200 km outside the area is ignored, and
/// said; the real threat on the path is taken (the control: the forgery does reach the team).
#[test]
fn an_unsigned_team_survives_a_forged_round_and_ignores_a_far_threat() {
    let (mut sim, sc) = paper_sim("simultaneous", Net::new(42, 0.0, 0.0, 0.01));
    start_and_agree(&mut sim, "unsigned");
    sim.run_for(30.0);
    let before = same_agreement(&sim);
    let t0 = sim.t;
    let far = threat_at(&sim, &before, (200_000.0, 0.0));
    sim.deliver_team(0, attacker(), &frame::encode(2, 191, 0, &far));
    sim.run_for(2.0);
    let said = sim.said_since(0, t0, "outside the operating area");
    println!("far threat: UAV 1 said {said:?}");
    assert!(
        said.iter()
            .any(|t| t.contains("194.6 km outside the operating area: ignored")),
        "{}",
        sim.texts()
    );
    assert!(same_round(&before, &same_agreement(&sim)));
    // The forged round.
    let t1 = sim.t;
    let m = forged_round(&before);
    sim.deliver_team(0, attacker(), &frame::encode(2, 191, 0, &m));
    let moved = sim.run_until(20.0, |s| {
        let a = agreements(s);
        a.len() == 3
            && a.iter()
                .all(|b| b.round > before.round && same_round(b, &a[0]))
    });
    assert!(
        moved,
        "no re-agreement after the forged round\n{}",
        sim.texts()
    );
    let after = same_agreement(&sim);
    let noted = sim.said_since(0, t1, "decided on other functions");
    println!(
        "forged round: round {} -> {} in {:.2} s, Ts moved {:+.3} s; UAV 1 said {noted:?}",
        before.round,
        after.round,
        sim.t - t1,
        after.decision.ts - before.decision.ts
    );
    assert!(!noted.is_empty(), "{}", sim.texts());
    let flown = fly_to_the_end(&mut sim, &sc, "after a forged round");
    assert_eq!(flown.errors.len(), 3);
}

/// A flood on the team link (unsigned): 1,000 forged frames a second for 10 s at UAV 1 in
/// flight, heartbeats, peer states and stale functions claiming to be UAV 2. The tracker keeps
/// its setpoint rate, what the daemon sends stays at its heartbeat rate (nothing is answered
/// per frame), and the team arrives on time.
#[test]
fn a_team_link_flood_leaves_the_tracker_its_rate() {
    let (mut sim, sc) = paper_sim("simultaneous", Net::new(43, 0.0, 0.0, 0.01));
    start_and_agree(&mut sim, "flood");
    sim.run_for(20.0);
    let a = same_agreement(&sim);
    let rate = |sim: &Sim, from: f64, to: f64| {
        sim.seen[0]
            .setpoints
            .iter()
            .filter(|&&t| t >= from && t < to)
            .count() as f64
            / (to - from)
    };
    let quiet = rate(&sim, sim.t - 10.0, sim.t);
    let t0 = sim.t;
    let sent_before = sim.seen[0].team_frames;
    // Every forged frame comes from the attacker's address claiming UAV 2: nothing is ever
    // sent there (replies go to the configured peers only, never to an address learned).
    assert_eq!(sim.seen[0].to_strangers, 0);
    let stale = wire::Function::new(
        2,
        0xBAD,
        a.mission,
        a.round.saturating_sub(1),
        a.members,
        0,
        0,
        0.0,
        0.0,
        0,
        &[],
    )
    .chunks()
    .remove(0);
    let msgs = [
        MavMessage::HEARTBEAT(HEARTBEAT_DATA::default()),
        MavMessage::COOP_PEER(COOP_PEER_DATA {
            team_mission: a.mission,
            round: a.round,
            view: a.members.bytes(),
            state: CoopPeerState::COOP_PEER_ACTIVE,
            ..Default::default()
        }),
        MavMessage::COOP_FUNCTION(stale),
    ];
    let mut forged = 0u64;
    let wall = std::time::Instant::now();
    for k in 0..1000 {
        // 10 frames every 10 ms step.
        for j in 0..10 {
            let m = &msgs[(k * 10 + j) % 3];
            sim.deliver_team(0, attacker(), &frame::encode(2, 191, j as u8, m));
            forged += 1;
        }
        sim.step();
    }
    let cpu = wall.elapsed().as_secs_f64();
    let flooded = rate(&sim, t0, sim.t);
    let answered = sim.seen[0].team_frames - sent_before;
    println!(
        "flood: {forged} forged frames in {:.0} s at UAV 1; setpoints {quiet:.2}/s before, {flooded:.2}/s during; \
         UAV 1 sent {answered} team frames meanwhile; {cpu:.2} s of this machine for 10 s simulated",
        sim.t - t0
    );
    assert!(
        (flooded - quiet).abs() <= 0.05 * quiet,
        "setpoint rate {quiet:.2} -> {flooded:.2}"
    );
    // The team's own traffic only: a heartbeat (COOP_PEER, COOP_REACH) to each of two
    // peers every PEER_PERIOD_S and the MAVLink HEARTBEAT, nothing per forged frame.
    let own = (sim.t - t0) * (2.0 * 2.0 / PEER_PERIOD_S + 2.0 * 1.0);
    assert!(
        (answered as f64) <= own * 1.2 + 10.0,
        "{answered} frames sent for {forged} (own traffic {own:.0})"
    );
    assert_eq!(sim.seen[0].to_strangers, 0, "a reply went to the attacker");
    assert!(same_round(&a, &same_agreement(&sim)), "{}", sim.texts());
    let flown = fly_to_the_end(&mut sim, &sc, "after a team-link flood");
    assert_eq!(flown.errors.len(), 3);
}

/// A stream of threat reports (unsigned team): 300 distinct small discs along the battle
/// area's southern edge, "from UAV 2", 10 a second, at UAV 1 in flight. UAV 1 keeps at most
/// `MAX_REPORTED_THREATS` of them, says it ignored the rest, re-agrees at most once every
/// `THREAT_ROUND_GAP_S` (around all reported by then), and the team still arrives.
#[test]
fn a_stream_of_threat_reports_is_bounded_and_said() {
    use cotiming::daemon::flight::MAX_REPORTED_THREATS;
    use cotiming::daemon::flight::THREAT_ROUND_GAP_S;
    let (mut sim, sc) = paper_sim("simultaneous", Net::new(44, 0.0, 0.0, 0.01));
    start_and_agree(&mut sim, "threat stream");
    sim.run_for(10.0);
    let a = same_agreement(&sim);
    let t0 = sim.t;
    for k in 0..300u32 {
        let g = sim.frame.to_geodetic([5.0, 10.0 + 15.0 * k as f64, 0.0]);
        let circle = Circle {
            lat_e7: (g.lat_deg * 1e7).round() as i32,
            lon_e7: (g.lon_deg * 1e7).round() as i32,
            radius: 2.0,
        };
        let m = MavMessage::COOP_THREAT(
            wire::threat_chunks(2, a.mission, 1000 + k, &[circle]).remove(0),
        );
        sim.deliver_team(0, attacker(), &frame::encode(2, 191, 0, &m));
        sim.run_for(0.1);
    }
    let kept = sim.node(0).flight().world().map_or(0, |w| w.keep_out.len());
    let said = sim.said_since(0, t0, "kept from teammates");
    let rounds = same_agreement(&sim).round - a.round;
    println!(
        "threat stream: 300 reports in {:.0} s; UAV 1 plans around {kept} keep-outs (33 its own), {rounds} rounds since; said {:?} and {:?}",
        sim.t - t0,
        said.first(),
        sim.said_since(0, t0, "after the last round for threats")
            .first()
    );
    assert_eq!(kept, 33 + MAX_REPORTED_THREATS, "{}", sim.texts());
    assert!(!said.is_empty(), "{}", sim.texts());
    // Ten reports a second, one round per THREAT_ROUND_GAP_S at most (256 before the gap),
    // the waiting said.
    let stream = sim.t - t0;
    assert!(
        (rounds as f64) <= stream / THREAT_ROUND_GAP_S + 2.0,
        "{rounds} rounds in {stream:.0} s"
    );
    let waited = sim.said_since(0, t0, "after the last round for threats");
    assert!(!waited.is_empty(), "{}", sim.texts());
    let flown = fly_to_the_end(&mut sim, &sc, "after a threat stream");
    assert_eq!(flown.errors.len(), 3);
}
