//! cotiming: cooperative timing for teams of fixed-wing UAVs, after McLain & Beard,
//! "Coordination Variables, Coordination Functions, and Cooperative Timing Missions" (JGCD 2005),
//! as a MAVLink companion.
//!
//! This crate is the application: the onboard [`daemon`], the [`offline`] planner behind
//! `cotiming plan`, the flying [`demo`] and its [`figures`]. The math it runs is
//! `cotiming-core` (pure, no IO), and the MAVLink edge it shares with the simulator is
//! `cotiming-mav`.

pub mod daemon;
pub mod demo;
pub mod figures;
pub mod keygen;
pub mod offline;
