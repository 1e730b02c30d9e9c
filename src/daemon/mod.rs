//! The onboard daemon of one UAV (`cotiming daemon`): a MAVLink companion (component 191) of
//! its autopilot, and a member of its team.
//!
//! The logic lives in pure modules (`params`, `mission_client`, `world`, `planner`,
//! `tracker`, `pilot`); this module is the tokio shell around them, one task per concern:
//! the autopilot link (receive, heartbeat and link watch), the parameter server, the mission
//! client, telemetry, the flight task (planner and tracker/commander), the team link and the
//! tlog. Tasks talk through channels; planning runs on the blocking pool so nothing waits on it.

pub mod config;
pub mod geojson;
pub mod link;
pub mod mission_client;
pub mod params;
pub mod pilot;
pub mod planner;
pub mod tracker;
pub mod world;

use std::net::SocketAddr;
use std::sync::Arc;
use std::time::Duration;

use tokio::net::UdpSocket;
use tokio::sync::{mpsc, watch};

use crate::dialect::cotiming::*;
use crate::geodesy::{Geodetic, LocalFrame};
use crate::geom::V2;
use config::DaemonConfig;
use link::{COMPONENT, Dispatch, Inbound, Link};
use mavlink_core::Message as _;
use mission_client::{Downloader, Event};
use params::CoopParams;
use pilot::{Action, Flown, Phase, Pilot};
use planner::{Goal, Plan};
use tracker::{Measured, TrackerConfig};
use world::World;

/// ArduPlane's GUIDED custom mode.
pub const GUIDED: u32 = 15;
// Message ids the tasks subscribe to.
const HEARTBEAT: u32 = 0;
const SYSTEM_TIME: u32 = 2;
const PARAM_REQUEST_READ: u32 = 20;
const PARAM_REQUEST_LIST: u32 = 21;
const PARAM_SET: u32 = 23;
const ATTITUDE: u32 = 30;
const GLOBAL_POSITION_INT: u32 = 33;
const MISSION_CURRENT: u32 = 42;
const MISSION_COUNT: u32 = 44;
const MISSION_ACK: u32 = 47;
const MISSION_ITEM_INT: u32 = 73;
const VFR_HUD: u32 = 74;
const COMMAND_INT: u32 = 75;
const COMMAND_LONG: u32 = 76;
const COMMAND_ACK: u32 = 77;

/// A re-plan in flight starts this far ahead on the flown path (vehicle s): time to plan and
/// for the first setpoints to reach the autopilot.
const REPLAN_LEAD_S: f64 = 3.0;
/// A re-plan whose start is more than this far in the past when it is ready is dropped.
const STALE_S: f64 = 1.0;
/// After a failed re-plan in flight, try again this much later (vehicle s).
const REPLAN_RETRY_S: f64 = 5.0;
/// No autopilot heartbeat for this long: the link is lost.
const LINK_TIMEOUT: Duration = Duration::from_secs(3);

#[derive(Debug, thiserror::Error)]
pub enum DaemonError {
    #[error("cannot bind the {what} socket {addr}: {source}")]
    Bind {
        what: &'static str,
        addr: SocketAddr,
        source: std::io::Error,
    },
    #[error("{0}")]
    Params(#[from] params::ParamError),
}

/// Telemetry of the vehicle, as the flight task sees it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Telemetry {
    pub m: Measured,
    pub boot_ms: u32,
    /// Vehicle clock (unix s) minus boot time (s).
    pub clock_offset: f64,
    pub mode: Option<u32>,
}

/// The autopilot's mission and fence as last downloaded.
#[derive(Debug, Clone, PartialEq)]
pub struct Stores {
    pub mission: Vec<MISSION_ITEM_INT_DATA>,
    pub fence: Vec<MISSION_ITEM_INT_DATA>,
    pub mission_id: u32,
    pub fence_id: u32,
    pub skip_home: bool,
}

/// The mission in flight, kept in the state file to resume after a restart: the arrival time
/// it was given and the plan being flown, exactly (its path primitives), so a restarted daemon
/// tracks the same reference as if it had never stopped.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Resume {
    /// The arrival time the mission was given (unix s).
    pub goal: f64,
    pub plan_id: u16,
    pub mission_id: u32,
    pub fence_id: u32,
    pub t0: f64,
    pub ts: f64,
    pub speed: f64,
    pub turn_rate: f64,
    pub length: f64,
    pub cost: f64,
    pub piece: usize,
    /// Path primitives: start north, start east, heading, length, curvature.
    pub prims: Vec<[f64; 5]>,
    pub waypoints: Vec<[f64; 2]>,
}

impl Resume {
    fn of(goal: f64, plan_id: u16, stores: Option<&Stores>, p: &Plan) -> Resume {
        Resume {
            goal,
            plan_id,
            mission_id: stores.map_or(0, |s| s.mission_id),
            fence_id: stores.map_or(0, |s| s.fence_id),
            t0: p.t0,
            ts: p.ts,
            speed: p.speed,
            turn_rate: p.path.turn_rate(),
            length: p.length,
            cost: p.cost,
            piece: p.piece,
            prims: p
                .path
                .prims()
                .iter()
                .map(|q| [q.start.x, q.start.y, q.heading, q.length, q.curvature])
                .collect(),
            waypoints: p.waypoints.iter().map(|w| [w.x, w.y]).collect(),
        }
    }

    /// The plan again, checked (a damaged file gives an error, not a wild path).
    fn plan(&self) -> Result<Plan, crate::dts::DtsError> {
        let prims = self
            .prims
            .iter()
            .map(|q| crate::dts::Prim {
                start: V2::new(q[0], q[1]),
                heading: q[2],
                length: q[3],
                curvature: q[4],
            })
            .collect();
        let path = crate::dts::Path::from_prims(prims, self.speed, self.turn_rate)?;
        Ok(Plan {
            t0: self.t0,
            arrival: self.t0 + path.duration(),
            ts: self.ts,
            speed: self.speed,
            length: self.length,
            cost: self.cost,
            piece: self.piece,
            candidates: Vec::new(),
            waypoints: self.waypoints.iter().map(|w| V2::new(w[0], w[1])).collect(),
            path,
            off_goal: None,
        })
    }
}

