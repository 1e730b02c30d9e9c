//! Following a plan: the [`pilot`] flies the plan it is given with the [`tracker`], which
//! turns the smoother's reference and the measured state into a course and an airspeed, paced
//! ([`pacing`]) to reach the path's end at the planned time in the estimated wind.

pub mod pacing;
pub mod pilot;
pub mod tracker;
