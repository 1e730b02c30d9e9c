//! The daemon's configuration file (TOML). Every key:
//!
//! ```toml
//! system_id = 1                        # the vehicle's MAVLink system id (1..=255)
//! autopilot = "udpout:127.0.0.1:14560" # the autopilot: udpout:HOST:PORT (or HOST:PORT),
//!                                      # udpin:ADDR:PORT, tcp:HOST:PORT, serial:DEVICE:BAUD
//! bind = "0.0.0.0:0"                   # optional: local address of a udpout autopilot link
//! origin = [40.2338, -111.6585, 1387.0] # local frame origin: latitude, longitude (deg), altitude (m)
//! state_dir = "run"                    # optional: where the runtime files go (default: the
//!                                      # current directory; `--state-dir` overrides)
//! params_file = "uav1.params"          # optional: COOP_* values, kept over restarts
//! state_file = "uav1.state"            # optional: the mission in flight, to resume after a restart
//! tlog = "uav1.tlog"                   # optional: .tlog of both links
//! geojson = "uav1.geojson"             # optional: the planned trajectory, rewritten per plan
//! log_level = "info"                   # optional: tracing filter (RUST_LOG overrides)
//! [team]                               # optional
//! bind = "0.0.0.0:14600"               # the team link's own UDP socket
//! peers = ["127.0.0.1:14601"]          # teammates' team sockets
//! signing_key = "team.key"             # optional: MAVLink 2 signing of the team link with the
//!                                      # key in this file (64 hex digits, mode 600; relative
//!                                      # to this file's directory); unsigned frames are refused
//! signing_link_id = 0                  # optional: this link's id in the signatures (0..=255)
//! [airframe]                           # optional; these are the defaults
//! airspeed_min = 15.0                  # m/s, the autopilot's limits (AIRSPEED_MIN/MAX)
//! airspeed_max = 35.0
//! roll_limit_deg = 30.0
//! [params]                             # optional: defaults for COOP_* before the params file
//! COOP_V_MIN = 20.0
//! ```
//!
//! The runtime files (`params_file`, `state_file`, `tlog`, `geojson`) are relative to the state
//! directory; `state_dir` itself is relative to the current directory. Without them the files
//! are `uav<system_id>.params` and `uav<system_id>.state`, and no tlog or GeoJSON is written.

use std::collections::BTreeMap;
use std::net::SocketAddr;
use std::path::{Path, PathBuf};

use serde::Deserialize;

use crate::daemon::endpoint::Endpoint;
use crate::daemon::params::CoopParams;
use crate::daemon::signing::Key;
use crate::geodesy::Geodetic;

