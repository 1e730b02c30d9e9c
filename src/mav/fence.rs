//! Limits on fence items, shared by the two sides of an upload: the simulator refuses at
//! upload what the daemon would refuse at download, so that what an autopilot stores, the
//! daemon can plan with.

/// Largest keep-out disc of a CIRCLE_EXCLUSION item (m): beyond it a radius is a mistake
/// (1e30 from a bad upload), not a threat.
pub const MAX_KEEP_OUT_RADIUS_M: f64 = 1e5;
/// Largest CIRCLE_INCLUSION item (m).
pub const MAX_INCLUSION_RADIUS_M: f64 = 1e6;
