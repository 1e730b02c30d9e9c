//! The fuzz targets, one function per ingress, shared by the libFuzzer crate
//! (`tests/fuzz`, `cargo +nightly fuzz run --fuzz-dir tests/fuzz TARGET`) and the corpus
//! replay that runs on stable in the test command (`tests/fuzz_replay.rs`).
//!
//! Most inputs become CRC-valid frames of the dialect (random bytes almost never pass the
//! checksum, so a fuzzer fed raw bytes only tests the checksum): each datagram starts with a
//! control byte; its high bit asks for the next bytes raw, otherwise a message id of the
//! dialect, a sender and a payload are taken from the input and framed with the right CRC.
//! Time moves on by an amount taken from the input, and the state machines tick.

#![allow(dead_code)]

use std::net::SocketAddr;
use std::sync::OnceLock;

use cotiming::daemon::config::DaemonConfig;
use cotiming::daemon::node::{Effect, Node};
use cotiming_core::time::{VehicleTime, WallTime};
use cotiming_mav::dialect::cotiming::MavMessage;
use cotiming_mav::frame;
use mavlink_core::Message as _;

/// The target names, as the fuzz crate's binaries and the corpus folders are named.
pub const TARGETS: [&str; 6] = [
    "autopilot_link",
    "team_link",
    "signed_links",
    "sitl_endpoint",
    "coordination_function",
    "config_files",
];

pub fn run(target: &str, data: &[u8]) {
    match target {
        "autopilot_link" => autopilot_link(data),
        "team_link" => team_link(data),
        "signed_links" => signed_links(data),
        "sitl_endpoint" => sitl_endpoint(data),
        "coordination_function" => coordination_function(data),
        "config_files" => config_files(data),
        _ => panic!("no fuzz target {target}"),
    }
}

/// Every message id of the dialect.
pub fn ids() -> &'static [u32] {
    static IDS: OnceLock<Vec<u32>> = OnceLock::new();
    IDS.get_or_init(|| {
        (0..65_536u32)
            .filter(|&id| MavMessage::default_message_from_id(id).is_some())
            .collect()
    })
}

/// The ids of the team protocol (45000-45099), which the team and CF targets favour.
fn coop_ids() -> Vec<u32> {
    ids()
        .iter()
        .copied()
        .filter(|id| (45_000..45_100).contains(id))
        .collect()
}

/// Reads an input a byte at a time (zeros once it runs out).
pub struct Bytes<'a> {
    data: &'a [u8],
    pos: usize,
}

impl<'a> Bytes<'a> {
    pub fn new(data: &'a [u8]) -> Bytes<'a> {
        Bytes { data, pos: 0 }
    }
    fn left(&self) -> usize {
        self.data.len() - self.pos
    }
    fn u8(&mut self) -> u8 {
        let b = self.data.get(self.pos).copied().unwrap_or(0);
        self.pos = (self.pos + 1).min(self.data.len());
        b
    }
    fn u16(&mut self) -> u16 {
        u16::from_le_bytes([self.u8(), self.u8()])
    }
    fn take(&mut self, n: usize) -> &'a [u8] {
        let n = n.min(self.left());
        let s = &self.data[self.pos..self.pos + n];
        self.pos += n;
        s
    }
}

/// The next datagram: (seconds to wait before it, bytes).
fn datagram(b: &mut Bytes, favoured: &[u32], sysids: &[u8]) -> (f64, Vec<u8>) {
    let control = b.u8();
    let dt = b.u8() as f64 * 0.01;
    let len = b.u8() as usize;
    if control & 0x80 != 0 {
        return (dt, b.take(len).to_vec());
    }
    let pick = b.u16() as usize;
    let msgid = if control & 0x40 != 0 && !favoured.is_empty() {
        favoured[pick % favoured.len()]
    } else {
        ids()[pick % ids().len()]
    };
    let sysid = match control & 0x03 {
        3 => b.u8(),
        k => sysids[k as usize % sysids.len()],
    };
    let compid = if control & 0x04 != 0 { b.u8() } else { 1 };
    let seq = b.u8();
    let payload = b.take(len);
    let mut frame = frame::encode_raw(sysid, compid, seq, msgid, payload);
    if control & 0x08 != 0 && frame.len() > 1 {
        // Two frames in one datagram, the second cut short.
        let cut = frame.len() / 2;
        let again = frame[..cut].to_vec();
        frame.extend_from_slice(&again);
    }
    (dt, frame)
}

