//! `cotiming`: offline planning (`plan`), and the demo of the bundled paper missions.

use std::path::PathBuf;
use std::process::ExitCode;

use clap::{Parser, Subcommand};

use cotiming::offline::plan::{plan_team, to_json, to_text};
use cotiming::offline::scenario::Scenario;

/// Cooperative timing for teams of fixed-wing UAVs (McLain & Beard 2005).
#[derive(Parser)]
#[command(version, about)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Plan a scenario offline: paths, coordination functions, team timing, trajectories.
    ///
    /// Exit status 2 with `file:line:column: message` when the scenario is wrong or its timing
    /// cannot be met.
    Plan {
        /// Scenario file (TOML; see the README for its keys).
        scenario: PathBuf,
        /// Print the plan as JSON (schema in the README) instead of tables.
        #[arg(long)]
        json: bool,
        /// Include each UAV's reference trajectory sampled at this rate (Hz) in the JSON.
        #[arg(long, value_name = "HZ", value_parser = parse_hz)]
        trajectory_hz: Option<f64>,
        /// Also draw the plan as SVG to this file: the threat field and its Voronoi graph,
        /// every UAV's candidate paths and its chosen, smoothed path.
        #[arg(long, value_name = "FILE")]
        svg: Option<PathBuf>,
        /// Also draw the plan's figures into this directory (created if missing): map.svg (as
        /// --svg), range.svg (range to target against time, as planned) and cf.svg (the
        /// coordination functions with Ts, the windows and the chosen points).
        #[arg(long, value_name = "DIR")]
        figures: Option<PathBuf>,
    },
    /// Run the onboard daemon of one UAV: a MAVLink companion (component 191) of its autopilot.
    ///
    /// Every configuration key is documented in the README ("cotiming daemon"). Exit status 2
    /// with `file:line:column: message` when the configuration or the parameters file is wrong.
    #[command(after_help = daemon_help())]
    Daemon {
        /// Vehicle configuration (TOML), e.g. configs/team/uav1.toml.
        #[arg(long)]
        config: PathBuf,
        /// Where the runtime files go (parameters, state, tlog, GeoJSON); overrides the
        /// configuration's state_dir; default the current directory. Created if missing.
        #[arg(long, value_name = "DIR")]
        state_dir: Option<PathBuf>,
        /// The team link's socket, already bound, at this descriptor (Unix): for a supervisor
        /// (or the demo) that binds the port itself, so no other program can take it between
        /// choosing it and the daemon starting. The configuration's `[team] bind` is then not
        /// bound; its peers and signing apply as ever.
        #[arg(long, value_name = "FD")]
        team_socket_fd: Option<i32>,
    },
    /// Write a new MAVLink 2 signing key (32 random bytes as 64 hex digits, mode 600) for the
    /// team link: every teammate's `[team] signing_key` names a copy of the same file. Never
    /// overwrites; exit status 2 when the file exists or cannot be written.
    Keygen {
        /// The key file to create.
        file: PathBuf,
    },
    /// Fly the paper's missions with the whole system and write a report.
    ///
    /// Starts cotiming-sitl with the team's three vehicles and one `cotiming daemon` per UAV
    /// on loopback UDP, acts as their ground station over MAVLink (mission and fence upload,
    /// COOP_* parameters, MISSION_START), follows the flight, stops every process at the end
    /// or on Ctrl-C, and writes DIR/report.html (figures inline), report.json, each mission's
    /// figures as SVG, GeoJSON and the .tlog of every link. Exit status 1 when a UAV did not
    /// arrive on time, 2 when the demo could not run, 130 on Ctrl-C.
    Demo {
        /// Which mission to fly.
        #[arg(long, value_enum, default_value_t = MissionChoice::All)]
        mission: MissionChoice,
        /// Simulated seconds per wall second (the three missions take under 40 s of wall
        /// time at the default; arrival errors were measured within 0.02 s there).
        #[arg(long, default_value_t = 40.0, value_parser = parse_speedup)]
        speedup: f64,
        #[arg(long, value_enum, default_value_t = cotiming::demo::Wind::Calm)]
        wind: cotiming::demo::Wind,
        /// Where the report and the runtime files go (created; each mission's directory in it
        /// is replaced).
        #[arg(long, value_name = "DIR", default_value = "demo-out")]
        out: PathBuf,
        /// Only plan the missions offline (no simulator) and print the plans.
        #[arg(long)]
        offline: bool,
        /// With --offline: print the three plans as a JSON array.
        #[arg(long, requires = "offline")]
        json: bool,
    },
}

