//! The demo's shell: it starts the simulator and one daemon per UAV as real processes on
//! loopback UDP, runs the ground station ([`super::ground::Ground`]) and the team-link monitor
//! over real sockets, records every link it holds as a .tlog, shows progress, stops every
//! process at the end or on Ctrl-C (and checks that none is left), and writes the report.
//! No rule lives here: the ground station decides, this only executes its effects.

use std::os::unix::process::CommandExt;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::Arc;
use std::time::{Duration, Instant};

use indicatif::{MultiProgress, ProgressBar, ProgressDrawTarget, ProgressStyle};
use tokio::net::UdpSocket;
use tokio::sync::mpsc;

use super::ground::{Effect, Ground, Phase};
use super::report::{self, MissionReport};
use super::teamlink::TeamLink;
use super::{Prepared, Wind};
use crate::daemon::shell::link::{self, TlogThread, TlogTx};
use crate::daemon::shell::rotation::Limit;
use cotiming_mav::frame;

/// The ground station's MAVLink identity (a GCS: system 255, MAV_COMP_ID_MISSIONPLANNER).
const GCS: (u8, u8) = (255, 190);

#[derive(Debug, Clone)]
pub struct Options {
    pub missions: Vec<(&'static str, &'static str)>,
    pub speedup: f64,
    pub wind: Wind,
    pub out: PathBuf,
}

#[derive(Debug, thiserror::Error)]
pub enum DemoError {
    /// Something the user can fix (a binary not built, a directory not writable).
    #[error("{0}")]
    Setup(String),
    #[error("interrupted (Ctrl-C); every process the demo started is stopped")]
    Interrupted,
}

fn setup<E: std::fmt::Display>(what: String) -> impl FnOnce(E) -> DemoError {
    move |e| DemoError::Setup(format!("{what}: {e}"))
}

/// The descriptor a daemon finds its team socket at (`--team-socket-fd`).
const TEAM_SOCKET_FD: i32 = 3;

/// The processes of one run; stopped (SIGTERM, then SIGKILL after 3 s) when dropped.
struct Procs {
    children: Vec<(String, Child)>,
    /// Each one's log, for what it said when it stopped early.
    logs: Vec<PathBuf>,
}

impl Procs {
    /// Starts `cmd` with `sock` (bound by the demo, held open until the child has it) as its
    /// descriptor [`TEAM_SOCKET_FD`]: the port is the demo's from binding to the daemon's
    /// first datagram, so no other program can take it in between.
    fn spawn_with_socket(
        &mut self,
        name: &str,
        cmd: &mut Command,
        log: &Path,
        sock: &std::net::UdpSocket,
    ) -> Result<(), DemoError> {
        use std::os::fd::AsRawFd;
        let fd = sock.as_raw_fd();
        cmd.arg("--team-socket-fd").arg(TEAM_SOCKET_FD.to_string());
        // SAFETY: between fork and exec only dup2 and fcntl run, both async-signal-safe. The
        // copy at TEAM_SOCKET_FD has no close-on-exec flag (dup2 clears it; fcntl when the
        // socket already sits there), so it is the one descriptor the daemon inherits
        // besides stdio.
        unsafe {
            cmd.pre_exec(move || {
                let ok = if fd == TEAM_SOCKET_FD {
                    libc::fcntl(fd, libc::F_SETFD, 0) >= 0
                } else {
                    libc::dup2(fd, TEAM_SOCKET_FD) >= 0
                };
                if ok {
                    Ok(())
                } else {
                    Err(std::io::Error::last_os_error())
                }
            });
        }
        self.spawn(name, cmd, log)
    }

    fn spawn(&mut self, name: &str, cmd: &mut Command, log: &Path) -> Result<(), DemoError> {
        let file =
            std::fs::File::create(log).map_err(setup(format!("creating {}", log.display())))?;
        let child = cmd
            .stdin(Stdio::null())
            .stdout(Stdio::null())
            .stderr(file)
            // Their own process group: Ctrl-C reaches the demo, which stops them in order.
            .process_group(0)
            .spawn()
            .map_err(setup(format!("starting {name} ({:?})", cmd.get_program())))?;
        self.children.push((name.to_string(), child));
        self.logs.push(log.to_path_buf());
        Ok(())
    }

