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
//! The samples used are those between the first and the last set-point on
//! `tension_command` (the node's own, or a recorded run's played back), so a
//! replay of a recorded calibration gives the live run's estimate; without
//! set-points (a bag of some other acquisition), every sample.
//!
//! Parameters: robot, sensors (tlse|lse|unified), euler (xyz|zyx),
//! kinematic_samples, window, ripple, home ([x, y, z]), grid_lb, grid_ub,
//! grid_n ([nx, ny, nz]), transition, dwell, frame_id, estimate_yaw_drift,
//! estimate_creep,
//! weights (auto|fixed|estimated; auto: estimated for unified).

use std::time::Duration;

use nalgebra::{Matrix6, Vector3};
use serde_json::json;
use taut_core::calibration::SensorSet;
use taut_core::calibration::acquisition::{Acquisition, in_static_workspace, order, plan_grid};
use taut_core::model::{Geometry, Pose, euler_rate_matrix};
use taut_msgs::{
    Calibrate, CalibrateFeedback, CalibrateResult, CalibrationResult, DiagnosticStatus, Header,
    Imu, JointState, PoseWithCovarianceStamped, RosAction,
};
use taut_ros::util::{Rate, diagnostic};
use taut_ros::{
    ActionServer, Publisher, RosError, RosNode, configure, qos, should_stop, shutdown_flag,
};

use crate::params::{InitialPoseParams, Mode};
use crate::pipeline::{Pipeline, PipelineResult};
use crate::samples::{Assembler, joint_names};

type Server = ActionServer<Calibrate>;

/// The result message and the pose with covariance (Euler covariance mapped
/// to rotation-vector covariance about the fixed axes: omega = H de).
pub fn messages(r: &PipelineResult, frame: &str) -> (CalibrationResult, PoseWithCovarianceStamped) {
    let e = &r.estimate;
    let header = Header::new(r.t0, frame);
    let result = CalibrationResult {
        header: header.clone(),
        method: r.set.name().into(),
        euler: r.conv.name().into(),
        zeta0: e.zeta0,
        l0: e.l0.clone(),
        sigma0: e.sigma0.clone(),
        chi0: e.chi0,
        samples_used: r.k() as u32,
        residual_rms_tension: e.rms.tension.unwrap_or(f64::NAN),
        residual_rms_length: e.rms.length,
        residual_rms_swivel: e.rms.swivel,
        residual_rms_euler: e.rms.euler,
        cost: e.cost,
        solve_time: r.solve_time_s,
    };
    let z = e.zeta0;
    let pose = Pose::from_zeta(&z, r.conv);
    let q = pose.quaternion();
    let mut j = Matrix6::identity();
    j.fixed_view_mut::<3, 3>(3, 3)
        .copy_from(&euler_rate_matrix(&Vector3::new(z[3], z[4], z[5]), r.conv));
    let cov = Matrix6::from_fn(|a, b| e.covariance[a][b]);
    let rot = j * cov * j.transpose();
    let mut covariance = [0.0; 36];
    for a in 0..6 {
        for b in 0..6 {
            covariance[6 * a + b] = rot[(a, b)];
        }
    }
    let msg = PoseWithCovarianceStamped {
        header,
        pose: taut_msgs::PoseWithCovariance {
            pose: taut_msgs::Pose {
                position: taut_msgs::Point {
                    x: z[0],
                    y: z[1],
                    z: z[2],
                },
                orientation: taut_msgs::Quaternion {
                    x: q.i,
                    y: q.j,
                    z: q.k,
                    w: q.w,
                },
            },
            covariance,
        },
    };
    (result, msg)
}

