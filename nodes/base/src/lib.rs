//! `taut base`: one per mobile base (runs on its Jetson/PC). Takes the
//! master's `cable_command` (taut_msgs/CableCommand), runs the cable loop at
//! `rate` Hz and drives its winches (`winch/command`, JointState positions =
//! paid-out lengths), reports `cable_state` (JointState: length [m] as
//! position, tension [N] as effort), `odom` (nav_msgs/Odometry: the EKF of
//! wheel odometry and gyro, with covariance), `/tf` (odom -> base_<i>) and
//! `/diagnostics`. A bad or stale command is rejected with a diagnostic and
//! the cables hold; so they do when the master goes silent.
//!
//! With `htlca` (default off; `taut fleet run` turns it on) the loop also follows the TDA tensions (HTLCA
//! paper Eqs. 12-13); a load cell reading that is NaN, negative or above
//! `load_cell_range` is refused with a diagnostic and the loop holds lengths.
//!
//! Parameters: `robot`, `base_id` (the id in the robot file), `rate` (500),
//! `command_timeout` (0.25 s), `cable_ea` (axial stiffness for the stretch
//! compensation, 0 = rigid), `home_pose` ([x, y, z, roll, pitch, yaw], the
//! EE pose at power-on where the winch lengths are known).

use std::time::Duration;

use serde_json::json;
use taut_core::control::cable_loop::{CableLoop, Command, paid_out};
use taut_core::control::htlca::HtlcaGains;
use taut_core::control::planner::Planner;
use taut_core::estimation::ekf::{EkfParams, PlanarEkf};
use taut_core::model::{EulerConvention, parse_robot};
use taut_msgs::{CableCommand, DiagnosticStatus, Header, JointState, Odometry};
use taut_ros::util::{Rate, Stats, diagnostic};
use taut_ros::{RosError, RosNode, configure, now, qos, should_stop, shutdown_flag};

