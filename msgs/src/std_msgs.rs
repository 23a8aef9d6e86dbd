//! std_msgs: the header of stamped messages.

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