pub fn run(argv: &[String]) -> Result<(), RosError> {
    let (_, cfg) = configure(argv, "calibration", "/")?;
    if crate::params::mode(&cfg.params)? == Mode::Routing {
        return crate::routing_node::run(cfg);
    }
    let params = InitialPoseParams::from_params(&cfg.params)?;
    let robot = taut_ros::convert::load_robot(&params.robot)?;
    let (default_set, conv, equilibrium) = (params.sensors, params.euler, params.equilibrium);
    let (home, lb, ub) = (params.home, params.grid_lb, params.grid_ub);
    let (transition, dwell) = (params.transition, params.dwell);
    let frame_id = params.frame_id.clone();
    let geometry = Geometry::nominal(&robot);
    // Plan once at start-up: a grid outside the workspace stops the node here.
    let home_pose = in_static_workspace(
        &robot,
        &geometry,
        conv,
        Vector3::new(home[0], home[1], home[2]),
    )
    .map_err(|why| {
        RosError::Params(cfg.params.error(
            "home",
            format!("{home:?} is outside the static workspace: {why:?}"),
        ))
    })?;
    let grid = plan_grid(
        &robot,
        &geometry,
        conv,
        Vector3::new(lb[0], lb[1], lb[2]),
        Vector3::new(ub[0], ub[1], ub[2]),
        params.grid_n,
    )
    .map_err(|e| RosError::Params(cfg.params.error("grid_lb", e.to_string())))?;
    let route: Vec<Vec<f64>> = order(&grid, &home_pose.tensions)
        .into_iter()
        .map(|i| grid[i].tensions.clone())
        .collect();

    let stop = shutdown_flag()?;
    let mut node = RosNode::new(cfg)?;
    let cables_sub = node.subscription::<JointState>("cable_joints", qos::lossless())?;
    let swivels_sub = node.subscription::<JointState>("swivel_joints", qos::lossless())?;
    let ahrs_sub = node.subscription::<Imu>("ahrs", qos::lossless())?;
    let command_pub = node.publisher::<JointState>("tension_command", qos::command())?;
    // Set-points seen on the topic (this node's own, or a bag's played back):
    // the acquisition starts at the first one, and so do the samples used,
    // so that a replay of a recorded run gives the live run's estimate.
    let command_sub = node.subscription::<JointState>("tension_command", qos::lossless())?;
    let mut acquisition_start: Option<f64> = None;
    let mut acquisition_end: Option<f64> = None;
    let mut output = Output {
        pose_pub: node.publisher::<PoseWithCovarianceStamped>("initial_pose", qos::command())?,
        result_pub: node.publisher::<CalibrationResult>("calibration_result", qos::command())?,
        frame_id: frame_id.clone(),
        estimates: Vec::new(),
    };
    let template = Pipeline {
        set: default_set,
        conv,
        weights: Default::default(),
        equilibrium,
        kinematic_samples: params.kinematic_samples,
        estimate_yaw_drift: params.estimate_yaw_drift,
        estimate_creep: params.estimate_creep,
        weighting: params.weighting,
    };
    let diag_pub = node.publisher::<taut_msgs::DiagnosticArray>("/diagnostics", qos::command())?;
    let mut server: Server = node.action_server("calibrate")?;

    let (cable_names, swivel_names) = joint_names(&robot);
    let mut assembler = Assembler::new(cable_names.clone(), swivel_names);
    let mut latest_tensions: Option<Vec<f64>> = None;
    let mut reported_rejections = 0;
    let mut acquisition: Option<(Acquisition, SensorSet)> = None;
    // A finished acquisition waits for its last samples to arrive (up to
    // CATCH_UP s): estimating at once used whatever the streams had
    // delivered by then, so on a loaded machine the live estimate lacked
    // the samples a replay of the same bag has (tests/calibration_dds.rs).
    let mut finishing: Option<Finishing> = None;
    const CATCH_UP: f64 = 2.0;
    let mut rate = Rate::new(Duration::from_millis(10));
    while !should_stop(&stop) {
        while let Some(m) = cables_sub.take() {
            if m.effort.len() == cable_names.len() && m.effort.iter().all(|v| v.is_finite()) {
                latest_tensions = Some(m.effort.clone());
            }
            assembler.cables(&m);
        }
        while let Some(m) = swivels_sub.take() {
            assembler.swivels(&m);
        }
        while let Some(m) = ahrs_sub.take() {
            assembler.ahrs(&m);
        }
        while let Some(m) = command_sub.take() {
            let t = m.header.stamp.seconds();
            if acquisition_start.is_none_or(|s| t < s) {
                acquisition_start = Some(t);
            }
            if acquisition_end.is_none_or(|e| t > e) {
                acquisition_end = Some(t);
            }
        }
        // Rejected messages: a diagnostic each (the first 20), then counted.
        while reported_rejections < assembler.rejected.len() {
            let r = &assembler.rejected[reported_rejections];
            reported_rejections += 1;
            if reported_rejections <= 20 {
                let _ = diag_pub.publish(diagnostic(
                    "calibration",
                    DiagnosticStatus::WARN,
                    &format!("dropped a {} message: {}", r.topic, r.why),
                    &[("stamp", format!("{:.3}", r.stamp))],
                ));
            }
        }
        let undecodable = node.undecodable_diagnostics(node.now());
        if !undecodable.is_empty() {
            taut_ros::logging::diagnostics(&undecodable);
            let d = taut_ros::convert::diagnostics("calibration", node.now(), &undecodable);
            let _ = diag_pub.publish(d);
        }
        while let Some(request) = server.next_goal() {
            let goal = request.goal.clone();
            let set = if goal.sensors.is_empty() {
                Some(default_set)
            } else {
                SensorSet::parse(&goal.sensors)
            };
            match (set, goal.acquire, &latest_tensions) {
                (None, _, _) => server.reject(request),
                (Some(_), true, None) => server.reject(request),
                (Some(set), true, Some(start)) => {
                    server.accept(request);
                    acquisition_start = None;
                    acquisition_end = None;
                    let mut setpoints = vec![home_pose.tensions.clone()];
                    setpoints.extend(route.iter().cloned());
                    acquisition = Some((
                        Acquisition::new(start.clone(), setpoints, transition, dwell)
                            .with_detection(equilibrium.window, equilibrium.ripple),
                        set,
                    ));
                }
                (Some(set), false, _) => {
                    server.accept(request);
                    acquisition = None;
                    output.estimate(
                        &mut server,
                        &Pipeline {
                            set,
                            ..template.clone()
                        },
                        &robot,
                        used(&assembler, acquisition_start.zip(acquisition_end)),
                    );
                }
            }
        }
        if let Some((acq, set)) = &mut acquisition {
            if let Some(measured) = &latest_tensions {
                let stamp = node.now();
                let sp = acq.step(stamp, measured);
                acquisition_start.get_or_insert(stamp);
                acquisition_end = Some(stamp);
                let _ = command_pub.publish(JointState {
                    header: Header::new(stamp, &frame_id),
                    name: cable_names.clone(),
                    effort: sp,
                    ..Default::default()
                });
                server.feedback(CalibrateFeedback {
                    phase: "acquiring".into(),
                    samples: assembler.len() as u32,
                    setpoints_reached: acq.reached.len() as u32,
                });
            }
            if acq.done() {
                finishing = Some(Finishing {
                    set: *set,
                    window: acquisition_start.zip(acquisition_end),
                    give_up: node.now() + CATCH_UP,
                });
                acquisition = None;
            }
        }
        if let Some(Finishing {
            set,
            window,
            give_up,
        }) = finishing
        {
            let caught_up = assembler
                .newest_complete()
                .zip(window)
                .is_some_and(|(newest, (_, end))| newest >= end);
            if caught_up || node.now() > give_up {
                finishing = None;
                output.estimate(
                    &mut server,
                    &Pipeline {
                        set,
                        ..template.clone()
                    },
                    &robot,
                    used(&assembler, window),
                );
            }
        }
        server.serve();
        rate.sleep();
    }
    println!(
        "{}",
        json!({
            "node": "calibration",
            "samples": assembler.len(),
            "rejected_messages": assembler.rejected.len(),
            "undecodable": node.undecodable(),
            "goals": {"accepted": server.accepted, "rejected": server.rejected, "succeeded": server.succeeded},
            "estimates": output.estimates,
        })
    );
    taut_ros::exit_within(taut_ros::TEARDOWN_GRACE);
    Ok(())
}