const DAEMON: &str = r#"
system_id = 1
autopilot = "127.0.0.1:14560"
origin = [40.2338, -111.6585, 1387.0]
[team]
members = [1, 2, 3]
insecure = true
bind = "127.0.0.1:14601"
peers = ["127.0.0.1:14602", "127.0.0.1:14603"]
"#;

/// A fresh node per input, from a configuration parsed once per process: parsing the TOML
/// took 43% of an autopilot_link run (and its coverage is `config_files`'s business).
fn node() -> Node {
    static CFG: std::sync::OnceLock<DaemonConfig> = std::sync::OnceLock::new();
    let cfg = CFG.get_or_init(|| {
        match DaemonConfig::parse(
            DAEMON,
            "fuzz.toml",
            Some(std::path::Path::new("/nonexistent")),
        ) {
            Ok(c) => c,
            Err(e) => panic!("{e}"),
        }
    });
    Node::new(cfg, cfg.params, None, 1)
}

/// Plans what the node asks for (at most a few per input: planning is the slow part).
fn execute(node: &mut Node, now: f64, fx: Vec<Effect>, budget: &mut u32) {
    let mut work = fx;
    while let Some(e) = work.pop() {
        if let Effect::Plan(job) = e
            && *budget > 0
        {
            *budget -= 1;
            let r = job.run();
            work.extend(node.on_planned(WallTime(now), job.id, r));
        }
    }
}

/// The daemon's autopilot link: frames as from the autopilot (system 1), a GCS (255) or
/// anyone, from its address or another.
pub fn autopilot_link(data: &[u8]) {
    let mut n = node();
    let ap: SocketAddr = ([127, 0, 0, 1], 14_560).into();
    let other: SocketAddr = ([10, 0, 0, 9], 5_760).into();
    let mut b = Bytes::new(data);
    let mut now = 0.0;
    let mut budget = 2;
    while b.left() > 0 {
        let (dt, bytes) = datagram(&mut b, &[], &[1, 255, 1]);
        now += dt;
        let fx = n.tick(WallTime(now));
        execute(&mut n, now, fx, &mut budget);
        let from = if bytes.len() % 7 == 0 { other } else { ap };
        let fx = n.on_autopilot(WallTime(now), Some(from), &bytes);
        execute(&mut n, now, fx, &mut budget);
    }
    let _ = n.shutdown();
}

/// The daemon's team link: frames as from teammates 2 and 3, itself, or strangers.
pub fn team_link(data: &[u8]) {
    let mut n = node();
    let mate: SocketAddr = ([127, 0, 0, 1], 14_602).into();
    let coop = coop_ids();
    let mut b = Bytes::new(data);
    let mut now = 0.0;
    let mut budget = 2;
    while b.left() > 0 {
        let (dt, bytes) = datagram(&mut b, &coop, &[2, 3, 1]);
        now += dt;
        let fx = n.tick(WallTime(now));
        execute(&mut n, now, fx, &mut budget);
        let fx = n.on_team(WallTime(now), mate, &bytes);
        execute(&mut n, now, fx, &mut budget);
    }
}

