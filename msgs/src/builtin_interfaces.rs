//! `builtin_interfaces`: time stamps.

use crate::type_names::ros_message;
use serde::{Deserialize, Serialize};

/// `builtin_interfaces/msg/Time`: seconds and nanoseconds since the epoch of its clock.
#[derive(
    Clone, Copy, Debug, Default, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize,
)]
pub struct Time {
    pub sec: i32,
    pub nanosec: u32,
}
ros_message!(Time, "builtin_interfaces", "Time");

impl Time {
    /// The time `nanos` nanoseconds after the epoch, or `None` outside what `sec: i32` holds.
    pub fn from_nanos(nanos: i64) -> Option<Time> {
        let sec = i32::try_from(nanos.div_euclid(1_000_000_000)).ok()?;
        let nanosec = u32::try_from(nanos.rem_euclid(1_000_000_000)).ok()?;
        Some(Time { sec, nanosec })
    }

    /// The time `seconds` after the epoch, rounded to the nanosecond; `None` if not representable.
    pub fn from_secs_f64(seconds: f64) -> Option<Time> {
        let nanos = (seconds * 1e9).round();
        // The range check is what makes the cast exact rather than saturating.
        if nanos.is_finite() && nanos.abs() < 9.0e18 {
            Time::from_nanos(nanos as i64)
        } else {
            None
        }
    }

    /// Nanoseconds since the epoch.
    pub fn as_nanos(self) -> i64 {
        i64::from(self.sec) * 1_000_000_000 + i64::from(self.nanosec)
    }

    /// Seconds since the epoch.
    pub fn as_secs_f64(self) -> f64 {
        f64::from(self.sec) + f64::from(self.nanosec) * 1e-9
    }
}
