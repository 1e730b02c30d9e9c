//! The onboard daemon of one UAV (`cotiming daemon`): a MAVLink companion (component 191) of
//! its autopilot, and a member of its team.
//!
//! All of its logic is pure and lives in [`node::Node`] and the machines it routes to
//! ([`heartbeat`], [`sync`], [`param_server`], [`telemetry`], [`flight`] with [`crate::team`]);
//! with the `runtime` feature, [`run`] is the tokio shell that only executes their effects:
//! it owns the sockets, the clock, the planning thread pool, the files and the tlog.

#[cfg(feature = "runtime")]
pub mod aplink;
pub mod config;
pub mod endpoint;
pub mod flight;
pub mod geojson;
pub mod heartbeat;
#[cfg(feature = "runtime")]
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
#[cfg(feature = "runtime")]
mod shell;
pub mod streams;
pub mod sync;
pub mod telemetry;
pub mod tracker;
pub mod world;

/// The daemon's component id (MAV_COMP_ID_ONBOARD_COMPUTER).
pub const COMPONENT: u8 = 191;

#[cfg(feature = "runtime")]
pub use shell::{DaemonError, run};
