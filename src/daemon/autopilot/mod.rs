//! The autopilot link's protocols, each a pure machine: the link watch and the daemon's own
//! heartbeat ([`heartbeat`]), which datagrams are the autopilot's ([`endpoint`]), the mission
//! and fence kept in step with the autopilot's ([`stores`], by [`mission_client`] downloads),
//! the telemetry asked for ([`streams`]) and the vehicle state it gives ([`telemetry`]), and
//! the parameter protocol for the daemon's COOP_* table ([`param_server`]).

pub mod endpoint;
pub mod heartbeat;
pub mod mission_client;
pub mod param_server;
pub mod stores;
pub mod streams;
pub mod telemetry;
