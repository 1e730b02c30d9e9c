//! The tokio shell around [`Node`]: one loop that receives datagrams on the autopilot and team
//! sockets, ticks at 20 Hz and hands finished planning jobs back, and executes what the node
//! asks (send, plan on the blocking pool, write files atomically, record the tlog). No rule
//! lives here: everything decided is decided in the node, where it is tested.

pub mod aplink;
pub mod inherit;
pub mod link;
pub mod rotation;

use std::net::SocketAddr;
use std::time::{Duration, Instant};

use tokio::net::UdpSocket;
use tokio::sync::mpsc;

use crate::daemon::COMPONENT;
use crate::daemon::config::DaemonConfig;
use crate::daemon::flight::resume::Resume;
use crate::daemon::node::{Effect, FileKind, Node};
use crate::daemon::params::{self, CoopParams};
use crate::daemon::planning::{Candidates, PlanningError};
use crate::daemon::shell::aplink::{ApLink, Incoming};
use cotiming_core::time::WallTime;
use link::TlogTx;

/// How often the node's timers are looked at (wall).
const TICK: Duration = Duration::from_millis(50);
/// After a receive error (an ICMP port unreachable while a peer is down, say), that socket
/// is not read again for this long, so the loop never spins.
const RECV_PAUSE: Duration = Duration::from_millis(100);

#[derive(Debug, thiserror::Error)]
pub enum DaemonError {
    #[error("cannot bind the {what} socket {addr}: {source}")]
    Bind {
        what: &'static str,
        addr: SocketAddr,
        source: std::io::Error,
    },
    #[error("cannot open the autopilot link {endpoint}: {source}")]
    Link {
        endpoint: String,
        source: std::io::Error,
    },
    #[error("{0}")]
    Params(#[from] params::ParamError),
    #[error("cannot create the state directory {dir}: {source}")]
    StateDir { dir: String, source: std::io::Error },
    #[error(
        "a team socket was handed over (--team-socket-fd), but the configuration has no [team]"
    )]
    NoTeam,
}

type Planned = (u64, Result<Candidates, PlanningError>);

