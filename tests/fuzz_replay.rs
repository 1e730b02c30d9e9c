//! The fuzz targets (`tests/fuzz/targets.rs`) on stable, in the test command: every input of
//! the corpus and every kept crash (`tests/fuzz/{corpus,regressions}/TARGET/`), every message
//! of the dialect as a CRC-valid frame with random and zero payloads, and a bounded seeded
//! random run per target. libFuzzer's long runs are documented in the README ("Fuzzing").

#[path = "fuzz/targets.rs"]
mod targets;

use std::path::PathBuf;
use std::time::Instant;

fn dir(kind: &str, target: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("tests/fuzz")
        .join(kind)
        .join(target)
}

fn files(kind: &str, target: &str) -> Vec<(String, Vec<u8>)> {
    let Ok(rd) = std::fs::read_dir(dir(kind, target)) else {
        return Vec::new();
    };
    let mut out: Vec<(String, Vec<u8>)> = rd
        .flatten()
        .filter(|e| e.path().is_file())
        .filter_map(|e| {
            let data = std::fs::read(e.path()).ok()?;
            Some((e.file_name().to_string_lossy().into_owned(), data))
        })
        .collect();
    out.sort();
    out
}

struct Rng(u64);

impl Rng {
    fn next(&mut self) -> u64 {
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        self.0.wrapping_mul(0x2545_F491_4F6C_DD1D)
    }
    fn below(&mut self, n: usize) -> usize {
        (self.next() % n.max(1) as u64) as usize
    }
}

/// Every kept crash, and every corpus input, runs clean on every target it was found for.
#[test]
fn the_corpus_and_every_kept_crash_run_clean() {
    let mut total = 0;
    for t in targets::TARGETS {
        let inputs: Vec<_> = files("regressions", t)
            .into_iter()
            .chain(files("corpus", t))
            .collect();
        for (name, data) in &inputs {
            let r = std::panic::catch_unwind(|| targets::run(t, data));
            assert!(r.is_ok(), "{t}: input {name} panics");
        }
        println!("{t}: {} corpus and regression inputs", inputs.len());
        total += inputs.len();
    }
    assert!(total > 0, "no corpus at all under tests/fuzz");
}

/// Each message of the dialect as a well-formed frame (zero payload, then random payloads of
/// every length up to the longest), to each frame target.
#[test]
fn every_dialect_message_as_a_valid_frame() {
    let ids = targets::ids();
    assert!(ids.len() > 200, "{} message ids", ids.len());
    let mut rng = Rng(0x0DDB_1A5E_5BAD_5EED);
    for t in [
        "autopilot_link",
        "team_link",
        "sitl_endpoint",
        "coordination_function",
    ] {
        let start = Instant::now();
        for (k, _) in ids.iter().enumerate() {
            let pick = (k as u16).to_le_bytes();
            let mut data = Vec::new();
            for len in [0u8, 255, rng.below(256) as u8] {
                // control 0: a dialect frame from the first sender; 0.1 s later; `len` bytes.
                data.extend_from_slice(&[0, 10, len, pick[0], pick[1], k as u8]);
                data.extend((0..len).map(|_| rng.next() as u8));
            }
            targets::run(t, &data);
        }
        println!(
            "{t}: {} messages x 3 payloads in {:.2} s",
            ids.len(),
            start.elapsed().as_secs_f64()
        );
    }
}

/// A seeded random run per target: corpus inputs mutated (bytes flipped, inserted, cut,
/// spliced) and fresh random ones. The number is bounded for the test command; libFuzzer
/// runs the same targets for millions.
#[test]
fn a_bounded_random_run_per_target() {
    const RUNS: usize = 3_000;
    for t in targets::TARGETS {
        let seeds: Vec<Vec<u8>> = files("corpus", t).into_iter().map(|(_, d)| d).collect();
        let mut rng = Rng(0x5EED ^ (t.len() as u64 * 0x9E37_79B9_7F4A_7C15));
        let start = Instant::now();
        for _ in 0..RUNS {
            let mut data = if seeds.is_empty() || rng.below(4) == 0 {
                (0..rng.below(600)).map(|_| rng.next() as u8).collect()
            } else {
                seeds[rng.below(seeds.len())].clone()
            };
            for _ in 0..1 + rng.below(8) {
                let at = rng.below(data.len() + 1);
                match rng.below(4) {
                    0 if at < data.len() => data[at] ^= 1 << rng.below(8),
                    1 => data.insert(at, rng.next() as u8),
                    2 if at < data.len() => {
                        let n = rng.below(data.len() - at + 1);
                        data.drain(at..at + n);
                    }
                    _ if !seeds.is_empty() => {
                        let other = &seeds[rng.below(seeds.len())];
                        let from = rng.below(other.len() + 1);
                        data.splice(at..at, other[from..].iter().copied());
                    }
                    _ => {}
                }
            }
            data.truncate(4096);
            targets::run(t, &data);
        }
        println!(
            "{t}: {RUNS} random inputs in {:.2} s",
            start.elapsed().as_secs_f64()
        );
    }
}