/// Runs the daemon until SIGINT/SIGTERM.
pub async fn run(cfg: DaemonConfig) -> Result<(), DaemonError> {
    let cfg = Arc::new(cfg);
    let params = load_params(&cfg).await?;
    let (tlog_tx, tlog_task) = match &cfg.tlog {
        Some(p) => {
            let (tx, rx) = mpsc::channel(16_384);
            (
                Some(tx),
                Some(tokio::spawn(link::tlog_writer(p.clone(), rx))),
            )
        }
        None => (None, None),
    };
    let ap = Arc::new(bind("autopilot link", cfg.bind, cfg.system_id, tlog_tx.clone()).await?);
    let mut dispatch = Dispatch::default();
    let hb_rx = dispatch.route(&[HEARTBEAT]);
    let params_rx_in = dispatch.route(&[PARAM_REQUEST_READ, PARAM_REQUEST_LIST, PARAM_SET]);
    let mission_rx = dispatch.route(&[
        HEARTBEAT,
        MISSION_CURRENT,
        MISSION_COUNT,
        MISSION_ITEM_INT,
        MISSION_ACK,
    ]);
    let tel_rx_in = dispatch.route(&[
        HEARTBEAT,
        SYSTEM_TIME,
        ATTITUDE,
        GLOBAL_POSITION_INT,
        VFR_HUD,
    ]);
    let flight_rx = dispatch.route(&[COMMAND_INT, COMMAND_LONG, COMMAND_ACK]);
    let (params_tx, params_rx) = watch::channel(params);
    let (stores_tx, stores_rx) = watch::channel::<Option<Arc<Stores>>>(None);
    let (tel_tx, tel_rx) = watch::channel::<Option<Telemetry>>(None);
    let (link_tx, link_rx) = watch::channel(false);
    let (sync_tx, sync_rx) = watch::channel(false);

    let mut tasks = vec![
        tokio::spawn(ap.clone().receive(dispatch)),
        tokio::spawn(heartbeat_task(cfg.clone(), ap.clone(), hb_rx, link_tx)),
        tokio::spawn(params_task(
            cfg.clone(),
            ap.clone(),
            params_rx_in,
            params_tx,
        )),
        tokio::spawn(mission_task(
            cfg.clone(),
            ap.clone(),
            mission_rx,
            link_rx,
            stores_tx,
            sync_tx,
        )),
        tokio::spawn(telemetry_task(cfg.clone(), tel_rx_in, tel_tx)),
        tokio::spawn(flight_task(
            cfg.clone(),
            ap.clone(),
            flight_rx,
            params_rx,
            stores_rx,
            tel_rx,
            sync_rx,
        )),
    ];
    if let Some(team) = &cfg.team {
        let team_link =
            Arc::new(bind("team link", team.bind, cfg.system_id, tlog_tx.clone()).await?);
        // The team messages come with the team protocol; until then the link is recorded only.
        tasks.push(tokio::spawn(team_link.receive(Dispatch::default())));
    }
    drop(tlog_tx);
    drop(ap);
    tracing::info!(
        system_id = cfg.system_id,
        autopilot = %cfg.autopilot,
        "cotiming daemon up (component {COMPONENT})"
    );
    shutdown_signal().await;
    tracing::info!("shutting down");
    for t in &tasks {
        t.abort();
    }
    for t in tasks {
        let _ = t.await;
    }
    if let Some(t) = tlog_task {
        let _ = tokio::time::timeout(Duration::from_secs(2), t).await;
    }
    Ok(())
}

