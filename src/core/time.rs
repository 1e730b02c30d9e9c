//! The two clocks a team member lives by, as types the compiler keeps apart.
//!
//! - [`WallTime`]: the daemon's own monotonic clock, seconds since it started. Timers,
//!   re-sends, link timeouts and rate limits run on it: it never jumps, and runs at one second
//!   a second whatever the simulation's speed.
//! - [`VehicleTime`]: the vehicle's clock, unix seconds (the GPS time a team agrees on; boot
//!   seconds stand in on an autopilot without one). Plans, arrivals and the coordination
//!   variable `Ts` are in it; it runs at the simulation's rate, and can jump (a GPS fix, a
//!   restarted autopilot).
//!
//! A time minus a time of the same clock is a duration in seconds (`f64`); a time plus or
//! minus seconds is a time of that clock. Mixing the clocks does not compile: a rate
//! (vehicle seconds per wall second) converts between them where the code says so.

use std::fmt;
use std::ops::{Add, AddAssign, Sub, SubAssign};

macro_rules! clock {
    ($(#[$doc:meta])* $name:ident) => {
        $(#[$doc])*
        #[derive(
            Debug, Clone, Copy, Default, PartialEq, PartialOrd, serde::Serialize, serde::Deserialize,
        )]
        #[serde(transparent)]
        pub struct $name(pub f64);

        impl $name {
            /// Before any time: "never" for the last time something happened.
            pub const NEG_INFINITY: $name = $name(f64::NEG_INFINITY);
            /// After any time: "never" for the next.
            pub const INFINITY: $name = $name(f64::INFINITY);

            /// Seconds on this clock.
            pub fn secs(self) -> f64 {
                self.0
            }

            pub fn max(self, other: $name) -> $name {
                $name(self.0.max(other.0))
            }

            pub fn min(self, other: $name) -> $name {
                $name(self.0.min(other.0))
            }

            pub fn is_finite(self) -> bool {
                self.0.is_finite()
            }
        }

        impl Sub for $name {
            type Output = f64;
            fn sub(self, earlier: $name) -> f64 {
                self.0 - earlier.0
            }
        }

        impl Add<f64> for $name {
            type Output = $name;
            fn add(self, seconds: f64) -> $name {
                $name(self.0 + seconds)
            }
        }

        impl Sub<f64> for $name {
            type Output = $name;
            fn sub(self, seconds: f64) -> $name {
                $name(self.0 - seconds)
            }
        }

        impl AddAssign<f64> for $name {
            fn add_assign(&mut self, seconds: f64) {
                self.0 += seconds;
            }
        }

        impl SubAssign<f64> for $name {
            fn sub_assign(&mut self, seconds: f64) {
                self.0 -= seconds;
            }
        }

        /// As the seconds, with the format's precision (`{:.1}`).
        impl fmt::Display for $name {
            fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
                fmt::Display::fmt(&self.0, f)
            }
        }
    };
}

clock!(
    /// A time on the daemon's monotonic clock (s since it started).
    WallTime
);

clock!(
    /// A time on the vehicle's clock (unix s, or boot s standing in).
    VehicleTime
);

impl VehicleTime {
    /// Unix microseconds, as the team's messages carry it (0 for a time before 1970).
    pub fn unix_us(self) -> u64 {
        (self.0 * 1e6).round().max(0.0) as u64
    }

    pub fn from_unix_us(us: u64) -> VehicleTime {
        VehicleTime(us as f64 * 1e-6)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn arithmetic_keeps_the_clock_and_differences_are_seconds() {
        let t = WallTime(10.0);
        assert_eq!(t + 2.5, WallTime(12.5));
        assert_eq!((t + 2.5) - t, 2.5);
        let mut v = VehicleTime(1.8e9);
        v += 1.0;
        assert_eq!(v - VehicleTime(1.8e9), 1.0);
        assert!(WallTime::NEG_INFINITY < t && t < WallTime::INFINITY);
        assert_eq!(format!("{:.1}", VehicleTime(12.34)), "12.3");
        assert_eq!(VehicleTime(1.5).unix_us(), 1_500_000);
        assert_eq!(VehicleTime(-1.0).unix_us(), 0);
        assert_eq!(VehicleTime::from_unix_us(2_000_000), VehicleTime(2.0));
    }
}