/// Runs the daemon until SIGINT/SIGTERM.
/// Runs the daemon of `cfg` until SIGTERM or Ctrl-C. `team_socket`: the team link's socket,
/// already bound by whoever started the daemon (`--team-socket-fd`), instead of binding the
/// configuration's `[team] bind`.
pub async fn run(
    cfg: DaemonConfig,
    team_socket: Option<std::net::UdpSocket>,
) -> Result<(), DaemonError> {
    tokio::fs::create_dir_all(&cfg.state_dir)
        .await
        .map_err(|source| DaemonError::StateDir {
            dir: cfg.state_dir.display().to_string(),
            source,
        })?;
    let params = load_params(&cfg).await?;
    let mut notices = Vec::new();
    let resume = match tokio::fs::read_to_string(&cfg.state_file).await {
        Ok(text) => match Resume::parse(&text) {
            Ok(r) => r,
            Err(why) => {
                // Said, and kept for a look: not resumed, and not overwritten by the next save.
                let kept = cfg.state_file.with_extension("corrupt");
                let moved = tokio::fs::rename(&cfg.state_file, &kept).await;
                let text = match moved {
                    Ok(()) => format!(
                        "state file {} is corrupt ({why}): no mission resumed; kept as {}",
                        cfg.state_file.display(),
                        kept.display()
                    ),
                    Err(e) => format!(
                        "state file {} is corrupt ({why}): no mission resumed (cannot keep it: {e})",
                        cfg.state_file.display()
                    ),
                };
                notices.push(text);
                None
            }
        },
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => None,
        Err(e) => {
            notices.push(format!(
                "cannot read the state file {}: {e}; no mission resumed",
                cfg.state_file.display()
            ));
            None
        }
    };
    let (tlog, tlog_thread) = match &cfg.tlog {
        Some(p) => {
            let (tx, thread) = link::tlog(p.clone(), cfg.tlog_limit, 16_384);
            (Some(tx), Some(thread))
        }
        None => (None, None),
    };
    let mut ap = ApLink::open(&cfg.autopilot, cfg.bind)
        .await
        .map_err(|source| DaemonError::Link {
            endpoint: cfg.autopilot.to_string(),
            source,
        })?;
    let team = match (&cfg.team, team_socket) {
        (Some(_), Some(s)) => Some(UdpSocket::from_std(s).map_err(|source| DaemonError::Bind {
            what: "inherited team link",
            addr: ([0, 0, 0, 0], 0).into(),
            source,
        })?),
        (Some(t), None) => Some(bind("team link", t.bind).await?),
        (None, Some(_)) => return Err(DaemonError::NoTeam),
        (None, None) => None,
    };
    if let (Some(t), Some(s)) = (&cfg.team, &team) {
        open_to_the_team(s, &t.peers);
    }
    // What was bound, as bound: an address given with port 0 gets one of the system's
    // choosing, which whoever started the daemon can read here.
    if let Some(a) = ap.local_addr() {
        tracing::info!("autopilot link on udp {a}");
    }
    if let Some(a) = team.as_ref().and_then(|s| s.local_addr().ok()) {
        tracing::info!("team link on udp {a}");
    }
    let mut node = Node::new(&cfg, params, resume, incarnation());
    for n in notices {
        node.notice(
            cotiming_mav::dialect::cotiming::MavSeverity::MAV_SEVERITY_ERROR,
            n,
        );
    }
    tracing::info!(
        system_id = cfg.system_id,
        autopilot = %cfg.autopilot,
        state_dir = %cfg.state_dir.display(),
        "cotiming daemon up (component {COMPONENT})"
    );
    if let Some(s) = cfg.team.as_ref().and_then(|t| t.signing.as_ref()) {
        tracing::info!(
            link_id = s.link_id,
            "team link signed (MAVLink 2): unsigned, badly signed and replayed frames are refused"
        );
    }
    let (plan_tx, mut plan_rx) = mpsc::channel::<Planned>(64);
    let started = Instant::now();
    node.set_unix_epoch(link::wall_us() as f64 * 1e-6);
    let now = || WallTime(started.elapsed().as_secs_f64());
    let mut tick = tokio::time::interval(TICK);
    tick.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Skip);
    let mut ap_buf = vec![0u8; 65_536];
    let mut team_buf = vec![0u8; 65_536];
    let mut ap_paused = Instant::now();
    let mut team_paused = Instant::now();
    let shutdown = shutdown_signal();
    tokio::pin!(shutdown);
    let mut exec = Executor {
        cfg: &cfg,
        team: team.as_ref(),
        tlog: &tlog,
        plan_tx: &plan_tx,
    };
    loop {
        let fx = tokio::select! {
            r = ap.recv(&mut ap_buf), if Instant::now() >= ap_paused => match r {
                Ok(Incoming::Datagram(from, n)) => {
                    link::record(&tlog, &ap_buf[..n]);
                    node.on_autopilot(now(), Some(from), &ap_buf[..n])
                }
                Ok(Incoming::Frames(frames)) => {
                    let mut fx = Vec::new();
                    for f in frames {
                        link::record(&tlog, &f);
                        fx.extend(node.on_autopilot(now(), None, &f));
                    }
                    fx
                }
                Ok(Incoming::Nothing) => Vec::new(),
                Err(e) => {
                    tracing::debug!("autopilot link receive error: {e}");
                    ap_paused = Instant::now() + RECV_PAUSE;
                    Vec::new()
                }
            },
            r = recv(team.as_ref(), &mut team_buf), if Instant::now() >= team_paused => match r {
                Ok((n, from)) => {
                    link::record(&tlog, &team_buf[..n]);
                    node.on_team(now(), from, &team_buf[..n])
                }
                Err(e) => {
                    tracing::debug!("team link receive error: {e}");
                    team_paused = Instant::now() + RECV_PAUSE;
                    Vec::new()
                }
            },
            Some((id, result)) = plan_rx.recv() => node.on_planned(now(), id, result),
            _ = tick.tick() => node.tick(now()),
            _ = &mut shutdown => break,
        };
        exec.run(fx, &mut ap, node.autopilot_peer()).await;
    }
    tracing::info!("shutting down");
    let fx = node.shutdown();
    exec.run(fx, &mut ap, node.autopilot_peer()).await;
    drop(tlog);
    if let Some(t) = tlog_thread {
        let done = tokio::task::spawn_blocking(move || t.finish());
        let _ = tokio::time::timeout(Duration::from_secs(2), done).await;
    }
    Ok(())
}

/// Receives on the team socket, or never when there is none.
async fn recv(sock: Option<&UdpSocket>, buf: &mut [u8]) -> std::io::Result<(usize, SocketAddr)> {
    match sock {
        Some(s) => s.recv_from(buf).await,
        None => std::future::pending().await,
    }
}

