//! `taut calibration`: the initial-pose self-calibration as a ROS 2 node.
//!
//! Subscribes (relative names, remap them): `cable_joints` and
//! `swivel_joints` (sensor_msgs/JointState: length and swivel increments,
//! tensions as effort), `ahrs` (sensor_msgs/Imu). Serves the `calibrate`
//! action (taut_msgs/action/Calibrate): with `acquire` it first drives the
//! robot through the planned grid in joint-space force control, publishing
//! set-points on `tension_command` (JointState effort); then it estimates
//! from every sample received and publishes `initial_pose`
//! (geometry_msgs/PoseWithCovarianceStamped) and `calibration_result`
//! (taut_msgs/CalibrationResult). A solve that fails publishes nothing and
//! aborts the goal with the reason.
//!
//! What it does is its node's ([`crate::calibrator::CalibrationNode`]: the
//! core, its port table and codecs), run by the executor over DDS; here only
//! the action server.
//!
//! Parameters: robot, sensors (tlse|lse|unified), euler (xyz|zyx),
//! kinematic_samples, window, ripple, home ([x, y, z]), grid_lb, grid_ub,
//! grid_n ([nx, ny, nz]), transition, dwell, frame_id, estimate_yaw_drift,
//! estimate_creep,
//! weights (auto|fixed|estimated; auto: estimated for unified).

use std::time::Duration;

use serde_json::json;
use taut_msgs::{Calibrate, CalibrateGoal, CalibrateResult, RosAction};
use taut_ros::transport::{Extras, spin};
use taut_ros::util::Rate;
use taut_ros::{ActionServer, GoalRequest, RosError, RosNode, configure};

use crate::calibrator::{CalibrationCore, CalibrationNode, Estimated};
use crate::params::{InitialPoseParams, Mode};

pub use crate::calibrator::messages;

pub fn run(argv: &[String]) -> Result<(), RosError> {
    let (_, cfg) = configure(argv, "calibration", "/")?;
    if crate::params::mode(&cfg.params)? == Mode::Routing {
        return crate::routing_node::run(cfg);
    }
    let params = InitialPoseParams::from_params(&cfg.params)?;
    let robot = taut_ros::convert::load_robot(&params.robot)?;
    // Plans once at start-up: a grid outside the workspace stops the node here.
    let core = CalibrationCore::new(&params, robot)
        .map_err(|e| RosError::Params(cfg.params.error(e.field, e.message)))?;
    let namespace = cfg.namespace.clone();
    let mut ros = RosNode::new(cfg)?;
    let mut action = Action {
        server: ros.action_server("calibrate")?,
        requests: Vec::new(),
    };
    let mut node = CalibrationNode::new(core, &namespace);
    let pace = &mut Rate::new(Duration::from_millis(10));
    let exec = spin(ros, &mut node, &mut action, pace)?;
    let (a, server) = (node.core.assembler(), &action.server);
    println!(
        "{}",
        json!({
            "node": "calibration",
            "samples": a.len(),
            "rejected_messages": a.rejected.len(),
            "undecodable": exec.transport().ros().undecodable(),
            "goals": {"accepted": server.accepted, "rejected": server.rejected, "succeeded": server.succeeded},
            "estimates": node.core.estimates,
        })
    );
    taut_ros::exit_within(taut_ros::TEARDOWN_GRACE);
    Ok(())
}

/// The `calibrate` action (relative: remap it): goals into the node before
/// its period, their replies, feedback and result after.
struct Action {
    server: ActionServer<Calibrate>,
    requests: Vec<GoalRequest<CalibrateGoal>>,
}

impl Extras<CalibrationNode> for Action {
    fn before(
        &mut self,
        node: &mut CalibrationNode,
        _: &mut RosNode,
        _: taut_core::time::Stamp,
    ) -> Result<(), RosError> {
        self.requests = std::iter::from_fn(|| self.server.next_goal()).collect();
        node.goals = self.requests.iter().map(|r| r.goal.clone()).collect();
        Ok(())
    }

    fn after(&mut self, node: &mut CalibrationNode, _: taut_core::time::Stamp) {
        let out = node.core.outputs();
        for (request, accepted) in self.requests.drain(..).zip(&out.accepted) {
            if *accepted {
                self.server.accept(request);
            } else {
                self.server.reject(request);
            }
        }
        for f in &out.feedback {
            self.server.feedback(f.clone());
        }
        match &out.estimated {
            Some(Estimated::Done(e)) => {
                e.warnings.iter().for_each(|w| log::warn!("{w}"));
                log::info!("estimated: {}", e.message);
                self.server.succeed(CalibrateResult {
                    success: true,
                    message: e.message.clone(),
                    result: e.result.clone(),
                });
            }
            Some(Estimated::Failed(why)) => {
                log::error!("estimate failed: {why}");
                self.server.abort(Calibrate::failed(why));
            }
            None => {}
        }
        self.server.serve();
    }
}
