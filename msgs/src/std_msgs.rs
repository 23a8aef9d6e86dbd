//! std_msgs: the header of stamped messages, the emergency stop's Bool,
//! the robot description's String and the markers' colours.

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

    /// Stamped at `ns` [integer ns], exactly.
    pub fn at_nanos(ns: i64, frame_id: &str) -> Self {
        Self {
            stamp: Time::from_nanos(ns),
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

/// `/robot_description`: the URDF.
#[derive(Debug, Clone, PartialEq, Eq, Default, Serialize, Deserialize)]
pub struct StdString {
    pub data: String,
}
ros_message!(StdString, "std_msgs", "String", "string data\n", []);

#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct ColorRGBA {
    pub r: f32,
    pub g: f32,
    pub b: f32,
    pub a: f32,
}
ros_message!(
    ColorRGBA,
    "std_msgs",
    "ColorRGBA",
    "float32 r\nfloat32 g\nfloat32 b\nfloat32 a\n",
    []
);