/// A link on a UDP socket of its own, bound to `addr`.
async fn bind(
    what: &'static str,
    addr: SocketAddr,
    sysid: u8,
    tlog: Option<link::TlogTx>,
) -> Result<Link, DaemonError> {
    let sock = UdpSocket::bind(addr)
        .await
        .map_err(|source| DaemonError::Bind { what, addr, source })?;
    Ok(Link::new(what, Arc::new(sock), sysid, tlog))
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

fn is_from_autopilot(cfg: &DaemonConfig, f: &Inbound) -> bool {
    f.frame.sysid == cfg.system_id && f.frame.compid == 1
}

fn for_me(cfg: &DaemonConfig, target: (u8, u8)) -> bool {
    target.0 == cfg.system_id && target.1 == COMPONENT
}

/// STATUSTEXT messages for `text`, split into 50-byte chunks (MAVLink 2 chunk ids when long).
pub fn statustext(severity: MavSeverity, text: &str, id: u16) -> Vec<MavMessage> {
    let bytes = text.as_bytes();
    let chunks: Vec<&[u8]> = bytes.chunks(50).collect();
    let many = chunks.len() > 1;
    chunks
        .iter()
        .enumerate()
        .map(|(i, c)| {
            let mut t = [0u8; 50];
            t[..c.len()].copy_from_slice(c);
            MavMessage::STATUSTEXT(STATUSTEXT_DATA {
                severity,
                text: t.into(),
                id: if many { id } else { 0 },
                chunk_seq: i as u8,
            })
        })
        .collect()
}

struct Texter {
    next_id: u16,
}

impl Texter {
    async fn say(&mut self, link: &Link, to: &[SocketAddr], severity: MavSeverity, text: &str) {
        match severity {
            MavSeverity::MAV_SEVERITY_EMERGENCY
            | MavSeverity::MAV_SEVERITY_ALERT
            | MavSeverity::MAV_SEVERITY_CRITICAL
            | MavSeverity::MAV_SEVERITY_ERROR => tracing::error!("{text}"),
            MavSeverity::MAV_SEVERITY_WARNING => tracing::warn!("{text}"),
            _ => tracing::info!("{text}"),
        }
        self.next_id = self.next_id.wrapping_add(1).max(1);
        for m in statustext(severity, text, self.next_id) {
            link.send(to, &m).await;
        }
    }
}

async fn heartbeat_task(
    cfg: Arc<DaemonConfig>,
    ap: Arc<Link>,
    mut rx: mpsc::Receiver<Arc<Inbound>>,
    link_up: watch::Sender<bool>,
) {
    let to = [cfg.autopilot];
    let hb = MavMessage::HEARTBEAT(HEARTBEAT_DATA {
        custom_mode: 0,
        mavtype: MavType::MAV_TYPE_ONBOARD_CONTROLLER,
        autopilot: MavAutopilot::MAV_AUTOPILOT_INVALID,
        base_mode: MavModeFlag::empty(),
        system_status: MavState::MAV_STATE_ACTIVE,
        mavlink_version: 3,
    });
    let mut tick = tokio::time::interval(Duration::from_secs(1));
    let mut last_seen: Option<tokio::time::Instant> = None;
    let mut up = false;
    loop {
        tokio::select! {
            _ = tick.tick() => {
                ap.send(&to, &hb).await;
                let alive = last_seen.is_some_and(|t| t.elapsed() < LINK_TIMEOUT);
                if up && !alive {
                    tracing::warn!("autopilot link lost (no heartbeat for {} s)", LINK_TIMEOUT.as_secs());
                    up = false;
                    let _ = link_up.send(false);
                }
            }
            r = rx.recv() => {
                let Some(f) = r else { return };
                if is_from_autopilot(&cfg, &f) && matches!(f.msg, Some(MavMessage::HEARTBEAT(_))) {
                    last_seen = Some(tokio::time::Instant::now());
                    if !up {
                        tracing::info!("autopilot link up");
                        up = true;
                        let _ = link_up.send(true);
                    }
                }
            }
        }
    }
}

fn param_value(p: &CoopParams, i: usize) -> MavMessage {
    MavMessage::PARAM_VALUE(PARAM_VALUE_DATA {
        param_value: p.values[i],
        param_count: params::SPECS.len() as u16,
        param_index: i as u16,
        param_id: params::SPECS[i].name.into(),
        param_type: MavParamType::MAV_PARAM_TYPE_REAL32,
    })
}

fn name_of(id: &mavlink_core::types::CharArray<16>) -> String {
    id.to_str().unwrap_or("").trim_end_matches('\0').to_string()
}

async fn params_task(
    cfg: Arc<DaemonConfig>,
    ap: Arc<Link>,
    mut rx: mpsc::Receiver<Arc<Inbound>>,
    out: watch::Sender<CoopParams>,
) {
    let to = [cfg.autopilot];
    let mut p = *out.borrow();
    let mut texter = Texter { next_id: 1000 };
    loop {
        let Some(f) = rx.recv().await else { return };
        let ours = |sys: u8, comp: u8, name: &str| {
            sys == cfg.system_id && (comp == COMPONENT || (comp == 0 && name.starts_with("COOP_")))
        };
        match &f.msg {
            Some(MavMessage::PARAM_REQUEST_LIST(r))
                if for_me(&cfg, (r.target_system, r.target_component)) =>
            {
                for i in 0..params::SPECS.len() {
                    ap.send(&to, &param_value(&p, i)).await;
                }
            }
            Some(MavMessage::PARAM_REQUEST_READ(r)) => {
                let name = name_of(&r.param_id);
                if !ours(r.target_system, r.target_component, &name) {
                    continue;
                }
                let i = if r.param_index >= 0 {
                    Some(r.param_index as usize).filter(|&i| i < params::SPECS.len())
                } else {
                    CoopParams::index(&name)
                };
                match i {
                    Some(i) => ap.send(&to, &param_value(&p, i)).await,
                    None if r.target_component == COMPONENT => {
                        let msg = format!("no parameter {name} (index {})", r.param_index);
                        texter
                            .say(&ap, &to, MavSeverity::MAV_SEVERITY_WARNING, &msg)
                            .await;
                    }
                    None => {}
                }
            }
            Some(MavMessage::PARAM_SET(s)) => {
                let name = name_of(&s.param_id);
                if !ours(s.target_system, s.target_component, &name) {
                    continue;
                }
                match p.set(&name, s.param_value) {
                    Ok(i) => {
                        ap.send(&to, &param_value(&p, i)).await;
                        tracing::info!("{name} = {}", s.param_value);
                        if let Err(e) = write_atomic(&cfg.params_file, p.to_file()).await {
                            let msg = format!("cannot save parameters: {e}");
                            texter
                                .say(&ap, &to, MavSeverity::MAV_SEVERITY_ERROR, &msg)
                                .await;
                        }
                        let _ = out.send(p);
                    }
                    Err(e) => {
                        if let Some(i) = CoopParams::index(&name) {
                            ap.send(&to, &param_value(&p, i)).await;
                        }
                        let msg = format!("refused: {e}");
                        texter
                            .say(&ap, &to, MavSeverity::MAV_SEVERITY_WARNING, &msg)
                            .await;
                    }
                }
            }
            _ => {}
        }
    }
}

async fn mission_task(
    cfg: Arc<DaemonConfig>,
    ap: Arc<Link>,
    mut rx: mpsc::Receiver<Arc<Inbound>>,
    mut link_up: watch::Receiver<bool>,
    out: watch::Sender<Option<Arc<Stores>>>,
    in_sync: watch::Sender<bool>,
) {
    use MavMissionType::{MAV_MISSION_TYPE_FENCE as FENCE, MAV_MISSION_TYPE_MISSION as MISSION};
    let to = [cfg.autopilot];
    let target = (cfg.system_id, 1u8);
    let started = tokio::time::Instant::now();
    let now = || started.elapsed().as_secs_f64();
    // Per kind (mission, fence): the id of the store as downloaded, the id last reported.
    let mut have: [Option<(u32, Vec<MISSION_ITEM_INT_DATA>)>; 2] = [None, None];
    let mut reported: [Option<u32>; 2] = [None, None];
    let mut active: Option<(Downloader, u32)> = None;
    let mut retry_at = [0.0f64; 2];
    let mut skip_home = true;
    let mut tick = tokio::time::interval(Duration::from_millis(50));
    tick.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Skip);
    let idx = |k: MavMissionType| usize::from(k == FENCE);
    loop {
        let mut events = Vec::new();
        tokio::select! {
            // Timeouts matter only while a download is in progress.
            _ = tick.tick(), if active.is_some() => {
                if let Some((d, _)) = &mut active {
                    events = d.on_tick(now());
                }
            }
            r = link_up.changed() => {
                if r.is_err() { return; }
                if *link_up.borrow() {
                    // After a link loss the stores may have changed unseen: download again.
                    have = [None, None];
                }
            }
            r = rx.recv() => {
                let Some(f) = r else { return };
                if !is_from_autopilot(&cfg, &f) {
                    continue;
                }
                match &f.msg {
                    Some(MavMessage::HEARTBEAT(h)) => {
                        skip_home = h.autopilot == MavAutopilot::MAV_AUTOPILOT_ARDUPILOTMEGA;
                    }
                    Some(MavMessage::MISSION_CURRENT(c)) => {
                        reported = [Some(c.mission_id), Some(c.fence_id)];
                    }
                    Some(m) => {
                        if let Some((d, _)) = &mut active {
                            let targeted = m.target_system_id() == Some(cfg.system_id)
                                && m.target_component_id() == Some(COMPONENT);
                            if targeted {
                                events = d.on_message(now(), m);
                            }
                        }
                    }
                    None => {
                        if let (Some((d, _)), Some((seq, cmd, _)), Some(t)) =
                            (&mut active, f.frame.raw_mission_item(), f.frame.raw_target())
                        {
                            if for_me(&cfg, t) {
                                events = d.on_unreadable_item(seq, cmd);
                            }
                        }
                    }
                }
            }
        }
        for e in events {
            match e {
                Event::Send(m) => ap.send(&to, &m).await,
                Event::Done(dl) => {
                    let want = active.as_ref().map_or(0, |a| a.1);
                    let id = if dl.opaque_id != 0 {
                        dl.opaque_id
                    } else {
                        want
                    };
                    tracing::info!(
                        "downloaded {:?}: {} items (id {id})",
                        dl.kind,
                        dl.items.len()
                    );
                    have[idx(dl.kind)] = Some((id, dl.items));
                    active = None;
                    if let [Some((mid, m)), Some((fid, fe))] = &have {
                        let s = Stores {
                            mission: m.clone(),
                            fence: fe.clone(),
                            mission_id: *mid,
                            fence_id: *fid,
                            skip_home,
                        };
                        out.send_if_modified(|old| {
                            if old.as_deref() == Some(&s) {
                                false
                            } else {
                                *old = Some(Arc::new(s));
                                true
                            }
                        });
                    }
                }
                Event::Failed(why) => {
                    tracing::warn!("download failed: {why}; retrying in 2 s");
                    if let Some((d, _)) = &active {
                        retry_at[idx(d.kind())] = now() + 2.0;
                    }
                    active = None;
                }
            }
        }
        let synced = active.is_none()
            && have
                .iter()
                .zip(reported)
                .all(|(h, r)| matches!((h, r), (Some((id, _)), Some(r)) if *id == r));
        in_sync.send_if_modified(|old| std::mem::replace(old, synced) != synced);
        // Start the next download needed: never downloaded, or the reported id changed.
        if active.is_none() && *link_up.borrow() {
            for kind in [MISSION, FENCE] {
                let i = idx(kind);
                let stale = match (&have[i], reported[i]) {
                    (None, Some(_)) => true,
                    (Some((id, _)), Some(r)) => *id != r,
                    _ => false,
                };
                if stale && now() >= retry_at[i] {
                    let (d, first) = Downloader::start(kind, target, now());
                    active = Some((d, reported[i].unwrap_or(0)));
                    if let Event::Send(m) = first {
                        ap.send(&to, &m).await;
                    }
                    break;
                }
            }
        }
    }
}

