//! `taut calibration --ros-args -p mode:=routing`: the routing
//! self-calibration of a cable-driven serial manipulator over ROS 2.
//! Subscribes `motor_positions` and `joint_states` (sensor_msgs/JointState,
//! names `motor_<cable id>` in counts and `joint_<k>` in rad); the action
//! `calibrate_routing` (taut_msgs/action/CalibrateRouting) runs the
//! calibration on every pair received so far. Parameters: mode, robot,
//! estimate_backlash.

use std::time::{Duration, Instant};

use taut_core::cdsm::{Cdsm, RoutingOptions, calibrate_routing, parse_cdsm};
use taut_msgs::{CalibrateRouting, CalibrateRoutingFeedback, CalibrateRoutingResult, RosAction};
use taut_ros::transport::{Extras, spin};
use taut_ros::util::Rate;
use taut_ros::{ActionServer, NodeConfig, RosError, RosNode};

use crate::params::RoutingParams;
use crate::routing::{RoutingNode, report};

pub fn run(cfg: NodeConfig) -> Result<(), RosError> {
    let RoutingParams {
        robot: robot_path,
        options,
    } = RoutingParams::from_params(&cfg.params)?;
    let text = std::fs::read_to_string(&robot_path).map_err(|e| RosError::File {
        file: robot_path.clone(),
        message: e.to_string(),
    })?;
    let cdsm = parse_cdsm(&text, &robot_path)?;
    let mut node = RoutingNode::new(&cdsm, &cfg.namespace);
    let mut ros = RosNode::new(cfg)?;
    let mut action = Action {
        server: ros.action_server("calibrate_routing")?,
        cdsm,
        options,
        reports: Vec::new(),
    };
    let pace = &mut Rate::new(Duration::from_millis(10));
    let exec = spin(ros, &mut node, &mut action, pace)?;
    let a = &node.assembler;
    println!(
        "{}",
        serde_json::json!({"node": "calibration", "mode": "routing", "measurements": a.measurements().len(), "rejected_messages": a.rejected.len(), "undecodable": exec.transport().ros().undecodable(), "reports": action.reports})
    );
    Ok(())
}

/// The `calibrate_routing` action: each goal solves on every pair received
/// so far.
struct Action {
    server: ActionServer<CalibrateRouting>,
    cdsm: Cdsm,
    options: RoutingOptions,
    /// Each solve's report, for the summary.
    reports: Vec<serde_json::Value>,
}

impl Extras<RoutingNode> for Action {
    /// After the node took this period's messages: a goal solves on them too.
    fn after(&mut self, node: &mut RoutingNode, _: taut_core::time::Stamp) {
        while let Some(request) = self.server.next_goal() {
            let min_poses = request.goal.min_poses as usize;
            self.server.accept(request);
            let data = node.assembler.measurements();
            self.server.feedback(CalibrateRoutingFeedback {
                poses: data.len() as u32,
            });
            match calibrate(&self.cdsm, &data, self.options, min_poses) {
                Ok((result, r)) => {
                    self.reports.push(r);
                    self.server.succeed(result);
                }
                Err(why) => self.server.abort(CalibrateRouting::failed(&why)),
            }
        }
        self.server.serve();
    }
}

/// A goal's calibration on the pairs received: the result and the report
/// for the summary, or why not.
fn calibrate(
    cdsm: &Cdsm,
    data: &[taut_core::cdsm::Measurement],
    opts: RoutingOptions,
    min_poses: usize,
) -> Result<(CalibrateRoutingResult, serde_json::Value), String> {
    if data.len() < min_poses {
        return Err(format!(
            "{} poses received, the goal asks for {min_poses}",
            data.len(),
        ));
    }
    let started = Instant::now();
    let r = calibrate_routing(cdsm, data, opts).map_err(|e| e.to_string())?;
    let (nominal, estimate) = crate::routing::values(cdsm, &r);
    let summary = report(cdsm, &r, data.len(), started.elapsed().as_secs_f64());
    let result = CalibrateRoutingResult {
        success: true,
        message: format!("{} poses, {} identifiable combinations", data.len(), r.rank),
        poses: data.len() as u32,
        rank: r.rank as u32,
        condition: r.condition,
        rms_nominal: r.rms_before,
        rms_calibrated: r.rms_after,
        names: r.names.clone(),
        nominal,
        estimate,
        std_dev: r.std_dev.clone(),
        identifiable: r.identifiable.clone(),
        unidentifiable: r.unidentifiable_directions.clone(),
    };
    Ok((result, summary))
}
