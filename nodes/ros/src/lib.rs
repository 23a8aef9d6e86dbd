//! taut_ros: the only crate of taut that knows DDS. It turns argv and the
//! environment into a configured ROS 2 node (ros2-client over RustDDS), and
//! gives the node crates typed publishers and subscriptions of taut_msgs.

pub mod action;
pub mod args;
pub mod convert;
pub mod dds_threads;
pub mod lifecycle_client;
pub mod lifecycle_server;
pub mod logging;
pub mod param_client;
pub mod param_server;
pub mod player;
pub mod raw;
pub mod runtime;
pub mod transport;
pub mod type_description;
pub mod util;

/// ROS 2 parameters (pure, in taut_core).
pub use taut_core::params;

pub use action::{Action, ActionClient, ActionServer, CallOutcome, GoalRequest};
pub use runtime::{
    LiveParameters, NodeConfig, Publisher, QosProfile, RosError, RosNode, Subscription,
    TEARDOWN_GRACE, configure, exit_within, now, qos, should_stop, shutdown_flag,
};
