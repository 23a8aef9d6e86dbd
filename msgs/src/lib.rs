//! taut_msgs: the ROS 2 message types taut speaks. Standard types (the
//! field layout of ros2/common_interfaces, serialized as CDR by serde) and
//! taut's own, whose source of truth is `msg/*.msg`.
//!
//! Every type knows its ROS name (`pkg/msg/Type`) and its full definition:
//! its own fields followed by each dependency as rosbag2 writes mcap schemas
//! (`====` line, `MSG: pkg/Type`, fields). Definitions here carry the fields
//! and constants only, not the upstream comments.

use serde::{Deserialize, Serialize};
use serde_big_array::BigArray;

/// A ROS 2 message type.
pub trait RosMessage {
    /// Package, e.g. "sensor_msgs".
    const PACKAGE: &'static str;
    /// Type name, e.g. "JointState".
    const NAME: &'static str;
    /// "sensor_msgs/JointState", as in a definition's `MSG:` line.
    const FULL: &'static str;
    /// This type's own fields (one per line, `type name`).
    const FIELDS: &'static str;
    /// Direct and indirect dependencies: (pkg/Type, fields).
    fn dependencies() -> Vec<(&'static str, &'static str)>;

    /// "sensor_msgs/msg/JointState"
    fn ros_name() -> String {
        format!("{}/msg/{}", Self::PACKAGE, Self::NAME)
    }

    /// The DDS type name, "sensor_msgs::msg::dds_::JointState_".
    fn dds_name() -> String {
        format!("{}::msg::dds_::{}_", Self::PACKAGE, Self::NAME)
    }

    /// Full definition as in rosbag2 mcap schemas (`ros2msg` encoding).
    fn definition() -> String {
        let mut text = Self::FIELDS.to_string();
        for (name, fields) in Self::dependencies() {
            text.push_str("\n================================================================================\nMSG: ");
            text.push_str(name);
            text.push('\n');
            text.push_str(fields);
        }
        text
    }
}

macro_rules! ros_message {
    ($ty:ident, $pkg:literal, $name:literal, $fields:expr, [$($dep:ident),*]) => {
        #[cfg(feature = "ros")]
        impl ros2_client::Message for $ty {}
        impl RosMessage for $ty {
            const PACKAGE: &'static str = $pkg;
            const NAME: &'static str = $name;
            const FULL: &'static str = concat!($pkg, "/", $name);
            const FIELDS: &'static str = $fields;
            fn dependencies() -> Vec<(&'static str, &'static str)> {
                #[allow(unused_mut)]
                let mut deps: Vec<(&'static str, &'static str)> = Vec::new();
                $(
                    let own = (<$dep as RosMessage>::FULL, <$dep as RosMessage>::FIELDS);
                    if !deps.contains(&own) { deps.push(own); }
                    for d in <$dep as RosMessage>::dependencies() {
                        if !deps.contains(&d) { deps.push(d); }
                    }
                )*
                deps
            }
        }
    };
}

// ---------------------------------------------------------------- builtin_interfaces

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

// ---------------------------------------------------------------- std_msgs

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

// ---------------------------------------------------------------- geometry_msgs

#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct Vector3 {
    pub x: f64,
    pub y: f64,
    pub z: f64,
}
ros_message!(
    Vector3,
    "geometry_msgs",
    "Vector3",
    "float64 x\nfloat64 y\nfloat64 z\n",
    []
);

#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct Point {
    pub x: f64,
    pub y: f64,
    pub z: f64,
}
ros_message!(
    Point,
    "geometry_msgs",
    "Point",
    "float64 x\nfloat64 y\nfloat64 z\n",
    []
);

#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Quaternion {
    pub x: f64,
    pub y: f64,
    pub z: f64,
    pub w: f64,
}
ros_message!(
    Quaternion,
    "geometry_msgs",
    "Quaternion",
    "float64 x 0\nfloat64 y 0\nfloat64 z 0\nfloat64 w 1\n",
    []
);

