//! `cotiming demo`: the paper's three missions flown by the whole system. One `cotiming-sitl`
//! with the team's three vehicles and one `cotiming daemon` per UAV run as real processes on
//! loopback UDP; the demo is their ground station over MAVLink only ([`ground`]: mission and
//! fence upload by the mission protocol, COOP_* parameters, MISSION_START), listens on the
//! team link as a silent peer ([`teamlink`]), and writes a report ([`report`]).
//!
//! The bundled team (configs/team/, built into the binary so the demo needs no files): the
//! simulator's vehicles, each daemon's configuration, each UAV's mission (its target) and the
//! fence (the threats and the operating area); each mission's windows come from its scenario
//! (configs/scenarios/*.toml, `[timing]`).
//!
//! This module is pure (set-up from the bundled files); [`shell`] runs the processes.

pub mod ground;
pub mod report;
pub mod shell;
pub mod teamlink;
pub mod upload;
pub mod wpl;

use crate::daemon::planning::world::{self, World};
use crate::offline::scenario::Scenario;
use cotiming_mav::dialect::cotiming::MavMissionType;
use cotiming_mav::geodesy::{Geodetic, LocalFrame};

use ground::Setup;

/// The simulator's configuration of the team (three vehicles at the paper's starts).
pub const SITL_TOML: &str = include_str!("../../configs/team/sitl.toml");
pub const FENCE: &str = include_str!("../../configs/team/fence.txt");
pub const MISSIONS: [&str; 3] = [
    include_str!("../../configs/team/mission1.txt"),
    include_str!("../../configs/team/mission2.txt"),
    include_str!("../../configs/team/mission3.txt"),
];
pub const DAEMONS: [&str; 3] = [
    include_str!("../../configs/team/uav1.toml"),
    include_str!("../../configs/team/uav2.toml"),
    include_str!("../../configs/team/uav3.toml"),
];
/// The paper's missions: (name, scenario), in the order the demo flies them.
pub const SCENARIOS: [(&str, &str); 3] = [
    (
        "simultaneous",
        include_str!("../../configs/scenarios/simultaneous.toml"),
    ),
    ("tight", include_str!("../../configs/scenarios/tight.toml")),
    ("loose", include_str!("../../configs/scenarios/loose.toml")),
];
/// The simulator's geodetic origin (configs/team/sitl.toml), which the daemons share.
pub const ORIGIN: [f64; 3] = [40.2338, -111.6585, 1387.0];

/// Wind for the flight: the simulator's steady wind (north, east, m/s, the direction it blows
/// towards) and turbulence.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum Wind {
    Calm,
    /// 3 m/s from the west, light turbulence.
    Light,
    /// 6 m/s from the south-west, moderate turbulence.
    Moderate,
}

impl Wind {
    /// The simulator's arguments for it.
    pub fn sitl_args(self) -> Vec<String> {
        let (w, t) = match self {
            Wind::Calm => return Vec::new(),
            Wind::Light => ("0,3", "light"),
            Wind::Moderate => ("4.243,4.243", "moderate"),
        };
        ["--wind", w, "--turbulence", t, "--seed", "1"]
            .iter()
            .map(|s| s.to_string())
            .collect()
    }

    pub fn as_str(self) -> &'static str {
        match self {
            Wind::Calm => "calm",
            Wind::Light => "light (3 m/s from the west, light turbulence)",
            Wind::Moderate => "moderate (6 m/s from the south-west, moderate turbulence)",
        }
    }
}