pub fn run(argv: &[String]) -> Result<(), RosError> {
    let (_, cfg) = configure(argv, "base", "/")?;
    let p = &cfg.params;
    p.reject_unknown(&[
        "robot",
        "base_id",
        "rate",
        "command_timeout",
        "cable_ea",
        "home_pose",
        "htlca",
        "htlca_tau",
        "htlca_max_correction",
        "load_cell_range",
        "max_winch_speed",
        "reading_timeout",
        "ekf.process_noise",
        "ekf.odom_twist_variance",
        "ekf.gyro_variance",
        "ekf.initial_pose_variance",
    ])?;
    let robot_path = p.string_or("robot", "params/robots/mcdpr_4base_8cable.yaml")?;
    let base_id = p.i64_or("base_id", 1)?;
    let rate = p.positive_f64_or("rate", 500.0)?;
    let timeout = p.positive_f64_or("command_timeout", 0.25)?;
    let ea = p.f64_or("cable_ea", 0.0)?;
    let htlca = p.bool_or("htlca", false)?;
    let htlca_tau = p.positive_f64_or("htlca_tau", 0.1)?;
    let htlca_max_correction = p.positive_f64_or(
        "htlca_max_correction",
        taut_core::control::htlca::DEFAULT_MAX_CORRECTION,
    )?;
    let load_cell_range = p.positive_f64_or("load_cell_range", 49.0)?;
    let max_winch_speed = p.positive_f64_or("max_winch_speed", 0.5)?;
    // Tension readings older than this are not used (the loop holds).
    let reading_timeout = p.positive_f64_or("reading_timeout", 0.1)?;
    let d = EkfParams::default();
    let array = |name: &str, default: &[f64], n: usize| -> Result<Vec<f64>, RosError> {
        let v = p.f64_array_or(name, default)?;
        if v.len() != n || v.iter().any(|x| *x < 0.0) {
            return Err(RosError::Env(format!(
                "parameter {name}: expected {n} non-negative numbers, got {v:?}"
            )));
        }
        Ok(v)
    };
    let pn = array("ekf.process_noise", &d.process_noise, 5)?;
    let ov = array("ekf.odom_twist_variance", &d.odom_twist_variance, 2)?;
    let iv = array("ekf.initial_pose_variance", &d.initial_pose_variance, 3)?;
    let ekf_params = EkfParams {
        process_noise: [pn[0], pn[1], pn[2], pn[3], pn[4]],
        odom_twist_variance: [ov[0], ov[1]],
        gyro_variance: p.positive_f64_or("ekf.gyro_variance", d.gyro_variance)?,
        initial_pose_variance: [iv[0], iv[1], iv[2]],
    };
    let home = p.f64_array_or("home_pose", &[0.0, 0.0, 0.5, 0.0, 0.0, 0.0])?;
    if home.len() != 6 {
        return Err(RosError::Env(format!(
            "parameter home_pose: expected 6 numbers, got {}",
            home.len()
        )));
    }
    let text = std::fs::read_to_string(&robot_path).map_err(|e| RosError::File {
        file: robot_path.clone(),
        message: e.to_string(),
    })?;
    let robot = parse_robot(&text, &robot_path)?;
    let b = robot
        .bases
        .iter()
        .position(|x| x.id as i64 == base_id)
        .ok_or_else(|| {
            RosError::Env(format!(
                "parameter base_id: {robot_path} has no base {base_id}"
            ))
        })?;
    let mut planner = Planner::new(robot.clone(), EulerConvention::Xyz);
    let mine = planner.cables_of_base(b);
    let home_zeta = [home[0], home[1], home[2], home[3], home[4], home[5]];
    let plan = planner
        .plan(&home_zeta, &robot.nominal_base_poses())
        .map_err(|e| RosError::Env(e.to_string()))?
        .map_err(|r| RosError::Env(format!("parameter home_pose: {r}")))?;
    let home_paid_out: Vec<f64> = mine
        .iter()
        .map(|&c| paid_out(ea, plan.lengths[c], plan.tensions[c]))
        .collect();
    let parked = robot.bases[b].pose;
    let mut ekf = PlanarEkf::new(ekf_params, parked.x, parked.y, parked.yaw);
    let max_tension = mine
        .iter()
        .map(|&c| robot.cables[c].tension_max)
        .fold(0.0, f64::max);
    let mut cable_loop = CableLoop::new(home_paid_out.clone(), ea, timeout)
        .with_limits(max_tension, max_winch_speed);
    if htlca {
        if ea <= 0.0 {
            return Err(RosError::Env(
                "parameter htlca: needs cable_ea > 0 (the cable stiffness sets its gains)".into(),
            ));
        }
        // Stiffness at the EE of this base's first cable at home (EA / L).
        let k = ea / plan.lengths[mine[0]].max(0.1);
        cable_loop = cable_loop.with_htlca(
            HtlcaGains::for_stiffness(k, htlca_tau, htlca_max_correction),
            load_cell_range,
        );
    }
    let names: Vec<String> = mine
        .iter()
        .map(|&c| format!("cable_{}", robot.cables[c].id))
        .collect();
    let t_min: Vec<f64> = mine.iter().map(|&c| robot.cables[c].tension_min).collect();

    let stop = shutdown_flag()?;
    let node_name = cfg.fqn();
    let mut node = RosNode::new(cfg)?;
    let cmd_sub = node.subscription::<CableCommand>("cable_command", qos::command())?;
    let winch_sub = node.subscription::<JointState>("winch/joint_states", qos::sensor())?;
    let wheel_sub = node.subscription::<Odometry>("wheel_odom", qos::sensor())?;
    let imu_sub = node.subscription::<taut_msgs::Imu>("imu", qos::sensor())?;
    let winch_pub = node.publisher::<JointState>("winch/command", qos::command())?;
    let state_pub = node.publisher::<JointState>("cable_state", qos::sensor())?;
    let odom_pub = node.publisher::<Odometry>("odom", qos::sensor())?;
    let tf_pub = node.publisher::<taut_msgs::TfMessage>("/tf", qos::sensor())?;
    let diag_pub = node.publisher::<taut_msgs::DiagnosticArray>("/diagnostics", qos::command())?;

    let n = mine.len();
    let (mut received, mut rejected, mut lost) = (0u64, 0u64, 0u64);
    let mut last_reject = String::new();
    let mut error_stats = vec![Stats::default(); n];
    let mut slack = vec![0u64; n];
    let mut measured: Option<(Vec<f64>, Vec<f64>)> = None;
    let mut measured_at = f64::NEG_INFINITY;
    let (mut bad_readings, mut last_bad_report) = (0u64, f64::NEG_INFINITY);
    let mut report_bad = |what: String, t: f64| {
        // At most one diagnostic a second: a broken sensor must not flood
        // the reliable /diagnostics writer from the 500 Hz loop.
        if t - last_bad_report >= 1.0 {
            last_bad_report = t;
            let _ = diag_pub.publish(diagnostic(&node_name, DiagnosticStatus::ERROR, &what, &[]));
        }
    };
    let dt = 1.0 / rate;
    let mut pace = Rate::new(Duration::from_secs_f64(dt));
    let mut tick: u64 = 0;
    let mut lost_master_reported = false;
    // Times the master went silent and came back (wall clock, s), and when
    // the first command arrived: how fast a base rejoins after a link cut or
    // a restart.
    let started_at = now();
    let mut first_command_at: Option<f64> = None;
    let mut lost_since: Option<f64> = None;
    let mut master_lost_intervals: Vec<[f64; 2]> = Vec::new();
    while !should_stop(&stop) {
        let t = now();
        while let Ok(Some((msg, _))) = cmd_sub.take() {
            received += 1;
            let cmd = Command {
                stamp: msg.header.stamp.seconds(),
                sequence: msg.sequence,
                lengths: msg.target_lengths.clone(),
                tensions: msg.target_tensions.clone(),
                control_time: msg.control_time.seconds(),
            };
            let previous = cable_loop.last_sequence();
            match cable_loop.command(&cmd, t) {
                Ok(()) => {
                    if let Some(p) = previous {
                        lost += msg.sequence.saturating_sub(p + 1);
                    }
                    lost_master_reported = false;
                    first_command_at.get_or_insert(t);
                    if let Some(since) = lost_since.take() {
                        master_lost_intervals.push([since, t]);
                    }
                }
                Err(e) => {
                    rejected += 1;
                    last_reject = e.to_string();
                    let _ = diag_pub.publish(diagnostic(
                        &node_name,
                        DiagnosticStatus::ERROR,
                        &format!("rejected command: {e}"),
                        &[("sequence", msg.sequence.to_string())],
                    ));
                }
            }
        }
        while let Ok(Some((msg, _))) = winch_sub.take() {
            if msg.position.len() == n && msg.effort.len() == n {
                let lengths: Vec<f64> =
                    (0..n).map(|k| home_paid_out[k] + msg.position[k]).collect();
                if measured.is_none() {
                    // Start from where the winches are (after a restart they
                    // are not at their power-on lengths).
                    cable_loop.hold_at(&lengths);
                }
                measured = Some((lengths, msg.effort.clone()));
                measured_at = t;
            } else {
                bad_readings += 1;
                report_bad(
                    format!(
                        "winch state with {} positions and {} efforts for {n} cables",
                        msg.position.len(),
                        msg.effort.len()
                    ),
                    t,
                );
            }
        }
        ekf.predict(dt);
        while let Ok(Some((imu, _))) = imu_sub.take() {
            ekf.update_gyro(imu.angular_velocity.z);
        }
        while let Ok(Some((wheel, _))) = wheel_sub.take() {
            ekf.update_odometry(wheel.twist.twist.linear.x, wheel.twist.twist.angular.z);
            // Publish the fused estimate at the wheel odometry's rate.
            let (x, y, yaw) = ekf.pose();
            let (v, w) = ekf.twist();
            let mut msg = Odometry {
                header: Header::new(t, "odom"),
                child_frame_id: wheel.child_frame_id.clone(),
                ..Default::default()
            };
            msg.pose.pose.position = taut_msgs::Point { x, y, z: 0.0 };
            msg.pose.pose.orientation = taut_msgs::Quaternion {
                x: 0.0,
                y: 0.0,
                z: (0.5 * yaw).sin(),
                w: (0.5 * yaw).cos(),
            };
            msg.pose.covariance = ekf.pose_covariance_6x6();
            msg.twist.twist.linear.x = v;
            msg.twist.twist.angular.z = w;
            let _ = tf_pub.publish(taut_msgs::TfMessage {
                transforms: vec![taut_msgs::TransformStamped {
                    header: msg.header.clone(),
                    child_frame_id: msg.child_frame_id.clone(),
                    transform: taut_msgs::Transform {
                        translation: taut_msgs::Vector3 { x, y, z: 0.0 },
                        rotation: msg.pose.pose.orientation,
                    },
                }],
            });
            let _ = odom_pub.publish(msg);
        }
        let fresh = t - measured_at <= reading_timeout;
        let setpoints = match &measured {
            Some((_, tension)) if fresh => match cable_loop.step_with_tensions(dt, tension) {
                Ok(sp) => sp.to_vec(),
                Err(bad) => {
                    bad_readings += 1;
                    report_bad(
                        format!(
                            "refused tension reading {} N of {}: holding",
                            bad.value, names[bad.cable]
                        ),
                        t,
                    );
                    cable_loop.setpoints().to_vec()
                }
            },
            Some(_) => {
                report_bad(
                    format!("no winch state for {:.3} s: holding", t - measured_at),
                    t,
                );
                cable_loop.step_holding(dt).to_vec()
            }
            // Never drive a winch before knowing where it is.
            None => Vec::new(),
        };
        if !setpoints.is_empty() {
            let _ = winch_pub.publish(JointState {
                header: Header::new(t, ""),
                name: names.clone(),
                position: setpoints,
                ..Default::default()
            });
        }
        if let Some((paid, tension)) = measured.as_ref().filter(|_| fresh) {
            // Geometric length = paid-out length stretched by the tension.
            let length: Vec<f64> = (0..n)
                .map(|k| {
                    if ea > 0.0 {
                        paid[k] * (1.0 + tension[k] / ea)
                    } else {
                        paid[k]
                    }
                })
                .collect();
            let _ = state_pub.publish(JointState {
                header: Header::new(t, ""),
                name: names.clone(),
                position: length,
                velocity: vec![],
                effort: tension.clone(),
            });
            if cable_loop.last_sequence().is_some() {
                for k in 0..n {
                    error_stats[k].add((cable_loop.target_tensions[k] - tension[k]).abs());
                    if tension[k] < t_min[k] {
                        slack[k] += 1;
                    }
                }
            }
        }
        if cable_loop.master_lost(t)
            && cable_loop.last_sequence().is_some()
            && !lost_master_reported
        {
            lost_master_reported = true;
            lost_since = Some(t);
            let _ = diag_pub.publish(diagnostic(
                &node_name,
                DiagnosticStatus::WARN,
                "master lost: holding cables",
                &[("timeout_s", timeout.to_string())],
            ));
        }
        tick += 1;
        if tick.is_multiple_of((rate as u64).max(1)) {
            let (level, message) = if cable_loop.master_lost(t) {
                (
                    DiagnosticStatus::WARN,
                    "no command from the master: holding cables",
                )
            } else {
                (DiagnosticStatus::OK, "tracking")
            };
            let _ = diag_pub.publish(diagnostic(
                &node_name,
                level,
                message,
                &[
                    ("received", received.to_string()),
                    ("rejected", rejected.to_string()),
                ],
            ));
        }
        pace.sleep();
    }
    let summary = json!({
        "node": node_name,
        "htlca": htlca,
        "refused_readings": cable_loop.refused_readings,
        "bad_readings": bad_readings,
        "cables": names,
        "tension_error_mean": error_stats.iter().map(|s| s.mean()).collect::<Vec<_>>(),
        "tension_error_max": error_stats.iter().map(|s| s.max).collect::<Vec<_>>(),
        "slack_time": slack.iter().map(|s| *s as f64 * dt).collect::<Vec<_>>(),
        "commands_received": received,
        "commands_rejected": rejected,
        "commands_lost": lost,
        "last_rejection": last_reject,
        "master_lost_at_end": cable_loop.master_lost(now()),
        "started_at": started_at,
        "first_command_at": first_command_at,
        "master_lost_intervals": master_lost_intervals,
    });
    println!("{summary}");
    Ok(())
}
