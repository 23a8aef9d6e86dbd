//! `taut sim`: the DDS adapter of the simulator's core
//! ([`taut_core::node::sim`]), standing in for the hardware in real time.
//! Per base (`/base_<i>`; a fixed-frame robot is `/winches`): takes
//! `winch/command` (JointState positions = paid-out lengths) and `cmd_vel`
//! (geometry_msgs/Twist), publishes `winch/joint_states` (position =
//! paid-out length since power-on [m], effort = load cell [N]),
//! `wheel_odom` (nav_msgs/Odometry) and `imu` (sensor_msgs/Imu, gyro z).
//! A fixed-frame robot (e.g. IRMA 4U) also publishes what its
//! self-calibration subscribes to, at the AHRS rate with one stamp:
//! `/winches/cable_joints`, `/winches/swivel_joints`, `/winches/ahrs`, and
//! takes `/winches/tension_command` (JointState effort: force control).
//! Ground truth: `/sim/tensions` (JointState effort, every step),
//! `/sim/ee_pose`, `/tf` (world -> ee_true), `/sim/base_poses`
//! (geometry_msgs/PoseArray) and `/sim/tipping_margins` (JointState
//! position [m] per base) at `truth_rate`.

use std::path::Path;
use std::time::Duration;

use taut_core::node::frames;
use taut_core::node::sim::{
    DriveIn, SimCore, SimInputs, SimNodeParams, TensionCommandIn, WinchCommandIn,
};
use taut_core::sim::parse_scenario;
use taut_msgs::{
    DiagnosticArray, Header, Imu, JointState, Odometry, PoseArray, PoseStamped, TfMessage, Twist,
};
use taut_ros::convert::{self, load_robot};
use taut_ros::util::RealTime;
use taut_ros::{RosError, RosNode, configure, qos, should_stop, shutdown_flag};

fn input(e: impl std::fmt::Display) -> RosError {
    RosError::Compute(e.to_string())
}