/// Both links signed (one key, link ids 1 and 0): each datagram goes to the autopilot or the
/// team link, unsigned, signed with the key, signed with another, signed and then changed, or
/// the last signed one again (a replay), so the signature check and what lies behind it (a
/// frame it takes) are both reached.
pub fn signed_links(data: &[u8]) {
    use cotiming::daemon::config::LinkSigning;
    use cotiming_mav::signing::{Key, Signing};
    const EPOCH: f64 = 1.7e9;
    static CFG: OnceLock<DaemonConfig> = OnceLock::new();
    let key = Key::from_bytes([0x5a; 32]);
    let cfg = CFG.get_or_init(|| {
        let mut cfg = match DaemonConfig::parse(
            DAEMON,
            "fuzz.toml",
            Some(std::path::Path::new("/nonexistent")),
        ) {
            Ok(c) => c,
            Err(e) => panic!("{e}"),
        };
        let key = Key::from_bytes([0x5a; 32]);
        cfg.autopilot_signing = Some(LinkSigning {
            key: key.clone(),
            link_id: 1,
        });
        if let Some(t) = &mut cfg.team {
            t.signing = Some(LinkSigning { key, link_id: 0 });
        }
        cfg
    });
    let mut n = Node::new(cfg, cfg.params, None, 1);
    n.set_unix_epoch(EPOCH);
    let mut ours = Signing::new(key, 2, EPOCH);
    let mut theirs = Signing::new(Key::from_bytes([0xa5; 32]), 2, EPOCH);
    let ap: SocketAddr = ([127, 0, 0, 1], 14_560).into();
    let mate: SocketAddr = ([127, 0, 0, 1], 14_602).into();
    let mut b = Bytes::new(data);
    let mut now = 0.0;
    let mut budget = 2;
    let mut last = Vec::new();
    while b.left() > 0 {
        let how = b.u8();
        let (dt, bytes) = datagram(&mut b, &[], &[1, 2, 255]);
        now += dt;
        let fx = n.tick(WallTime(now));
        execute(&mut n, now, fx, &mut budget);
        let bytes = match how % 5 {
            0 => bytes,
            1 => ours.sign(now, &bytes),
            2 => theirs.sign(now, &bytes),
            3 => {
                let mut s = ours.sign(now, &bytes);
                let at = how as usize % s.len().max(1);
                if let Some(x) = s.get_mut(at) {
                    *x ^= 0x01;
                }
                s
            }
            _ => last.clone(),
        };
        if how % 5 == 1 {
            last = bytes.clone();
        }
        let fx = if how & 0x80 != 0 {
            n.on_team(WallTime(now), mate, &bytes)
        } else {
            n.on_autopilot(WallTime(now), Some(ap), &bytes)
        };
        execute(&mut n, now, fx, &mut budget);
    }
    let _ = n.shutdown();
}

/// The SITL's endpoint: every frame a client could send to vehicle 1, stepped in between.
pub fn sitl_endpoint(data: &[u8]) {
    use cotiming_sitl::mission::Peer;
    use cotiming_sitl::vehicle::Vehicle;
    // One vehicle is built and trimmed once per process and cloned per input: building it is
    // the trim's solve, which would otherwise be most of each input's time.
    static TEMPLATE: OnceLock<Option<Vehicle>> = OnceLock::new();
    let Some(template) = TEMPLATE.get_or_init(sitl_vehicle) else {
        return;
    };
    let mut v = template.clone();
    let mut b = Bytes::new(data);
    let mut t = 0.0;
    while b.left() > 0 {
        let (dt, bytes) = datagram(&mut b, &[], &[255, 1, 2]);
        // Steps of the simulation for the time that passed (at most 0.1 s per datagram: the
        // handlers are the point, and the flight model is exercised by its own tests).
        for _ in 0..((dt * 100.0) as usize).min(10) {
            v.step();
        }
        t += dt;
        let _ = v.tick(t);
        for f in frame::frames(&bytes).into_iter().flatten() {
            let _ = v.handle(
                Peer {
                    sysid: f.sysid,
                    compid: f.compid,
                },
                &f,
                t,
            );
        }
    }
}