impl Default for Quaternion {
    fn default() -> Self {
        Self {
            x: 0.0,
            y: 0.0,
            z: 0.0,
            w: 1.0,
        }
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct Pose {
    pub position: Point,
    pub orientation: Quaternion,
}
ros_message!(
    Pose,
    "geometry_msgs",
    "Pose",
    "Point position\nQuaternion orientation\n",
    [Point, Quaternion]
);

#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct PoseWithCovariance {
    pub pose: Pose,
    #[serde(with = "BigArray")]
    pub covariance: [f64; 36],
}
ros_message!(
    PoseWithCovariance,
    "geometry_msgs",
    "PoseWithCovariance",
    "Pose pose\nfloat64[36] covariance\n",
    [Pose]
);

impl Default for PoseWithCovariance {
    fn default() -> Self {
        Self {
            pose: Pose::default(),
            covariance: [0.0; 36],
        }
    }
}

#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct PoseWithCovarianceStamped {
    pub header: Header,
    pub pose: PoseWithCovariance,
}
ros_message!(
    PoseWithCovarianceStamped,
    "geometry_msgs",
    "PoseWithCovarianceStamped",
    "std_msgs/Header header\nPoseWithCovariance pose\n",
    [Header, PoseWithCovariance]
);

#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct Twist {
    pub linear: Vector3,
    pub angular: Vector3,
}
ros_message!(
    Twist,
    "geometry_msgs",
    "Twist",
    "Vector3 linear\nVector3 angular\n",
    [Vector3]
);

#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct TwistWithCovariance {
    pub twist: Twist,
    #[serde(with = "BigArray")]
    pub covariance: [f64; 36],
}
ros_message!(
    TwistWithCovariance,
    "geometry_msgs",
    "TwistWithCovariance",
    "Twist twist\nfloat64[36] covariance\n",
    [Twist]
);

impl Default for TwistWithCovariance {
    fn default() -> Self {
        Self {
            twist: Twist::default(),
            covariance: [0.0; 36],
        }
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct Wrench {
    pub force: Vector3,
    pub torque: Vector3,
}
ros_message!(
    Wrench,
    "geometry_msgs",
    "Wrench",
    "Vector3 force\nVector3 torque\n",
    [Vector3]
);

#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct WrenchStamped {
    pub header: Header,
    pub wrench: Wrench,
}
ros_message!(
    WrenchStamped,
    "geometry_msgs",
    "WrenchStamped",
    "std_msgs/Header header\nWrench wrench\n",
    [Header, Wrench]
);

#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct Transform {
    pub translation: Vector3,
    pub rotation: Quaternion,
}
ros_message!(
    Transform,
    "geometry_msgs",
    "Transform",
    "Vector3 translation\nQuaternion rotation\n",
    [Vector3, Quaternion]
);

#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct TransformStamped {
    pub header: Header,
    pub child_frame_id: String,
    pub transform: Transform,
}
ros_message!(
    TransformStamped,
    "geometry_msgs",
    "TransformStamped",
    "std_msgs/Header header\nstring child_frame_id\nTransform transform\n",
    [Header, Transform]
);

#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct PoseStamped {
    pub header: Header,
    pub pose: Pose,
}
ros_message!(
    PoseStamped,
    "geometry_msgs",
    "PoseStamped",
    "std_msgs/Header header\nPose pose\n",
    [Header, Pose]
);

// ---------------------------------------------------------------- sensor_msgs

/// Cables as joints: position = length [m], effort = tension [N]; swivel
/// pulleys as joints too (position = angle [rad]).
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct JointState {
    pub header: Header,
    pub name: Vec<String>,
    pub position: Vec<f64>,
    pub velocity: Vec<f64>,
    pub effort: Vec<f64>,
}
ros_message!(
    JointState,
    "sensor_msgs",
    "JointState",
    "std_msgs/Header header\nstring[] name\nfloat64[] position\nfloat64[] velocity\nfloat64[] effort\n",
    [Header]
);

#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct Imu {
    pub header: Header,
    pub orientation: Quaternion,
    pub orientation_covariance: [f64; 9],
    pub angular_velocity: Vector3,
    pub angular_velocity_covariance: [f64; 9],
    pub linear_acceleration: Vector3,
    pub linear_acceleration_covariance: [f64; 9],
}
ros_message!(
    Imu,
    "sensor_msgs",
    "Imu",
    "std_msgs/Header header\ngeometry_msgs/Quaternion orientation\nfloat64[9] orientation_covariance\ngeometry_msgs/Vector3 angular_velocity\nfloat64[9] angular_velocity_covariance\ngeometry_msgs/Vector3 linear_acceleration\nfloat64[9] linear_acceleration_covariance\n",
    [Header, Quaternion, Vector3]
);

// ---------------------------------------------------------------- nav_msgs

