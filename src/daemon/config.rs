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
//! tlog_max_mb = 100.0                  # optional: the tlog rotates past this size (0: never)
//! log_file = "uav1.log"                # optional: the log to this file instead of stderr
//! log_max_mb = 10.0                    # optional: the log file rotates past this size (0: never)
//! rotate_keep = 4                      # optional: rotated copies kept of each (uav1.1.tlog, ...)
//! geojson = "uav1.geojson"             # optional: the planned trajectory, rewritten per plan
//! autopilot_signing_key = "ap.key"     # optional: MAVLink 2 signing of the autopilot link (the
//!                                      # key set on the autopilot with SETUP_SIGNING); unsigned
//!                                      # frames from it, or routed through it, are refused
//! autopilot_signing_link_id = 0        # optional: this link's id in the signatures (0..=255)
//! log_level = "info"                   # optional: tracing filter (RUST_LOG overrides)
//! [team]                               # optional: without it the UAV flies alone
//! members = [1, 2, 3]                  # the team's system ids (1-250, this one's included), a
//!                                      # list or a string of runs ("1-50,60")
//! bind = "0.0.0.0:14600"               # the team link's own UDP socket
//! peers = ["127.0.0.1:14601"]          # where team frames go: teammates' sockets, or one
//!                                      # broadcast (192.168.1.255:14600) or multicast
//!                                      # (239.1.2.3:14600) address that reaches them all
//! signing_key = "team.key"             # MAVLink 2 signing of the team link with the key in
//!                                      # this file (`cotiming keygen FILE` makes one; relative
//!                                      # to this file's directory); unsigned frames are refused
//! signing_link_id = 0                  # optional: this link's id in the signatures (0..=255)
//! insecure = false                     # true: an unsigned team link (said at WARN every
//!                                      # minute); without it a signing_key is required
//! [airframe]                           # optional; these are the defaults
//! airspeed_min = 15.0                  # m/s, the autopilot's limits (AIRSPEED_MIN/MAX)
//! airspeed_max = 35.0
//! roll_limit_deg = 30.0
//! [params]                             # optional: defaults for COOP_* before the params file
//! COOP_V_MIN = 20.0
//! ```
//!
//! The runtime files (`params_file`, `state_file`, `tlog`, `log_file`, `geojson`) are relative to the state
//! directory; `state_dir` itself is relative to the current directory. Without them the files
//! are `uav<system_id>.params` and `uav<system_id>.state`, and no tlog or GeoJSON is written.

use std::collections::BTreeMap;
use std::net::SocketAddr;
use std::path::{Path, PathBuf};

use serde::Deserialize;

use crate::daemon::autopilot::endpoint::Endpoint;
use crate::daemon::params::CoopParams;
use crate::daemon::shell::rotation::Limit;
use cotiming_core::team::Members;
use cotiming_mav::geodesy::Geodetic;
use cotiming_mav::signing::Key;

/// Default size limits (MB) of the tlog and the log file, and copies kept of each: at most
/// 500 MB of tlog and 50 MB of log on the disk.
pub const TLOG_MAX_MB: f64 = 100.0;
pub const LOG_MAX_MB: f64 = 10.0;
pub const ROTATE_KEEP: u32 = 4;

/// A problem in the daemon's configuration, located.
pub type ConfigError = cotiming_mav::located::Located;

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
    tlog_max_mb: Option<toml::Spanned<f64>>,
    log_file: Option<String>,
    log_max_mb: Option<toml::Spanned<f64>>,
    rotate_keep: Option<toml::Spanned<i64>>,
    geojson: Option<String>,
    log_level: Option<String>,
    autopilot_signing_key: Option<toml::Spanned<String>>,
    autopilot_signing_link_id: Option<toml::Spanned<i64>>,
    team: Option<RawTeam>,
    airframe: Option<toml::Spanned<RawAirframe>>,
    #[serde(default)]
    params: BTreeMap<String, toml::Spanned<f64>>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawTeam {
    members: Option<toml::Spanned<Members>>,
    insecure: Option<toml::Spanned<bool>>,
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
    /// The roster (this UAV included).
    pub members: Members,
    pub bind: SocketAddr,
    pub peers: Vec<SocketAddr>,
    /// MAVLink 2 signing of every team frame, both ways; None only with `insecure = true`.
    pub signing: Option<LinkSigning>,
}

