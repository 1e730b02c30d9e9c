//! Tests of the ground station against a scripted team.

use super::*;
use cotiming_mav::dialect::cotiming::{
    COMMAND_ACK_DATA, GLOBAL_POSITION_INT_DATA, MISSION_ACK_DATA, MISSION_REQUEST_INT_DATA,
    MavMissionResult, PARAM_VALUE_DATA, STATUSTEXT_DATA,
};
use cotiming_mav::geodesy::Geodetic;

fn frame() -> LocalFrame {
    LocalFrame::new(Geodetic::new(40.0, -111.0, 1000.0).unwrap())
}

fn setups(n: u8) -> Vec<Setup> {
    (1..=n)
        .map(|sysid| Setup {
            sysid,
            mission: vec![MISSION_ITEM_INT_DATA::default(); 2],
            fence: vec![MISSION_ITEM_INT_DATA::default(); 3],
            params: vec![
                ("COOP_DELTA".into(), 10.0 * f32::from(sysid)),
                ("COOP_TAU".into(), 0.0),
            ],
        })
        .collect()
}

/// A scripted team on the other side of the links: each autopilot answers the uploads as
/// ArduPilot does, each daemon echoes its parameters, reports its status and acknowledges
/// MISSION_START; `status` says what each daemon reports at a given boot time.
struct Team {
    boot: f64,
    state: Vec<CoopState>,
    view: [u8; 32],
    param_echo: f32,
    start_result: MavResult,
    starts: usize,
    uploads: Vec<Vec<MavMissionType>>,
}

impl Team {
    fn new(n: usize) -> Team {
        Team {
            boot: 0.0,
            state: vec![CoopState::COOP_STATE_IDLE; n],
            view: cotiming_core::team::Members::range(1, n as u8).bytes(),
            param_echo: 0.0,
            start_result: MavResult::MAV_RESULT_ACCEPTED,
            starts: 0,
            uploads: vec![Vec::new(); n],
        }
    }

    /// Answers to what the ground station sent vehicle `i`: (sysid, compid, message).
    fn answer(&mut self, i: usize, m: &MavMessage) -> Vec<(u8, u8, MavMessage)> {
        let sysid = i as u8 + 1;
        match m {
            MavMessage::MISSION_COUNT(c) => {
                self.uploads[i].push(c.mission_type);
                let mut out: Vec<_> = (0..c.count)
                    .map(|seq| {
                        (
                            sysid,
                            1,
                            MavMessage::MISSION_REQUEST_INT(MISSION_REQUEST_INT_DATA {
                                seq,
                                mission_type: c.mission_type,
                                ..Default::default()
                            }),
                        )
                    })
                    .collect();
                out.push((
                    sysid,
                    1,
                    MavMessage::MISSION_ACK(MISSION_ACK_DATA {
                        mavtype: MavMissionResult::MAV_MISSION_ACCEPTED,
                        mission_type: c.mission_type,
                        ..Default::default()
                    }),
                ));
                out
            }
            MavMessage::PARAM_SET(p) => {
                assert_eq!(
                    (p.target_system, p.target_component),
                    (sysid, DAEMON_COMPONENT)
                );
                let value = if self.param_echo != 0.0 {
                    self.param_echo
                } else {
                    p.param_value
                };
                vec![(
                    sysid,
                    DAEMON_COMPONENT,
                    MavMessage::PARAM_VALUE(PARAM_VALUE_DATA {
                        param_value: value,
                        param_id: p.param_id,
                        ..Default::default()
                    }),
                )]
            }
            MavMessage::COMMAND_LONG(c) if c.command == MavCmd::MAV_CMD_MISSION_START => {
                assert_eq!((i, c.target_component), (0, DAEMON_COMPONENT));
                self.starts += 1;
                vec![(
                    1,
                    DAEMON_COMPONENT,
                    MavMessage::COMMAND_ACK(COMMAND_ACK_DATA {
                        command: MavCmd::MAV_CMD_MISSION_START,
                        result: self.start_result,
                        ..Default::default()
                    }),
                )]
            }
            _ => Vec::new(),
        }
    }

    fn telemetry(&self, i: usize) -> Vec<(u8, u8, MavMessage)> {
        let sysid = i as u8 + 1;
        let ms = (self.boot * 1e3) as u32;
        vec![
            (sysid, 1, MavMessage::HEARTBEAT(HEARTBEAT_DATA::default())),
            (
                sysid,
                1,
                MavMessage::GLOBAL_POSITION_INT(GLOBAL_POSITION_INT_DATA {
                    time_boot_ms: ms,
                    lat: 400_000_000 + (self.boot * 10.0) as i32,
                    lon: -1_110_000_000,
                    vx: 1000,
                    ..Default::default()
                }),
            ),
            (
                sysid,
                DAEMON_COMPONENT,
                MavMessage::COOP_STATUS(COOP_STATUS_DATA {
                    time_boot_ms: ms,
                    state: self.state[i],
                    view: self.view,
                    ..Default::default()
                }),
            ),
        ]
    }
}

