//! The project's MAVLink dialect, generated at build time from `cotiming.xml` beside this file
//! (common.xml plus the team messages, ids 45000-45099) with MAVLink 2 message extensions,
//! so mission messages keep their `mission_type`.
//!
//! Every message id the project names comes from here (`HEARTBEAT_DATA::ID`, ...): the XML is
//! the one source of truth, for the Rust of the daemon and the simulator as for the Python
//! of the tests (pymavlink's mavgen reads the same file).

include!(concat!(env!("OUT_DIR"), "/dialect.rs"));