async fn telemetry_task(
    cfg: Arc<DaemonConfig>,
    mut rx: mpsc::Receiver<Arc<Inbound>>,
    out: watch::Sender<Option<Telemetry>>,
) {
    let frame = LocalFrame::new(cfg.origin);
    let mut offset: Option<f64> = None;
    let mut yaw = f64::NAN;
    let mut airspeed = f64::NAN;
    let mut mode = None;
    loop {
        let Some(f) = rx.recv().await else { return };
        if !is_from_autopilot(&cfg, &f) {
            continue;
        }
        match &f.msg {
            Some(MavMessage::SYSTEM_TIME(s)) => {
                let unix = if s.time_unix_usec > 0 {
                    s.time_unix_usec as f64 * 1e-6
                } else {
                    s.time_boot_ms as f64 * 1e-3
                };
                offset = Some(unix - s.time_boot_ms as f64 * 1e-3);
            }
            Some(MavMessage::ATTITUDE(a)) if a.yaw.is_finite() => yaw = a.yaw as f64,
            Some(MavMessage::VFR_HUD(v)) if v.airspeed.is_finite() => airspeed = v.airspeed as f64,
            Some(MavMessage::HEARTBEAT(h)) => mode = Some(h.custom_mode),
            Some(MavMessage::GLOBAL_POSITION_INT(g)) => {
                let Some(off) = offset else { continue };
                let Ok(geo) = Geodetic::new(
                    g.lat as f64 * 1e-7,
                    g.lon as f64 * 1e-7,
                    g.alt as f64 * 1e-3,
                ) else {
                    continue;
                };
                let [n, e, _] = frame.to_ned(&geo);
                let m = Measured {
                    t: off + g.time_boot_ms as f64 * 1e-3,
                    pos: V2::new(n, e),
                    vel: V2::new(g.vx as f64 * 0.01, g.vy as f64 * 0.01),
                    yaw,
                    airspeed,
                };
                let _ = out.send(Some(Telemetry {
                    m,
                    boot_ms: g.time_boot_ms,
                    clock_offset: off,
                    mode,
                }));
            }
            _ => {}
        }
    }
}

/// What the flight task is doing with the mission.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Mission {
    Idle,
    /// Started; the arrival time is fixed once the first plan is made.
    Active {
        goal: Option<f64>,
    },
}

struct Flight {
    cfg: Arc<DaemonConfig>,
    ap: Arc<Link>,
    to: [SocketAddr; 1],
    frame: LocalFrame,
    params: CoopParams,
    world: Option<World>,
    stores: Option<Arc<Stores>>,
    tel: Option<Telemetry>,
    mission: Mission,
    pilot: Pilot,
    plan_id: u16,
    /// Generation of the last planning request; older results are dropped.
    generation: u64,
    planning: bool,
    replan_pending: bool,
    resume: Option<Resume>,
    texter: Texter,
    last_status: f64,
    last_ack_warning: f64,
    saw_guided: bool,
    retry_at: Option<f64>,
    /// Re-plans dropped in a row for arriving after their start time.
    stale: u32,
    /// Vehicle seconds per wall second (the SITL's speedup; 1 in flight), and the last sample.
    clock_rate: f64,
    clock_sample: Option<(f64, std::time::Instant)>,
    /// Wall time the last plan took (s).
    plan_wall_s: f64,
    plan_tx: mpsc::Sender<(u64, Result<Plan, planner::PlanError>, std::time::Instant)>,
    /// The downloaded mission and fence are those the autopilot reports now.
    in_sync: watch::Receiver<bool>,
}

impl Flight {
    async fn say(&mut self, severity: MavSeverity, text: &str) {
        self.texter.say(&self.ap, &self.to, severity, text).await;
    }

    async fn send(&self, m: &MavMessage) {
        self.ap.send(&self.to, m).await;
    }

    async fn command_int(&self, command: MavCmd, frame: MavFrame, p: [f32; 4], z: f32) {
        self.send(&MavMessage::COMMAND_INT(COMMAND_INT_DATA {
            param1: p[0],
            param2: p[1],
            param3: p[2],
            param4: p[3],
            x: 0,
            y: 0,
            z,
            command,
            target_system: self.cfg.system_id,
            target_component: 1,
            frame,
            current: 0,
            autocontinue: 0,
        }))
        .await;
    }

