//! `cotiming-sitl`: simulated fixed-wing vehicles (12-state model, successive-loop autopilot)
//! speaking MAVLink 2 over UDP like ArduPlane, several on one simulated clock.

use std::net::IpAddr;
use std::path::PathBuf;
use std::process::ExitCode;

use clap::{Parser, ValueEnum};

use cotiming_mav::geodesy::Geodetic;
use cotiming_sitl::airframe::Airframe;
use cotiming_sitl::autopilot::Design;
use cotiming_sitl::config::{Config, Turbulence};
use cotiming_sitl::model::V3;
use cotiming_sitl::server::{self, Server, Speedup};
use cotiming_sitl::vehicle::Vehicle;
use cotiming_sitl::wind::Wind;

#[derive(Debug, Clone, Copy, ValueEnum)]
enum Gusts {
    None,
    Light,
    Moderate,
}

/// Simulated fixed-wing vehicles speaking MAVLink 2 over UDP (vehicle i: system id i,
/// component 1, at udp BIND:(BASE_PORT + 10 (i - 1))), starting airborne in GUIDED.
#[derive(Parser)]
#[command(version, about)]
struct Cli {
    /// Number of vehicles (default 1, or as many as the config file lists).
    #[arg(long)]
    vehicles: Option<usize>,
    /// UDP port of vehicle 1; vehicle i listens 10 (i - 1) above. 0: every vehicle on a port
    /// the system chooses, reported in the log and in --ports-file.
    #[arg(long, default_value_t = 14560)]
    base_port: u16,
    /// Once every endpoint is bound, write their addresses to this file (JSON:
    /// {"vehicles": [{"system_id": 1, "udp": "127.0.0.1:PORT"}, ...]}), replacing it whole:
    /// how a script that started the simulator with --base-port 0 finds the vehicles.
    #[arg(long, value_name = "FILE")]
    ports_file: Option<PathBuf>,
    /// Address to listen on.
    #[arg(long, default_value = "127.0.0.1")]
    bind: IpAddr,
    /// Simulated seconds per wall second, or "max".
    #[arg(long, default_value = "1")]
    speedup: Speedup,
    /// Configuration file: origin, airframe, wind, vehicles (TOML; see the README).
    #[arg(long)]
    config: Option<PathBuf>,
    /// Airframe file (overrides the config's; the built-in Aerosonde otherwise).
    #[arg(long)]
    airframe: Option<PathBuf>,
    /// Steady wind as NORTH,EAST[,DOWN] in m/s (the direction it blows towards).
    #[arg(long, value_name = "N,E[,D]")]
    wind: Option<String>,
    /// Dryden turbulence.
    #[arg(long, value_enum)]
    turbulence: Option<Gusts>,
    /// Seed of the turbulence.
    #[arg(long)]
    seed: Option<u64>,
    /// Run headless without sockets for --duration simulated seconds and print the
    /// real-time factor.
    #[arg(long)]
    bench: bool,
    /// Simulated seconds for --bench.
    #[arg(long, default_value_t = 60.0)]
    duration: f64,
    /// Report no opaque ids for the mission, fence and rally lists (0 in MISSION_CURRENT,
    /// MISSION_COUNT and MISSION_ACK), as ArduPilot does.
    #[arg(long)]
    no_opaque_ids: bool,
    /// Simulated seconds before the GPS fix: until then SYSTEM_TIME's time_unix_usec is 0, as
    /// on ArduPilot before a fix.
    #[arg(long, value_name = "SECONDS", default_value_t = 0.0)]
    gps_fix_after: f64,
    /// MAVLink 2 signing key (a file of 64 hex digits, mode 600), as if set on every vehicle
    /// before take-off: they sign what they send and take only frames signed with it (but
    /// RADIO_STATUS), as ArduPilot does on its SERIAL1 and up.
    #[arg(long, value_name = "FILE")]
    signing_key: Option<PathBuf>,
    /// Log filter (error, warn, info, debug, trace, or tracing directives).
    #[arg(long, default_value = "info")]
    log: String,
}

/// The vehicles' bound addresses as JSON, written beside and renamed into place so a reader
/// never sees half a file.
fn write_ports(path: &std::path::Path, server: &Server) -> std::io::Result<()> {
    let vehicles: Vec<String> = (0..server.vehicles())
        .map(|i| {
            let sysid = server.sysid(i);
            let udp = server
                .local_addr(i)
                .map_or_else(String::new, |a| a.to_string());
            format!("{{\"system_id\": {sysid}, \"udp\": \"{udp}\"}}")
        })
        .collect();
    let text = format!("{{\"vehicles\": [{}]}}\n", vehicles.join(", "));
    let tmp = path.with_extension("tmp");
    std::fs::write(&tmp, text)?;
    std::fs::rename(&tmp, path)
}

