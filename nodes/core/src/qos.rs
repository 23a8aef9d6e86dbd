//! QoS as plain data: what rosbag2 records of a topic
//! (`offered_qos_profiles` in metadata.yaml) and what a port asks of the
//! transport. No DDS here: taut_ros maps it to DDS policies, so a bag file
//! is read and written without linking a DDS implementation.

/// One topic's QoS. Durations in ns, None = unspecified (infinite).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct TopicQos {
    pub reliable: bool,
    pub transient_local: bool,
    /// None = keep all.
    pub depth: Option<u32>,
    pub deadline_ns: Option<i64>,
    pub lifespan_ns: Option<i64>,
    /// false = automatic, true = manual by topic.
    pub liveliness_manual: bool,
    pub lease_ns: Option<i64>,
}

impl Default for TopicQos {
    /// ROS 2's default profile: reliable, volatile, keep last 10.
    fn default() -> Self {
        Self {
            reliable: true,
            transient_local: false,
            depth: Some(10),
            deadline_ns: None,
            lifespan_ns: None,
            liveliness_manual: false,
            lease_ns: None,
        }
    }
}