/// Set-up that cannot be built from the bundled files (a defect of the build, said plainly).
#[derive(Debug, thiserror::Error)]
pub enum SetupError {
    #[error(transparent)]
    Wpl(#[from] wpl::WplError),
    #[error(transparent)]
    Scenario(#[from] crate::offline::scenario::ScenarioError),
    #[error("UAV {0}: {1}")]
    World(u8, world::WorldError),
    #[error("{0}")]
    Other(String),
}

/// One mission ready to fly: what the ground station uploads and sets, and the worlds the
/// daemons will build from it (for the report).
pub struct Prepared {
    pub name: &'static str,
    pub frame: LocalFrame,
    pub setups: Vec<Setup>,
    pub worlds: Vec<World>,
    pub delta: Vec<f64>,
    pub tau: Vec<f64>,
}

pub fn frame() -> Result<LocalFrame, SetupError> {
    Geodetic::new(ORIGIN[0], ORIGIN[1], ORIGIN[2])
        .map(LocalFrame::new)
        .map_err(|e| SetupError::Other(format!("the origin: {e}")))
}

/// The bundled mission `name` ("simultaneous", "tight", "loose").
pub fn prepare(name: &'static str, text: &str) -> Result<Prepared, SetupError> {
    let file = format!("configs/scenarios/{name}.toml");
    let sc = Scenario::parse(text, &file)?;
    let frame = frame()?;
    let fence = wpl::parse(
        FENCE,
        "configs/team/fence.txt",
        MavMissionType::MAV_MISSION_TYPE_FENCE,
    )?;
    let mut setups = Vec::new();
    let mut worlds = Vec::new();
    for (i, m) in MISSIONS.iter().enumerate() {
        let sysid = i as u8 + 1;
        let mission = wpl::parse(
            m,
            &format!("configs/team/mission{sysid}.txt"),
            MavMissionType::MAV_MISSION_TYPE_MISSION,
        )?;
        let (delta, tau) = match (sc.timing.delta.get(i), sc.timing.tau.get(i)) {
            (Some(&d), Some(&t)) => (d, t),
            _ => {
                return Err(SetupError::Other(format!(
                    "{file}: no window for UAV {sysid}"
                )));
            }
        };
        // As ArduPilot does, item 0 of the mission is home (skipped), and the daemon's
        // acceptance radius default (COOP_ACC_RAD) applies where the item gives none.
        let acc_rad =
            crate::daemon::params::CoopParams::default().get(crate::daemon::params::ACC_RAD);
        let w = world::build(&frame, &mission, &fence, true, acc_rad)
            .map_err(|e| SetupError::World(sysid, e))?;
        worlds.push(w);
        setups.push(Setup {
            sysid,
            mission,
            fence: fence.clone(),
            params: vec![
                ("COOP_DELTA".into(), delta as f32),
                ("COOP_TAU".into(), tau as f32),
            ],
        });
    }
    Ok(Prepared {
        name,
        frame,
        setups,
        worlds,
        delta: sc.timing.delta.clone(),
        tau: sc.timing.tau.clone(),
    })
}

/// The configuration of UAV `sysid`'s daemon for one run: the bundled configs/team/uav<i>.toml
/// with the autopilot's port, this run's team sockets (the demo's monitor among the peers)
/// and its runtime files (tlog and GeoJSON on; relative to the state directory).
pub fn daemon_config(
    sysid: u8,
    autopilot_port: u16,
    team_ports: &[u16],
    monitor_port: u16,
    key: &std::path::Path,
) -> Result<String, SetupError> {
    let bad = |e: String| SetupError::Other(format!("configs/team/uav{sysid}.toml: {e}"));
    let text = DAEMONS
        .get(usize::from(sysid).wrapping_sub(1))
        .ok_or_else(|| bad("no such UAV".into()))?;
    let mut t: toml::Table = toml::from_str(text).map_err(|e| bad(e.to_string()))?;
    let s = |v: String| toml::Value::String(v);
    t.insert("autopilot".into(), s(format!("127.0.0.1:{autopilot_port}")));
    t.insert("bind".into(), s("127.0.0.1:0".into()));
    t.remove("state_dir");
    for (k, ext) in [
        ("params_file", "params"),
        ("state_file", "state"),
        ("tlog", "tlog"),
        ("geojson", "geojson"),
    ] {
        t.insert(k.into(), s(format!("uav{sysid}.{ext}")));
    }
    let mut team = toml::Table::new();
    let own = team_ports
        .get(usize::from(sysid) - 1)
        .ok_or_else(|| bad("no team port".into()))?;
    team.insert("bind".into(), s(format!("127.0.0.1:{own}")));
    let peers: Vec<toml::Value> = team_ports
        .iter()
        .enumerate()
        .filter(|&(k, _)| k + 1 != usize::from(sysid))
        .map(|(_, p)| *p)
        .chain([monitor_port])
        .map(|p| s(format!("127.0.0.1:{p}")))
        .collect();
    team.insert("peers".into(), toml::Value::Array(peers));
    let members: Vec<toml::Value> = (1..=team_ports.len() as i64)
        .map(toml::Value::Integer)
        .collect();
    team.insert("members".into(), toml::Value::Array(members));
    team.insert("signing_key".into(), s(key.display().to_string()));
    t.insert("team".into(), toml::Value::Table(team));
    toml::to_string(&t).map_err(|e| bad(e.to_string()))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::daemon::config::DaemonConfig;

    /// Every bundled mission prepares: three UAVs with their windows as parameters, 33
    /// threats in a fenced area, one target.
    #[test]
    fn the_bundled_missions_prepare() {
        for (name, text) in SCENARIOS {
            let p = prepare(name, text).unwrap();
            assert_eq!(p.setups.len(), 3);
            for (i, s) in p.setups.iter().enumerate() {
                assert_eq!(s.sysid as usize, i + 1);
                assert_eq!(s.params[0], ("COOP_DELTA".to_string(), p.delta[i] as f32));
                assert_eq!(s.params[1], ("COOP_TAU".to_string(), p.tau[i] as f32));
                assert_eq!(p.worlds[i].threats.len(), 33);
                assert!(p.worlds[i].area.is_some());
            }
        }
    }

    /// The generated daemon configuration is one the daemon loads, with this run's ports and
    /// the monitor among the peers.
    #[test]
    fn daemon_configs_load() {
        let key = std::env::temp_dir().join(format!("cotiming-demo-key-{}", std::process::id()));
        let _ = std::fs::remove_file(&key);
        crate::keygen::keygen(&key).unwrap();
        let text = daemon_config(2, 20010, &[30001, 30002, 30003], 30099, &key).unwrap();
        let c =
            DaemonConfig::parse(&text, "uav2.toml", Some(std::path::Path::new("/tmp/x"))).unwrap();
        assert_eq!(c.system_id, 2);
        assert_eq!(c.autopilot.to_string(), "udpout:127.0.0.1:20010");
        let peers: Vec<String> = c
            .team
            .as_ref()
            .unwrap()
            .peers
            .iter()
            .map(|p| p.to_string())
            .collect();
        assert_eq!(
            peers,
            ["127.0.0.1:30001", "127.0.0.1:30003", "127.0.0.1:30099"]
        );
        assert_eq!(
            c.tlog.as_deref(),
            Some(std::path::Path::new("/tmp/x/uav2.tlog"))
        );
        assert!(daemon_config(4, 1, &[1, 2, 3], 4, std::path::Path::new("/k")).is_err());
    }
}
