//! std_msgs: the header of stamped messages, and the emergency stop's
//! Bool.

use serde::{Deserialize, Serialize};

use crate::*;

#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct Header {
    pub stamp: Time,
    pub frame_id: String,
}
ros_message!(
    Header,
    "std_msgs",
    "Header",
    "builtin_interfaces/Time stamp\nstring frame_id\n",
    [Time]
);

impl Header {
    pub fn new(t: f64, frame_id: &str) -> Self {
        Self {
            stamp: Time::from_seconds(t),
            frame_id: frame_id.to_string(),
        }
    }
}

/// `/emergency_stop`: true engages the fleet's stop, false releases it.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
pub struct Bool {
    pub data: bool,
}
ros_message!(Bool, "std_msgs", "Bool", "bool data\n", []);