    /// The first process that has exited on its own, with its status and the last lines of
    /// its log (why it stopped, as it said).
    fn exited_saying(&mut self) -> Option<String> {
        let k = self
            .children
            .iter_mut()
            .position(|(_, c)| c.try_wait().ok().flatten().is_some())?;
        let status = self.exited()?;
        let text = std::fs::read_to_string(&self.logs[k]).unwrap_or_default();
        let lines: Vec<&str> = text.lines().rev().take(3).collect();
        let tail: Vec<&str> = lines.into_iter().rev().collect();
        Some(if tail.is_empty() {
            status
        } else {
            format!("{status}: {}", tail.join(" / "))
        })
    }

    /// The first process that has exited on its own, with its status.
    fn exited(&mut self) -> Option<String> {
        self.children.iter_mut().find_map(|(n, c)| {
            c.try_wait()
                .ok()
                .flatten()
                .map(|s| format!("{n} exited ({s})"))
        })
    }

    /// Stops every process; what had to be killed or could not be stopped, said.
    fn stop(&mut self) -> Vec<String> {
        let mut said = Vec::new();
        for (_, c) in &mut self.children {
            if matches!(c.try_wait(), Ok(None))
                && let Ok(pid) = i32::try_from(c.id())
            {
                // SIGTERM: the daemons flush their tlogs and files, the simulator stops.
                unsafe { libc::kill(pid, libc::SIGTERM) };
            }
        }
        let deadline = Instant::now() + Duration::from_secs(3);
        for (n, c) in &mut self.children {
            loop {
                match c.try_wait() {
                    Ok(Some(_)) => break,
                    Ok(None) if Instant::now() < deadline => {
                        std::thread::sleep(Duration::from_millis(20))
                    }
                    _ => {
                        said.push(format!("{n} did not stop on SIGTERM: killed"));
                        let _ = c.kill();
                        let _ = c.wait();
                        break;
                    }
                }
            }
        }
        for (n, c) in &mut self.children {
            if !matches!(c.try_wait(), Ok(Some(_))) {
                said.push(format!("{n} (pid {}) is still running", c.id()));
            }
        }
        self.children.clear();
        said
    }
}

impl Drop for Procs {
    fn drop(&mut self) {
        for w in self.stop() {
            eprintln!("warning: {w}");
        }
    }
}

/// `cotiming-sitl`: `$COTIMING_SITL`, else next to this binary. When it is not built and the
/// demo runs under cargo (`cargo run -- demo`, which builds only `cotiming`), it is built the
/// same way, once, and said.
fn find_sitl() -> Result<PathBuf, DemoError> {
    if let Some(p) = std::env::var_os("COTIMING_SITL") {
        return Ok(PathBuf::from(p));
    }
    let exe = std::env::current_exe().map_err(setup("finding this binary".into()))?;
    let dir = exe.parent().unwrap_or(Path::new("."));
    let sitl = dir.join("cotiming-sitl");
    if sitl.exists() {
        return Ok(sitl);
    }
    let Some(cargo) = std::env::var_os("CARGO") else {
        return Err(DemoError::Setup(format!(
            "{} is not built: build it with `cargo build --release -p cotiming-sitl`, or set COTIMING_SITL",
            sitl.display()
        )));
    };
    eprintln!(
        "cotiming-sitl is not built next to {}: building it (cargo build -p cotiming-sitl) ...",
        exe.display()
    );
    let mut cmd = Command::new(cargo);
    cmd.args([
        "build",
        "--locked",
        "-p",
        "cotiming-sitl",
        "--manifest-path",
    ])
    .arg(concat!(env!("CARGO_MANIFEST_DIR"), "/Cargo.toml"));
    if dir.file_name().is_some_and(|n| n == "release") {
        cmd.arg("--release");
    }
    let ok = cmd
        .status()
        .map_err(setup("running cargo".into()))?
        .success();
    if ok && sitl.exists() {
        Ok(sitl)
    } else {
        Err(DemoError::Setup(format!(
            "building cotiming-sitl failed; {} is missing",
            sitl.display()
        )))
    }
}

/// How long the simulator may take to bind its endpoints and say where they are.
const SITL_START: Duration = Duration::from_secs(20);

/// `n` team sockets on loopback, bound here at ports the system chooses and held: each is
/// handed to its daemon, so no port is chosen and released for another program to take.
fn team_sockets(n: usize) -> Result<Vec<std::net::UdpSocket>, DemoError> {
    (0..n)
        .map(|_| std::net::UdpSocket::bind("127.0.0.1:0"))
        .collect::<Result<_, _>>()
        .map_err(setup("binding the team sockets".into()))
}

