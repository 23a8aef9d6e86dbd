//! `taut lifecycle`: a managed node's state, and its transitions, through
//! its lifecycle services (what `ros2 lifecycle get|set` does).

use std::time::Duration;

use clap::Subcommand;
use taut_ros::lifecycle_client::LifecycleClient;
use taut_ros::{RosNode, configure};

use crate::Failure;

#[derive(Subcommand)]
pub enum LifecycleCommand {
    /// A managed node's state, as `ros2 lifecycle get` prints it:
    /// `inactive [2]`.
    Get {
        /// The node, /ns/name.
        node: String,
        #[arg(long, default_value_t = 10.0)]
        timeout: f64,
    },
    /// Asks a managed node for a transition: configure, cleanup, activate,
    /// deactivate, shutdown, or its lifecycle_msgs id. Exit 1 when the node
    /// refuses it or its hook fails.
    Set {
        node: String,
        transition: String,
        #[arg(long, default_value_t = 10.0)]
        timeout: f64,
    },
}

/// The transition `what` names: (id, label) for the request.
fn transition(what: &str) -> Result<(u8, String), Failure> {
    const LABELS: [&str; 5] = ["configure", "cleanup", "activate", "deactivate", "shutdown"];
    if let Ok(id) = what.parse::<u8>() {
        return Ok((id, String::new()));
    }
    if LABELS.contains(&what) {
        return Ok((0, what.to_string()));
    }
    Err(Failure::Input(format!(
        "transition `{what}`: expected one of {} or an id",
        LABELS.join(", ")
    )))
}

pub fn run(cmd: LifecycleCommand) -> Result<(), Failure> {
    let (_, cfg) =
        configure(&[], "taut_lifecycle", "/").map_err(|e| Failure::Input(e.to_string()))?;
    let compute = |e: taut_ros::RosError| Failure::Compute(e.to_string());
    let mut ros = RosNode::new(cfg).map_err(compute)?;
    match cmd {
        LifecycleCommand::Get { node, timeout } => {
            let client = LifecycleClient::new(&mut ros, &node).map_err(compute)?;
            let s = client
                .state(Duration::from_secs_f64(timeout))
                .map_err(compute)?;
            println!("{} [{}]", s.label, s.id);
            Ok(())
        }
        LifecycleCommand::Set {
            node,
            transition: what,
            timeout,
        } => {
            let (id, label) = transition(&what)?;
            let client = LifecycleClient::new(&mut ros, &node).map_err(compute)?;
            let t = Duration::from_secs_f64(timeout);
            if client.change(id, &label, t).map_err(compute)? {
                println!("Transitioning successful");
                Ok(())
            } else {
                Err(Failure::Compute(format!(
                    "Transitioning failed: {node} refused {what} (or its hook failed)"
                )))
            }
        }
    }
}
