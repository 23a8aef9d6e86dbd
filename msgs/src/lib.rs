//! taut_msgs: the ROS 2 message types taut speaks, one module per ROS
//! package. Standard types (the field layout of ros2/common_interfaces,
//! serialized as CDR by serde) and taut's own ([`taut`], package taut_msgs), whose source
//! of truth is `msg/*.msg` and `action/*.action`; `tests/conformance.rs`
//! checks every struct against its .msg/.action file (field names, types,
//! order, constants). Every type is also re-exported at the crate root.
//!
//! Every type knows its ROS name (`pkg/msg/Type`) and its full definition:
//! its own fields followed by each dependency as rosbag2 writes mcap schemas
//! (`====` line, `MSG: pkg/Type`, fields). Definitions here carry the fields
//! and constants only, not the upstream comments.

pub mod builtin_interfaces;
pub mod diagnostic_msgs;
pub mod geometry_msgs;
pub mod lifecycle_msgs;
pub mod nav_msgs;
pub mod rcl_interfaces;
pub mod rosgraph_msgs;
pub mod sensor_msgs;
pub mod std_msgs;
pub mod taut;
pub mod tf2_msgs;
pub mod visualization_msgs;

pub use builtin_interfaces::*;
pub use diagnostic_msgs::*;
pub use geometry_msgs::*;
pub use lifecycle_msgs::*;
pub use nav_msgs::*;
pub use rcl_interfaces::*;
pub use rosgraph_msgs::*;
pub use sensor_msgs::*;
pub use std_msgs::*;
pub use taut::*;
pub use tf2_msgs::*;
pub use visualization_msgs::*;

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

/// A ROS 2 action type: its goal, result and feedback messages.
pub trait RosAction {
    type Goal;
    type Result;
    type Feedback;
    const PACKAGE: &'static str;
    const NAME: &'static str;
    /// The `.action` file: goal, result and feedback fields, `---` apart.
    const DEFINITION: &'static str;

    /// "taut_msgs/action/MoveTo"
    fn ros_name() -> String {
        format!("{}/action/{}", Self::PACKAGE, Self::NAME)
    }

    /// The result of a goal that ends without doing its work.
    fn failed(why: &str) -> Self::Result;
}

macro_rules! ros_action {
    ($action:ident, $pkg:literal, $name:literal, $definition:expr,
     $goal:ident, $result:ident, $feedback:ident, $failed:expr) => {
        /// The action type (its messages: goal, result, feedback).
        pub struct $action;
        impl RosAction for $action {
            type Goal = $goal;
            type Result = $result;
            type Feedback = $feedback;
            const PACKAGE: &'static str = $pkg;
            const NAME: &'static str = $name;
            const DEFINITION: &'static str = $definition;
            fn failed(why: &str) -> $result {
                let f: fn(&str) -> $result = $failed;
                f(why)
            }
        }
        #[cfg(feature = "ros")]
        impl ros2_client::Message for $goal {}
        #[cfg(feature = "ros")]
        impl ros2_client::Message for $result {}
        #[cfg(feature = "ros")]
        impl ros2_client::Message for $feedback {}
    };
}
pub(crate) use ros_action;
pub(crate) use ros_message;

/// Calls `$m!(Time, Duration, ...)` with every message type taut knows (the
/// names must be in scope where it expands: `use taut_msgs::*`).
#[macro_export]
macro_rules! for_all_messages {
    ($m:ident) => {
        $m!(
            Time,
            Duration,
            Header,
            Bool,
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
            PoseArray,
            JointState,
            Imu,
            Odometry,
            NavPath,
            KeyValue,
            DiagnosticStatus,
            DiagnosticArray,
            TfMessage,
            CableCommand,
            Clock,
            Log,
            StdString,
            ColorRGBA,
            CompressedImage,
            UVCoordinate,
            MeshFile,
            Marker,
            MarkerArray,
            CalibrationResult,
            State,
            Transition,
            TransitionDescription,
            TransitionEvent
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

/// Calls `$m!(MoveTo, ...)` with every action type taut knows.
#[macro_export]
macro_rules! for_all_actions {
    ($m:ident) => {
        $m!(Calibrate, CalibrateRouting, FollowPath, MoveTo)
    };
}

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
