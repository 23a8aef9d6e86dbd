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
//! What it does is its core's ([`crate::calibrator`]); this adapter moves
//! the messages.
//!
//! Parameters: robot, sensors (tlse|lse|unified), euler (xyz|zyx),
//! kinematic_samples, window, ripple, home ([x, y, z]), grid_lb, grid_ub,
//! grid_n ([nx, ny, nz]), transition, dwell, frame_id, estimate_yaw_drift,
//! estimate_creep,
//! weights (auto|fixed|estimated; auto: estimated for unified).

use std::time::Duration;

use serde_json::json;
use taut_msgs::{
    Calibrate, CalibrateResult, CalibrationResult, Imu, JointState, PoseWithCovarianceStamped,
    RosAction,
};
use taut_ros::convert::diagnostics;
use taut_ros::util::Rate;
use taut_ros::{
    ActionServer, Publisher, RosError, RosNode, Subscription, configure, should_stop, shutdown_flag,
};

use crate::calibrator::{CalibrationCore, CalibrationInputs, CalibrationOutputs, Estimated};
use crate::params::{InitialPoseParams, Mode};

pub use crate::calibrator::messages;

type Server = ActionServer<Calibrate>;

pub fn run(argv: &[String]) -> Result<(), RosError> {
    let (_, cfg) = configure(argv, "calibration", "/")?;
    if crate::params::mode(&cfg.params)? == Mode::Routing {
        return crate::routing_node::run(cfg);
    }
    let params = InitialPoseParams::from_params(&cfg.params)?;
    let robot = taut_ros::convert::load_robot(&params.robot)?;
    // Plans once at start-up: a grid outside the workspace stops the node here.
    let mut core = CalibrationCore::new(&params, robot)
        .map_err(|e| RosError::Params(cfg.params.error(e.field, e.message)))?;
    let stop = shutdown_flag()?;
    let mut node = RosNode::new(cfg)?;
    let mut ports = Ports::open(&mut node, &core.ports())?;
    let mut rate = Rate::new(Duration::from_millis(10));
    while !should_stop(&stop) {
        let now = node.now();
        let (requests, inputs) = ports.take();
        let goals: Vec<_> = requests.iter().map(|r| r.goal.clone()).collect();
        let out = core.step(inputs.with(&goals), now);
        for (request, accepted) in requests.into_iter().zip(&out.accepted) {
            if *accepted {
                ports.server.accept(request);
            } else {
                ports.server.reject(request);
            }
        }
        ports.publish(out, now);
        let undecodable = node.undecodable_diagnostics(now);
        if !undecodable.is_empty() {
            taut_ros::logging::diagnostics(&undecodable);
            let _ = ports
                .diagnostics
                .publish(diagnostics("calibration", now, &undecodable));
        }
        ports.server.serve();
        rate.sleep();
    }
    let a = core.assembler();
    println!(
        "{}",
        json!({
            "node": "calibration",
            "samples": a.len(),
            "rejected_messages": a.rejected.len(),
            "undecodable": node.undecodable(),
            "goals": {"accepted": ports.server.accepted, "rejected": ports.server.rejected, "succeeded": ports.server.succeeded},
            "estimates": core.estimates,
        })
    );
    taut_ros::exit_within(taut_ros::TEARDOWN_GRACE);
    Ok(())
}

/// The node's topics and its action (relative names: remap them).
struct Ports {
    cables: Subscription<JointState>,
    swivels: Subscription<JointState>,
    ahrs: Subscription<Imu>,
    /// Set-points seen on the topic (this node's own, or a bag's played
    /// back): the acquisition's window.
    commands: Subscription<JointState>,
    command: Publisher<JointState>,
    pose: Publisher<PoseWithCovarianceStamped>,
    result: Publisher<CalibrationResult>,
    diagnostics: Publisher<taut_msgs::DiagnosticArray>,
    server: Server,
}

/// This period's messages.
struct Taken {
    cables: Vec<JointState>,
    swivels: Vec<JointState>,
    ahrs: Vec<Imu>,
    commands: Vec<JointState>,
}

impl Taken {
    fn with<'a>(&'a self, goals: &'a [taut_msgs::CalibrateGoal]) -> CalibrationInputs<'a> {
        CalibrationInputs {
            cables: &self.cables,
            swivels: &self.swivels,
            ahrs: &self.ahrs,
            commands: &self.commands,
            goals,
        }
    }
}

impl Ports {
    fn open(node: &mut RosNode, table: &taut_core::node::ports::Ports) -> Result<Self, RosError> {
        Ok(Self {
            cables: node.port_subscription(table, "cable_joints")?,
            swivels: node.port_subscription(table, "swivel_joints")?,
            ahrs: node.port_subscription(table, "ahrs")?,
            commands: node.port_subscription(table, "tension_command")?,
            command: node.port_publisher(table, "tension_command")?,
            pose: node.port_publisher(table, "initial_pose")?,
            result: node.port_publisher(table, "calibration_result")?,
            diagnostics: node.port_publisher(table, "/diagnostics")?,
            server: node.action_server("calibrate")?,
        })
    }

    fn take(&mut self) -> (Vec<taut_ros::GoalRequest<taut_msgs::CalibrateGoal>>, Taken) {
        let requests = std::iter::from_fn(|| self.server.next_goal()).collect();
        let taken = Taken {
            cables: self.cables.drain(),
            swivels: self.swivels.drain(),
            ahrs: self.ahrs.drain(),
            commands: self.commands.drain(),
        };
        (requests, taken)
    }

    fn publish(&mut self, out: &CalibrationOutputs, now: f64) {
        if let Some(sp) = &out.setpoint {
            let _ = self.command.publish(sp.clone());
        }
        for f in &out.feedback {
            self.server.feedback(f.clone());
        }
        match &out.estimated {
            Some(Estimated::Done(e)) => {
                e.warnings.iter().for_each(|w| log::warn!("{w}"));
                log::info!("estimated: {}", e.message);
                let _ = self.pose.publish(e.pose.clone());
                let _ = self.result.publish(e.result.clone());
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
        if !out.diagnostics.is_empty() {
            let _ = self
                .diagnostics
                .publish(diagnostics("calibration", now, &out.diagnostics));
        }
    }
}
