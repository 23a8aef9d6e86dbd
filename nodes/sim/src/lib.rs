//! `taut sim`: the simulator as a ROS 2 node standing in for the hardware.
//! It runs a scenario in real time at the scenario's step, takes each base's
//! winch set-points and publishes what the hardware would:
//! - `/base_<i>/winch/joint_states` (sensor_msgs/JointState): per cable of
//!   the base, position = paid-out length since power-on [m] (motor encoder
//!   counts / counts per metre), effort = load cell [N];
//! - `/base_<i>/wheel_odom` (nav_msgs/Odometry), `/base_<i>/imu` (sensor_msgs/Imu, gyro z);
//! - `/sim/ee_pose` (geometry_msgs/PoseStamped), `/tf` (world -> ee_true)
//!   and `/sim/tensions` (JointState): ground truth for evaluation.
//!
//! A fixed-frame robot (no bases, e.g. IRMA 4U) also publishes, at the AHRS
//! rate and with one stamp, what its self-calibration subscribes to:
//! `/winches/cable_joints` (position = length increment [m], effort = load
//! cell [N]), `/winches/swivel_joints` (swivel increments [rad]) and
//! `/winches/ahrs` (sensor_msgs/Imu, orientation R = Rz Ry Rx, yaw relative
//! to power-on); and takes joint-space force control set-points on
//! `/winches/tension_command` (JointState effort [N]).
//!
//! Parameters: `scenario` (path), `realtime_factor` (1.0).

use std::path::Path;
use std::time::Duration;

use serde_json::json;
use taut_core::model::parse_robot;
use taut_core::sim::{Simulator, WinchCommand, parse_scenario};
use taut_msgs::{DiagnosticStatus, Header, Imu, JointState, Odometry, PoseStamped};
use taut_ros::util::{RealTime, Stats, diagnostic};
use taut_ros::{RosError, RosNode, configure, now, qos, should_stop, shutdown_flag};

fn input(e: impl std::fmt::Display) -> RosError {
    RosError::Env(e.to_string())
}

pub fn pose_msg(zeta_pose: &taut_core::model::Pose, stamp: f64, frame: &str) -> PoseStamped {
    let q = zeta_pose.quaternion();
    let p = zeta_pose.position;
    PoseStamped {
        header: Header::new(stamp, frame),
        pose: taut_msgs::Pose {
            position: taut_msgs::Point {
                x: p.x,
                y: p.y,
                z: p.z,
            },
            orientation: taut_msgs::Quaternion {
                x: q.i,
                y: q.j,
                z: q.k,
                w: q.w,
            },
        },
    }
}

