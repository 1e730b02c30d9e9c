//! Teammates gone wrong and strangers: clocks that disagree, functions no planner makes, a
//! stream of threat reports, a flood of frames needing answers. Each is refused or bounded,
//! said once, and the real teammates still count.

use super::*;

/// Vehicle clocks that disagree (two simulators, a vehicle without GPS time) are said once.
#[test]
fn teammates_clocks_that_disagree_are_said() {
    let mut a = Team::new(1, 0b11);
    a.set_ready(true);
    a.set_clock(VehicleTime(1_800_000_000.0), WallTime(10.0), 20.0);
    let peer = |t: f64| {
        MavMessage::COOP_PEER(COOP_PEER_DATA {
            state: CoopPeerState::COOP_PEER_READY,
            time_unix_usec: (t * 1e6) as u64,
            ..Default::default()
        })
    };
    let notes = |ev: &[Event]| ev.iter().filter(|e| matches!(e, Event::Note(_))).count();
    // 0.1 s of wall later at 20x, the teammate's clock reads 2 s later: in step.
    let mut ev = Vec::new();
    a.receive(WallTime(10.1), 2, &peer(1_800_000_002.0), &mut ev);
    assert_eq!(notes(&ev), 0);
    // 31 s ahead: said, once.
    let mut ev = Vec::new();
    a.receive(WallTime(10.1), 2, &peer(1_800_000_033.0), &mut ev);
    a.receive(WallTime(10.2), 2, &peer(1_800_000_035.0), &mut ev);
    assert_eq!(notes(&ev), 1);
    assert!(
        matches!(&ev[0], Event::Note(t) if t.contains("31.0 s ahead")),
        "{ev:?}"
    );
}

/// A damaged or forged function (NaN, negative or absurd times; one made to be refused) is
/// refused at reception and said as such; the real function that follows is taken and the
/// round decides on it. The chunk count is one byte, so "10,000 pieces" cannot be sent: a
/// function claiming more pieces than its chunks carry is refused as malformed.
#[test]
fn implausible_functions_are_refused_and_the_real_one_still_counts() {
    let mut a = Team::new(1, 0b11);
    a.set_ready(true);
    a.set_clock(VehicleTime(1.8e9), WallTime(0.0), 1.0);
    let mut ev = Vec::new();
    a.receive(
        WallTime(0.0),
        2,
        &MavMessage::COOP_PEER(COOP_PEER_DATA {
            view: 0b11,
            state: CoopPeerState::COOP_PEER_READY,
            ..Default::default()
        }),
        &mut ev,
    );
    a.tick(WallTime(0.0), &mut ev);
    let mut ev = Vec::new();
    assert!(a.start_mission(WallTime(0.1), &mut ev));
    let (mission, round) = (a.mission(), a.round());
    let t0 = 1_800_000_000_000_000u64;
    let f = |t0_us: u64, delta: f32, tau: f32, theta: (f64, f64)| {
        Function::new(
            2,
            mission,
            round,
            0b11,
            t0_us,
            0,
            delta,
            tau,
            0,
            &[Piece {
                theta_min: theta.0,
                theta_max: theta.1,
                a: 1.0,
                b: 0.0,
            }],
        )
    };
    let offer = offer_of(vec![(100.0, 300.0, 1.0, 0.0)], 0.0, 0.0, t0);
    let mut ev = Vec::new();
    a.publish(WallTime(0.2), mission, round, &offer, &mut ev);
    let mut raw = f(t0, 0.0, 0.0, (100.0, 120.0));
    raw.pieces[0][0] = f32::NAN;
    let bad = [
        ("NaN arrival", raw),
        ("NaN delta", f(t0, f32::NAN, 0.0, (100.0, 120.0))),
        ("negative tau", f(t0, 0.0, -1.0, (100.0, 120.0))),
        ("negative arrival", f(t0, 0.0, 0.0, (-5.0, 120.0))),
        ("absurd arrival", f(t0, 0.0, 0.0, (100.0, 1e30))),
        ("absurd delta", f(t0, 1e9, 0.0, (100.0, 120.0))),
        (
            "time zero in 2286",
            f(u64::MAX / 2, 0.0, 0.0, (100.0, 120.0)),
        ),
        ("time zero of 0", f(0, 0.0, 0.0, (100.0, 120.0))),
    ];
    for (what, func) in bad {
        let mut ev = Vec::new();
        for c in func.chunks() {
            a.receive(WallTime(0.3), 2, &MavMessage::COOP_FUNCTION(c), &mut ev);
        }
        assert!(
            ev.iter()
                .any(|e| matches!(e, Event::Note(n) if n.contains("from UAV 2 refused"))),
            "{what}: {ev:?}"
        );
        assert!(a.r.own.is_none(), "{what}: decided on it");
        assert!(!ev.iter().any(|e| matches!(e, Event::Failed { .. })));
    }
    // 255 pieces claimed in one chunk: malformed.
    let mut c = f(t0, 0.0, 0.0, (100.0, 120.0)).chunks().remove(0);
    c.count = 255;
    let mut ev = Vec::new();
    a.receive(WallTime(0.35), 2, &MavMessage::COOP_FUNCTION(c), &mut ev);
    assert!(
        ev.iter()
            .any(|e| matches!(e, Event::Note(n) if n.contains("refused"))),
        "{ev:?}"
    );
    // The real one.
    let mut ev = Vec::new();
    for c in f(t0, 0.0, 0.0, (100.0, 120.0)).chunks() {
        a.receive(WallTime(0.4), 2, &MavMessage::COOP_FUNCTION(c), &mut ev);
    }
    let own = a.r.own.as_ref().expect("decided on the real function");
    assert!(own.1.is_ok(), "{:?}", own.1);
}

