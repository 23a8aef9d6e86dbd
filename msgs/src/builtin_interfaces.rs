//! builtin_interfaces: Time and Duration.

use serde::{Deserialize, Serialize};

use crate::*;

#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
pub struct Time {
    pub sec: i32,
    pub nanosec: u32,
}
ros_message!(
    Time,
    "builtin_interfaces",
    "Time",
    "int32 sec\nuint32 nanosec\n",
    []
);

impl Time {
    /// From seconds (e.g. a simulation clock); negative times clamp to 0.
    pub fn from_seconds(t: f64) -> Self {
        let t = t.max(0.0);
        let sec = t.floor();
        Self {
            sec: sec as i32,
            nanosec: (((t - sec) * 1e9).round() as u32).min(999_999_999),
        }
    }

    pub fn seconds(&self) -> f64 {
        self.sec as f64 + self.nanosec as f64 * 1e-9
    }

    /// From integer nanoseconds, exactly (nanosec in [0, 1e9), as ROS 2
    /// normalizes it); negative times clamp to 0 as `from_seconds` does.
    pub fn from_nanos(ns: i64) -> Self {
        let ns = ns.max(0);
        Self {
            sec: (ns / 1_000_000_000) as i32,
            nanosec: (ns % 1_000_000_000) as u32,
        }
    }

    pub fn nanos(&self) -> i64 {
        self.sec as i64 * 1_000_000_000 + self.nanosec as i64
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
pub struct Duration {
    pub sec: i32,
    pub nanosec: u32,
}
ros_message!(
    Duration,
    "builtin_interfaces",
    "Duration",
    "int32 sec\nuint32 nanosec\n",
    []
);

impl Duration {
    pub fn from_seconds(t: f64) -> Self {
        let Time { sec, nanosec } = Time::from_seconds(t);
        Self { sec, nanosec }
    }

    pub fn seconds(&self) -> f64 {
        self.sec as f64 + self.nanosec as f64 * 1e-9
    }
}