pub fn run(argv: &[String]) -> Result<(), RosError> {
    let (_, cfg) = configure(argv, "sim", "/")?;
    cfg.params
        .reject_unknown(&["scenario", "realtime_factor", "command_timeout"])?;
    let scenario_path = cfg
        .params
        .string_or("scenario", "params/scenarios/mcdpr_parked_hold.yaml")?;
    let rtf = cfg.params.positive_f64_or("realtime_factor", 1.0)?;
    // A winch command older than this (by its stamp) is refused: after a
    // link cut, DDS delivers the commands queued during the cut at once, and
    // replaying them would jerk the winches through stale set-points.
    let command_timeout = cfg.params.positive_f64_or("command_timeout", 0.1)?;
    let text = std::fs::read_to_string(&scenario_path).map_err(|e| RosError::File {
        file: scenario_path.clone(),
        message: e.to_string(),
    })?;
    let scenario = parse_scenario(&text, &scenario_path)?;
    let robot_path = Path::new(&scenario_path)
        .parent()
        .unwrap_or(Path::new("."))
        .join(&scenario.robot);
    let robot_text = std::fs::read_to_string(&robot_path).map_err(|e| RosError::File {
        file: robot_path.display().to_string(),
        message: e.to_string(),
    })?;
    let robot = parse_robot(&robot_text, &robot_path.display().to_string())?;
    let mut sim =
        Simulator::new(&robot, scenario.params.clone(), &scenario.initial).map_err(input)?;
    let cpm = scenario.params.winch.counts_per_metre;
    let dt = scenario.params.time_step;

    let stop = shutdown_flag()?;
    let mut node = RosNode::new(cfg)?;
    let nb = robot.bases.len().max(1);
    // Per base: the cable indices it carries (a fixed-frame robot is one "base").
    let groups: Vec<Vec<usize>> = if robot.bases.is_empty() {
        vec![(0..robot.cables.len()).collect()]
    } else {
        (0..nb)
            .map(|b| {
                robot
                    .cables
                    .iter()
                    .enumerate()
                    .filter(|(_, c)| c.base == Some(b))
                    .map(|(i, _)| i)
                    .collect()
            })
            .collect()
    };
    let ns = |b: usize| {
        if robot.bases.is_empty() {
            "/winches".to_string()
        } else {
            format!("/base_{}", robot.bases[b].id)
        }
    };
    let mut winch_pub = Vec::new();
    let mut odom_pub = Vec::new();
    let mut imu_pub = Vec::new();
    let mut cmd_sub = Vec::new();
    for b in 0..nb {
        winch_pub.push(
            node.publisher::<JointState>(&format!("{}/winch/joint_states", ns(b)), qos::sensor())?,
        );
        odom_pub.push(node.publisher::<Odometry>(&format!("{}/wheel_odom", ns(b)), qos::sensor())?);
        imu_pub.push(node.publisher::<Imu>(&format!("{}/imu", ns(b)), qos::sensor())?);
        cmd_sub.push(
            node.subscription::<JointState>(&format!("{}/winch/command", ns(b)), qos::command())?,
        );
    }
    // The self-calibration's sensors and force control (fixed-frame robots).
    let fixed = robot.bases.is_empty();
    let calib = if fixed {
        Some((
            node.publisher::<JointState>("/winches/cable_joints", qos::stream())?,
            node.publisher::<JointState>("/winches/swivel_joints", qos::stream())?,
            node.publisher::<Imu>("/winches/ahrs", qos::stream())?,
            node.subscription::<JointState>("/winches/tension_command", qos::command())?,
        ))
    } else {
        None
    };
    let swivel_names: Vec<String> = robot
        .cables
        .iter()
        .map(|c| format!("swivel_{}", c.id))
        .collect();
    let pose_pub = node.publisher::<PoseStamped>("/sim/ee_pose", qos::sensor())?;
    let tf_pub = node.publisher::<taut_msgs::TfMessage>("/tf", qos::sensor())?;
    let tension_pub = node.publisher::<JointState>("/sim/tensions", qos::sensor())?;
    let diag_pub = node.publisher::<taut_msgs::DiagnosticArray>("/diagnostics", qos::command())?;
    let reference_sub = node.subscription::<PoseStamped>("/ee_reference", qos::sensor())?;
    let names: Vec<String> = robot
        .cables
        .iter()
        .map(|c| format!("cable_{}", c.id))
        .collect();
    let zero = sim.readings().encoder_counts.value.clone();

    let mut tracking = Stats::default();
    let mut reference: Option<[f64; 3]> = None;
    let (mut rejected, mut slack_steps) = (0u64, vec![0u64; robot.cables.len()]);
    // When each cable was below T_min ([from, to] by the wall clock the
    // nodes stamp with, the first few): to tie a dip to what caused it.
    let mut slack_intervals: Vec<Vec<[f64; 2]>> = vec![Vec::new(); robot.cables.len()];
    const SLACK_INTERVALS_KEPT: usize = 20;
    let mut was_slack = vec![false; robot.cables.len()];
    let (mut stale_commands, mut last_stale_report) = (0u64, f64::NEG_INFINITY);
    // Published winch states, for checking recorders against.
    let mut joint_states_published = 0u64;
    // Self-calibration samples DDS refused (a reader blocked past the wait).
    let mut calibration_publish_failures = 0u64;
    let mut t_lo = vec![f64::INFINITY; robot.cables.len()];
    let mut t_hi = vec![0.0f64; robot.cables.len()];
    // Simulated time kept on the wall clock the nodes stamp with: a sim
    // starved of CPU for a moment catches up instead of falling behind the
    // master's plan (the bases' and winches' motion would part).
    let mut rate = RealTime::new(
        Duration::from_secs_f64(dt / rtf),
        Duration::from_millis(500),
    );
    let mut step: u64 = 0;
    while !should_stop(&stop) {
        for (b, sub) in cmd_sub.iter().enumerate() {
            while let Ok(Some((msg, _))) = sub.take() {
                let age = now() - msg.header.stamp.seconds();
                if age.abs() > command_timeout {
                    stale_commands += 1;
                    // One diagnostic a second at most: a burst is one event.
                    if now() - last_stale_report >= 1.0 {
                        last_stale_report = now();
                        let _ = diag_pub.publish(diagnostic(
                            "sim",
                            DiagnosticStatus::WARN,
                            "refused stale winch command",
                            &[("base", ns(b)), ("age_s", format!("{age:.3}"))],
                        ));
                    }
                    continue;
                }
                if msg.position.len() != groups[b].len()
                    || msg.position.iter().any(|v| !v.is_finite() || *v <= 0.0)
                {
                    rejected += 1;
                    let _ = diag_pub.publish(diagnostic(
                        "sim",
                        DiagnosticStatus::ERROR,
                        "rejected winch command",
                        &[
                            ("base", ns(b)),
                            ("positions", format!("{:?}", msg.position)),
                        ],
                    ));
                    continue;
                }
                for (k, &c) in groups[b].iter().enumerate() {
                    sim.command_winch(c, WinchCommand::Length(msg.position[k]))
                        .map_err(input)?;
                }
            }
        }
        if let Some((_, _, _, tension_sub)) = &calib {
            while let Ok(Some((msg, _))) = tension_sub.take() {
                let n = robot.cables.len();
                if msg.effort.len() != n || msg.effort.iter().any(|v| !v.is_finite() || *v < 0.0) {
                    rejected += 1;
                    let _ = diag_pub.publish(diagnostic(
                        "sim",
                        DiagnosticStatus::ERROR,
                        "rejected tension command",
                        &[("efforts", format!("{:?}", msg.effort))],
                    ));
                    continue;
                }
                for (c, &t) in msg.effort.iter().enumerate() {
                    sim.command_winch(c, WinchCommand::Tension(t))
                        .map_err(input)?;
                }
            }
        }
        while let Ok(Some((msg, _))) = reference_sub.take() {
            reference = Some([
                msg.pose.position.x,
                msg.pose.position.y,
                msg.pose.position.z,
            ]);
        }
        sim.step().map_err(input)?;
        step += 1;
        let stamp = now();
        let r = sim.readings();
        if r.encoder_counts.fresh || r.load_cells.fresh {
            for (b, cables) in groups.iter().enumerate() {
                let msg = JointState {
                    header: Header::new(stamp, &ns(b)),
                    name: cables.iter().map(|&c| names[c].clone()).collect(),
                    position: cables
                        .iter()
                        .map(|&c| (r.encoder_counts.value[c] - zero[c]) as f64 / cpm)
                        .collect(),
                    velocity: vec![],
                    effort: cables.iter().map(|&c| r.load_cells.value[c]).collect(),
                };
                if winch_pub[b].publish(msg).is_ok() {
                    joint_states_published += 1;
                }
            }
        }
        if let Some((cables_pub, swivels_pub, ahrs_pub, _)) = &calib
            && r.ahrs.fresh
        {
            let header = Header::new(stamp, "world");
            let all: Vec<usize> = (0..robot.cables.len()).collect();
            let cables = cables_pub.publish(JointState {
                header: header.clone(),
                name: names.clone(),
                position: all
                    .iter()
                    .map(|&c| (r.encoder_counts.value[c] - zero[c]) as f64 / cpm)
                    .collect(),
                velocity: vec![],
                effort: r.load_cells.value.clone(),
            });
            let swivels = swivels_pub.publish(JointState {
                header: header.clone(),
                name: swivel_names.clone(),
                position: r.swivel.value.clone(),
                ..Default::default()
            });
            let [roll, pitch, yaw] = r.ahrs.value;
            let q = nalgebra::UnitQuaternion::from_euler_angles(roll, pitch, yaw);
            let mut imu = Imu {
                header,
                orientation: taut_msgs::Quaternion {
                    x: q.i,
                    y: q.j,
                    z: q.k,
                    w: q.w,
                },
                ..Default::default()
            };
            imu.angular_velocity_covariance[0] = -1.0; // orientation only (REP-145)
            imu.linear_acceleration_covariance[0] = -1.0;
            let ahrs = ahrs_pub.publish(imu);
            calibration_publish_failures += [cables.is_err(), swivels.is_err(), ahrs.is_err()]
                .iter()
                .filter(|e| **e)
                .count() as u64;
        }
        if r.odometry.fresh || r.gyro_z.fresh {
            for b in 0..robot.bases.len() {
                if r.odometry.fresh {
                    let (p, v, w) = r.odometry.value[b];
                    let mut o = Odometry {
                        header: Header::new(stamp, "odom"),
                        child_frame_id: format!("base_{}", robot.bases[b].id),
                        ..Default::default()
                    };
                    o.pose.pose.position = taut_msgs::Point {
                        x: p.x,
                        y: p.y,
                        z: 0.0,
                    };
                    o.pose.pose.orientation = taut_msgs::Quaternion {
                        x: 0.0,
                        y: 0.0,
                        z: (0.5 * p.yaw).sin(),
                        w: (0.5 * p.yaw).cos(),
                    };
                    o.twist.twist.linear.x = v;
                    o.twist.twist.angular.z = w;
                    let _ = odom_pub[b].publish(o);
                }
                if r.gyro_z.fresh {
                    let mut imu = Imu {
                        header: Header::new(stamp, &format!("base_{}", robot.bases[b].id)),
                        ..Default::default()
                    };
                    imu.orientation_covariance[0] = -1.0; // no orientation (REP-145)
                    imu.angular_velocity.z = r.gyro_z.value[b];
                    let _ = imu_pub[b].publish(imu);
                }
            }
        }
        for (c, &t) in sim.tensions().iter().enumerate() {
            if t < robot.cables[c].tension_min {
                let spans = &mut slack_intervals[c];
                if !was_slack[c] && spans.len() < SLACK_INTERVALS_KEPT {
                    spans.push([stamp, stamp]);
                } else if was_slack[c]
                    && let Some(span) = spans.last_mut()
                {
                    span[1] = stamp;
                }
                slack_steps[c] += 1;
            }
            was_slack[c] = t < robot.cables[c].tension_min;
            t_lo[c] = t_lo[c].min(t);
            t_hi[c] = t_hi[c].max(t);
        }
        if step.is_multiple_of(10) {
            let pose = sim.pose();
            let msg = pose_msg(&pose, stamp, "world");
            let p = msg.pose.position;
            let _ = tf_pub.publish(taut_msgs::TfMessage {
                transforms: vec![taut_msgs::TransformStamped {
                    header: msg.header.clone(),
                    child_frame_id: "ee_true".into(),
                    transform: taut_msgs::Transform {
                        translation: taut_msgs::Vector3 {
                            x: p.x,
                            y: p.y,
                            z: p.z,
                        },
                        rotation: msg.pose.orientation,
                    },
                }],
            });
            let _ = pose_pub.publish(msg);
            let _ = tension_pub.publish(JointState {
                header: Header::new(stamp, "world"),
                name: names.clone(),
                effort: sim.tensions().to_vec(),
                ..Default::default()
            });
            if let Some(r) = reference {
                let p = pose.position;
                tracking.add(
                    ((p.x - r[0]).powi(2) + (p.y - r[1]).powi(2) + (p.z - r[2]).powi(2)).sqrt(),
                );
            }
        }
        rate.sleep();
    }
    let summary = json!({
        "node": "sim",
        "simulated_seconds": sim.time(),
        "realtime_lag_max": rate.lag_max.as_secs_f64(),
        "realtime_resyncs": rate.resyncs,
        "ee_tracking_error": {"mean": tracking.mean(), "max": tracking.max, "samples": tracking.count},
        "slack_time": slack_steps.iter().map(|s| *s as f64 * dt).collect::<Vec<_>>(),
        "slack_intervals": slack_intervals,
        "tension_min": t_lo,
        "tension_max": t_hi,
        "tipping_margin_min": sim.bases().iter().map(|b| b.tipping_margin).fold(f64::INFINITY, f64::min),
        "rejected_commands": rejected,
        "stale_commands": stale_commands,
        "joint_states_published": joint_states_published,
        "calibration_publish_failures": calibration_publish_failures,
    });
    println!("{summary}");
    Ok(())
}