#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct Odometry {
    pub header: Header,
    pub child_frame_id: String,
    pub pose: PoseWithCovariance,
    pub twist: TwistWithCovariance,
}
ros_message!(
    Odometry,
    "nav_msgs",
    "Odometry",
    "std_msgs/Header header\nstring child_frame_id\ngeometry_msgs/PoseWithCovariance pose\ngeometry_msgs/TwistWithCovariance twist\n",
    [Header, PoseWithCovariance, TwistWithCovariance]
);

// ---------------------------------------------------------------- diagnostic_msgs

#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct KeyValue {
    pub key: String,
    pub value: String,
}
ros_message!(
    KeyValue,
    "diagnostic_msgs",
    "KeyValue",
    "string key\nstring value\n",
    []
);

#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct DiagnosticStatus {
    pub level: u8,
    pub name: String,
    pub message: String,
    pub hardware_id: String,
    pub values: Vec<KeyValue>,
}
ros_message!(
    DiagnosticStatus,
    "diagnostic_msgs",
    "DiagnosticStatus",
    "byte OK=0\nbyte WARN=1\nbyte ERROR=2\nbyte STALE=3\nbyte level\nstring name\nstring message\nstring hardware_id\nKeyValue[] values\n",
    [KeyValue]
);

impl DiagnosticStatus {
    pub const OK: u8 = 0;
    pub const WARN: u8 = 1;
    pub const ERROR: u8 = 2;
    pub const STALE: u8 = 3;
}

#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct DiagnosticArray {
    pub header: Header,
    pub status: Vec<DiagnosticStatus>,
}
ros_message!(
    DiagnosticArray,
    "diagnostic_msgs",
    "DiagnosticArray",
    "std_msgs/Header header\nDiagnosticStatus[] status\n",
    [Header, DiagnosticStatus]
);

// ---------------------------------------------------------------- tf2_msgs

#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct TfMessage {
    pub transforms: Vec<TransformStamped>,
}
ros_message!(
    TfMessage,
    "tf2_msgs",
    "TFMessage",
    "geometry_msgs/TransformStamped[] transforms\n",
    [TransformStamped]
);

// ---------------------------------------------------------------- taut_msgs

/// Master -> base: `msg/CableCommand.msg`.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct CableCommand {
    pub header: Header,
    pub sequence: u64,
    pub names: Vec<String>,
    pub target_lengths: Vec<f64>,
    pub target_tensions: Vec<f64>,
    pub control_time: Duration,
}
ros_message!(
    CableCommand,
    "taut_msgs",
    "CableCommand",
    include_str!("../msg/CableCommand.msg"),
    [Header, Duration]
);

/// `msg/CalibrationResult.msg`.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct CalibrationResult {
    pub header: Header,
    pub method: String,
    pub euler: String,
    pub zeta0: [f64; 6],
    pub l0: Vec<f64>,
    pub sigma0: Vec<f64>,
    pub chi0: f64,
    pub samples_used: u32,
    pub residual_rms_tension: f64,
    pub residual_rms_length: f64,
    pub residual_rms_swivel: f64,
    pub residual_rms_euler: f64,
    pub cost: f64,
    pub solve_time: f64,
}
ros_message!(
    CalibrationResult,
    "taut_msgs",
    "CalibrationResult",
    include_str!("../msg/CalibrationResult.msg"),
    [Header]
);

/// Goal of `action/Calibrate.action`.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct CalibrateGoal {
    pub acquire: bool,
    pub sensors: String,
}

/// Result of `action/Calibrate.action`.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct CalibrateResult {
    pub success: bool,
    pub message: String,
    pub result: CalibrationResult,
}

/// Feedback of `action/Calibrate.action`.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct CalibrateFeedback {
    pub phase: String,
    pub samples: u32,
    pub setpoints_reached: u32,
}

#[cfg(feature = "ros")]
impl ros2_client::Message for CalibrateGoal {}
#[cfg(feature = "ros")]
impl ros2_client::Message for CalibrateResult {}
#[cfg(feature = "ros")]
impl ros2_client::Message for CalibrateFeedback {}

/// Goal of `action/CalibrateRouting.action`.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct CalibrateRoutingGoal {
    pub min_poses: u32,
}

/// Result of `action/CalibrateRouting.action`.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct CalibrateRoutingResult {
    pub success: bool,
    pub message: String,
    pub poses: u32,
    pub rank: u32,
    pub condition: f64,
    pub rms_nominal: f64,
    pub rms_calibrated: f64,
    pub names: Vec<String>,
    pub nominal: Vec<f64>,
    pub estimate: Vec<f64>,
    pub std_dev: Vec<f64>,
    pub identifiable: Vec<bool>,
    pub unidentifiable: Vec<String>,
}

