//! `taut action move-to`: a synchronous EE move through the master's
//! `/move_to` action: sends the goal, waits for it to be accepted and done,
//! prints the result as JSON. Exit 0 when it succeeded, 1 when the master
//! rejected or aborted it (or no master answered).

use std::time::{Duration, Instant};

use clap::Subcommand;
use serde_json::json;
use taut_core::model::{EulerConvention, Pose};
use taut_msgs::{MoveToFeedback, MoveToGoal, MoveToResult};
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
}

pub fn run(cmd: ActionCommand) -> Result<(), Failure> {
    let ActionCommand::MoveTo {
        pose,
        duration,
        timeout,
    } = cmd;
    let zeta = crate::pose6_raw(&pose)?;
    let (_, cfg) =
        configure(&[], "taut_move_to", "/").map_err(|e| Failure::Input(e.to_string()))?;
    let mut node = RosNode::new(cfg).map_err(|e| Failure::Compute(e.to_string()))?;
    let client = node
        .action_client::<MoveToGoal, MoveToResult, MoveToFeedback>(
            "/move_to",
            "taut_msgs",
            "MoveTo",
        )
        .map_err(|e| Failure::Compute(e.to_string()))?;
    let p = Pose::from_zeta(&zeta, EulerConvention::Xyz);
    let q = p.quaternion();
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
    let expired = || started.elapsed().as_secs_f64() > timeout;
    // Resend the goal until the server has been discovered and answers.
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
            return Err(Failure::Compute("no /move_to server answered".into()));
        }
    };
    if !accepted {
        println!("{}", json!({"accepted": false}));
        return Err(Failure::Compute("the master rejected the goal".into()));
    }
    let req = client
        .request_result(goal_id)
        .map_err(|e| Failure::Compute(format!("request result: {e:?}")))?;
    let mut last_progress = 0.0;
    loop {
        while let Ok(Some(f)) = client.receive_feedback(goal_id) {
            last_progress = f.progress;
        }
        if let Ok(Some((status, result))) = client.receive_result(req) {
            let out = json!({
                "accepted": true,
                "status": format!("{status:?}"),
                "success": result.success,
                "message": result.message,
                "position_error": result.position_error,
                "last_feedback": last_progress,
                "seconds": started.elapsed().as_secs_f64(),
            });
            println!("{out}");
            return if result.success {
                Ok(())
            } else {
                Err(Failure::Compute(result.message))
            };
        }
        if expired() {
            return Err(Failure::Compute(format!("no result within {timeout} s")));
        }
        std::thread::sleep(Duration::from_millis(5));
    }
}