/// The fuzzed SITL vehicle: an Aerosonde trimmed at 25 m/s, 100 m up, over the paper's origin.
fn sitl_vehicle() -> Option<cotiming_sitl::vehicle::Vehicle> {
    use cotiming_mav::geodesy::Geodetic;
    use cotiming_sitl::airframe::Airframe;
    use cotiming_sitl::autopilot::Design;
    use cotiming_sitl::vehicle::{Start, Vehicle};
    use cotiming_sitl::wind::Wind;
    let origin = Geodetic::new(40.2338, -111.6585, 1387.0).ok()?;
    let start = Start {
        north: 0.0,
        east: 0.0,
        altitude: 100.0,
        heading: 0.0,
        airspeed: 25.0,
    };
    Vehicle::new(
        1,
        Airframe::aerosonde(),
        origin,
        start,
        Wind::calm(),
        &Design::default(),
        1_800_000_000_000_000,
        1.0,
    )
    .ok()
}

/// The coordination-function decoder and the agreement machine: COOP_* messages from
/// teammates 2 and 3 at member 1 (chunks, decisions, threats, peers), in any order.
pub fn coordination_function(data: &[u8]) {
    use cotiming_core::team::{Event, Team};
    let mut team = Team::new(1, cotiming_core::team::Members::range(1, 3), 1);
    team.set_ready(true);
    team.set_clock(VehicleTime(1.8e9), WallTime(0.0), 1.0);
    let coop = coop_ids();
    let mut b = Bytes::new(data);
    let mut now = 0.0;
    let mut out: Vec<Event> = Vec::new();
    if b.u8() & 1 == 1 {
        team.start_mission(WallTime(now), &mut out);
    }
    while b.left() > 0 {
        let (dt, bytes) = datagram(&mut b, &coop, &[2, 3, 2]);
        now += dt;
        team.tick(WallTime(now), &mut out);
        for f in frame::frames(&bytes).into_iter().flatten() {
            if let Ok(m) = f.parse() {
                team.receive(WallTime(now), f.sysid, &m, &mut out);
            }
        }
        for e in out.drain(..) {
            if let Event::Agreed(a) = e {
                // What the flight reads of an agreement must be there for every member.
                for id in a.members.iter() {
                    assert!(a.assignment(id).is_some(), "member {id} unassigned");
                }
            }
        }
    }
    let _ = MavMessage::extra_crc(0);
}

/// Every text file the project reads: the daemon's configuration, scenarios, the SITL's
/// configuration and airframes, parameters files, state files, waypoint files, keys.
pub fn config_files(data: &[u8]) {
    let Some((&kind, rest)) = data.split_first() else {
        return;
    };
    let text = String::from_utf8_lossy(rest);
    match kind % 8 {
        0 => {
            let _ = DaemonConfig::parse(&text, "fuzz.toml", None);
        }
        1 => {
            let _ = cotiming::offline::scenario::Scenario::parse(&text, "fuzz.toml");
        }
        2 => {
            let _ = cotiming_sitl::config::Config::parse(&text, "fuzz.toml");
        }
        3 => {
            let _ = cotiming_sitl::airframe::Airframe::parse(&text, "fuzz.toml");
        }
        4 => {
            let mut p = cotiming::daemon::params::CoopParams::default();
            let _ = p.apply_file(&text, "fuzz.params");
        }
        5 => {
            let _ = cotiming::daemon::flight::resume::Resume::parse(&text);
        }
        6 => {
            let _ = cotiming_mav::signing::Key::parse(rest);
        }
        _ => {
            for kind in [
                cotiming_mav::dialect::cotiming::MavMissionType::MAV_MISSION_TYPE_MISSION,
                cotiming_mav::dialect::cotiming::MavMissionType::MAV_MISSION_TYPE_FENCE,
            ] {
                let _ = cotiming::demo::wpl::parse(&text, "fuzz.txt", kind);
            }
        }
    }
}
