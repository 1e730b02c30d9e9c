//! The onboard daemon of one UAV (`cotiming daemon`): a MAVLink companion (component 191) of
//! its autopilot, and a member of its team.
//!
//! All of its logic is pure and lives in [`node::Node`] and the machines it routes to
//! ([`heartbeat`], [`sync`], [`param_server`], [`telemetry`], [`flight`] with [`cotiming_core::team`]);
//! [`run`] is the tokio shell that only executes their effects:
//! it owns the sockets, the clock, the planning thread pool, the files and the tlog.

pub mod aplink;
pub mod config;
pub mod endpoint;
pub mod flight;
pub mod geojson;
pub mod heartbeat;
pub mod link;
pub mod mission_client;
pub mod node;
pub mod pacing;
pub mod param_server;
pub mod params;
pub mod pilot;
pub mod planner;
pub mod repeats;
pub mod resume;
pub mod rotation;
mod shell;
pub mod streams;
pub mod sync;
pub mod telemetry;
pub mod tracker;
pub mod world;

/// The daemon's component id (MAV_COMP_ID_ONBOARD_COMPUTER).
pub const COMPONENT: u8 = 191;

pub use shell::{DaemonError, run};