/// A problem in the daemon's configuration, located.
pub type ConfigError = crate::located::Located;

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct Raw {
    system_id: toml::Spanned<i64>,
    autopilot: toml::Spanned<String>,
    bind: Option<toml::Spanned<String>>,
    origin: toml::Spanned<[f64; 3]>,
    state_dir: Option<String>,
    params_file: Option<String>,
    state_file: Option<String>,
    tlog: Option<String>,
    geojson: Option<String>,
    log_level: Option<String>,
    team: Option<RawTeam>,
    airframe: Option<toml::Spanned<RawAirframe>>,
    #[serde(default)]
    params: BTreeMap<String, toml::Spanned<f64>>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawTeam {
    bind: toml::Spanned<String>,
    #[serde(default)]
    peers: Vec<toml::Spanned<String>>,
    signing_key: Option<toml::Spanned<String>>,
    signing_link_id: Option<toml::Spanned<i64>>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawAirframe {
    airspeed_min: Option<f64>,
    airspeed_max: Option<f64>,
    roll_limit_deg: Option<f64>,
}

#[derive(Debug, Clone, PartialEq)]
pub struct Airframe {
    pub airspeed_min: f64,
    pub airspeed_max: f64,
    pub roll_limit: f64,
}

#[derive(Debug, Clone, PartialEq)]
pub struct Team {
    pub bind: SocketAddr,
    pub peers: Vec<SocketAddr>,
    /// MAVLink 2 signing of every team frame, both ways.
    pub signing: Option<TeamSigning>,
}

#[derive(Debug, Clone, PartialEq)]
pub struct TeamSigning {
    pub key: Key,
    pub link_id: u8,
}

#[derive(Debug, Clone, PartialEq)]
pub struct DaemonConfig {
    pub file: String,
    pub system_id: u8,
    pub autopilot: Endpoint,
    pub bind: SocketAddr,
    pub origin: Geodetic,
    /// Where the runtime files go.
    pub state_dir: PathBuf,
    pub params_file: PathBuf,
    pub state_file: PathBuf,
    pub tlog: Option<PathBuf>,
    pub geojson: Option<PathBuf>,
    pub log_level: String,
    pub team: Option<Team>,
    pub airframe: Airframe,
    /// COOP_* defaults: the built-in ones with the `[params]` table applied.
    pub params: CoopParams,
}

impl DaemonConfig {
    /// Reads `path`; `state_dir` (the `--state-dir` option) overrides the file's.
    pub fn load(path: &Path, state_dir: Option<&Path>) -> Result<DaemonConfig, ConfigError> {
        let file = path.display().to_string();
        let text = std::fs::read_to_string(path)
            .map_err(|e| ConfigError::unreadable(&file, "configuration", &e))?;
        DaemonConfig::parse(&text, &file, state_dir)
    }

    pub fn parse(
        text: &str,
        file: &str,
        state_dir: Option<&Path>,
    ) -> Result<DaemonConfig, ConfigError> {
        let err = |offset: usize, msg: String| ConfigError::at(text, file, offset, msg);
        let raw: Raw = toml::from_str(text).map_err(|e| ConfigError::toml(text, file, &e))?;
        let system_id = match u8::try_from(*raw.system_id.get_ref()) {
            Ok(id) if id >= 1 => id,
            _ => {
                return Err(err(
                    raw.system_id.span().start,
                    "system_id must be 1..=255".into(),
                ));
            }
        };
        let addr = |s: &toml::Spanned<String>, what: &str| {
            s.get_ref().parse::<SocketAddr>().map_err(|e| {
                err(
                    s.span().start,
                    format!("{what} {:?} is not an address:port ({e})", s.get_ref()),
                )
            })
        };
        let autopilot: Endpoint = raw
            .autopilot
            .get_ref()
            .parse()
            .map_err(|e| err(raw.autopilot.span().start, format!("autopilot: {e}")))?;
        let bind = match &raw.bind {
            Some(b) => addr(b, "bind")?,
            None => SocketAddr::from(([0, 0, 0, 0], 0)),
        };
        let [lat, lon, alt] = *raw.origin.get_ref();
        let origin = Geodetic::new(lat, lon, alt).map_err(|_| {
            err(
                raw.origin.span().start,
                "origin is [latitude, longitude, altitude] in degrees and metres".into(),
            )
        })?;
        let team = match &raw.team {
            None => None,
            Some(t) => Some(Team {
                bind: addr(&t.bind, "team bind")?,
                peers: t
                    .peers
                    .iter()
                    .map(|p| addr(p, "team peer"))
                    .collect::<Result<_, _>>()?,
                signing: team_signing(t, file, &err)?,
            }),
        };
        let airframe = match &raw.airframe {
            None => Airframe {
                airspeed_min: 15.0,
                airspeed_max: 35.0,
                roll_limit: 30f64.to_radians(),
            },
            Some(a) => {
                let r = a.get_ref();
                let af = Airframe {
                    airspeed_min: r.airspeed_min.unwrap_or(15.0),
                    airspeed_max: r.airspeed_max.unwrap_or(35.0),
                    roll_limit: r.roll_limit_deg.unwrap_or(30.0).to_radians(),
                };
                if !(af.airspeed_min > 0.0
                    && af.airspeed_max > af.airspeed_min
                    && af.airspeed_max < 200.0
                    && af.roll_limit > 0.0
                    && af.roll_limit < 80f64.to_radians())
                {
                    return Err(err(
                        a.span().start,
                        "airframe: need 0 < airspeed_min < airspeed_max < 200 and roll_limit_deg in (0, 80)".into(),
                    ));
                }
                af
            }
        };
        let mut params = CoopParams::default();
        let table: Vec<(&String, &toml::Spanned<f64>)> = raw.params.iter().collect();
        params
            .set_all(
                table
                    .iter()
                    .map(|(name, v)| (name.as_str(), *v.get_ref() as f32)),
            )
            .map_err(|(k, e)| err(table[k].1.span().start, e.to_string()))?;
        let dir = match (state_dir, &raw.state_dir) {
            (Some(d), _) => d.to_path_buf(),
            (None, Some(d)) => PathBuf::from(d),
            (None, None) => PathBuf::from("."),
        };
        let rel = |p: &str| {
            let p = PathBuf::from(p);
            if p.is_absolute() { p } else { dir.join(p) }
        };
        let params_file = raw
            .params_file
            .clone()
            .unwrap_or_else(|| format!("uav{system_id}.params"));
        let state_file = raw
            .state_file
            .clone()
            .unwrap_or_else(|| format!("uav{system_id}.state"));
        Ok(DaemonConfig {
            file: file.to_string(),
            system_id,
            autopilot,
            bind,
            origin,
            params_file: rel(&params_file),
            state_file: rel(&state_file),
            tlog: raw.tlog.as_deref().map(rel),
            geojson: raw.geojson.as_deref().map(rel),
            log_level: raw.log_level.unwrap_or_else(|| "info".into()),
            state_dir: dir.clone(),
            team,
            airframe,
            params,
        })
    }
}

/// The team link's signing: the key file read now, so that a missing, unreadable or
/// malformed key stops the daemon at start (never a silent fall back to unsigned).
fn team_signing(
    t: &RawTeam,
    file: &str,
    err: &dyn Fn(usize, String) -> ConfigError,
) -> Result<Option<TeamSigning>, ConfigError> {
    let link_id = match &t.signing_link_id {
        None => 0,
        Some(id) => u8::try_from(*id.get_ref())
            .map_err(|_| err(id.span().start, "signing_link_id is 0..=255".into()))?,
    };
    let Some(path) = &t.signing_key else {
        if let Some(id) = &t.signing_link_id {
            return Err(err(
                id.span().start,
                "signing_link_id without a signing_key".into(),
            ));
        }
        return Ok(None);
    };
    let p = PathBuf::from(path.get_ref());
    let p = match Path::new(file).parent() {
        Some(dir) if p.is_relative() => dir.join(p),
        _ => p,
    };
    let key = Key::load(&p).map_err(|e| err(path.span().start, e.to_string()))?;
    Ok(Some(TeamSigning { key, link_id }))
}

#[cfg(test)]
mod tests {
    use super::*;

    const GOOD: &str = r#"
system_id = 1
autopilot = "127.0.0.1:14560"
origin = [40.2338, -111.6585, 1387.0]
params_file = "p.params"
state_file = "s.state"
[params]
COOP_V_MIN = 19.0
"#;

    #[test]
    fn reads_the_documented_keys() {
        let c = DaemonConfig::parse(GOOD, "v.toml", Some(Path::new("/x"))).unwrap();
        assert_eq!(c.system_id, 1);
        assert_eq!(c.params_file, PathBuf::from("/x/p.params"));
        // Without a state directory the runtime files go to the current one, named after
        // the system id when the file does not name them.
        let bare = GOOD.replace("params_file = \"p.params\"\n", "");
        let c = DaemonConfig::parse(&bare, "configs/v.toml", None).unwrap();
        assert_eq!(c.params_file, PathBuf::from("./uav1.params"));
        assert_eq!(c.state_file, PathBuf::from("./s.state"));
        assert_eq!(c.params.get(crate::daemon::params::V_MIN), 19.0);
    }

    #[test]
    fn errors_point_at_the_line() {
        for (bad, line) in [
            (GOOD.replace("system_id = 1", "system_id = 300"), 2),
            (GOOD.replace("127.0.0.1:14560", "nowhere"), 3),
            (GOOD.replace("19.0", "nan"), 8),
            (GOOD.replace("COOP_V_MIN", "COOP_V_MINN"), 8),
            (format!("{GOOD}\nsurprise = 1\n"), 10),
        ] {
            let e = DaemonConfig::parse(&bad, "v.toml", None).unwrap_err();
            assert_eq!(e.line, line, "{e}");
        }
    }

    #[cfg(unix)]
    #[test]
    fn a_signing_key_is_read_at_start_and_every_problem_stops_the_daemon() {
        use std::os::unix::fs::PermissionsExt;
        let dir = std::env::temp_dir().join(format!("cotiming-cfg-key-{}", std::process::id()));
        let _ = std::fs::create_dir_all(&dir);
        let cfg = dir.join("uav.toml");
        let cfg = cfg.to_str().unwrap();
        let team = |extra: &str| {
            format!("{GOOD}[team]\nbind = \"127.0.0.1:0\"\n{extra}")
                .replace("[params]\nCOOP_V_MIN = 19.0\n", "")
        };
        // Relative to the configuration file's directory.
        let key = dir.join("team.key");
        std::fs::write(&key, "0f".repeat(32)).unwrap();
        std::fs::set_permissions(&key, std::fs::Permissions::from_mode(0o600)).unwrap();
        let c = DaemonConfig::parse(
            &team("signing_key = \"team.key\"\nsigning_link_id = 4\n"),
            cfg,
            None,
        )
        .unwrap();
        let s = c.team.unwrap().signing.unwrap();
        assert_eq!((s.key, s.link_id), (Key::from_bytes([0x0f; 32]), 4));
        for (extra, says) in [
            (
                "signing_key = \"missing.key\"\n",
                "cannot read the signing key",
            ),
            (
                "signing_key = \"team.key\"\nsigning_link_id = 256\n",
                "0..=255",
            ),
            ("signing_link_id = 1\n", "without a signing_key"),
        ] {
            let e = DaemonConfig::parse(&team(extra), cfg, None).unwrap_err();
            assert!(e.to_string().contains(says), "{e}");
            assert!(e.line >= 9, "points at the team table: {e}");
        }
        std::fs::set_permissions(&key, std::fs::Permissions::from_mode(0o640)).unwrap();
        let e = DaemonConfig::parse(&team("signing_key = \"team.key\"\n"), cfg, None).unwrap_err();
        assert!(e.to_string().contains("chmod 600"), "{e}");
        assert!(
            !e.to_string().contains(&"0f".repeat(32)),
            "the key is never printed: {e}"
        );
        let _ = std::fs::remove_dir_all(&dir);
    }
}
