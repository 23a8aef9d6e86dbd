//! `taut calibration --ros-args -p mode:=routing`: the routing
//! self-calibration of a cable-driven serial manipulator over ROS 2.
//! Subscribes `motor_positions` and `joint_states` (sensor_msgs/JointState,
//! names `motor_<cable id>` in counts and `joint_<k>` in rad); the action
//! `calibrate_routing` (taut_msgs/action/CalibrateRouting) runs the
//! calibration on every pair received so far. Parameters: mode, robot,
//! estimate_backlash.

use std::time::{Duration, Instant};

use taut_core::cdsm::{calibrate_routing, parse_cdsm};
use taut_msgs::{
    CalibrateRouting, CalibrateRoutingFeedback, CalibrateRoutingResult, DiagnosticStatus,
    JointState, RosAction,
};
use taut_ros::util::{Rate, diagnostic};
use taut_ros::{NodeConfig, RosError, RosNode, qos, should_stop, shutdown_flag};

use crate::params::RoutingParams;
use crate::routing::{RoutingAssembler, report};

pub fn run(cfg: NodeConfig) -> Result<(), RosError> {
    let RoutingParams {
        robot: robot_path,
        options: opts,
    } = RoutingParams::from_params(&cfg.params)?;
    let text = std::fs::read_to_string(&robot_path).map_err(|e| RosError::File {
        file: robot_path.clone(),
        message: e.to_string(),
    })?;
    let cdsm = parse_cdsm(&text, &robot_path)?;
    let stop = shutdown_flag()?;
    let mut node = RosNode::new(cfg)?;
    let motors_sub = node.subscription::<JointState>("motor_positions", qos::lossless())?;
    let joints_sub = node.subscription::<JointState>("joint_states", qos::lossless())?;
    let diag_pub = node.publisher::<taut_msgs::DiagnosticArray>("/diagnostics", qos::command())?;
    let mut server = node.action_server::<CalibrateRouting>("calibrate_routing")?;
    let mut a = RoutingAssembler::new(&cdsm);
    let mut reported = 0;
    let mut reports = Vec::new();
    let mut rate = Rate::new(Duration::from_millis(10));
    while !should_stop(&stop) {
        while let Some(m) = motors_sub.take() {
            a.motors(&m);
        }
        while let Some(m) = joints_sub.take() {
            a.joints(&m);
        }
        while reported < a.rejected.len() {
            let r = &a.rejected[reported];
            reported += 1;
            if reported <= 20 {
                let _ = diag_pub.publish(diagnostic(
                    "calibration",
                    DiagnosticStatus::WARN,
                    &format!("dropped a {} message: {}", r.topic, r.why),
                    &[("stamp", format!("{:.3}", r.stamp))],
                ));
            }
        }
        while let Some(request) = server.next_goal() {
            let min_poses = request.goal.min_poses as usize;
            server.accept(request);
            let data = a.measurements();
            server.feedback(CalibrateRoutingFeedback {
                poses: data.len() as u32,
            });
            match calibrate(&cdsm, &data, opts, min_poses) {
                Ok((result, r)) => {
                    reports.push(r);
                    server.succeed(result);
                }
                Err(why) => server.abort(CalibrateRouting::failed(&why)),
            }
        }
        let undecodable = node.undecodable_diagnostics(node.now());
        if !undecodable.is_empty() {
            let d = taut_ros::convert::diagnostics("calibration", node.now(), &undecodable);
            let _ = diag_pub.publish(d);
        }
        server.serve();
        rate.sleep();
    }
    println!(
        "{}",
        serde_json::json!({"node": "calibration", "mode": "routing", "measurements": a.measurements().len(), "rejected_messages": a.rejected.len(), "undecodable": node.undecodable(), "reports": reports})
    );
    Ok(())
}

/// A goal's calibration on the pairs received: the result and the report
/// for the summary, or why not.
fn calibrate(
    cdsm: &taut_core::cdsm::Cdsm,
    data: &[taut_core::cdsm::Measurement],
    opts: taut_core::cdsm::RoutingOptions,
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
