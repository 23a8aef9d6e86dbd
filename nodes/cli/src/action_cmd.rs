//! `taut action ...`: call an action synchronously: send the goal, wait for
//! it to be accepted and done, print the result as JSON. Exit 0 when it
//! succeeded, 1 when it was rejected or aborted (or no server answered).
//! - `move-to`: an EE move through the master's `/move_to`.
//! - `follow-path`: a task file through the master's `/follow_path`.
//! - `calibrate`: the calibration node's `calibrate` (initial pose).

use std::time::{Duration, Instant};

use clap::Subcommand;
use serde_json::{Value, json};
use taut_core::node::PoseQ;
use taut_core::task::Poses;
use taut_msgs::{
    Calibrate, CalibrateFeedback, CalibrateGoal, CalibrateRouting, CalibrateRoutingGoal,
    FollowPath, FollowPathFeedback, FollowPathGoal, MoveTo, MoveToGoal,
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
    /// A task file (docs/TASKS.md) through the master's `/follow_path`:
    /// checked whole before it moves, run, its result; exit 1 when refused,
    /// aborted or canceled, 2 on a bad file.
    FollowPath {
        task: std::path::PathBuf,
        /// Ask the master to cancel this many seconds after acceptance (a
        /// smooth stop, then hold).
        #[arg(long)]
        cancel_after: Option<f64>,
        #[arg(long, default_value_t = 600.0)]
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
    cancel_after: Option<Duration>,
    feedback: impl FnMut(A::Feedback),
) -> Result<(String, A::Result), Failure> {
    let (_, cfg) = configure(&[], "taut_action", "/").map_err(|e| Failure::Input(e.to_string()))?;
    let mut node = RosNode::new(cfg).map_err(|e| Failure::Compute(e.to_string()))?;
    let client = node
        .action_client::<A>(name)
        .map_err(|e| Failure::Compute(e.to_string()))?;
    match client
        .call(
            goal,
            Duration::from_secs_f64(timeout),
            cancel_after,
            feedback,
        )
        .map_err(|e| Failure::Compute(e.to_string()))?
    {
        CallOutcome::Rejected => {
            println!("{}", json!({"accepted": false}));
            Err(Failure::Compute(format!("{name} rejected the goal")))
        }
        CallOutcome::Done { status, result } => Ok((status, result)),
    }
}

/// `taut action follow-path`: the task file as a goal, its feedback and
/// result as JSON (`feedback`: how many came, the last one).
fn follow_path(
    task: &std::path::Path,
    cancel_after: Option<f64>,
    timeout: f64,
) -> Result<(), Failure> {
    let t = crate::plan_cmd::read_task(task)?;
    if let Some(c) = cancel_after.filter(|c| !(c.is_finite() && *c >= 0.0)) {
        return Err(Failure::Input(format!("--cancel-after: {c} is not a time")));
    }
    let pose = |z: &[f64; 6]| taut_ros::convert::pose(&PoseQ::from_zeta(z));
    let (times, poses) = match &t.poses {
        Poses::Untimed(p) => (Vec::new(), p.iter().map(pose).collect()),
        Poses::Timed(p) => (
            p.iter().map(|q| q.0).collect(),
            p.iter().map(|q| pose(&q.1)).collect(),
        ),
    };
    let (floor, obstacles) = (t.reconfigure.as_ref())
        .map(taut_core::node::follow_path::site_fields)
        .unwrap_or_default();
    let goal = FollowPathGoal {
        frame_id: taut_core::task::file::FRAME.into(),
        poses,
        times,
        margin: t.margin,
        speed: t.limits.speed,
        accel: t.limits.accel,
        angular_speed: t.limits.angular_speed,
        angular_accel: t.limits.angular_accel,
        reconfigure: t.reconfigure.is_some(),
        floor,
        obstacles,
        hold_timeout: t.hold_timeout.unwrap_or(0.0),
    };
    let started = Instant::now();
    let (mut count, mut last) = (0u64, FollowPathFeedback::default());
    let cancel = cancel_after.map(Duration::from_secs_f64);
    let (status, r) = call::<FollowPath>("/follow_path", goal, timeout, cancel, |f| {
        count += 1;
        last = f;
    })?;
    let finite = |v: f64| if v.is_finite() { json!(v) } else { Value::Null };
    let refusal = (!r.refusal_quantity.is_empty()).then(|| {
        json!({
            "t": r.refusal_time, "pose": r.refusal_pose, "quantity": r.refusal_quantity,
            "cables": r.refusal_cables, "value": r.refusal_value, "limit": r.refusal_limit,
        })
    });
    let out = json!({
        "accepted": true,
        "status": status,
        "success": r.success,
        "result": r.result,
        "message": r.message,
        "duration": r.duration,
        "min_margin": finite(r.min_margin),
        "final_error": finite(r.final_error),
        "refusal": refusal,
        "feedback": {
            "count": count, "time": last.time, "pose_index": last.pose_index,
            "min_margin": finite(last.min_margin), "tracking_error": finite(last.tracking_error),
        },
        "seconds": started.elapsed().as_secs_f64(),
    });
    report(out, r.success, &r.message)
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
            let (status, result) = call::<MoveTo>("/move_to", goal, timeout, None, |f| {
                last_progress = f.progress
            })?;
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
        ActionCommand::FollowPath {
            task,
            cancel_after,
            timeout,
        } => follow_path(&task, cancel_after, timeout),
        ActionCommand::Calibrate {
            name,
            acquire,
            sensors,
            timeout,
        } => {
            let started = Instant::now();
            let mut last = CalibrateFeedback::default();
            let (status, r) = call::<Calibrate>(
                &name,
                CalibrateGoal { acquire, sensors },
                timeout,
                None,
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
            let (status, r) = call::<CalibrateRouting>(
                &name,
                CalibrateRoutingGoal { min_poses },
                timeout,
                None,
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
