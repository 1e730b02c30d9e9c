//! Offline planning (`cotiming plan`): a [`scenario`] file to each UAV's candidate paths,
//! coordination function, the team's decision and the smoothed trajectories ([`plan`]), by the
//! same steps the daemons take in flight.

pub mod plan;
pub mod scenario;