fn daemon_help() -> String {
    format!(
        "Configuration keys: system_id, autopilot, bind, origin, state_dir, params_file, state_file, tlog,\n\
         geojson, log_level, [team] members/bind/peers/signing_key/insecure, [airframe] airspeed_min/airspeed_max/roll_limit_deg,\n\
         [params] COOP_* defaults.\n\nCOOP_* parameters (set them from a GCS; kept in params_file):\n{}",
        cotiming::daemon::params::help()
    )
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
enum MissionChoice {
    Simultaneous,
    Tight,
    Loose,
    All,
}

fn parse_speedup(s: &str) -> Result<f64, String> {
    let v: f64 = s.parse().map_err(|e| format!("{e}"))?;
    if v.is_finite() && (0.1..=100.0).contains(&v) {
        Ok(v)
    } else {
        Err("must be a factor in [0.1, 100]".into())
    }
}

fn parse_hz(s: &str) -> Result<f64, String> {
    let v: f64 = s.parse().map_err(|e| format!("{e}"))?;
    if v.is_finite() && v > 0.0 && v <= 1000.0 {
        Ok(v)
    } else {
        Err("must be a rate in (0, 1000] Hz".into())
    }
}

/// Exit status for input the user must fix (scenario, timing).
const USAGE: u8 = 2;

fn main() -> ExitCode {
    let cli = Cli::parse();
    match cli.command {
        Command::Plan {
            scenario,
            json,
            trajectory_hz,
            svg,
            figures,
        } => {
            let sc = match Scenario::load(&scenario) {
                Ok(sc) => sc,
                Err(e) => return fail(&e.to_string()),
            };
            for w in &sc.warnings {
                eprintln!("warning: {w}");
            }
            match plan_team(&sc) {
                Ok(plan) => {
                    if let Some(file) = &svg {
                        let title = format!("{} ({})", sc.file, sc.timing.kind.as_str());
                        let drawn = cotiming::figures::plan_svg(&sc.threats, &plan, &title)
                            .map_err(|e| e.to_string())
                            .and_then(|text| {
                                std::fs::write(file, text)
                                    .map_err(|e| format!("writing {}: {e}", file.display()))
                            });
                        if let Err(e) = drawn {
                            return fail(&e);
                        }
                        eprintln!("wrote {}", file.display());
                    }
                    if let Some(dir) = &figures {
                        let title = format!("{} ({})", sc.file, sc.timing.kind.as_str());
                        if let Err(e) = write_figures(dir, &sc, &plan, &title) {
                            return fail(&e);
                        }
                    }
                    if json || trajectory_hz.is_some() {
                        println!("{}", to_json(&plan, trajectory_hz));
                    } else {
                        print!("{}", to_text(&sc, &plan));
                    }
                    ExitCode::SUCCESS
                }
                Err(e) => fail(&e.to_string()),
            }
        }
        Command::Daemon {
            config,
            state_dir,
            team_socket_fd,
        } => daemon(&config, state_dir.as_deref(), team_socket_fd),
        Command::Keygen { file } => match cotiming::keygen::keygen(&file) {
            Ok(()) => {
                eprintln!(
                    "wrote {} (mode 600): copy it to every teammate and name it as [team] signing_key",
                    file.display()
                );
                ExitCode::SUCCESS
            }
            Err(e) => fail(&e.to_string()),
        },
        Command::Demo {
            offline: true,
            json,
            ..
        } => demo_offline(json),
        Command::Demo {
            mission,
            speedup,
            wind,
            out,
            ..
        } => demo(mission, speedup, wind, out),
    }
}

fn daemon(
    config: &std::path::Path,
    state_dir: Option<&std::path::Path>,
    team_socket_fd: Option<i32>,
) -> ExitCode {
    let cfg = match cotiming::daemon::config::DaemonConfig::load(config, state_dir) {
        Ok(c) => c,
        Err(e) => return fail(&e.to_string()),
    };
    let team_socket = match team_socket_fd.map(cotiming::daemon::shell::inherit::udp_socket) {
        None => None,
        Some(Ok(s)) => Some(s),
        Some(Err(e)) => return fail(&format!("--team-socket-fd: {e}")),
    };
    let filter = tracing_subscriber::EnvFilter::try_from_default_env()
        .or_else(|_| tracing_subscriber::EnvFilter::try_new(&cfg.log_level));
    let filter = match filter {
        Ok(f) => f,
        Err(e) => return fail(&format!("{}: log_level {:?}: {e}", cfg.file, cfg.log_level)),
    };
    let log = tracing_subscriber::fmt().with_env_filter(filter);
    match &cfg.log_file {
        None => log
            .with_writer(std::io::stderr)
            .with_ansi(std::io::IsTerminal::is_terminal(&std::io::stderr()))
            .init(),
        Some(path) => {
            use cotiming::daemon::shell::rotation::{LogFile, RotatingFile};
            let file = match RotatingFile::open(path, cfg.log_limit) {
                Ok(f) => f,
                Err(e) => {
                    return fail(&format!("{}: log_file {}: {e}", cfg.file, path.display()));
                }
            };
            log.with_writer(std::sync::Mutex::new(LogFile(file)))
                .with_ansi(false)
                .init();
        }
    }
    // One thread for the IO tasks (they only move messages; a second worker would cost more in
    // cross-thread wake-ups than it saves); planning runs on tokio's blocking pool.
    let rt = match tokio::runtime::Builder::new_current_thread()
        .enable_all()
        .build()
    {
        Ok(rt) => rt,
        Err(e) => {
            eprintln!("error: cannot start the runtime: {e}");
            return ExitCode::FAILURE;
        }
    };
    match rt.block_on(cotiming::daemon::run(cfg, team_socket)) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e @ cotiming::daemon::DaemonError::Params(_)) => fail(&e.to_string()),
        Err(e) => {
            eprintln!("error: {e}");
            ExitCode::FAILURE
        }
    }
}

