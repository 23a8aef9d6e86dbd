//! taut_ros: the only crate of taut that knows DDS. It turns argv and the
//! environment into a configured ROS 2 node (ros2-client over RustDDS), and
//! gives the node crates typed publishers and subscriptions of taut_msgs.

pub mod action;
pub mod args;
pub mod params;
pub mod raw;
pub mod runtime;

pub use runtime::{NodeConfig, RosError, RosNode, configure, now, qos, should_stop, shutdown_flag};
pub mod util;
