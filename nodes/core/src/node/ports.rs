//! Each node's port table: every topic it reads or writes, with the
//! message type and the QoS, declared by its core from its parameters. The
//! node adapters open exactly these (taut_ros refuses a port that is not
//! in the table, or of another type), and the transport tests check that a
//! ROS 2 peer sees every one of them with its type and QoS.

use crate::qos::TopicQos;

/// The QoS of a port, by the profile it follows (taut_ros maps each to
/// the DDS policies; [`Qos::topic_qos`] is the same as plain data).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Qos {
    /// Best effort, volatile, keep-last 100: streams where the newest
    /// counts (rclcpp's SensorDataQoS, deeper).
    Sensor,
    /// Reliable, volatile, keep-last 10: commands and events.
    Command,
    /// Reliable, transient local, keep-last 1: a state a late joiner
    /// still gets (the emergency stop, the robot description).
    Latched,
    /// Reliable, volatile, keep-last 100: /tf as tf2_ros uses it.
    Tf,
    /// Reliable, transient local, keep-last 1: /tf_static as tf2_ros's
    /// static broadcaster.
    TfStatic,
    /// Reliable, volatile, keep-last 1000: sensor streams a recorder or a
    /// calibration must get whole.
    Stream,
    /// Reliable, volatile, keep-last 10 000: a reader that must lose
    /// nothing (the calibration's samples, a bag played into a node).
    Lossless,
}

impl Qos {
    pub fn topic_qos(self) -> TopicQos {
        let (reliable, transient_local, depth) = match self {
            Self::Sensor => (false, false, 100),
            Self::Command => (true, false, 10),
            Self::Latched | Self::TfStatic => (true, true, 1),
            Self::Tf => (true, false, 100),
            Self::Stream => (true, false, 1000),
            Self::Lossless => (true, false, 10_000),
        };
        TopicQos {
            reliable,
            transient_local,
            depth: Some(depth),
            ..TopicQos::default()
        }
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Direction {
    /// The node subscribes.
    In,
    /// The node publishes.
    Out,
}

/// One topic of a node.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Port {
    /// As the node names it: relative to its namespace ("cable_state"),
    /// or absolute ("/emergency_stop").
    pub topic: String,
    /// ROS type, "sensor_msgs/msg/JointState".
    pub type_name: &'static str,
    pub qos: Qos,
    pub direction: Direction,
}

/// The message types the nodes' ports carry.
pub mod types {
    pub const BOOL: &str = "std_msgs/msg/Bool";
    pub const STRING: &str = "std_msgs/msg/String";
    pub const JOINT_STATE: &str = "sensor_msgs/msg/JointState";
    pub const IMU: &str = "sensor_msgs/msg/Imu";
    pub const ODOMETRY: &str = "nav_msgs/msg/Odometry";
    pub const TWIST: &str = "geometry_msgs/msg/Twist";
    pub const POSE_STAMPED: &str = "geometry_msgs/msg/PoseStamped";
    pub const POSE_ARRAY: &str = "geometry_msgs/msg/PoseArray";
    pub const PATH: &str = "nav_msgs/msg/Path";
    pub const POSE_WITH_COVARIANCE: &str = "geometry_msgs/msg/PoseWithCovarianceStamped";
    pub const TF: &str = "tf2_msgs/msg/TFMessage";
    pub const DIAGNOSTICS: &str = "diagnostic_msgs/msg/DiagnosticArray";
    pub const MARKERS: &str = "visualization_msgs/msg/MarkerArray";
    pub const CABLE_COMMAND: &str = "taut_msgs/msg/CableCommand";
    pub const CALIBRATION_RESULT: &str = "taut_msgs/msg/CalibrationResult";
}

/// A table under construction: `.input(..)` and `.output(..)` in the
/// order the node opens them.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct Ports(pub Vec<Port>);

impl Ports {
    pub fn input(self, topic: impl Into<String>, type_name: &'static str, qos: Qos) -> Self {
        self.with(topic.into(), type_name, qos, Direction::In)
    }

    pub fn output(self, topic: impl Into<String>, type_name: &'static str, qos: Qos) -> Self {
        self.with(topic.into(), type_name, qos, Direction::Out)
    }

    fn with(
        mut self,
        topic: String,
        type_name: &'static str,
        qos: Qos,
        direction: Direction,
    ) -> Self {
        self.0.push(Port {
            topic,
            type_name,
            qos,
            direction,
        });
        self
    }

    /// The index of port `topic` in `direction`, if the table has it.
    pub fn index(&self, topic: &str, direction: Direction) -> Option<usize> {
        self.0
            .iter()
            .position(|p| p.topic == topic && p.direction == direction)
    }

    /// The port `topic` in `direction`, if the table has it.
    pub fn find(&self, topic: &str, direction: Direction) -> Option<&Port> {
        self.0
            .iter()
            .find(|p| p.topic == topic && p.direction == direction)
    }
}