/// A link's MAVLink 2 signing: the key (read at start) and this end's link id.
#[derive(Debug, Clone, PartialEq)]
pub struct LinkSigning {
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
    pub tlog_limit: Limit,
    /// The log's file; stderr without one.
    pub log_file: Option<PathBuf>,
    pub log_limit: Limit,
    pub geojson: Option<PathBuf>,
    pub log_level: String,
    /// MAVLink 2 signing of every frame to and from the autopilot, when configured.
    pub autopilot_signing: Option<LinkSigning>,
    pub team: Option<Team>,
    pub airframe: Airframe,
    /// COOP_* defaults: the built-in ones with the `[params]` table applied.
    pub params: CoopParams,
}

impl DaemonConfig {
    /// The team's members: `[team] members`, or this UAV alone.
    pub fn roster(&self) -> Members {
        self.team
            .as_ref()
            .map_or(Members::one(self.system_id), |t| t.members)
    }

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
            Some(t) => {
                let members = match &t.members {
                    Some(m) if !m.get_ref().contains(system_id) => {
                        return Err(err(
                            m.span().start,
                            format!(
                                "team members {} do not include this UAV's system_id {system_id}",
                                m.get_ref()
                            ),
                        ));
                    }
                    Some(m) => *m.get_ref(),
                    None => {
                        return Err(err(
                            t.bind.span().start,
                            "[team] needs members: the team's system ids, like members = [1, 2, 3]"
                                .into(),
                        ));
                    }
                };
                let peers: Vec<SocketAddr> = t
                    .peers
                    .iter()
                    .map(|p| addr(p, "team peer"))
                    .collect::<Result<_, _>>()?;
                if peers.is_empty() && members.len() > 1 {
                    return Err(err(
                        t.bind.span().start,
                        "[team] has teammates but no peers: list their team sockets, or one \
                         broadcast or multicast address"
                            .into(),
                    ));
                }
                let signing = signing(&t.signing_key, &t.signing_link_id, "", file, &err)?;
                match (&signing, &t.insecure) {
                    (None, None) => {
                        return Err(err(
                            t.bind.span().start,
                            "the team link is signed unless said otherwise: set signing_key \
                             (`cotiming keygen team.key` makes one; every teammate uses the \
                             same), or insecure = true for an unsigned link"
                                .into(),
                        ));
                    }
                    (None, Some(i)) if !*i.get_ref() => {
                        return Err(err(
                            i.span().start,
                            "insecure = false needs a signing_key (`cotiming keygen team.key`)"
                                .into(),
                        ));
                    }
                    (Some(_), Some(i)) if *i.get_ref() => {
                        return Err(err(
                            i.span().start,
                            "insecure = true and a signing_key: choose one".into(),
                        ));
                    }
                    _ => {}
                }
                Some(Team {
                    members,
                    bind: addr(&t.bind, "team bind")?,
                    peers,
                    signing,
                })
            }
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
        let keep = match &raw.rotate_keep {
            None => ROTATE_KEEP,
            Some(k) => match u32::try_from(*k.get_ref()) {
                Ok(k) if k <= 100 => k,
                _ => return Err(err(k.span().start, "rotate_keep is 0..=100".into())),
            },
        };
        let limit = |mb: &Option<toml::Spanned<f64>>, default: f64, key: &str| match mb {
            None => Ok(Limit {
                max_bytes: (default * 1e6) as u64,
                keep,
            }),
            Some(m) if m.get_ref().is_finite() && (0.0..=1e6).contains(m.get_ref()) => Ok(Limit {
                max_bytes: (m.get_ref() * 1e6) as u64,
                keep,
            }),
            Some(m) => Err(err(
                m.span().start,
                format!("{key} is a size in MB, 0 (no limit) to 1e6"),
            )),
        };
        Ok(DaemonConfig {
            file: file.to_string(),
            system_id,
            autopilot,
            bind,
            origin,
            params_file: rel(&params_file),
            state_file: rel(&state_file),
            tlog: raw.tlog.as_deref().map(rel),
            tlog_limit: limit(&raw.tlog_max_mb, TLOG_MAX_MB, "tlog_max_mb")?,
            log_file: raw.log_file.as_deref().map(rel),
            log_limit: limit(&raw.log_max_mb, LOG_MAX_MB, "log_max_mb")?,
            geojson: raw.geojson.as_deref().map(rel),
            log_level: raw.log_level.unwrap_or_else(|| "info".into()),
            state_dir: dir.clone(),
            autopilot_signing: signing(
                &raw.autopilot_signing_key,
                &raw.autopilot_signing_link_id,
                "autopilot_",
                file,
                &err,
            )?,
            team,
            airframe,
            params,
        })
    }
}