/// Runs ground and team for `secs` of wall time at 20 Hz, the vehicles' clock at speedup
/// 10; returns every effect that was not a send.
fn run(g: &mut Ground, team: &mut Team, from: f64, secs: f64) -> Vec<Effect> {
    let mut said = Vec::new();
    let mut now = from;
    while now < from + secs {
        now += 0.05;
        team.boot += 0.5;
        let mut inbox: Vec<(usize, u8, u8, MavMessage)> = Vec::new();
        for i in 0..g.vehicles.len() {
            inbox.extend(team.telemetry(i).into_iter().map(|(s, c, m)| (i, s, c, m)));
        }
        let mut effects = g.on_tick(now);
        while !inbox.is_empty() || !effects.is_empty() {
            for (i, s, c, m) in inbox.drain(..) {
                effects.extend(g.on_message(now, i, s, c, &m));
            }
            for e in effects.drain(..) {
                match e {
                    Effect::Send(i, m) => {
                        inbox.extend(team.answer(i, &m).into_iter().map(|(s, c, m)| (i, s, c, m)))
                    }
                    other => said.push(other),
                }
            }
        }
    }
    said
}

/// The whole run: both stores uploaded to every vehicle (mission, then fence), the
/// windows set, one MISSION_START to UAV 1 once every daemon hears the team after 5 s of
/// boot time, and done half a second after every UAV has arrived.
#[test]
fn prepares_starts_follows_and_ends() {
    let mut g = Ground::new(frame(), setups(3));
    let mut team = Team::new(3);
    team.view = cotiming_core::team::Members::range(1, 2).bytes();
    run(&mut g, &mut team, 0.0, 2.0);
    assert!(g.vehicles.iter().all(Member::ready));
    assert_eq!(g.phase, Phase::Preparing, "UAV 3 is not heard by all yet");
    assert_eq!(team.starts, 0);
    for u in &team.uploads {
        assert_eq!(
            u,
            &[
                MavMissionType::MAV_MISSION_TYPE_MISSION,
                MavMissionType::MAV_MISSION_TYPE_FENCE
            ]
        );
    }
    team.view = cotiming_core::team::Members::range(1, 3).bytes();
    run(&mut g, &mut team, 2.0, 0.2);
    assert!(matches!(g.phase, Phase::Flying(_)));
    assert_eq!(team.starts, 1);
    team.state = vec![CoopState::COOP_STATE_FLYING; 3];
    team.state = vec![
        CoopState::COOP_STATE_ARRIVED,
        CoopState::COOP_STATE_ARRIVED,
        CoopState::COOP_STATE_FLYING,
    ];
    run(&mut g, &mut team, 2.2, 1.0);
    assert!(matches!(g.phase, Phase::Flying(_)));
    team.state[2] = CoopState::COOP_STATE_ARRIVED;
    let said = run(&mut g, &mut team, 3.2, 0.4);
    assert!(
        !said.contains(&Effect::Done),
        "half a second more for the last fixes"
    );
    let said = run(&mut g, &mut team, 3.6, 0.3);
    assert!(said.contains(&Effect::Done));
    assert_eq!(g.phase, Phase::Done);
    assert!(
        g.vehicles
            .iter()
            .all(|v| v.track.len() > 10 && v.track.windows(2).all(|w| w[0].t < w[1].t))
    );
}