    async fn set_guided(&self) {
        self.send(&MavMessage::COMMAND_LONG(COMMAND_LONG_DATA {
            param1: 1.0, // MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
            param2: GUIDED as f32,
            command: MavCmd::MAV_CMD_DO_SET_MODE,
            target_system: self.cfg.system_id,
            target_component: 1,
            ..Default::default()
        }))
        .await;
    }

    async fn ack(&self, to: (u8, u8), command: MavCmd, result: MavResult) {
        self.send(&MavMessage::COMMAND_ACK(COMMAND_ACK_DATA {
            command,
            result,
            progress: 0,
            result_param2: 0,
            target_system: to.0,
            target_component: to.1,
        }))
        .await;
    }

    /// The world from the stores and parameters; a problem is said, and the last good world
    /// (and plan) stays.
    async fn rebuild_world(&mut self) -> bool {
        let Some(s) = self.stores.clone() else {
            return false;
        };
        match world::build(
            &self.frame,
            &s.mission,
            &s.fence,
            s.skip_home,
            self.params.get(params::ACC_RAD),
        ) {
            Ok(w) => {
                for note in &w.ignored {
                    tracing::info!("{note}");
                }
                let changed = self.world.as_ref() != Some(&w);
                self.world = Some(w);
                changed
            }
            Err(world::WorldError::NoTarget) if s.mission.is_empty() => {
                tracing::info!("no mission on the autopilot yet");
                false
            }
            Err(e) => {
                let keep = if self.pilot.flown().is_some() {
                    "; keeping the current plan"
                } else {
                    ""
                };
                let msg = format!("mission/fence rejected: {e}{keep}");
                self.say(MavSeverity::MAV_SEVERITY_ERROR, &msg).await;
                false
            }
        }
    }

    fn request_plan(&mut self, goal: Goal) {
        let (Some(w), Some(tel)) = (self.world.clone(), self.tel) else {
            return;
        };
        if self.planning {
            self.replan_pending = true;
            return;
        }
        // In flight, re-plan from the flown path a little ahead (where a straight begins), so
        // the new plan takes over smoothly; from the measured state otherwise.
        let start = match (self.pilot.phase(), self.pilot.latest()) {
            (Phase::Flying, Some(f)) => {
                // Room for planning itself, at the vehicle's clock rate, with a margin.
                let lead = tel.m.t + REPLAN_LEAD_S + 3.0 * self.plan_wall_s * self.clock_rate;
                let min_straight = self.params.get(params::V_MAX)
                    / self.params.get(params::TURN_RATE).to_radians();
                planner::splice(&f.plan, lead, min_straight, &w.keep_out).unwrap_or(tel.m)
            }
            _ => tel.m,
        };
        self.planning = true;
        self.generation += 1;
        let generation = self.generation;
        let p = planning_params(&self.params, &self.cfg.airframe, self.pilot.wind());
        let id = self.cfg.system_id;
        let tx = self.plan_tx.clone();
        let asked = std::time::Instant::now();
        tokio::task::spawn_blocking(move || {
            let r = planner::plan(&w, &p, id, &start, goal);
            let _ = tx.blocking_send((generation, r, asked));
        });
    }

    fn goal(&self) -> Option<Goal> {
        match self.mission {
            Mission::Idle => None,
            Mission::Active { goal: Some(t) } => Some(Goal::Arrive(t)),
            Mission::Active { goal: None } => {
                let t = self.tel?.m.t;
                Some(Goal::Best {
                    earliest: t + self.params.get(params::TS_MIN),
                })
            }
        }
    }

    async fn on_command(&mut self, f: &Inbound) {
        let Some((cmd, ts, tc)) = f.frame.raw_command() else {
            return;
        };
        if !for_me(&self.cfg, (ts, tc)) {
            return;
        }
        let from = (f.frame.sysid, f.frame.compid);
        let command = match &f.msg {
            Some(MavMessage::COMMAND_LONG(c)) => c.command,
            Some(MavMessage::COMMAND_INT(c)) => c.command,
            _ => {
                let seq = self.ap.next_seq();
                let bytes = crate::mavframe::encode_unknown_command_ack(
                    self.cfg.system_id,
                    COMPONENT,
                    seq,
                    cmd,
                    MavResult::MAV_RESULT_UNSUPPORTED as u8,
                    from,
                );
                self.ap.send_bytes(&self.to, &bytes).await;
                return;
            }
        };
        if command != MavCmd::MAV_CMD_MISSION_START {
            self.ack(from, command, MavResult::MAV_RESULT_UNSUPPORTED)
                .await;
            return;
        }
        let why = if self.tel.is_none() {
            Some((
                MavResult::MAV_RESULT_TEMPORARILY_REJECTED,
                "no telemetry from the vehicle yet",
            ))
        } else if self.stores.is_none() || !*self.in_sync.borrow() {
            Some((
                MavResult::MAV_RESULT_TEMPORARILY_REJECTED,
                "mission and fence still downloading",
            ))
        } else if self.world.is_none() {
            Some((
                MavResult::MAV_RESULT_DENIED,
                "no usable mission target (see earlier errors)",
            ))
        } else {
            None
        };
        if let Some((result, text)) = why {
            self.ack(from, command, result).await;
            self.say(
                MavSeverity::MAV_SEVERITY_WARNING,
                &format!("mission start refused: {text}"),
            )
            .await;
            return;
        }
        self.ack(from, command, MavResult::MAV_RESULT_ACCEPTED)
            .await;
        self.mission = Mission::Active { goal: None };
        self.resume = None;
        if let Some(g) = self.goal() {
            self.request_plan(g);
        }
    }

    async fn on_plan(
        &mut self,
        generation: u64,
        r: Result<Plan, planner::PlanError>,
        asked: std::time::Instant,
    ) {
        self.planning = false;
        let took = asked.elapsed().as_secs_f64();
        self.plan_wall_s = 0.5 * self.plan_wall_s + 0.5 * took;
        if generation == self.generation && self.mission != Mission::Idle {
            match r {
                Ok(plan) => {
                    let now = self.tel.map_or(plan.t0, |t| t.m.t);
                    let late = now - plan.t0;
                    if self.pilot.flown().is_some() && late > STALE_S && self.stale < 3 {
                        // Spliced onto a point already passed: the aircraft is not where the
                        // plan starts. Plan again, with more lead (planning took `took`).
                        self.stale += 1;
                        let msg =
                            format!("re-plan came {late:.1} s after its start: planning again");
                        self.say(MavSeverity::MAV_SEVERITY_WARNING, &msg).await;
                        self.replan_pending = true;
                    } else {
                        self.stale = 0;
                        self.fly(plan, asked).await;
                    }
                }
                Err(e) => {
                    let keep = match self.pilot.flown() {
                        Some(f) => format!("; keeping plan {}", f.id),
                        None => String::new(),
                    };
                    let msg = format!("planning failed: {e}{keep}");
                    self.say(MavSeverity::MAV_SEVERITY_ERROR, &msg).await;
                    match self.mission {
                        // A new mission that cannot be planned is not started.
                        Mission::Active { goal: None } => self.mission = Mission::Idle,
                        // In flight (or resuming): keep trying as the aircraft moves on.
                        _ => self.retry_at = self.tel.map(|t| t.m.t + REPLAN_RETRY_S),
                    }
                }
            }
        }
        if std::mem::take(&mut self.replan_pending) {
            if let Some(g) = self.goal() {
                self.request_plan(g);
            }
        }
    }

