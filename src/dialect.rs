//! The project's MAVLink dialect, generated at build time from `src/dialect/cotiming.xml`
//! (common.xml plus the team messages, ids 45000-45099) with MAVLink 2 message extensions,
//! so mission messages keep their `mission_type`.

include!(concat!(env!("OUT_DIR"), "/mod.rs"));
