//! `taut topic pub-pose`: publish a geometry_msgs/PoseStamped a few times
//! (as `ros2 topic pub` would), e.g. an EE target for the master. With
//! `--raw` the numbers are sent as given, NaN included: for robustness tests.

use std::time::Duration;

use clap::Subcommand;
use taut_msgs::PoseStamped;
use taut_ros::{RosNode, configure, qos};

use crate::Failure;

/// `taut param dump NODE`: a node's parameters through its ROS 2 parameter
/// services, as JSON {name: value}.
#[derive(Subcommand)]
pub enum ParamCommand {
    Dump {
        /// Fully qualified node name, e.g. /base_1/base.
        node: String,
        #[arg(long, default_value_t = 10.0)]
        timeout: f64,
    },
}

pub fn run_param(cmd: ParamCommand) -> Result<(), Failure> {
    let ParamCommand::Dump {
        node: target,
        timeout,
    } = cmd;
    let (_, cfg) = configure(&[], "taut_param", "/").map_err(|e| Failure::Input(e.to_string()))?;
    let mut node = RosNode::new(cfg).map_err(|e| Failure::Compute(e.to_string()))?;
    let params = node
        .remote_parameters(&target, Duration::from_secs_f64(timeout))
        .map_err(|e| Failure::Compute(e.to_string()))?;
    let map: serde_json::Map<String, serde_json::Value> = params
        .into_iter()
        .map(|(k, v)| (k, serde_json::Value::String(v)))
        .collect();
    println!("{}", serde_json::Value::Object(map));
    Ok(())
}

#[derive(Subcommand)]
pub enum TopicCommand {
    PubPose {
        #[arg(long, default_value = "/ee_target")]
        topic: String,
        /// x,y,z,roll,pitch,yaw (xyz Euler) [m, rad].
        #[arg(long, allow_hyphen_values = true)]
        pose: String,
        #[arg(long, default_value_t = 5)]
        count: u32,
        /// Seconds to wait for subscribers before publishing.
        #[arg(long, default_value_t = 1.0)]
        wait: f64,
    },
}

pub fn run(cmd: TopicCommand) -> Result<(), Failure> {
    let TopicCommand::PubPose {
        topic,
        pose,
        count,
        wait,
    } = cmd;
    let zeta = crate::pose6_raw(&pose)?;
    let (_, cfg) =
        configure(&[], "taut_topic_pub", "/").map_err(|e| Failure::Input(e.to_string()))?;
    let mut node = RosNode::new(cfg).map_err(|e| Failure::Compute(e.to_string()))?;
    let publisher = node
        .publisher::<PoseStamped>(&topic, qos::command())
        .map_err(|e| Failure::Compute(e.to_string()))?;
    std::thread::sleep(Duration::from_secs_f64(wait));
    let mut msg = taut_ros::convert::pose_stamped(
        &taut_core::node::PoseQ::from_zeta(&zeta),
        taut_ros::now(),
        "world",
    );
    // Keep non-finite input as given (the rotation of a NaN angle is NaN anyway).
    msg.pose.position = taut_msgs::Point {
        x: zeta[0],
        y: zeta[1],
        z: zeta[2],
    };
    for _ in 0..count {
        publisher
            .publish(msg.clone())
            .map_err(|e| Failure::Compute(e.to_string()))?;
        std::thread::sleep(Duration::from_millis(100));
    }
    Ok(())
}

/// `taut estop [--release]`: publishes the fleet's emergency stop.
pub fn estop(engaged: bool, linger: f64) -> Result<(), Failure> {
    if !(linger.is_finite() && linger >= 0.0) {
        return Err(Failure::Input(format!("--linger: {linger} is not a time")));
    }
    let (_, cfg) = configure(&[], "taut_estop", "/").map_err(|e| Failure::Input(e.to_string()))?;
    let mut node = RosNode::new(cfg).map_err(|e| Failure::Compute(e.to_string()))?;
    let publisher = node
        .publisher::<taut_msgs::Bool>("/emergency_stop", qos::latched())
        .map_err(|e| Failure::Compute(e.to_string()))?;
    publisher
        .publish(taut_msgs::Bool { data: engaged })
        .map_err(|e| Failure::Compute(e.to_string()))?;
    eprintln!(
        "estop: {} published; staying {linger} s for late joiners",
        if engaged { "stop" } else { "release" }
    );
    std::thread::sleep(Duration::from_secs_f64(linger));
    println!("{}", serde_json::json!({"emergency_stop": engaged}));
    Ok(())
}