/// `plan --figures DIR`: every figure of the plan into `dir`, each named on stderr.
fn write_figures(
    dir: &std::path::Path,
    sc: &Scenario,
    plan: &cotiming::offline::plan::TeamPlan,
    title: &str,
) -> Result<(), String> {
    let figures =
        cotiming::figures::plan_figures(&sc.threats, plan, title).map_err(|e| e.to_string())?;
    std::fs::create_dir_all(dir).map_err(|e| format!("creating {}: {e}", dir.display()))?;
    for (name, text) in figures {
        let file = dir.join(name);
        std::fs::write(&file, text).map_err(|e| format!("writing {}: {e}", file.display()))?;
        eprintln!("wrote {}", file.display());
    }
    Ok(())
}

fn fail(msg: &str) -> ExitCode {
    eprintln!("error: {msg}");
    ExitCode::from(USAGE)
}

fn demo_offline(json: bool) -> ExitCode {
    let mut docs = Vec::new();
    let mut summary = String::new();
    for (name, text) in cotiming::demo::SCENARIOS {
        let file = format!("configs/scenarios/{name}.toml");
        let sc = match Scenario::parse(text, &file) {
            Ok(sc) => sc,
            Err(e) => return fail(&e.to_string()),
        };
        let plan = match plan_team(&sc) {
            Ok(p) => p,
            Err(e) => return fail(&e.to_string()),
        };
        if json {
            docs.push(to_json(&plan, None));
        } else {
            println!("{}", to_text(&sc, &plan));
        }
        let arrivals: Vec<String> = plan
            .uavs
            .iter()
            .map(|u| format!("UAV {} {:.1} s", u.spec.id, u.assignment.arrival))
            .collect();
        summary.push_str(&format!(
            "  {:<13} Ts {:>7.2} s  cost {:>8.4}  {}\n",
            sc.timing.kind.as_str(),
            plan.decision.ts,
            plan.decision.cost,
            arrivals.join(", ")
        ));
    }
    if json {
        println!("[{}]", docs.join(",\n"));
    } else {
        println!(
            "Paper missions, planned offline (`cotiming demo` without --offline flies them on \
             cotiming-sitl with one daemon per UAV):"
        );
        print!("{summary}");
    }
    ExitCode::SUCCESS
}

/// The flying demo (`cotiming demo`): every mission chosen, the tables, where the report is.
fn demo(
    mission: MissionChoice,
    speedup: f64,
    wind: cotiming::demo::Wind,
    out: PathBuf,
) -> ExitCode {
    use cotiming::demo::{SCENARIOS, report, shell};
    let missions = SCENARIOS
        .iter()
        .copied()
        .filter(|(name, _)| match mission {
            MissionChoice::All => true,
            MissionChoice::Simultaneous => *name == "simultaneous",
            MissionChoice::Tight => *name == "tight",
            MissionChoice::Loose => *name == "loose",
        })
        .collect();
    let opts = shell::Options {
        missions,
        speedup,
        wind,
        out,
    };
    let t0 = std::time::Instant::now();
    match shell::run(&opts) {
        Ok(reports) => {
            println!();
            for r in &reports {
                print!("{}", report::table(r));
            }
            println!(
                "\nTimes are seconds after the team's Ts; achieved = closest approach in the telemetry \
                 (tolerance {} s). {} mission(s) in {:.1} s of wall time.\nReport: {}",
                report::ARRIVAL_TOLERANCE_S,
                reports.len(),
                t0.elapsed().as_secs_f64(),
                opts.out.join("report.html").display()
            );
            if reports.iter().all(|r| r.ok) {
                ExitCode::SUCCESS
            } else {
                eprintln!("error: not every UAV arrived on time (see the report)");
                ExitCode::FAILURE
            }
        }
        Err(e @ shell::DemoError::Interrupted) => {
            eprintln!("{e}");
            ExitCode::from(130)
        }
        Err(e) => fail(&e.to_string()),
    }
}