fn fail(msg: &str) -> ExitCode {
    eprintln!("error: {msg}");
    ExitCode::from(2)
}

fn parse_wind(s: &str) -> Result<V3, String> {
    let v: Result<Vec<f64>, _> = s.split(',').map(|x| x.trim().parse::<f64>()).collect();
    match v.map_err(|e| e.to_string())?.as_slice() {
        [n, e] if n.is_finite() && e.is_finite() => Ok(V3::new(*n, *e, 0.0)),
        [n, e, d] if n.is_finite() && e.is_finite() && d.is_finite() => Ok(V3::new(*n, *e, *d)),
        _ => Err(format!("--wind takes NORTH,EAST[,DOWN] in m/s, not {s:?}")),
    }
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    let filter = tracing_subscriber::EnvFilter::try_new(&cli.log)
        .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new("info"));
    tracing_subscriber::fmt()
        .with_env_filter(filter)
        .with_writer(std::io::stderr)
        .init();

    let mut config = match &cli.config {
        Some(p) => match Config::load(p) {
            Ok(c) => c,
            Err(e) => return fail(&e.to_string()),
        },
        None => Config::default_for(0),
    };
    if config.vehicles.is_empty() {
        config.vehicles = Config::default_for(cli.vehicles.unwrap_or(1)).vehicles;
    } else if let Some(n) = cli.vehicles {
        if n != config.vehicles.len() {
            return fail(&format!(
                "--vehicles {n} but the configuration lists {} vehicles",
                config.vehicles.len()
            ));
        }
    }
    if config.vehicles.is_empty() || config.vehicles.len() > 250 {
        return fail("--vehicles must be 1..=250");
    }
    let airframe_file = cli
        .airframe
        .clone()
        .or(config.airframe.clone().map(PathBuf::from));
    let airframe = match airframe_file {
        Some(p) => match Airframe::load(&p) {
            Ok(a) => a,
            Err(e) => return fail(&e.to_string()),
        },
        None => Airframe::aerosonde(),
    };
    let steady = match &cli.wind {
        Some(s) => match parse_wind(s) {
            Ok(w) => w,
            Err(e) => return fail(&e),
        },
        None => V3::new(config.wind.north, config.wind.east, config.wind.down),
    };
    let gusts = match cli.turbulence {
        Some(Gusts::None) => None,
        Some(Gusts::Light) => Turbulence::Light.dryden(),
        Some(Gusts::Moderate) => Turbulence::Moderate.dryden(),
        None => config.wind.turbulence.dryden(),
    };
    let seed = cli.seed.unwrap_or(config.wind.seed);
    let [lat, lon, alt] = config.origin;
    let origin = match Geodetic::new(lat, lon, alt) {
        Ok(g) => g,
        Err(e) => return fail(&e.to_string()),
    };
    let epoch_us = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map(|d| d.as_micros() as u64)
        .unwrap_or(0);
    let speedup_value = match cli.speedup {
        Speedup::Factor(x) => x as f32,
        Speedup::Max => 0.0,
    };
    let key = match &cli.signing_key {
        Some(p) => match cotiming_mav::signing::Key::load(p) {
            Ok(k) => Some(k),
            Err(e) => return fail(&e.to_string()),
        },
        None => None,
    };
    let design = Design::default();
    let mut vehicles = Vec::with_capacity(config.vehicles.len());
    for (i, start) in config.vehicles.iter().enumerate() {
        let wind = Wind::new(steady, gusts, seed.wrapping_add(i as u64));
        match Vehicle::new(
            i as u8 + 1,
            airframe.clone(),
            origin,
            *start,
            wind,
            &design,
            epoch_us,
            speedup_value,
        ) {
            Ok(mut v) => {
                v.missions.report_ids = !cli.no_opaque_ids;
                v.gps_fix_after(cli.gps_fix_after);
                v.set_signing_key(key.clone());
                vehicles.push(v)
            }
            Err(e) => return fail(&format!("vehicle {}: {e}", i + 1)),
        }
    }
    if cli.bench {
        if !(cli.duration.is_finite() && cli.duration > 0.0) {
            return fail("--duration must be positive");
        }
        let factor = server::bench(&mut vehicles, cli.duration);
        println!(
            "{} vehicle(s), {} s simulated: {:.0}x real time ({:.0}x per vehicle)",
            vehicles.len(),
            cli.duration,
            factor,
            factor * vehicles.len() as f64
        );
        return ExitCode::SUCCESS;
    }
    let mut server = match Server::new(vehicles, cli.bind, cli.base_port, cli.speedup) {
        Ok(s) => s,
        Err(e) => return fail(&format!("cannot open the UDP endpoints: {e}")),
    };
    if let Some(path) = &cli.ports_file
        && let Err(e) = write_ports(path, &server)
    {
        return fail(&format!(
            "cannot write the ports file {}: {e}",
            path.display()
        ));
    }
    server.run()
}
