//! `taut topic pub-pose`: publish a geometry_msgs/PoseStamped a few times
//! (as `ros2 topic pub` would), e.g. an EE target for the master. With
//! `--raw` the numbers are sent as given, NaN included: for robustness tests.

use std::time::Duration;

use clap::Subcommand;
use taut_msgs::PoseStamped;
use taut_ros::param_client::{ParamClient, params_yaml};
use taut_ros::{RosNode, configure, qos};

use crate::Failure;

/// `taut param`: another node's parameters through its ROS 2 parameter
/// services, as `ros2 param` does.
#[derive(Subcommand)]
pub enum ParamCommand {
    /// Every parameter (given and defaults) as a params file that
    /// `--params-file` loads back (`--json`: one JSON object).
    Dump {
        /// Fully qualified node name, e.g. /base_1/base.
        node: String,
        #[arg(long)]
        json: bool,
        /// Write the file here instead of stdout.
        #[arg(long, short)]
        output: Option<std::path::PathBuf>,
        #[arg(long, default_value_t = 10.0)]
        timeout: f64,
    },
    /// Sets one parameter of a running node; a value it refuses exits 1
    /// with the node's reason, and nothing changes.
    Set {
        node: String,
        name: String,
        /// As after `-p NAME:=`: 0.2, 3, true, [0.0, 0.1, 0.5], text.
        #[arg(allow_hyphen_values = true)]
        value: String,
        #[arg(long, default_value_t = 10.0)]
        timeout: f64,
    },
}

fn param_value_json(v: &taut_ros::params::ParamValue) -> serde_json::Value {
    use taut_ros::params::ParamValue as P;
    match v {
        P::Bool(b) => (*b).into(),
        P::Integer(i) => (*i).into(),
        P::Double(d) => (*d).into(),
        P::String(s) => s.clone().into(),
        P::BoolArray(a) => a.clone().into(),
        P::IntegerArray(a) => a.clone().into(),
        P::DoubleArray(a) => a.clone().into(),
        P::StringArray(a) => a.clone().into(),
    }
}

pub fn run_param(cmd: ParamCommand) -> Result<(), Failure> {
    let (_, cfg) = configure(&[], "taut_param", "/").map_err(|e| Failure::Input(e.to_string()))?;
    let mut node = RosNode::new(cfg).map_err(|e| Failure::Compute(e.to_string()))?;
    let compute = |e: taut_ros::RosError| Failure::Compute(e.to_string());
    match cmd {
        ParamCommand::Dump {
            node: target,
            json,
            output,
            timeout,
        } => {
            let client = ParamClient::new(&mut node, &target).map_err(compute)?;
            let params = client
                .all(Duration::from_secs_f64(timeout))
                .map_err(compute)?;
            let text = if json {
                let map: serde_json::Map<String, serde_json::Value> = params
                    .iter()
                    .map(|(k, v)| (k.clone(), param_value_json(v)))
                    .collect();
                format!("{}\n", serde_json::Value::Object(map))
            } else {
                params_yaml(&target, &params)
            };
            match output {
                Some(path) => std::fs::write(&path, text)
                    .map_err(|e| Failure::Input(format!("{}: {e}", path.display())))?,
                None => print!("{text}"),
            }
        }
        ParamCommand::Set {
            node: target,
            name,
            value,
            timeout,
        } => {
            let v = taut_ros::params::parse_value(&value)
                .map_err(|e| Failure::Input(format!("{name}:={value}: {e}")))?;
            let client = ParamClient::new(&mut node, &target).map_err(compute)?;
            let results = client
                .set(&[(name.clone(), v)], Duration::from_secs_f64(timeout))
                .map_err(compute)?;
            match results.into_iter().next() {
                Some(Ok(())) => println!("{target}: {name} set to {value}"),
                Some(Err(reason)) => {
                    return Err(Failure::Compute(format!(
                        "{target} refused {name}:={value}: {reason}"
                    )));
                }
                None => return Err(Failure::Compute(format!("{target}: no result"))),
            }
        }
    }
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
        taut_ros::runtime::wall_clock(),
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
