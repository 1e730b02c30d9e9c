//! cotiming-mav: what the cotiming daemon and its simulator share at the MAVLink edge, and
//! nothing of either: the project's dialect (generated from `dialect/cotiming.xml`), frames
//! in datagrams and streams, MAVLink 2 signing, the WGS-84 local frame, the airspeed
//! conventions autopilots use, the limits on fence items both sides enforce, and the
//! `file:line:col` errors of the configuration files both read.
//!
//! The layers above: `cotiming-core` (the planning and agreement math, pure) and the
//! simulator `cotiming-sitl` build on this crate; the `cotiming` crate (daemon, offline
//! planning, demo) builds on both.

pub mod atmosphere;
pub mod dialect;
pub mod fence;
pub mod frame;
pub mod geodesy;
pub mod located;
pub mod signing;