/// A daemon that keeps another value, a start refused, a missed target and a silent
/// vehicle each end the run with the reason, once.
#[test]
fn failures_say_why() {
    let mut g = Ground::new(frame(), setups(2));
    let mut team = Team::new(2);
    team.param_echo = 3.0;
    let said = run(&mut g, &mut team, 0.0, 1.0);
    let fails: Vec<_> = said
        .iter()
        .filter(|e| matches!(e, Effect::Failed(_)))
        .collect();
    assert!(
        matches!(fails.as_slice(), [Effect::Failed(w)] if w.contains("kept COOP_DELTA = 3")),
        "{said:?}"
    );

    let mut g = Ground::new(frame(), setups(2));
    let mut team = Team::new(2);
    team.start_result = MavResult::MAV_RESULT_DENIED;
    let said = run(&mut g, &mut team, 0.0, 2.0);
    assert!(
        said.iter()
            .any(|e| matches!(e, Effect::Failed(w) if w.contains("DENIED"))),
        "{said:?}"
    );

    let mut g = Ground::new(frame(), setups(2));
    let mut team = Team::new(2);
    run(&mut g, &mut team, 0.0, 2.0);
    team.state[0] = CoopState::COOP_STATE_FLYING;
    team.state[1] = CoopState::COOP_STATE_MISSED;
    let said = run(&mut g, &mut team, 2.0, 0.2);
    assert!(
        said.iter()
            .any(|e| matches!(e, Effect::Failed(w) if w == "UAV 2 missed its target")),
        "{said:?}"
    );

    // Accepted, but a daemon stays idle (the team's timing cannot be met): said with its
    // last message once the grace is over.
    let mut g = Ground::new(frame(), setups(2));
    let mut team = Team::new(2);
    let said = run(&mut g, &mut team, 0.0, 2.0);
    assert!(matches!(g.phase, Phase::Flying(_)), "{said:?}");
    team.state[0] = CoopState::COOP_STATE_FLYING;
    let text = MavMessage::STATUSTEXT(STATUSTEXT_DATA {
        text: "timing cannot be met".into(),
        ..Default::default()
    });
    g.on_message(2.0, 1, 2, DAEMON_COMPONENT, &text);
    let said = run(&mut g, &mut team, 2.0, START_GRACE_S + 1.0);
    let fails: Vec<_> = said
        .iter()
        .filter(|e| matches!(e, Effect::Failed(_)))
        .collect();
    assert!(
        matches!(fails.as_slice(), [Effect::Failed(w)] if w == "UAV 2 did not start the mission: timing cannot be met"),
        "{said:?}"
    );

    let mut g = Ground::new(frame(), setups(1));
    let mut team = Team::new(1);
    run(&mut g, &mut team, 0.0, 1.0);
    let out = g.on_tick(1.0 + SILENCE_S + 0.1);
    assert!(
        out.iter()
            .any(|e| matches!(e, Effect::Failed(w) if w.contains("nothing heard"))),
        "{out:?}"
    );
    assert!(
        g.on_tick(30.0)
            .iter()
            .all(|e| !matches!(e, Effect::Failed(_))),
        "said once"
    );
}

/// Long STATUSTEXTs arrive in 50-byte chunks: joined into one line, said once; another
/// sender's or component's texts are not this daemon's.
#[test]
fn chunked_texts_are_joined() {
    let mut g = Ground::new(frame(), setups(1));
    let text = |s: &str, id: u16, seq: u8| {
        MavMessage::STATUSTEXT(STATUSTEXT_DATA {
            text: s.into(),
            id,
            chunk_seq: seq,
            ..Default::default()
        })
    };
    let a = "a".repeat(50);
    let mut said = g.on_message(0.0, 0, 1, DAEMON_COMPONENT, &text(&a, 7, 0));
    assert!(said.is_empty());
    said.extend(g.on_message(0.0, 0, 1, DAEMON_COMPONENT, &text("bc", 7, 1)));
    said.extend(g.on_message(0.0, 0, 1, DAEMON_COMPONENT, &text("short", 0, 0)));
    said.extend(g.on_message(0.0, 0, 2, DAEMON_COMPONENT, &text("not ours", 0, 0)));
    said.extend(g.on_message(0.0, 0, 1, 1, &text("autopilot", 0, 0)));
    assert_eq!(
        said,
        vec![
            Effect::Say(format!("UAV 1: {a}bc")),
            Effect::Say("UAV 1: short".into())
        ]
    );
    let texts: Vec<&str> = g.vehicles[0].texts.iter().map(|t| t.1.as_str()).collect();
    assert_eq!(texts, [format!("{a}bc").as_str(), "short"]);
}

/// The closest approach between fixes, by their velocity: a pass 3 m abeam of the target
/// half-way between two fixes.
#[test]
fn closest_approach_interpolates() {
    let fix = |t: f64, n: f64| Fix {
        t,
        pos: V2::new(n, 3.0),
        alt: 100.0,
        vel: V2::new(20.0, 0.0),
    };
    let track = [
        fix(0.0, -40.0),
        fix(1.0, -20.0),
        fix(2.0, 0.0),
        fix(3.0, 20.0),
    ];
    let (d, t) = closest_approach(&track, V2::new(-10.0, 0.0)).unwrap();
    assert!((d - 3.0).abs() < 1e-9 && (t - 1.5).abs() < 1e-9, "{d} {t}");
    assert!(closest_approach(&track[..1], V2::zeros()).is_none());
}