/// Writes the seed corpus (`cargo test --release --test fuzz_replay -- --ignored`): the
/// bundled text files for `config_files`, and for the frame targets short sessions of what
/// the link really carries (raw-mode datagrams: control 0x80, delay, length, frame).
#[test]
#[ignore]
fn write_seed_corpus() {
    use cotiming_mav::dialect::cotiming::*;
    use cotiming_mav::frame::encode;
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR"));
    let put = |target: &str, name: &str, data: &[u8]| {
        let d = dir("corpus", target);
        std::fs::create_dir_all(&d).expect("corpus folder");
        std::fs::write(d.join(name), data).expect("seed");
    };
    for (kind, file) in [
        (0u8, "configs/team/uav1.toml"),
        (0, "configs/vehicles/uav1.toml"),
        (1, "configs/scenarios/simultaneous.toml"),
        (1, "configs/scenarios/tight.toml"),
        (1, "configs/scenarios/loose.toml"),
        (2, "configs/team/sitl.toml"),
        (3, "configs/airframes/aerosonde.toml"),
        (7, "configs/team/mission1.txt"),
        (7, "configs/team/fence.txt"),
    ] {
        let mut data = vec![kind];
        data.extend(std::fs::read(root.join(file)).expect("bundled file"));
        put("config_files", &file.replace('/', "_"), &data);
    }
    put(
        "config_files",
        "params",
        b"\x04COOP_V_MIN 20.0\nCOOP_V_MAX 28\n",
    );
    put("config_files", "state", b"\x05{}");
    put(
        "config_files",
        "key",
        &[&[6u8][..], "ab".repeat(32).as_bytes()].concat(),
    );
    let session = |msgs: &[(u8, MavMessage)]| {
        let mut data = Vec::new();
        for (k, (sysid, m)) in msgs.iter().enumerate() {
            let f = encode(*sysid, if *sysid == 255 { 190 } else { 1 }, k as u8, m);
            if f.len() > 255 {
                continue;
            }
            data.extend_from_slice(&[0x80, 5, f.len() as u8]);
            data.extend_from_slice(&f);
        }
        data
    };
    let hb = MavMessage::HEARTBEAT(HEARTBEAT_DATA {
        mavtype: MavType::MAV_TYPE_FIXED_WING,
        autopilot: MavAutopilot::MAV_AUTOPILOT_ARDUPILOTMEGA,
        custom_mode: 15,
        ..Default::default()
    });
    let time = MavMessage::SYSTEM_TIME(SYSTEM_TIME_DATA {
        time_unix_usec: 1_800_000_000_000_000,
        time_boot_ms: 1000,
    });
    let pos = MavMessage::GLOBAL_POSITION_INT(GLOBAL_POSITION_INT_DATA {
        time_boot_ms: 1000,
        lat: 402_338_000,
        lon: -1_116_585_000,
        alt: 1_487_000,
        relative_alt: 100_000,
        vx: 2500,
        ..Default::default()
    });
    let count = |n, kind| {
        MavMessage::MISSION_COUNT(MISSION_COUNT_DATA {
            count: n,
            target_system: 1,
            target_component: 191,
            mission_type: kind,
            opaque_id: 7,
        })
    };
    let item = |seq, x, y, kind, command| {
        MavMessage::MISSION_ITEM_INT(MISSION_ITEM_INT_DATA {
            seq,
            x,
            y,
            z: 100.0,
            param1: 100.0,
            target_system: 1,
            target_component: 191,
            command,
            frame: MavFrame::MAV_FRAME_GLOBAL_RELATIVE_ALT,
            mission_type: kind,
            autocontinue: 1,
            ..Default::default()
        })
    };
    let mission = MavMissionType::MAV_MISSION_TYPE_MISSION;
    let fence = MavMissionType::MAV_MISSION_TYPE_FENCE;
    let start = MavMessage::COMMAND_LONG(COMMAND_LONG_DATA {
        command: MavCmd::MAV_CMD_MISSION_START,
        target_system: 1,
        target_component: 191,
        ..Default::default()
    });
    let ap = [
        (1, hb.clone()),
        (1, time.clone()),
        (1, pos.clone()),
        (1, count(2, mission)),
        (
            1,
            item(
                0,
                402_338_000,
                -1_116_585_000,
                mission,
                MavCmd::MAV_CMD_NAV_WAYPOINT,
            ),
        ),
        (
            1,
            item(
                1,
                402_518_000,
                -1_116_350_000,
                mission,
                MavCmd::MAV_CMD_NAV_WAYPOINT,
            ),
        ),
        (1, count(1, fence)),
        (
            1,
            item(
                0,
                402_400_000,
                -1_116_450_000,
                fence,
                MavCmd::MAV_CMD_NAV_FENCE_CIRCLE_EXCLUSION,
            ),
        ),
        (255, start.clone()),
        (1, pos.clone()),
        (
            255,
            MavMessage::PARAM_REQUEST_LIST(PARAM_REQUEST_LIST_DATA {
                target_system: 1,
                target_component: 191,
            }),
        ),
    ];
    put("autopilot_link", "session", &session(&ap));
    let f = cotiming_core::team::wire::Function::new(
        2,
        22,
        1,
        1,
        cotiming_core::team::Members::range(1, 3),
        1_800_000_001_000_000,
        0,
        0.0,
        0.0,
        0,
        &[cotiming_core::cf::Piece {
            theta_min: 200.0,
            theta_max: 300.0,
            a: 1.0,
            b: 10.0,
        }],
    );
    let peer = |state| {
        MavMessage::COOP_PEER(COOP_PEER_DATA {
            team_mission: 1,
            round: 1,
            view: cotiming_core::team::Members::range(1, 3).bytes(),
            incarnation: 22,
            state,
            time_unix_usec: 1_800_000_001_000_000,
            ..Default::default()
        })
    };
    let mut team = vec![
        (2, hb.clone()),
        (2, peer(CoopPeerState::COOP_PEER_READY)),
        (3, peer(CoopPeerState::COOP_PEER_ACTIVE)),
    ];
    for c in f.chunks() {
        team.push((2, MavMessage::COOP_FUNCTION(c)));
    }
    let mut heard = [0u8; 250];
    heard[..3].copy_from_slice(&[4, 5, 6]);
    team.push((2, MavMessage::COOP_REACH(COOP_REACH_DATA { heard })));
    team.push((
        3,
        MavMessage::COOP_WANT(COOP_WANT_DATA {
            team_mission: 1,
            round: 1,
            digest: [1; 16],
        }),
    ));
    put("team_link", "session", &session(&team));
    // signed_links: each datagram after a byte saying how: 1 signed with the key to the
    // autopilot link, 0x81 the same to the team link.
    let signed = |how: u8, s: Vec<u8>| {
        let mut out = Vec::new();
        let mut i = 0;
        while i + 3 <= s.len() {
            let n = s[i + 2] as usize;
            out.push(how);
            out.extend_from_slice(&s[i..(i + 3 + n).min(s.len())]);
            i += 3 + n;
        }
        out
    };
    put(
        "signed_links",
        "session",
        &[signed(1, session(&ap)), signed(0x81, session(&team))].concat(),
    );
    put(
        "coordination_function",
        "session",
        &[&[1u8][..], &session(&team)].concat(),
    );
    let sitl = [
        (255, hb),
        (
            255,
            MavMessage::MISSION_COUNT(MISSION_COUNT_DATA {
                count: 2,
                target_system: 1,
                target_component: 1,
                mission_type: mission,
                opaque_id: 0,
            }),
        ),
        (
            255,
            item(
                0,
                402_338_000,
                -1_116_585_000,
                mission,
                MavCmd::MAV_CMD_NAV_WAYPOINT,
            ),
        ),
        (
            255,
            item(
                1,
                402_518_000,
                -1_116_350_000,
                mission,
                MavCmd::MAV_CMD_NAV_WAYPOINT,
            ),
        ),
        (
            255,
            MavMessage::MISSION_REQUEST_LIST(MISSION_REQUEST_LIST_DATA {
                target_system: 1,
                target_component: 1,
                mission_type: fence,
            }),
        ),
        (
            255,
            MavMessage::PARAM_REQUEST_LIST(PARAM_REQUEST_LIST_DATA {
                target_system: 1,
                target_component: 1,
            }),
        ),
        (255, start),
    ];
    put("sitl_endpoint", "session", &session(&sitl));
}
