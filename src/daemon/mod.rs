//! The onboard daemon of one UAV (`cotiming daemon`): a MAVLink companion (component 191) of
//! its autopilot, and a member of its team.
//!
//! Pure core, thin shell. Everything the daemon decides is decided in [`node::Node`], one
//! state machine with time and inputs passed in and effects returned, and in the machines it
//! routes to; [`run`] is the tokio shell that only executes those effects (it owns the
//! sockets, the clock, the planning thread pool, the files and the tlog). The same `Node` runs
//! under tokio and under the deterministic, stepped simulation of the tests.
//!
//! The folders are the layers, each using only those listed before it:
//! - [`autopilot`]: the autopilot link's protocols (the link watch, mission and fence
//!   downloads, telemetry streams and the vehicle state they give, the parameter protocol);
//! - [`guidance`]: following a plan (the pilot, its tracker and pacing);
//! - [`planning`]: the world from the autopilot's stores, and one UAV's plan in the paper's
//!   three steps;
//! - [`flight`]: the mission as a state machine of phases, from MISSION_START to the arrival,
//!   with its team (`cotiming_core::team`);
//! - [`route`], [`texts`], [`node`]: which frame goes to which machine, what is said to the
//!   ground station, and the whole;
//! - [`shell`]: sockets, files and the clock.

pub mod autopilot;
pub mod config;
pub mod flight;
pub mod guidance;
pub mod node;
pub mod params;
pub mod planning;
pub mod route;
pub mod shell;
pub mod texts;

/// The daemon's component id (MAV_COMP_ID_ONBOARD_COMPUTER).
pub const COMPONENT: u8 = 191;

pub use shell::{DaemonError, run};