    async fn fly(&mut self, plan: Plan, asked: std::time::Instant) {
        let Some(w) = self.world.clone() else { return };
        self.retry_at = None;
        let first = self.pilot.flown().is_none();
        self.plan_id = self.plan_id.wrapping_add(1);
        let goal = match self.mission {
            Mission::Active { goal: Some(g) } => g,
            _ => plan.arrival,
        };
        self.mission = Mission::Active { goal: Some(goal) };
        let off = plan.off_goal;
        let (arrival, speed, piece, n) =
            (plan.arrival, plan.speed, plan.piece, plan.candidates.len());
        let (t0, duration) = (plan.t0, plan.path.duration());
        if let Some(path) = &self.cfg.geojson {
            let text = geojson::plan_geojson(&self.frame, &plan, self.plan_id, &w);
            if let Err(e) = write_atomic(path, text).await {
                tracing::warn!("cannot write {}: {e}", path.display());
            }
        }
        self.pilot.fly(Flown {
            id: self.plan_id,
            plan,
            target: w.target.pos,
            radius: w.target.radius,
        });
        // GUIDED first (the autopilot refuses guided setpoints otherwise), then the altitude,
        // then the first course and speed from the latest measurement.
        if self.tel.and_then(|t| t.mode) != Some(GUIDED) {
            self.set_guided().await;
        }
        self.saw_guided = false;
        self.command_int(
            MavCmd::MAV_CMD_GUIDED_CHANGE_ALTITUDE,
            w.target.alt_frame,
            [0.0; 4],
            w.target.alt as f32,
        )
        .await;
        if let Some(tel) = self.tel {
            self.on_measurement(&tel).await;
        }
        let ms = asked.elapsed().as_secs_f64() * 1e3;
        let kind = if first { "planned" } else { "replanned" };
        let boot = arrival - self.tel.map_or(0.0, |t| t.clock_offset);
        let msg = format!(
            "{kind} {}: arrive in {:.1} s (boot {:.1} s), path {}/{n}, {speed:.1} m/s",
            self.plan_id,
            duration - (self.tel.map_or(t0, |t| t.m.t) - t0),
            boot,
            piece + 1
        );
        tracing::debug!("planning to first setpoint: {ms:.1} ms");
        self.say(MavSeverity::MAV_SEVERITY_INFO, &msg).await;
        if let Some(x) = off {
            let msg = format!(
                "cannot arrive at the mission time: best achievable is {:.1} s {}",
                x.abs(),
                if x > 0.0 { "late" } else { "early" }
            );
            self.say(MavSeverity::MAV_SEVERITY_WARNING, &msg).await;
        }
        let state = self
            .pilot
            .latest()
            .map(|f| Resume::of(goal, f.id, self.stores.as_deref(), &f.plan));
        self.save_resume(state).await;
        self.status().await;
    }

    async fn save_resume(&mut self, r: Option<Resume>) {
        let text = match r {
            Some(r) => serde_json::to_string(&r).unwrap_or_else(|_| "{}".into()),
            None => "{}".to_string(),
        };
        if let Err(e) = write_atomic(&self.cfg.state_file, text).await {
            tracing::warn!(
                "cannot write the state file {}: {e}",
                self.cfg.state_file.display()
            );
        }
    }

    async fn on_measurement(&mut self, tel: &Telemetry) {
        let wall = std::time::Instant::now();
        match self.clock_sample {
            Some((t, w)) if wall.duration_since(w).as_secs_f64() >= 0.5 => {
                let rate = (tel.m.t - t) / wall.duration_since(w).as_secs_f64();
                if rate.is_finite() && rate > 0.0 {
                    self.clock_rate = 0.5 * self.clock_rate + 0.5 * rate;
                }
                self.clock_sample = Some((tel.m.t, wall));
            }
            None => self.clock_sample = Some((tel.m.t, wall)),
            _ => {}
        }
        let actions = self.pilot.on_measurement(&tel.m);
        if tel.mode == Some(GUIDED) {
            self.saw_guided = true;
        } else if self.saw_guided && self.pilot.phase() == Phase::Flying && tel.mode.is_some() {
            // Someone else took the vehicle out of GUIDED: stand back until told again.
            let msg = format!(
                "mode changed to {:?} by someone else: mission paused",
                tel.mode
            );
            self.say(MavSeverity::MAV_SEVERITY_WARNING, &msg).await;
            self.pilot.stop();
            self.mission = Mission::Idle;
            self.status().await;
            return;
        }
        for a in actions {
            match a {
                Action::Setpoint(sp) => {
                    let accel = 9.81 * self.cfg.airframe.roll_limit.tan();
                    self.command_int(
                        MavCmd::MAV_CMD_GUIDED_CHANGE_HEADING,
                        MavFrame::MAV_FRAME_GLOBAL,
                        [
                            0.0,
                            (sp.course.to_degrees() as f32).rem_euclid(360.0) % 360.0,
                            accel as f32,
                            0.0,
                        ],
                        0.0,
                    )
                    .await;
                    self.command_int(
                        MavCmd::MAV_CMD_GUIDED_CHANGE_SPEED,
                        MavFrame::MAV_FRAME_GLOBAL,
                        [0.0, sp.airspeed as f32, 0.0, 0.0],
                        0.0,
                    )
                    .await;
                }
                Action::Arrived(pilot::Arrival { at, miss, error }) => {
                    let msg = format!(
                        "arrived: {error:+.2} s from the plan, {miss:.1} m from the target (boot {:.2} s)",
                        at - tel.clock_offset
                    );
                    self.say(MavSeverity::MAV_SEVERITY_NOTICE, &msg).await;
                    self.mission = Mission::Idle;
                    self.save_resume(None).await;
                    self.status().await;
                }
                Action::Missed { closest } => {
                    let msg = format!("missed the target: closest {closest:.0} m");
                    self.say(MavSeverity::MAV_SEVERITY_ERROR, &msg).await;
                    self.mission = Mission::Idle;
                    self.save_resume(None).await;
                    self.status().await;
                }
            }
        }
        if self.retry_at.is_some_and(|t| tel.m.t >= t) {
            self.retry_at = None;
            if let Some(g) = self.goal() {
                self.request_plan(g);
            }
        }
        if tel.m.t - self.last_status >= 1.0 {
            self.status().await;
        }
    }

