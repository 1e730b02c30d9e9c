//! cotiming-sitl: the vehicle the cotiming daemon flies. A 12-state fixed-wing model with
//! successive-loop autopilots (pure code, time passed in), behind a MAVLink face.

pub mod airframe;
pub mod autopilot;
pub mod config;
pub mod mission;
pub mod model;
pub mod server;
pub mod sim;
pub mod trim;
pub mod vehicle;
pub mod wind;
