//! `taut action ...`: call an action synchronously: send the goal, wait for
//! it to be accepted and done, print the result as JSON. Exit 0 when it
//! succeeded, 1 when it was rejected or aborted (or no server answered).
//! - `move-to`: an EE move through the master's `/move_to`.
//! - `calibrate`: the calibration node's `calibrate` (initial pose).

use std::time::{Duration, Instant};

use clap::Subcommand;
use serde_json::{Value, json};
use taut_core::node::PoseQ;
use taut_msgs::{
    Calibrate, CalibrateFeedback, CalibrateGoal, CalibrateRouting, CalibrateRoutingGoal, MoveTo,
    MoveToGoal,
};
use taut_ros::{CallOutcome, RosNode, configure};

use crate::Failure;

#[derive(Subcommand)]
pub enum ActionCommand {
    MoveTo {
        /// x,y,z,roll,pitch,yaw (xyz Euler) [m, rad].
        #[arg(long, allow_hyphen_values = true)]
        pose: String,
        /// Seconds for the move.
        #[arg(long, default_value_t = 2.0)]
        duration: f64,
        /// Give up after this many seconds.
        #[arg(long, default_value_t = 15.0)]
        timeout: f64,
    },
    /// Initial-pose self-calibration through a calibration node's action.
    Calibrate {
        /// The action's name (the node's namespace + `/calibrate`).
        #[arg(long, default_value = "/calibrate")]
        name: String,
        /// Drive the robot through the planned grid first.
        #[arg(long)]
        acquire: bool,
        /// tlse | lse | unified (default: the node's parameter).
        #[arg(long, default_value = "")]
        sensors: String,
        #[arg(long, default_value_t = 600.0)]
        timeout: f64,
    },
    /// Routing self-calibration through a calibration node in routing mode.
    CalibrateRouting {
        #[arg(long, default_value = "/calibrate_routing")]
        name: String,
        /// Refuse with fewer measured poses.
        #[arg(long, default_value_t = 0)]
        min_poses: u32,
        #[arg(long, default_value_t = 60.0)]
        timeout: f64,
    },
}

/// Sends `goal` to action `A` at `name`, waits for its result; a rejected
/// goal prints `{"accepted": false}` and fails.
fn call<A: taut_ros::Action>(
    name: &str,
    goal: A::Goal,
    timeout: f64,
    feedback: impl FnMut(A::Feedback),
) -> Result<(String, A::Result), Failure> {
    let (_, cfg) = configure(&[], "taut_action", "/").map_err(|e| Failure::Input(e.to_string()))?;
    let mut node = RosNode::new(cfg).map_err(|e| Failure::Compute(e.to_string()))?;
    let client = node
        .action_client::<A>(name)
        .map_err(|e| Failure::Compute(e.to_string()))?;
    match client
        .call(goal, Duration::from_secs_f64(timeout), feedback)
        .map_err(|e| Failure::Compute(e.to_string()))?
    {
        CallOutcome::Rejected => {
            println!("{}", json!({"accepted": false}));
            Err(Failure::Compute(format!("{name} rejected the goal")))
        }
        CallOutcome::Done { status, result } => Ok((status, result)),
    }
}

fn report(out: Value, success: bool, message: &str) -> Result<(), Failure> {
    println!("{out}");
    if success {
        Ok(())
    } else {
        Err(Failure::Compute(message.to_string()))
    }
}

pub fn run(cmd: ActionCommand) -> Result<(), Failure> {
    match cmd {
        ActionCommand::MoveTo {
            pose,
            duration,
            timeout,
        } => {
            let zeta = crate::pose6_raw(&pose)?;
            let mut target = PoseQ::from_zeta(&zeta);
            // Non-finite input as given: the master must refuse it.
            target.position = [zeta[0], zeta[1], zeta[2]];
            let goal = MoveToGoal {
                target: taut_ros::convert::pose(&target),
                duration,
            };
            let started = Instant::now();
            let mut last_progress = 0.0;
            let (status, result) =
                call::<MoveTo>("/move_to", goal, timeout, |f| last_progress = f.progress)?;
            let out = json!({
                "accepted": true,
                "status": status,
                "success": result.success,
                "message": result.message,
                "position_error": result.position_error,
                "last_feedback": last_progress,
                "seconds": started.elapsed().as_secs_f64(),
            });
            report(out, result.success, &result.message)
        }
        ActionCommand::Calibrate {
            name,
            acquire,
            sensors,
            timeout,
        } => {
            let started = Instant::now();
            let mut last = CalibrateFeedback::default();
            let (status, r) =
                call::<Calibrate>(&name, CalibrateGoal { acquire, sensors }, timeout, |f| {
                    last = f
                })?;
            let c = &r.result;
            let out = json!({
                "accepted": true,
                "status": status,
                "success": r.success,
                "message": r.message,
                "zeta0": c.zeta0,
                "t0": c.header.stamp.seconds(),
                "k": c.samples_used,
                "l0": c.l0,
                "sigma0": c.sigma0,
                "chi0": c.chi0,
                "method": c.method,
                "cost": c.cost,
                "solve_time_s": c.solve_time,
                "setpoints_reached": last.setpoints_reached,
                "seconds": started.elapsed().as_secs_f64(),
            });
            report(out, r.success, &r.message)
        }
        ActionCommand::CalibrateRouting {
            name,
            min_poses,
            timeout,
        } => {
            let (status, r) = call::<CalibrateRouting>(
                &name,
                CalibrateRoutingGoal { min_poses },
                timeout,
                |_| {},
            )?;
            let nan_null = |v: &[f64]| -> Vec<Value> {
                v.iter()
                    .map(|x| if x.is_finite() { json!(x) } else { Value::Null })
                    .collect()
            };
            let out = json!({
                "accepted": true,
                "status": status,
                "success": r.success,
                "message": r.message,
                "poses": r.poses,
                "rank": r.rank,
                "condition": r.condition,
                "rms_nominal": r.rms_nominal,
                "rms_calibrated": r.rms_calibrated,
                "names": r.names,
                "nominal": r.nominal,
                "estimate": r.estimate,
                "std_dev": nan_null(&r.std_dev),
                "identifiable": r.identifiable,
                "unidentifiable": r.unidentifiable,
            });
            report(out, r.success, &r.message)
        }
    }
}
