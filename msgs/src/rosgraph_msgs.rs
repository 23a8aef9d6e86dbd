//! rosgraph_msgs: /clock.

use serde::{Deserialize, Serialize};

use crate::*;

/// Simulated time, published on /clock by `taut bag play --clock`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
pub struct Clock {
    pub clock: Time,
}
ros_message!(
    Clock,
    "rosgraph_msgs",
    "Clock",
    "builtin_interfaces/Time clock\n",
    [Time]
);