    async fn on_ack(&mut self, a: &COMMAND_ACK_DATA) {
        if a.result == MavResult::MAV_RESULT_ACCEPTED {
            return;
        }
        let now = self.tel.map_or(0.0, |t| t.m.t);
        let guided_cmd = matches!(
            a.command,
            MavCmd::MAV_CMD_GUIDED_CHANGE_HEADING
                | MavCmd::MAV_CMD_GUIDED_CHANGE_SPEED
                | MavCmd::MAV_CMD_GUIDED_CHANGE_ALTITUDE
        );
        if now - self.last_ack_warning >= 5.0 {
            self.last_ack_warning = now;
            let msg = format!("autopilot answered {:?} with {:?}", a.command, a.result);
            self.say(MavSeverity::MAV_SEVERITY_WARNING, &msg).await;
        }
        if guided_cmd
            && a.result == MavResult::MAV_RESULT_FAILED
            && self.pilot.phase() == Phase::Flying
            && !self.saw_guided
        {
            self.set_guided().await;
        }
    }

    async fn status(&mut self) {
        let Some(tel) = self.tel else { return };
        self.last_status = tel.m.t;
        let us = |t: f64| if t > 0.0 { (t * 1e6).round() as u64 } else { 0 };
        let state = match (self.mission, self.pilot.phase()) {
            (Mission::Active { .. }, Phase::Idle) => CoopState::COOP_STATE_PLANNING,
            (_, Phase::Flying) if self.mission != Mission::Idle => CoopState::COOP_STATE_FLYING,
            (_, Phase::Arrived(_)) => CoopState::COOP_STATE_ARRIVED,
            (_, Phase::Missed { .. }) => CoopState::COOP_STATE_MISSED,
            (Mission::Idle, Phase::Flying) => CoopState::COOP_STATE_PAUSED,
            _ => CoopState::COOP_STATE_IDLE,
        };
        let sp = self.pilot.last_setpoint();
        let mut m = COOP_STATUS_DATA {
            time_boot_ms: tel.boot_ms,
            state,
            along_track_error: sp.map_or(f32::NAN, |s| s.along as f32),
            cross_track_error: sp.map_or(f32::NAN, |s| s.cross as f32),
            arrival_error: match self.pilot.phase() {
                Phase::Arrived(a) => a.error as f32,
                _ => f32::NAN,
            },
            ..Default::default()
        };
        if let Some(f) = self.pilot.latest() {
            let p = &f.plan;
            m.t0_unix_usec = us(p.t0);
            m.arrival_unix_usec = us(p.arrival);
            m.ts_unix_usec = us(p.ts);
            m.arrival_boot_ms = ((p.arrival - tel.clock_offset) * 1e3).round().max(0.0) as u32;
            m.speed = p.speed as f32;
            m.length = p.length as f32;
            m.cost = p.cost as f32;
            m.plan_id = f.id;
            m.path_index = p.piece as u8;
            m.candidates = p.candidates.len() as u8;
        }
        self.send(&MavMessage::COOP_STATUS(m)).await;
    }
}

/// Airspeed kept in hand beyond the wind when narrowing the planning speeds (m/s).
const WIND_MARGIN: f64 = 1.0;

/// The parameters a plan is made with: the ground speeds narrowed, when the wind would need
/// airspeeds outside the autopilot's limits to fly them, by the wind estimate and a margin (a
/// plan the aircraft cannot fly in this wind would be a lie). When that leaves no speeds, the
/// parameters are used as set.
fn planning_params(p: &CoopParams, af: &config::Airframe, wind: V2) -> CoopParams {
    let w = wind.norm();
    if !w.is_finite() {
        return *p;
    }
    let lo = p.get(params::V_MIN).max(af.airspeed_min + w + WIND_MARGIN);
    let hi = p.get(params::V_MAX).min(af.airspeed_max - w - WIND_MARGIN);
    let mut q = *p;
    if lo <= hi {
        q.values[params::V_MIN] = lo as f32;
        q.values[params::V_MAX] = hi as f32;
    }
    q
}

async fn read_resume(path: &std::path::Path) -> Option<Resume> {
    let text = tokio::fs::read_to_string(path).await.ok()?;
    serde_json::from_str(&text).ok()
}

