//! Oracles and a field study, for tests and benches only (feature `test-kit`): independent,
//! slow and obviously right implementations the fast code is checked against.

pub mod oracle;
#[cfg(feature = "test-kit")]
pub mod study;