#[test]
fn a_stream_of_threat_reports_is_announced_once_each_in_bounded_memory() {
    let mut team = Team::new(1, 0b11);
    let mut out = Vec::new();
    let circle = [wire::Circle {
        lat_e7: 402_338_000,
        lon_e7: -1_116_585_000,
        radius: 100.0,
    }];
    let mut announced = 0;
    for report in 1..=5_000u32 {
        for c in wire::threat_chunks(0, report, &circle) {
            // Each sent twice, as a lost ACK makes the sender repeat it.
            for _ in 0..2 {
                out.clear();
                team.receive(
                    WallTime(0.0),
                    2,
                    &MavMessage::COOP_THREAT(c.clone()),
                    &mut out,
                );
                announced += out
                    .iter()
                    .filter(|e| matches!(e, Event::Threats { .. }))
                    .count();
            }
        }
    }
    assert_eq!(announced, 5_000);
    assert_eq!(team.threats_seen.len(), MAX_THREAT_CHUNKS_SEEN);
    // The newest are the ones remembered.
    assert_eq!(team.threats_seen.last(), Some(&(2, 5_000, 0)));
}

#[test]
fn answers_to_one_teammate_are_rate_limited_and_the_withheld_said() {
    let mut team = Team::new(1, 0b111);
    let f = Function::new(2, 1, 1, 0b111, 0, 0, 0.0, 0.0, 0, &[])
        .chunks()
        .remove(0);
    let m = MavMessage::COOP_FUNCTION(f);
    let mut sent = [0usize; 2];
    let mut notes = Vec::new();
    // 10 s of 1,000 frames a second from UAV 2, and a frame a second from UAV 3.
    for k in 0..10_000 {
        let now = k as f64 * 1e-3;
        let mut out = Vec::new();
        team.receive(WallTime(now), 2, &m, &mut out);
        if k % 1000 == 0 {
            team.receive(WallTime(now), 3, &m, &mut out);
        }
        for e in out {
            match e {
                Event::Send(Dest::Member(to), MavMessage::COOP_ACK(_)) => {
                    sent[to as usize - 2] += 1
                }
                Event::Note(n) if n.contains("that need an answer") => notes.push(n),
                _ => {}
            }
        }
    }
    let budget = ANSWER_BURST + ANSWERS_PER_S * 10.0;
    assert!(sent[0] as f64 <= budget + 1.0, "{} answers", sent[0]);
    assert!(sent[0] as f64 >= budget - 2.0, "{} answers", sent[0]);
    // The other teammate is answered every time.
    assert_eq!(sent[1], 10);
    // Said at once, then 10 s later at the earliest (with the count): once in these 10 s.
    assert_eq!(notes.len(), 1, "{notes:?}");
    assert!(
        notes[0].contains("answering at most 50 a second"),
        "{notes:?}"
    );
    let mut out = Vec::new();
    for k in 0..=500 {
        team.receive(WallTime(10.0 + k as f64 * 1e-3), 2, &m, &mut out);
    }
    let later: Vec<String> = out
        .into_iter()
        .filter_map(|e| match e {
            Event::Note(n) => Some(n),
            _ => None,
        })
        .collect();
    assert!(
        later.len() == 1 && later[0].contains("answers withheld in the last 10 s"),
        "{later:?}"
    );
}