pub fn run(argv: &[String]) -> Result<(), RosError> {
    let (_, cfg) = configure(argv, "sim", "/")?;
    let params = SimNodeParams::from_params(&cfg.params)?;
    let text = std::fs::read_to_string(&params.scenario).map_err(|e| RosError::File {
        file: params.scenario.clone(),
        message: e.to_string(),
    })?;
    let scenario = parse_scenario(&text, &params.scenario)?;
    let robot_path = Path::new(&params.scenario)
        .parent()
        .unwrap_or(Path::new("."))
        .join(&scenario.robot);
    let robot = load_robot(&robot_path.display().to_string())?;
    let rtf = params.realtime_factor;
    let (world, ee_true) = (params.frame_world.clone(), params.frame_ee_true.clone());
    let mut core = SimCore::new(params, &scenario, &robot).map_err(input)?;
    let dt = core.time_step();

    let stop = shutdown_flag()?;
    let mut node = RosNode::new(cfg)?;
    let fixed = robot.bases.is_empty();
    let groups = core.groups().to_vec();
    let ns: Vec<String> = if fixed {
        vec!["/winches".to_string()]
    } else {
        robot
            .bases
            .iter()
            .map(|b| format!("/base_{}", b.id))
            .collect()
    };
    let names: Vec<String> = robot
        .cables
        .iter()
        .map(|c| format!("cable_{}", c.id))
        .collect();
    let group_names: Vec<Vec<String>> = groups
        .iter()
        .map(|g| g.iter().map(|&c| names[c].clone()).collect())
        .collect();
    let swivel_names: Vec<String> = robot
        .cables
        .iter()
        .map(|c| format!("swivel_{}", c.id))
        .collect();
    let base_names: Vec<String> = robot
        .bases
        .iter()
        .map(|b| format!("base_{}", b.id))
        .collect();
    let (mut winch_pub, mut odom_pub, mut imu_pub, mut cmd_sub, mut drive_sub) =
        (Vec::new(), Vec::new(), Vec::new(), Vec::new(), Vec::new());
    for n in &ns {
        winch_pub
            .push(node.publisher::<JointState>(&format!("{n}/winch/joint_states"), qos::sensor())?);
        odom_pub.push(node.publisher::<Odometry>(&format!("{n}/wheel_odom"), qos::sensor())?);
        imu_pub.push(node.publisher::<Imu>(&format!("{n}/imu"), qos::sensor())?);
        cmd_sub
            .push(node.subscription::<JointState>(&format!("{n}/winch/command"), qos::sensor())?);
        drive_sub.push(node.subscription::<Twist>(&format!("{n}/cmd_vel"), qos::command())?);
    }
    // The self-calibration's sensors and force control (fixed-frame robots).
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
    let pose_pub = node.publisher::<PoseStamped>("/sim/ee_pose", qos::sensor())?;
    let tf_pub = node.publisher::<TfMessage>("/tf", qos::tf())?;
    let tension_pub = node.publisher::<JointState>("/sim/tensions", qos::sensor())?;
    let bases_pub = node.publisher::<PoseArray>("/sim/base_poses", qos::sensor())?;
    let tipping_pub = node.publisher::<JointState>("/sim/tipping_margins", qos::sensor())?;
    let diag_pub = node.publisher::<DiagnosticArray>("/diagnostics", qos::command())?;
    let reference_sub = node.subscription::<PoseStamped>("/ee_reference", qos::sensor())?;

    let (mut joint_states_published, mut calibration_publish_failures) = (0u64, 0u64);
    let mut reference = None;
    let (mut winch, mut tension, mut drive) = (Vec::new(), Vec::new(), Vec::new());
    // Simulated time kept on the wall clock the nodes stamp with: a sim
    // starved of CPU for a moment catches up instead of falling behind the
    // master's plan (the bases' and winches' motion would part).
    let mut rate = RealTime::new(
        Duration::from_secs_f64(dt / rtf),
        Duration::from_millis(500),
    );
    while !should_stop(&stop) {
        let t = node.now();
        winch.clear();
        tension.clear();
        drive.clear();
        for (b, sub) in cmd_sub.iter().enumerate() {
            winch.extend(sub.drain().into_iter().map(|m| WinchCommandIn {
                base: b,
                stamp: m.header.stamp.seconds(),
                positions: m.position,
            }));
        }
        for (b, sub) in drive_sub.iter().enumerate() {
            drive.extend(sub.drain().iter().map(|m| DriveIn {
                base: b,
                v: m.linear.x,
                w: m.angular.z,
            }));
        }
        if let Some((_, _, _, sub)) = &calib {
            tension.extend(sub.drain().into_iter().map(|m| TensionCommandIn {
                stamp: m.header.stamp.seconds(),
                efforts: m.effort,
            }));
        }
        if let Some(m) = reference_sub.drain().last() {
            let p = &m.pose.position;
            reference = Some((m.header.stamp.seconds(), [p.x, p.y, p.z]));
        }
        let out = core
            .step(
                SimInputs {
                    winch: &winch,
                    tension: &tension,
                    drive: &drive,
                    reference,
                },
                t,
            )
            .map_err(input)?;
        for w in &out.winch_states {
            let msg = JointState {
                header: Header::new(t, &ns[w.base]),
                name: group_names[w.base].clone(),
                position: w.position.clone(),
                velocity: vec![],
                effort: w.effort.clone(),
            };
            if winch_pub[w.base].publish(msg).is_ok() {
                joint_states_published += 1;
            }
        }
        if let (Some((cables, swivels, ahrs, _)), Some(c)) = (&calib, &out.calibration) {
            let header = Header::new(t, &world);
            let sent = [
                cables.publish(JointState {
                    header: header.clone(),
                    name: names.clone(),
                    position: c.lengths.clone(),
                    velocity: vec![],
                    effort: c.tensions.clone(),
                }),
                swivels.publish(JointState {
                    header: header.clone(),
                    name: swivel_names.clone(),
                    position: c.swivels.clone(),
                    ..Default::default()
                }),
                ahrs.publish({
                    let mut imu = Imu {
                        header,
                        orientation: convert::quaternion(c.ahrs),
                        ..Default::default()
                    };
                    imu.angular_velocity_covariance[0] = -1.0; // orientation only (REP-145)
                    imu.linear_acceleration_covariance[0] = -1.0;
                    imu
                }),
            ];
            calibration_publish_failures += sent.iter().filter(|r| r.is_err()).count() as u64;
        }
        for o in &out.odometry {
            let mut msg = Odometry {
                // Dead reckoning from the parked pose, in world coordinates.
                header: Header::new(t, &world),
                child_frame_id: base_names[o.base].clone(),
                ..Default::default()
            };
            msg.pose.pose = convert::pose(&frames::planar(&o.pose));
            msg.twist.twist.linear.x = o.v;
            msg.twist.twist.angular.z = o.w;
            let _ = odom_pub[o.base].publish(msg);
        }
        for &(b, g) in &out.gyro {
            let mut imu = Imu {
                header: Header::new(t, &base_names[b]),
                ..Default::default()
            };
            imu.orientation_covariance[0] = -1.0; // no orientation (REP-145)
            imu.angular_velocity.z = g;
            let _ = imu_pub[b].publish(imu);
        }
        let _ = tension_pub.publish(JointState {
            header: Header::new(t, &world),
            name: names.clone(),
            effort: out.tensions.clone(),
            ..Default::default()
        });
        if let Some(truth) = &out.truth {
            let _ = tf_pub.publish(convert::tf(vec![convert::transform(
                &truth.ee, t, &world, &ee_true,
            )]));
            let _ = pose_pub.publish(convert::pose_stamped(&truth.ee, t, &world));
            if !fixed {
                let _ = bases_pub.publish(PoseArray {
                    header: Header::new(t, &world),
                    poses: truth
                        .bases
                        .iter()
                        .map(|p| convert::pose(&frames::planar(p)))
                        .collect(),
                });
                let _ = tipping_pub.publish(JointState {
                    header: Header::new(t, &world),
                    name: base_names.clone(),
                    position: truth.tipping_margins.clone(),
                    ..Default::default()
                });
            }
        }
        let undecodable = node.undecodable_diagnostics(t);
        if !out.events.is_empty() || !undecodable.is_empty() {
            let mut d: Vec<_> = out
                .events
                .iter()
                .map(|e| {
                    let group = match e {
                        taut_core::node::sim::SimEvent::StaleCommand { base, .. }
                        | taut_core::node::sim::SimEvent::RejectedWinchCommand { base, .. } => {
                            ns[*base].as_str()
                        }
                        _ => "",
                    };
                    e.diagnostic(group)
                })
                .collect();
            d.extend(undecodable);
            taut_ros::logging::diagnostics(&d);
            let _ = diag_pub.publish(convert::diagnostics("sim", t, &d));
        }
        rate.sleep();
    }
    let mut summary = convert::summary("sim", &core.summary());
    summary["realtime_lag_max"] = rate.lag_max.as_secs_f64().into();
    summary["realtime_resyncs"] = rate.resyncs.into();
    summary["joint_states_published"] = joint_states_published.into();
    summary["calibration_publish_failures"] = calibration_publish_failures.into();
    summary["undecodable"] = serde_json::json!(node.undecodable());
    println!("{summary}");
    taut_ros::exit_within(taut_ros::TEARDOWN_GRACE);
    Ok(())
}