/// Feedback of `action/CalibrateRouting.action`.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct CalibrateRoutingFeedback {
    pub poses: u32,
}

#[cfg(feature = "ros")]
impl ros2_client::Message for CalibrateRoutingGoal {}
#[cfg(feature = "ros")]
impl ros2_client::Message for CalibrateRoutingResult {}
#[cfg(feature = "ros")]
impl ros2_client::Message for CalibrateRoutingFeedback {}

// ---------------------------------------------------------------- rosgraph_msgs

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

// ---------------------------------------------------------------- registry

/// Calls `$m!(Time, Duration, ...)` with every message type taut knows (the
/// names must be in scope where it expands: `use taut_msgs::*`).
#[macro_export]
macro_rules! for_all_messages {
    ($m:ident) => {
        $m!(
            Time,
            Duration,
            Header,
            Vector3,
            Point,
            Quaternion,
            Pose,
            PoseWithCovariance,
            PoseWithCovarianceStamped,
            Twist,
            TwistWithCovariance,
            Wrench,
            WrenchStamped,
            Transform,
            TransformStamped,
            PoseStamped,
            JointState,
            Imu,
            Odometry,
            KeyValue,
            DiagnosticStatus,
            DiagnosticArray,
            TfMessage,
            CableCommand,
            Clock,
            CalibrationResult
        )
    };
}

/// Full definition (mcap `ros2msg` schema) of every message type taut knows,
/// by ROS name ("sensor_msgs/msg/JointState"). None for other types: the
/// recorder still records them, with an empty schema.
pub fn definition_of(ros_name: &str) -> Option<String> {
    macro_rules! lookup {
        ($($ty:ident),*) => {
            $(if ros_name == <$ty as RosMessage>::ros_name() {
                return Some(<$ty as RosMessage>::definition());
            })*
        };
    }
    for_all_messages!(lookup);
    None
}

// ---------------------------------------------------------------- taut_msgs/action/MoveTo

/// Goal of `action/MoveTo.action`.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct MoveToGoal {
    pub target: Pose,
    pub duration: f64,
}

/// Result of `action/MoveTo.action`.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct MoveToResult {
    pub success: bool,
    pub message: String,
    pub position_error: f64,
}

/// Feedback of `action/MoveTo.action`.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct MoveToFeedback {
    pub progress: f64,
}

#[cfg(feature = "ros")]
impl ros2_client::Message for MoveToGoal {}
#[cfg(feature = "ros")]
impl ros2_client::Message for MoveToResult {}
#[cfg(feature = "ros")]
impl ros2_client::Message for MoveToFeedback {}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_follow_ros_conventions() {
        assert_eq!(JointState::ros_name(), "sensor_msgs/msg/JointState");
        assert_eq!(
            JointState::dds_name(),
            "sensor_msgs::msg::dds_::JointState_"
        );
        assert_eq!(TfMessage::ros_name(), "tf2_msgs/msg/TFMessage");
        assert_eq!(
            definition_of("sensor_msgs/msg/JointState"),
            Some(JointState::definition())
        );
        assert_eq!(
            definition_of("rosgraph_msgs/msg/Clock"),
            Some(Clock::definition())
        );
        assert_eq!(definition_of("unknown_msgs/msg/Thing"), None);
    }

    #[test]
    fn definitions_list_every_dependency_once() {
        let def = Odometry::definition();
        for dep in [
            "MSG: std_msgs/Header",
            "MSG: builtin_interfaces/Time",
            "MSG: geometry_msgs/PoseWithCovariance",
            "MSG: geometry_msgs/Pose",
            "MSG: geometry_msgs/Point",
            "MSG: geometry_msgs/Quaternion",
            "MSG: geometry_msgs/TwistWithCovariance",
            "MSG: geometry_msgs/Twist",
            "MSG: geometry_msgs/Vector3",
        ] {
            assert_eq!(
                def.matches(&format!("{dep}\n")).count(),
                1,
                "{dep} in\n{def}"
            );
        }
        assert!(def.starts_with("std_msgs/Header header\n"));
        assert!(CableCommand::definition().contains("float64[] target_lengths"));
    }

    #[test]
    fn time_conversions() {
        let t = Time::from_seconds(12.25);
        assert_eq!((t.sec, t.nanosec), (12, 250_000_000));
        assert!((t.seconds() - 12.25).abs() < 1e-12);
        assert_eq!(Time::from_seconds(-1.0), Time::default());
    }
}