async fn flight_task(
    cfg: Arc<DaemonConfig>,
    ap: Arc<Link>,
    mut rx: mpsc::Receiver<Arc<Inbound>>,
    mut params_rx: watch::Receiver<CoopParams>,
    mut stores_rx: watch::Receiver<Option<Arc<Stores>>>,
    mut tel_rx: watch::Receiver<Option<Telemetry>>,
    in_sync: watch::Receiver<bool>,
) {
    let (plan_tx, mut plan_rx) = mpsc::channel(4);
    let tcfg = TrackerConfig {
        airspeed_min: cfg.airframe.airspeed_min,
        airspeed_max: cfg.airframe.airspeed_max,
        ..TrackerConfig::default()
    };
    let resume = read_resume(&cfg.state_file).await;
    if let Some(r) = &resume {
        tracing::info!(
            "state file: a mission was in flight (plan {}); resuming once the vehicle is heard",
            r.plan_id
        );
    }
    let mut fl = Flight {
        to: [cfg.autopilot],
        frame: LocalFrame::new(cfg.origin),
        params: *params_rx.borrow(),
        cfg,
        ap,
        world: None,
        stores: None,
        tel: None,
        mission: Mission::Idle,
        pilot: Pilot::new(tcfg),
        plan_id: resume.as_ref().map_or(0, |r| r.plan_id),
        generation: 0,
        planning: false,
        replan_pending: false,
        resume,
        texter: Texter { next_id: 1 },
        last_status: f64::NEG_INFINITY,
        last_ack_warning: f64::NEG_INFINITY,
        saw_guided: false,
        retry_at: None,
        stale: 0,
        clock_rate: 1.0,
        clock_sample: None,
        plan_wall_s: 0.01,
        plan_tx,
        in_sync,
    };
    loop {
        tokio::select! {
            r = rx.recv() => {
                let Some(f) = r else { return };
                match &f.msg {
                    Some(MavMessage::COMMAND_ACK(a))
                        if is_from_autopilot(&fl.cfg, &f) && for_me(&fl.cfg, (a.target_system, a.target_component)) =>
                    {
                        fl.on_ack(a).await;
                    }
                    _ if f.frame.raw_command().is_some() => fl.on_command(&f).await,
                    _ => {}
                }
            }
            Some((g, r, asked)) = plan_rx.recv() => fl.on_plan(g, r, asked).await,
            r = tel_rx.changed() => {
                if r.is_err() { return; }
                let tel = *tel_rx.borrow_and_update();
                fl.tel = tel;
                if let Some(t) = tel {
                    fl.on_measurement(&t).await;
                }
                fl.try_resume().await;
            }
            r = stores_rx.changed() => {
                if r.is_err() { return; }
                fl.stores = stores_rx.borrow_and_update().clone();
                let changed = fl.rebuild_world().await;
                if changed && fl.pilot.flown().is_some() && fl.mission != Mission::Idle {
                    fl.say(MavSeverity::MAV_SEVERITY_INFO, "mission or fence changed: replanning").await;
                    if let Some(g) = fl.goal() { fl.request_plan(g); }
                }
                fl.try_resume().await;
            }
            r = params_rx.changed() => {
                if r.is_err() { return; }
                fl.params = *params_rx.borrow_and_update();
                fl.rebuild_world().await;
                if fl.pilot.flown().is_some() && fl.mission != Mission::Idle {
                    if let Some(g) = fl.goal() { fl.request_plan(g); }
                }
            }
        }
    }
}

impl Flight {
    /// After a restart with a mission in flight: once world and telemetry are back, fly the
    /// stored plan on (re-planned onto it if the mission or fence changed meanwhile), or re-plan
    /// to the stored arrival time if the plan cannot be read back.
    async fn try_resume(&mut self) {
        let Some(r) = self.resume.clone() else { return };
        let (Some(w), Some(stores)) = (self.world.clone(), self.stores.clone()) else {
            return;
        };
        if self.tel.is_none() || !*self.in_sync.borrow() {
            return;
        }
        self.resume = None;
        self.mission = Mission::Active { goal: Some(r.goal) };
        match r.plan() {
            Ok(plan) => {
                let msg = format!("resuming plan {} after a restart", r.plan_id);
                self.say(MavSeverity::MAV_SEVERITY_NOTICE, &msg).await;
                self.pilot.fly(Flown {
                    id: r.plan_id,
                    plan,
                    target: w.target.pos,
                    radius: w.target.radius,
                });
                self.set_guided().await;
                self.command_int(
                    MavCmd::MAV_CMD_GUIDED_CHANGE_ALTITUDE,
                    w.target.alt_frame,
                    [0.0; 4],
                    w.target.alt as f32,
                )
                .await;
                if stores.mission_id != r.mission_id || stores.fence_id != r.fence_id {
                    self.say(
                        MavSeverity::MAV_SEVERITY_INFO,
                        "mission or fence changed meanwhile: replanning",
                    )
                    .await;
                    self.request_plan(Goal::Arrive(r.goal));
                }
                self.status().await;
            }
            Err(e) => {
                let msg =
                    format!("resuming after a restart: stored plan unusable ({e}); replanning");
                self.say(MavSeverity::MAV_SEVERITY_WARNING, &msg).await;
                self.request_plan(Goal::Arrive(r.goal));
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn a_plan() -> Plan {
        let w = world::tests::world();
        let m = Measured {
            t: 1.8e9,
            pos: V2::zeros(),
            vel: V2::new(25.0, 0.0),
            yaw: 0.0,
            airspeed: 25.0,
        };
        match planner::plan(
            &w,
            &CoopParams::default(),
            1,
            &m,
            Goal::Best { earliest: 0.0 },
        ) {
            Ok(p) => p,
            Err(e) => panic!("{e}"),
        }
    }

    /// The state file gives back the very path that was flown (JSON keeps f64 exactly), and a
    /// damaged one is an error, not a path.
    #[test]
    fn the_resume_state_round_trips_and_refuses_damage() {
        let p = a_plan();
        let r = Resume::of(p.arrival, 3, None, &p);
        let text = serde_json::to_string(&r).unwrap();
        let back: Resume = serde_json::from_str(&text).unwrap();
        assert_eq!(back, r);
        let q = back.plan().unwrap();
        assert_eq!(q.arrival, p.arrival);
        for k in 0..50 {
            let t = p.path.duration() * k as f64 / 49.0;
            assert_eq!(q.path.sample(t).pos, p.path.sample(t).pos);
        }
        let mut bad = r.clone();
        bad.prims[1][0] += 5.0; // no longer joins
        assert!(bad.plan().is_err());
        let mut bad = r.clone();
        bad.prims[0][4] = 1.0; // a 1 m radius turn
        assert!(bad.plan().is_err());
        let mut bad = r;
        bad.speed = f64::NAN;
        assert!(bad.plan().is_err());
    }

    #[test]
    fn long_statustext_is_chunked() {
        let text = "x".repeat(120);
        let m = statustext(MavSeverity::MAV_SEVERITY_INFO, &text, 7);
        assert_eq!(m.len(), 3);
        for (i, msg) in m.iter().enumerate() {
            match msg {
                MavMessage::STATUSTEXT(s) => {
                    assert_eq!((s.id, s.chunk_seq as usize), (7, i));
                }
                _ => panic!(),
            }
        }
        assert_eq!(
            statustext(MavSeverity::MAV_SEVERITY_INFO, "short", 7).len(),
            1
        );
    }
}

#[cfg(test)]
mod wind_tests {
    use super::*;

    #[test]
    fn planning_speeds_leave_room_for_the_wind() {
        let af = config::Airframe {
            airspeed_min: 15.0,
            airspeed_max: 35.0,
            roll_limit: 0.5,
        };
        let p = CoopParams::default(); // 20..28 m/s
        let calm = planning_params(&p, &af, V2::zeros());
        assert_eq!(calm, p);
        let windy = planning_params(&p, &af, V2::new(3.0, 4.0)); // 5 m/s
        assert_eq!(windy.get(params::V_MIN), 21.0);
        assert_eq!(windy.get(params::V_MAX), 28.0);
        let gale = planning_params(&p, &af, V2::new(0.0, 15.0)); // nothing left: as set
        assert_eq!(gale, p);
    }
}