/// An acquisition done, its estimate waiting for the streams to catch up.
#[derive(Clone, Copy)]
struct Finishing {
    set: SensorSet,
    /// The set-points' first and last stamps [s].
    window: Option<(f64, f64)>,
    /// Estimate with what has arrived by then [s].
    give_up: f64,
}

/// The samples between the first and the last set-point, if any were seen.
fn used(assembler: &Assembler, window: Option<(f64, f64)>) -> Vec<taut_core::calibration::Sample> {
    assembler
        .samples()
        .into_iter()
        .filter(|s| window.is_none_or(|(a, b)| s.t >= a && s.t <= b))
        .collect()
}

/// Where estimates go: the two topics, the goal's result, the summary.
struct Output {
    pose_pub: Publisher<PoseWithCovarianceStamped>,
    result_pub: Publisher<CalibrationResult>,
    frame_id: String,
    estimates: Vec<serde_json::Value>,
}

impl Output {
    fn estimate(
        &mut self,
        server: &mut Server,
        pipeline: &Pipeline,
        robot: &taut_core::model::Robot,
        samples: Vec<taut_core::calibration::Sample>,
    ) {
        server.feedback(CalibrateFeedback {
            phase: "estimating".into(),
            samples: samples.len() as u32,
            setpoints_reached: 0,
        });
        match pipeline.run(robot, &samples) {
            Ok(r) => {
                let (result, pose) = messages(&r, &self.frame_id);
                let _ = self.pose_pub.publish(pose);
                let _ = self.result_pub.publish(result.clone());
                self.estimates.push(r.to_json());
                let mut message = format!(
                    "{} poses, cost {:.4}, {} weights",
                    r.k(),
                    r.estimate.cost,
                    r.estimate.weighting.name()
                );
                for w in &r.estimate.warnings {
                    log::warn!("{w}");
                    message += &format!("; warning: {w}");
                }
                log::info!("estimated: {message}");
                server.succeed(CalibrateResult {
                    success: true,
                    message,
                    result,
                });
            }
            // Nothing is published: the reason goes back with the goal.
            Err(e) => {
                log::error!("estimate failed: {e}");
                server.abort(Calibrate::failed(&e.to_string()))
            }
        }
    }
}