/// The simulator's vehicle ports from its `--ports-file`, once it has written it: each
/// vehicle bound a port of the system's choosing (`--base-port 0`). The simulator exiting
/// first, or not answering in [`SITL_START`], means the run cannot start.
fn sitl_ports(path: &Path, n: usize, procs: &mut Procs) -> Result<Vec<u16>, DemoError> {
    #[derive(serde::Deserialize)]
    struct Ports {
        vehicles: Vec<Vehicle>,
    }
    #[derive(serde::Deserialize)]
    struct Vehicle {
        system_id: u8,
        udp: std::net::SocketAddr,
    }
    let until = Instant::now() + SITL_START;
    loop {
        if let Some(w) = procs.exited_saying() {
            return Err(DemoError::Setup(format!("could not start: {w}")));
        }
        if let Ok(text) = std::fs::read_to_string(path) {
            let ports: Ports = serde_json::from_str(&text).map_err(setup(format!(
                "cotiming-sitl's ports file {}",
                path.display()
            )))?;
            return (1..=n)
                .map(|i| {
                    ports
                        .vehicles
                        .iter()
                        .find(|v| usize::from(v.system_id) == i)
                        .map(|v| v.udp.port())
                        .ok_or_else(|| {
                            DemoError::Setup(format!("cotiming-sitl has no vehicle {i}"))
                        })
                })
                .collect();
        }
        if Instant::now() > until {
            return Err(DemoError::Setup(format!(
                "could not start: cotiming-sitl did not bind its endpoints in {} s",
                SITL_START.as_secs()
            )));
        }
        std::thread::sleep(Duration::from_millis(20));
    }
}

/// A tlog of the demo's own (without a size limit: a demo is minutes long), its writer kept
/// in `threads` to be waited for at the end.
fn tlog(path: PathBuf, threads: &mut Vec<TlogThread>) -> TlogTx {
    let (tx, thread) = link::tlog(path, Limit::NONE, 65_536);
    threads.push(thread);
    tx
}

