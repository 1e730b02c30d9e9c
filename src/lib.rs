//! cotiming: cooperative timing for teams of fixed-wing UAVs, after McLain & Beard,
//! "Coordination Variables, Coordination Functions, and Cooperative Timing Missions" (JGCD 2005).
//!
//! The planning core is pure: no IO, no clocks, no threads. Time is an argument.

pub mod atmosphere;
pub mod cf;
pub mod cm;
pub mod daemon;
#[cfg(feature = "figures")]
pub mod demo;
pub mod dialect;
pub mod dts;
pub mod exposure;
#[cfg(feature = "figures")]
pub mod figures;
pub mod geodesy;
pub mod geom;
pub mod located;
pub mod mavframe;
pub mod oracle;
pub mod plan;
pub mod quadrature;
pub mod scenario;
pub mod signing;
pub mod team;
pub mod wpp;