struct Executor<'a> {
    cfg: &'a DaemonConfig,
    team: Option<&'a UdpSocket>,
    tlog: &'a Option<TlogTx>,
    plan_tx: &'a mpsc::Sender<Planned>,
}

impl Executor<'_> {
    /// Executes the node's effects in order. Send errors are logged, never fatal (a peer may
    /// simply not be up yet).
    async fn run(&mut self, fx: Vec<Effect>, ap: &mut ApLink, peer: Option<SocketAddr>) {
        for e in fx {
            match e {
                Effect::Autopilot(bytes) => {
                    link::record(self.tlog, &bytes);
                    ap.send(&bytes, peer).await;
                }
                Effect::Team(addrs, bytes) => {
                    let Some(sock) = self.team else { continue };
                    link::record(self.tlog, &bytes);
                    for a in addrs {
                        if let Err(e) = sock.send_to(&bytes, a).await {
                            tracing::debug!(%a, "send to a teammate failed: {e}");
                        }
                    }
                }
                Effect::Plan(job) => {
                    let tx = self.plan_tx.clone();
                    tokio::task::spawn_blocking(move || {
                        let r = job.run();
                        let _ = tx.blocking_send((job.id, r));
                    });
                }
                Effect::Write(kind, text) => {
                    let path = match kind {
                        FileKind::Params => Some(&self.cfg.params_file),
                        FileKind::State => Some(&self.cfg.state_file),
                        FileKind::GeoJson => self.cfg.geojson.as_ref(),
                    };
                    if let Some(p) = path {
                        if let Err(e) = write_atomic(p, text).await {
                            tracing::error!("cannot write {}: {e}", p.display());
                        }
                    }
                }
            }
        }
    }
}

/// A random number for this run of the daemon (std's per-process random hash keys): it
/// tells two daemons with one system id apart on the team link.
fn incarnation() -> u32 {
    use std::hash::{BuildHasher, Hasher};
    let mut h = std::collections::hash_map::RandomState::new().build_hasher();
    h.write_u32(std::process::id());
    (h.finish() as u32).max(1)
}

/// The team socket reaches the whole team in one send where the peers say so: broadcast
/// permitted (a peer like 192.168.1.255), multicast groups among the peers joined (their
/// frames come back too; the team ignores its own).
fn open_to_the_team(s: &UdpSocket, peers: &[SocketAddr]) {
    if let Err(e) = s.set_broadcast(true) {
        tracing::warn!("team link: cannot permit broadcast: {e}");
    }
    for p in peers {
        if let std::net::IpAddr::V4(g) = p.ip()
            && g.is_multicast()
        {
            match s.join_multicast_v4(g, std::net::Ipv4Addr::UNSPECIFIED) {
                Ok(()) => tracing::info!("team link: joined multicast group {g}"),
                Err(e) => tracing::warn!("team link: cannot join multicast group {g}: {e}"),
            }
        }
    }
}

/// A UDP socket bound to `addr`.
async fn bind(what: &'static str, addr: SocketAddr) -> Result<UdpSocket, DaemonError> {
    let sock = UdpSocket::bind(addr)
        .await
        .map_err(|source| DaemonError::Bind { what, addr, source })?;
    Ok(sock)
}

async fn shutdown_signal() {
    #[cfg(unix)]
    {
        use tokio::signal::unix::{SignalKind, signal};
        match signal(SignalKind::terminate()) {
            Ok(mut term) => {
                tokio::select! {
                    _ = tokio::signal::ctrl_c() => {}
                    _ = term.recv() => {}
                }
            }
            Err(_) => {
                let _ = tokio::signal::ctrl_c().await;
            }
        }
    }
    #[cfg(not(unix))]
    {
        let _ = tokio::signal::ctrl_c().await;
    }
}

async fn load_params(cfg: &DaemonConfig) -> Result<CoopParams, DaemonError> {
    let mut p = cfg.params;
    match tokio::fs::read_to_string(&cfg.params_file).await {
        Ok(text) => p.apply_file(&text, &cfg.params_file.display().to_string())?,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => {}
        Err(e) => {
            return Err(DaemonError::Params(params::ParamError::File {
                file: cfg.params_file.display().to_string(),
                line: 1,
                msg: e.to_string(),
            }));
        }
    }
    Ok(p)
}

/// Writes `text` to `path` by a rename, so a crash never leaves half a file.
async fn write_atomic(path: &std::path::Path, text: String) -> std::io::Result<()> {
    let tmp = path.with_extension("tmp");
    tokio::fs::write(&tmp, text).await?;
    tokio::fs::rename(&tmp, path).await
}