/// Every mission of `opts`, one after the other; the reports, written to `opts.out`.
pub fn run(opts: &Options) -> Result<Vec<MissionReport>, DemoError> {
    std::fs::create_dir_all(&opts.out)
        .map_err(setup(format!("creating {}", opts.out.display())))?;
    let sitl = find_sitl()?;
    let exe = std::env::current_exe().map_err(setup("finding this binary".into()))?;
    let rt = tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()
        .map_err(setup("starting the runtime".into()))?;
    let mut done = Vec::new();
    for &(name, text) in &opts.missions {
        let p = super::prepare(name, text).map_err(|e| DemoError::Setup(e.to_string()))?;
        let built = rt.block_on(fly(opts, &sitl, &exe, &p))?;
        done.push(built);
    }
    let header = format!(
        "<p>Flown by <code>cotiming demo</code> ({} {}): one <code>cotiming-sitl</code> with three vehicles at speedup {}, wind {}, and one <code>cotiming daemon</code> per UAV, driven over MAVLink by the demo as their ground station. Times are seconds after the team's coordination variable Ts; <em>achieved</em> is the closest approach to the target in the telemetry. Tlogs, GeoJSON and the data (<a href=\"report.json\">report.json</a>) are beside this page.</p>",
        env!("CARGO_PKG_NAME"),
        env!("CARGO_PKG_VERSION"),
        opts.speedup,
        opts.wind.as_str()
    );
    let pages: Vec<(MissionReport, Vec<(&'static str, String)>)> = done
        .iter()
        .map(|b| (b.report.clone(), b.figures.clone()))
        .collect();
    let html = report::html(&pages, &header);
    let reports: Vec<MissionReport> = done.into_iter().map(|b| b.report).collect();
    let json = serde_json::json!({
        "speedup": opts.speedup,
        "wind": opts.wind.as_str(),
        "arrival_tolerance_s": report::ARRIVAL_TOLERANCE_S,
        "missions": reports,
    });
    write(&opts.out.join("report.html"), &html)?;
    write(
        &opts.out.join("report.json"),
        &serde_json::to_string_pretty(&json).unwrap_or_default(),
    )?;
    Ok(reports)
}

fn write(path: &Path, text: &str) -> Result<(), DemoError> {
    std::fs::write(path, text).map_err(setup(format!("writing {}", path.display())))
}

/// One mission, start to report.
async fn fly(
    opts: &Options,
    sitl: &Path,
    exe: &Path,
    p: &Prepared,
) -> Result<report::Built, DemoError> {
    let dir = opts.out.join(p.name);
    if dir.exists() {
        std::fs::remove_dir_all(&dir).map_err(setup(format!("clearing {}", dir.display())))?;
    }
    std::fs::create_dir_all(&dir).map_err(setup(format!("creating {}", dir.display())))?;
    let n = p.setups.len();
    let team = team_sockets(n)?;
    let team_ports: Vec<u16> = team
        .iter()
        .map(|s| s.local_addr().map(|a| a.port()))
        .collect::<Result<_, _>>()
        .map_err(setup("the team sockets".into()))?;
    let monitor = UdpSocket::bind("127.0.0.1:0")
        .await
        .map_err(setup("binding the team monitor".into()))?;
    let monitor_port = monitor
        .local_addr()
        .map_err(setup("the team monitor".into()))?
        .port();

    let mut procs = Procs {
        children: Vec::new(),
        logs: Vec::new(),
    };
    let sitl_cfg = dir.join("sitl.toml");
    write(&sitl_cfg, super::SITL_TOML)?;
    let ports_file = dir.join("sitl-ports.json");
    let mut cmd = Command::new(sitl);
    cmd.arg("--config")
        .arg(&sitl_cfg)
        .args(["--base-port", "0", "--ports-file"])
        .arg(&ports_file)
        .args(["--speedup", &opts.speedup.to_string()])
        .args(opts.wind.sitl_args());
    procs.spawn("cotiming-sitl", &mut cmd, &dir.join("sitl.log"))?;
    let vehicle_ports = sitl_ports(&ports_file, n, &mut procs)?;
    // The team link is signed: a key of this run's own, in its directory.
    let key = dir.join("team.key");
    crate::keygen::keygen(&key).map_err(|e| DemoError::Setup(e.to_string()))?;
    let key = std::path::absolute(&key).map_err(setup(format!("locating {}", key.display())))?;
    for (s, sock) in p.setups.iter().zip(&team) {
        let i = s.sysid;
        let state = dir.join(format!("uav{i}"));
        std::fs::create_dir_all(&state).map_err(setup(format!("creating {}", state.display())))?;
        let ap_port = vehicle_ports[usize::from(i) - 1];
        let cfg = super::daemon_config(i, ap_port, &team_ports, monitor_port, &key)
            .map_err(|e| DemoError::Setup(e.to_string()))?;
        let cfg_file = state.join(format!("uav{i}.toml"));
        write(&cfg_file, &cfg)?;
        let mut cmd = Command::new(exe);
        cmd.arg("daemon")
            .arg("--config")
            .arg(&cfg_file)
            .arg("--state-dir")
            .arg(&state);
        procs.spawn_with_socket(
            &format!("daemon {i}"),
            &mut cmd,
            &state.join(format!("uav{i}.log")),
            sock,
        )?;
    }
    // The daemons hold their copies: the demo's go.
    drop(team);
    let base = vehicle_ports[0];
    eprintln!(
        "\n== {}: cotiming-sitl (vehicles on udp 127.0.0.1:{}), 3 daemons; files in {}",
        p.name,
        vehicle_ports
            .iter()
            .map(u16::to_string)
            .collect::<Vec<_>>()
            .join(", "),
        dir.display()
    );
    eprintln!(
        "   watch live: mavproxy.py --master=udpout:127.0.0.1:{base} --source-system=250 (UAV 1: system 1, autopilot component 1, daemon 191; UAV i at the i-th port above); QGroundControl: a UDP comm link to server 127.0.0.1:{base}. At speedup {} a mission lasts seconds: --speedup 1 flies it in real time.",
        opts.speedup
    );

    // Receive tasks: every socket's datagrams into one queue (index n is the team monitor).
    let (tx, mut rx) = mpsc::channel::<(usize, Vec<u8>)>(4096);
    let mut socks = Vec::new();
    let mut tlogs = Vec::new();
    let mut writers = Vec::new();
    for (k, &port) in vehicle_ports.iter().enumerate() {
        let s = UdpSocket::bind("127.0.0.1:0")
            .await
            .map_err(setup("binding a GCS socket".into()))?;
        s.connect(("127.0.0.1", port))
            .await
            .map_err(setup("connecting a GCS socket".into()))?;
        let s = Arc::new(s);
        socks.push(s.clone());
        tlogs.push(Some(tlog(
            dir.join(format!("gcs-uav{}.tlog", k + 1)),
            &mut writers,
        )));
        let tx = tx.clone();
        tokio::spawn(async move {
            let mut buf = vec![0u8; 65_536];
            // A refused send (the simulator not up yet) surfaces here as an error: keep on.
            loop {
                match s.recv(&mut buf).await {
                    Ok(len) => {
                        if tx.send((k, buf[..len].to_vec())).await.is_err() {
                            return;
                        }
                    }
                    Err(_) => tokio::time::sleep(Duration::from_millis(50)).await,
                }
            }
        });
    }
    let team_tlog = Some(tlog(dir.join("team.tlog"), &mut writers));
    {
        let tx = tx.clone();
        tokio::spawn(async move {
            let mut buf = vec![0u8; 65_536];
            while let Ok((len, _)) = monitor.recv_from(&mut buf).await {
                if tx.send((n, buf[..len].to_vec())).await.is_err() {
                    return;
                }
            }
        });
    }
    drop(tx);

    let mut ground = Ground::new(p.frame, p.setups.clone());
    let mut link = TeamLink::default();
    let mut seq = vec![0u8; n];
    let bars = Bars::new(p.worlds.iter().map(|w| w.target.pos).collect());
    let t_start = Instant::now();
    let mut t_flying: Option<f64> = None;
    let mut t_end = None;
    let wall_cap = 90.0 + 1_200.0 / opts.speedup;
    let mut tick = tokio::time::interval(Duration::from_millis(50));
    tick.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Skip);
    let ctrl_c = tokio::signal::ctrl_c();
    tokio::pin!(ctrl_c);
    let mut failure: Option<String> = None;
    let mut interrupted = false;
    let mut not_started = None;
    loop {
        let now = t_start.elapsed().as_secs_f64();
        let effects = tokio::select! {
            got = rx.recv() => match got {
                Some((k, bytes)) if k == n => {
                    link.on_datagram(&bytes);
                    link::record(&team_tlog, &bytes);
                    Vec::new()
                }
                Some((k, bytes)) => {
                    link::record(&tlogs[k], &bytes);
                    let mut out = Vec::new();
                    for f in frame::frames(&bytes).into_iter().flatten() {
                        if let Ok(m) = f.parse() {
                            out.extend(ground.on_message(now, k, f.sysid, f.compid, &m));
                        }
                    }
                    out
                }
                None => vec![Effect::Failed("the sockets closed".into())],
            },
            _ = tick.tick() => {
                bars.show(&ground, now);
                let mut out = ground.on_tick(now);
                if let Some(w) = procs.exited_saying() {
                    if ground.phase == Phase::Preparing {
                        // Before the mission: the run could not start (a port taken, a bad
                        // configuration), which is not a result about the team.
                        not_started = Some(w);
                        break;
                    }
                    out.push(Effect::Failed(w));
                } else if now > wall_cap {
                    out.push(Effect::Failed(format!("not done after {wall_cap:.0} s of wall time")));
                }
                out
            }
            _ = &mut ctrl_c => { interrupted = true; break; }
        };
        let mut end = false;
        for e in effects {
            match e {
                Effect::Send(k, m) => {
                    let bytes = frame::encode(GCS.0, GCS.1, seq[k], &m);
                    seq[k] = seq[k].wrapping_add(1);
                    link::record(&tlogs[k], &bytes);
                    // A lost datagram is the protocol's to repeat; nothing to do here.
                    let _ = socks[k].send(&bytes).await;
                }
                Effect::Say(s) => bars.say(&s),
                Effect::Done => end = true,
                Effect::Failed(w) => {
                    failure = Some(w);
                    end = true;
                }
            }
        }
        if t_flying.is_none() && matches!(ground.phase, Phase::Flying(_)) {
            t_flying = Some(now);
        }
        if end {
            t_end = Some(now);
            break;
        }
    }
    bars.show(&ground, t_start.elapsed().as_secs_f64());
    bars.finish();
    let problems = procs.stop();
    // The tlogs are written out and flushed once their senders are gone.
    drop(tlogs);
    drop(team_tlog);
    let written =
        tokio::task::spawn_blocking(move || writers.into_iter().for_each(TlogThread::finish));
    let _ = tokio::time::timeout(Duration::from_secs(5), written).await;
    if interrupted {
        return Err(DemoError::Interrupted);
    }
    if let Some(w) = not_started {
        return Err(DemoError::Setup(format!(
            "{}: could not start: {w} (the processes' logs are in {})",
            p.name,
            dir.display()
        )));
    }
    if !problems.is_empty() {
        let w = problems.join("; ");
        eprintln!("warning: {w}");
        failure.get_or_insert(w);
    }
    if let Some(w) = &failure {
        eprintln!(
            "{}: {w} (the processes' logs are in {})",
            p.name,
            dir.display()
        );
    }
    let plans = p
        .setups
        .iter()
        .map(|s| {
            let f = dir.join(format!("uav{0}/uav{0}.geojson", s.sysid));
            std::fs::read_to_string(f)
                .ok()
                .and_then(|t| serde_json::from_str(&t).ok())
        })
        .collect();
    let flown = report::Flown {
        name: p.name,
        frame: p.frame,
        worlds: p.worlds.clone(),
        vehicles: &ground.vehicles,
        link: &link,
        plans,
        delta: p.delta.clone(),
        tau: p.tau.clone(),
        wall_s: t_end.unwrap_or(0.0) - t_flying.unwrap_or(0.0),
        failure,
    };
    let built = report::build(&flown).map_err(|e| DemoError::Setup(e.to_string()))?;
    for (name, svg) in &built.figures {
        write(&dir.join(name), svg)?;
    }
    write(&dir.join("mission.geojson"), &built.geojson)?;
    Ok(built)
}

/// One progress line per UAV in simulated time (on a terminal; elsewhere a status line every
/// few seconds of wall time).
struct Bars {
    multi: MultiProgress,
    bars: Vec<ProgressBar>,
    targets: Vec<cotiming_core::geom::V2>,
    tty: bool,
    last_line: std::cell::Cell<f64>,
}

impl Bars {
    fn new(targets: Vec<cotiming_core::geom::V2>) -> Bars {
        let n = targets.len();
        let tty = std::io::IsTerminal::is_terminal(&std::io::stderr());
        let multi = MultiProgress::with_draw_target(if tty {
            ProgressDrawTarget::stderr_with_hz(10)
        } else {
            ProgressDrawTarget::hidden()
        });
        let style = ProgressStyle::with_template("{prefix} [{bar:28}] {msg}")
            .unwrap_or_else(|_| ProgressStyle::default_bar())
            .progress_chars("=> ");
        let bars = (0..n)
            .map(|k| {
                let b = multi.add(ProgressBar::new(1000).with_style(style.clone()));
                b.set_prefix(format!("UAV {}", k + 1));
                b
            })
            .collect();
        Bars {
            multi,
            bars,
            targets,
            tty,
            last_line: std::cell::Cell::new(f64::NEG_INFINITY),
        }
    }

    fn say(&self, s: &str) {
        if self.tty {
            let _ = self.multi.println(format!("   {s}"));
        } else {
            eprintln!("   {s}");
        }
    }

    fn show(&self, g: &Ground, now: f64) {
        let mut lines = Vec::new();
        for ((b, v), &target) in self.bars.iter().zip(&g.vehicles).zip(&self.targets) {
            let boot = v.boot();
            let range = v.track.last().map_or(f64::NAN, |f| (f.pos - target).norm());
            let (frac, agreed) = match &v.status {
                Some(s) if s.arrival_boot_ms > 0 && s.t0_unix_usec > 0 => {
                    let arr = f64::from(s.arrival_boot_ms) * 1e-3;
                    let t0 =
                        arr - (s.arrival_unix_usec.saturating_sub(s.t0_unix_usec)) as f64 * 1e-6;
                    (
                        ((boot - t0) / (arr - t0).max(1e-3)).clamp(0.0, 1.0),
                        format!("agreed arrival {arr:.1} s"),
                    )
                }
                _ => (0.0, String::new()),
            };
            let along = v.status.as_ref().map_or(String::new(), |s| {
                if s.round > 0 {
                    format!("round {}", s.round)
                } else {
                    String::new()
                }
            });
            let msg = format!(
                "{:<10} t {boot:>6.1} s  range {range:>5.0} m  {agreed}  {along}",
                v.state()
            );
            b.set_position((frac * 1000.0) as u64);
            b.set_message(msg.clone());
            lines.push(format!("UAV {}: {msg}", v.setup.sysid));
        }
        if !self.tty && now - self.last_line.get() >= 3.0 {
            self.last_line.set(now);
            eprintln!("   [{now:5.1} s] {}", lines.join(" | "));
        }
    }

    fn finish(&self) {
        for b in &self.bars {
            b.finish();
        }
    }
}