/// A link's signing (`[team] signing_key`, or `autopilot_signing_key` with `prefix`
/// "autopilot_"): the key file read now, so that a missing, unreadable or malformed key stops
/// the daemon at start (never a silent fall back to unsigned).
fn signing(
    key: &Option<toml::Spanned<String>>,
    link_id: &Option<toml::Spanned<i64>>,
    prefix: &str,
    file: &str,
    err: &dyn Fn(usize, String) -> ConfigError,
) -> Result<Option<LinkSigning>, ConfigError> {
    let id = match link_id {
        None => 0,
        Some(id) => u8::try_from(*id.get_ref()).map_err(|_| {
            err(
                id.span().start,
                format!("{prefix}signing_link_id is 0..=255"),
            )
        })?,
    };
    let Some(path) = key else {
        if let Some(id) = link_id {
            return Err(err(
                id.span().start,
                format!("{prefix}signing_link_id without {prefix}signing_key"),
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
    Ok(Some(LinkSigning { key, link_id: id }))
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
    fn the_tlog_and_the_log_are_size_limited_by_default_and_as_configured() {
        let c = DaemonConfig::parse(GOOD, "v.toml", Some(Path::new("/x"))).unwrap();
        let default = |mb: f64| Limit {
            max_bytes: (mb * 1e6) as u64,
            keep: ROTATE_KEEP,
        };
        assert_eq!(c.tlog_limit, default(TLOG_MAX_MB));
        assert_eq!(c.log_limit, default(LOG_MAX_MB));
        assert_eq!(c.log_file, None);
        let set = GOOD.replace(
            "[params]",
            "tlog = \"a.tlog\"\ntlog_max_mb = 0.5\nlog_file = \"a.log\"\nlog_max_mb = 0\nrotate_keep = 9\n[params]",
        );
        let c = DaemonConfig::parse(&set, "v.toml", Some(Path::new("/x"))).unwrap();
        assert_eq!(
            (c.tlog_limit, c.log_limit),
            (
                Limit {
                    max_bytes: 500_000,
                    keep: 9
                },
                Limit {
                    max_bytes: 0,
                    keep: 9
                }
            )
        );
        assert_eq!(c.log_file, Some(PathBuf::from("/x/a.log")));
        for (bad, line) in [
            ("tlog_max_mb = -1", 7),
            ("log_max_mb = nan", 7),
            ("tlog_max_mb = 1e7", 7),
            ("rotate_keep = 101", 7),
            ("rotate_keep = -1", 7),
        ] {
            let text = GOOD.replace("[params]", &format!("{bad}\n[params]"));
            let e = DaemonConfig::parse(&text, "v.toml", None).unwrap_err();
            assert_eq!(e.line, line, "{bad}: {e}");
        }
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
            format!("{GOOD}[team]\nmembers = [1]\nbind = \"127.0.0.1:0\"\n{extra}")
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
            ("signing_link_id = 1\n", "without signing_key"),
        ] {
            let e = DaemonConfig::parse(&team(extra), cfg, None).unwrap_err();
            assert!(e.to_string().contains(says), "{e}");
            assert!(e.line >= 9, "points at the team table: {e}");
        }
        // Signed unless said otherwise; members and peers as the team needs them.
        for (extra, says) in [
            ("", "signed unless said otherwise"),
            ("insecure = false\n", "needs a signing_key"),
            (
                "insecure = true\nsigning_key = \"team.key\"\n",
                "choose one",
            ),
        ] {
            let e = DaemonConfig::parse(&team(extra), cfg, None).unwrap_err();
            assert!(e.to_string().contains(says), "{extra}: {e}");
            assert!(
                e.to_string().contains("keygen") || says == "choose one",
                "{e}"
            );
        }
        let c = DaemonConfig::parse(&team("insecure = true\n"), cfg, None).unwrap();
        assert!(c.team.as_ref().unwrap().signing.is_none());
        assert_eq!(c.roster(), Members::one(1));
        let t = |members: &str, peers: &str| {
            format!("{GOOD}[team]\nmembers = {members}\nbind = \"127.0.0.1:0\"\n{peers}insecure = true\n")
                .replace("[params]\nCOOP_V_MIN = 19.0\n", "")
        };
        let peers = "peers = [\"192.168.1.255:14600\"]\n";
        let c = DaemonConfig::parse(&t("\"1-100,200\"", peers), cfg, None).unwrap();
        assert_eq!(c.roster().len(), 101);
        for (members, peers, says) in [
            ("[2, 3]", peers, "do not include this UAV"),
            ("[1, 2]", "", "no peers"),
            ("[1, 251]", peers, "1-250"),
            ("\"1-x\"", peers, "not a system id"),
        ] {
            let e = DaemonConfig::parse(&t(members, peers), cfg, None).unwrap_err();
            assert!(e.to_string().contains(says), "{members}: {e}");
        }
        let e = DaemonConfig::parse(
            &format!("{GOOD}[team]\nbind = \"127.0.0.1:0\"\ninsecure = true\n"),
            cfg,
            None,
        )
        .unwrap_err();
        assert!(e.to_string().contains("needs members"), "{e}");
        std::fs::set_permissions(&key, std::fs::Permissions::from_mode(0o640)).unwrap();
        let e = DaemonConfig::parse(&team("signing_key = \"team.key\"\n"), cfg, None).unwrap_err();
        assert!(e.to_string().contains("chmod 600"), "{e}");
        assert!(
            !e.to_string().contains(&"0f".repeat(32)),
            "the key is never printed: {e}"
        );
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn an_autopilot_signing_key_is_read_at_start_and_every_problem_stops_the_daemon() {
        use std::os::unix::fs::PermissionsExt;
        let dir = std::env::temp_dir().join(format!("cotiming-cfg-apkey-{}", std::process::id()));
        let _ = std::fs::create_dir_all(&dir);
        let cfg = dir.join("uav.toml");
        let cfg = cfg.to_str().unwrap();
        let with =
            |extra: &str| GOOD.replacen("system_id = 1\n", &format!("system_id = 1\n{extra}"), 1);
        let key = dir.join("ap.key");
        std::fs::write(&key, format!("{}\n", "a5".repeat(32))).unwrap();
        std::fs::set_permissions(&key, std::fs::Permissions::from_mode(0o400)).unwrap();
        let c = DaemonConfig::parse(&with(""), cfg, None).unwrap();
        assert_eq!(c.autopilot_signing, None, "unsigned unless a key is given");
        let c = DaemonConfig::parse(
            &with("autopilot_signing_key = \"ap.key\"\nautopilot_signing_link_id = 2\n"),
            cfg,
            None,
        )
        .unwrap();
        let s = c.autopilot_signing.unwrap();
        assert_eq!((s.key, s.link_id), (Key::from_bytes([0xa5; 32]), 2));
        assert!(c.team.is_none(), "independent of the team link");
        // (the lines added, what is said, the line pointed at)
        for (extra, says, line) in [
            (
                "autopilot_signing_key = \"nope.key\"\n",
                "cannot read the signing key",
                3,
            ),
            (
                "autopilot_signing_key = \"uav.toml\"\n",
                "not 64 hex digits",
                3,
            ),
            (
                "autopilot_signing_key = \"ap.key\"\nautopilot_signing_link_id = -1\n",
                "autopilot_signing_link_id is 0..=255",
                4,
            ),
            (
                "autopilot_signing_link_id = 1\n",
                "without autopilot_signing_key",
                3,
            ),
        ] {
            if extra.contains("uav.toml") {
                std::fs::write(cfg, "x").unwrap();
                std::fs::set_permissions(cfg, std::fs::Permissions::from_mode(0o600)).unwrap();
            }
            let e = DaemonConfig::parse(&with(extra), cfg, None).unwrap_err();
            assert!(e.to_string().contains(says), "{extra}: {e}");
            assert_eq!(e.line, line, "points at the key: {e}");
        }
        let _ = std::fs::remove_dir_all(&dir);
    }
}
