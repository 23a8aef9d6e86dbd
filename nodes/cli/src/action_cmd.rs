//! `taut action ...`: call an action synchronously: send the goal, wait for
//! it to be accepted and done, print the result as JSON. Exit 0 when it
//! succeeded, 1 when it was rejected or aborted (or no server answered).
//! - `move-to`: an EE move through the master's `/move_to`.
//! - `calibrate`: the calibration node's `calibrate` (initial pose).

use std::time::{Duration, Instant};

use clap::Subcommand;
use serde_json::{Value, json};
use taut_core::model::{EulerConvention, Pose};
use taut_msgs::{
    CalibrateFeedback, CalibrateGoal, CalibrateResult, CalibrateRoutingFeedback,
    CalibrateRoutingGoal, CalibrateRoutingResult, MoveToFeedback, MoveToGoal, MoveToResult,
};
use taut_ros::{RosNode, configure};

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

/// Sends `goal` (again until a server answers), then waits for its result.
fn call<G, R, F>(
    name: &str,
    type_name: &str,
    goal: G,
    timeout: f64,
    mut feedback: impl FnMut(F),
) -> Result<(String, R), Failure>
where
    G: ros2_client::Message + Clone + 'static,
    R: ros2_client::Message + Clone + 'static,
    F: ros2_client::Message + 'static,
{
    let (_, cfg) = configure(&[], "taut_action", "/").map_err(|e| Failure::Input(e.to_string()))?;
    let mut node = RosNode::new(cfg).map_err(|e| Failure::Compute(e.to_string()))?;
    let client = node
        .action_client::<G, R, F>(name, "taut_msgs", type_name)
        .map_err(|e| Failure::Compute(e.to_string()))?;
    let started = Instant::now();
    let expired = || started.elapsed().as_secs_f64() > timeout;
    let (goal_id, accepted) = 'send: loop {
        let (req, id) = client
            .send_goal(goal.clone())
            .map_err(|e| Failure::Compute(format!("send goal: {e:?}")))?;
        let resend = Instant::now() + Duration::from_millis(500);
        while Instant::now() < resend {
            if let Ok(Some(resp)) = client.receive_goal_response(req) {
                break 'send (id, resp.accepted);
            }
            std::thread::sleep(Duration::from_millis(2));
        }
        if expired() {
            return Err(Failure::Compute(format!("no {name} server answered")));
        }
    };
    if !accepted {
        println!("{}", json!({"accepted": false}));
        return Err(Failure::Compute(format!("{name} rejected the goal")));
    }
    let req = client
        .request_result(goal_id)
        .map_err(|e| Failure::Compute(format!("request result: {e:?}")))?;
    loop {
        while let Ok(Some(f)) = client.receive_feedback(goal_id) {
            feedback(f);
        }
        if let Ok(Some((status, result))) = client.receive_result(req) {
            return Ok((format!("{status:?}"), result));
        }
        if expired() {
            return Err(Failure::Compute(format!("no result within {timeout} s")));
        }
        std::thread::sleep(Duration::from_millis(5));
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
            let q = Pose::from_zeta(&zeta, EulerConvention::Xyz).quaternion();
            let goal = MoveToGoal {
                target: taut_msgs::Pose {
                    position: taut_msgs::Point {
                        x: zeta[0],
                        y: zeta[1],
                        z: zeta[2],
                    },
                    orientation: taut_msgs::Quaternion {
                        x: q.i,
                        y: q.j,
                        z: q.k,
                        w: q.w,
                    },
                },
                duration,
            };
            let started = Instant::now();
            let mut last_progress = 0.0;
            let (status, result) = call::<MoveToGoal, MoveToResult, MoveToFeedback>(
                "/move_to",
                "MoveTo",
                goal,
                timeout,
                |f| last_progress = f.progress,
            )?;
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
            let (status, r) = call::<CalibrateGoal, CalibrateResult, CalibrateFeedback>(
                &name,
                "Calibrate",
                CalibrateGoal { acquire, sensors },
                timeout,
                |f| last = f,
            )?;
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
            let (status, r) =
                call::<CalibrateRoutingGoal, CalibrateRoutingResult, CalibrateRoutingFeedback>(
                    &name,
                    "CalibrateRouting",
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
