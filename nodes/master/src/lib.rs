//! `taut master`: follows an EE trajectory (a circle from params, or a pose
//! received on `/ee_target`, geometry_msgs/PoseStamped), uses every base's
//! estimated pose (`/base_<i>/odom`) as the moving exit points, runs IK +
//! exact TDA and sends each base its `cable_command` at `rate` Hz. A target
//! that is not finite or leaves the wrench-feasible workspace is refused with
//! a diagnostic; the last good plan keeps going out.
//!
//! Synchronous moves: the `/move_to` action (taut_msgs/action/MoveTo) takes a
//! target pose and a duration and answers when the reference has arrived.
//!
//! Parameters: `robot`, `rate` (100), `control_time` (s, default 2/rate:
//! each command's target is due at its stamp + control_time, and the master
//! plans for that moment; 10/rate, as the in-process scenarios use, made a
//! restarted base dip below T_min in the LAN fault test),
//! `circle.centre`, `circle.radius`, `circle.period`, `circle.ramp`,
//! `move_time` (s to reach an `/ee_target`, 2.0), `base_timeout` (s without
//! a base's odometry before it counts as lost and the reference holds, 0.2).

mod action;

use std::time::Duration;

use nalgebra::{Quaternion, UnitQuaternion};
use serde_json::json;
use taut_core::control::planner::{Plan, Planner};
use taut_core::control::trajectory::{Circle, quintic};
use taut_core::model::{EulerConvention, PlanarPose, Pose, parse_robot};
use taut_msgs::{CableCommand, DiagnosticStatus, Header, Odometry, PoseStamped};
use taut_ros::util::{Rate, diagnostic};
use taut_ros::{RosError, RosNode, configure, now, qos, should_stop, shutdown_flag};

fn yaw_of(q: &taut_msgs::Quaternion) -> f64 {
    (2.0 * (q.w * q.z + q.x * q.y)).atan2(1.0 - 2.0 * (q.y * q.y + q.z * q.z))
}

pub fn run(argv: &[String]) -> Result<(), RosError> {
    let (_, cfg) = configure(argv, "master", "/")?;
    let p = &cfg.params;
    p.reject_unknown(&[
        "robot",
        "rate",
        "control_time",
        "circle.centre",
        "circle.radius",
        "circle.period",
        "circle.ramp",
        "move_time",
        "base_timeout",
    ])?;
    let robot_path = p.string_or("robot", "params/robots/mcdpr_4base_8cable.yaml")?;
    let rate = p.positive_f64_or("rate", 100.0)?;
    let control_time = p.positive_f64_or("control_time", 2.0 / rate)?;
    let centre = p.f64_array_or("circle.centre", &[0.0, 0.0, 0.5])?;
    if centre.len() != 3 {
        return Err(RosError::Env(format!(
            "parameter circle.centre: expected 3 numbers, got {}",
            centre.len()
        )));
    }
    let circle = Circle {
        centre: [centre[0], centre[1], centre[2]],
        radius: p.f64_or("circle.radius", 0.05)?,
        period: p.positive_f64_or("circle.period", 20.0)?,
        ramp: p.positive_f64_or("circle.ramp", 3.0)?,
        orientation: [0.0; 3],
    };
    let move_time = p.positive_f64_or("move_time", 2.0)?;
    // A base whose odometry (50 Hz) is silent this long is lost: the
    // reference freezes. Short, because until then the other bases move on
    // while the lost base's winches hold, which strains its cables.
    let base_timeout = p.positive_f64_or("base_timeout", 0.2)?;
    let text = std::fs::read_to_string(&robot_path).map_err(|e| RosError::File {
        file: robot_path.clone(),
        message: e.to_string(),
    })?;
    let robot = parse_robot(&text, &robot_path)?;
    let mut planner = Planner::new(robot.clone(), EulerConvention::Xyz);
    let groups: Vec<Vec<usize>> = (0..robot.bases.len())
        .map(|b| planner.cables_of_base(b))
        .collect();

    let stop = shutdown_flag()?;
    let mut node = RosNode::new(cfg)?;
    let mut cmd_pubs = Vec::new();
    let mut odom_subs = Vec::new();
    for base in &robot.bases {
        cmd_pubs.push(node.publisher::<CableCommand>(
            &format!("/base_{}/cable_command", base.id),
            qos::command(),
        )?);
        odom_subs.push(
            node.subscription::<Odometry>(&format!("/base_{}/odom", base.id), qos::sensor())?,
        );
    }
    let target_sub = node.subscription::<PoseStamped>("/ee_target", qos::command())?;
    let reference_pub = node.publisher::<PoseStamped>("/ee_reference", qos::sensor())?;
    let diag_pub = node.publisher::<taut_msgs::DiagnosticArray>("/diagnostics", qos::command())?;
    let server = node
        .action_server::<taut_msgs::MoveToGoal, taut_msgs::MoveToResult, taut_msgs::MoveToFeedback>(
            "/move_to",
            "taut_msgs",
            "MoveTo",
        )?;
    let mut move_to = action::MoveTo::new(action::failed);

    let mut bases: Vec<PlanarPose> = robot.nominal_base_poses();
    // Each base's latest odometry: its twist (v, w) and stamp.
    let mut twists = vec![(0.0, 0.0, now()); bases.len()];
    // Until the first odometry arrives, the parked poses count as fresh for a
    // grace period of one timeout.
    let mut odom_at = vec![now(); bases.len()];
    let mut frozen = false;
    let mut refused_odometry = 0u64;
    let mut targets_refused = 0u64;
    let mut frozen_since: Option<f64> = None;
    let mut last_plan: Option<Plan> = None;
    let (mut sent, mut refused, mut sequence) = (0u64, 0u64, 0u64);
    // A received target: (from, to, start time, duration).
    let mut goal: Option<([f64; 6], [f64; 6], f64, f64)> = None;
    let mut last_reference = circle.pose(0.0);
    let mut reported_reference = last_reference;
    let start = now();
    let mut paused = 0.0;
    // Each base's silences (wall clock, s): the fleet's record of link cuts
    // and restarts.
    let mut base_lost_since: Vec<Option<f64>> = vec![None; bases.len()];
    let mut bases_lost: Vec<serde_json::Value> = Vec::new();
    let dt = 1.0 / rate;
    let mut pace = Rate::new(Duration::from_secs_f64(dt));
    while !should_stop(&stop) {
        let t = now();
        for (b, sub) in odom_subs.iter().enumerate() {
            while let Ok(Some((o, _))) = sub.take() {
                let pp = o.pose.pose.position;
                let pose = PlanarPose::new(pp.x, pp.y, yaw_of(&o.pose.pose.orientation));
                let (v, w) = (o.twist.twist.linear.x, o.twist.twist.angular.z);
                let stamp = o.header.stamp.seconds();
                if [pose.x, pose.y, pose.yaw, v, w, stamp]
                    .iter()
                    .all(|q| q.is_finite())
                {
                    bases[b] = pose;
                    twists[b] = (v, w, stamp);
                    odom_at[b] = t;
                } else {
                    refused_odometry += 1;
                    let _ = diag_pub.publish(diagnostic(
                        "/master",
                        DiagnosticStatus::ERROR,
                        &format!("refused non-finite odometry of base {}", robot.bases[b].id),
                        &[],
                    ));
                }
            }
        }
        // A base whose estimate went silent: freeze the reference (its cables
        // hold; moving the others would pull against them).
        let stale: Vec<u32> = (0..bases.len())
            .filter(|&b| t - odom_at[b] > base_timeout)
            .map(|b| robot.bases[b].id)
            .collect();
        if !stale.is_empty() && !frozen {
            let _ = diag_pub.publish(diagnostic(
                "/master",
                DiagnosticStatus::WARN,
                &format!("no odometry from bases {stale:?}: holding the reference"),
                &[],
            ));
        }
        frozen = !stale.is_empty();
        for b in 0..bases.len() {
            let silent = t - odom_at[b] > base_timeout;
            match (silent, base_lost_since[b]) {
                (true, None) => base_lost_since[b] = Some(t),
                (false, Some(since)) => {
                    base_lost_since[b] = None;
                    bases_lost.push(json!({"base": robot.bases[b].id, "from": since, "to": t}));
                    let _ = diag_pub.publish(diagnostic(
                        "/master",
                        DiagnosticStatus::OK,
                        &format!(
                            "base {} is back after {:.2} s",
                            robot.bases[b].id,
                            t - since
                        ),
                        &[],
                    ));
                }
                _ => {}
            }
        }
        while let Ok(Some((msg, _))) = target_sub.take() {
            let q = msg.pose.orientation;
            let pos = msg.pose.position;
            let uq = UnitQuaternion::new_normalize(Quaternion::new(q.w, q.x, q.y, q.z));
            let euler = Pose::from_quaternion(nalgebra::Vector3::new(pos.x, pos.y, pos.z), &uq)
                .euler(EulerConvention::Xyz);
            let target = [pos.x, pos.y, pos.z, euler.x, euler.y, euler.z];
            // A target repeated by its publisher does not restart the move.
            if goal.is_some_and(|(_, to, _, _)| {
                to.iter().zip(&target).all(|(a, b)| (a - b).abs() < 1e-9)
            }) {
                continue;
            }
            // Check the end pose before accepting the move.
            match planner
                .plan(&target, &bases)
                .map_err(|e| RosError::Env(e.to_string()))?
            {
                Ok(_) => {
                    move_to.preempt(&server, "preempted by /ee_target");
                    goal = Some((last_reference, target, t - paused, move_time));
                }
                Err(refusal) => {
                    targets_refused += 1;
                    let _ = diag_pub.publish(diagnostic(
                        "/master",
                        DiagnosticStatus::ERROR,
                        &format!("refused /ee_target: {refusal}"),
                        &[("target", format!("{target:?}"))],
                    ));
                }
            }
        }
        while let Some((req, id, g)) = action::MoveTo::next_request(&server) {
            let q = g.target.orientation;
            let pos = g.target.position;
            let finite = [pos.x, pos.y, pos.z, q.x, q.y, q.z, q.w, g.duration]
                .iter()
                .all(|v| v.is_finite());
            if !finite || g.duration <= 0.0 || q.x * q.x + q.y * q.y + q.z * q.z + q.w * q.w < 1e-12
            {
                move_to.reject(&server, req);
                continue;
            }
            let uq = UnitQuaternion::new_normalize(Quaternion::new(q.w, q.x, q.y, q.z));
            let e = Pose::from_quaternion(nalgebra::Vector3::new(pos.x, pos.y, pos.z), &uq)
                .euler(EulerConvention::Xyz);
            let target = [pos.x, pos.y, pos.z, e.x, e.y, e.z];
            match planner
                .plan(&target, &bases)
                .map_err(|e| RosError::Env(e.to_string()))?
            {
                Ok(_) => {
                    move_to.accept(&server, req, id);
                    goal = Some((last_reference, target, t - paused, g.duration));
                }
                Err(refusal) => {
                    move_to.reject(&server, req);
                    let _ = diag_pub.publish(diagnostic(
                        "/master",
                        DiagnosticStatus::ERROR,
                        &format!("refused /move_to goal: {refusal}"),
                        &[],
                    ));
                }
            }
        }
        move_to.serve_results(&server);
        // While frozen, time stands still for the trajectory.
        if frozen {
            frozen_since.get_or_insert(t);
        } else if let Some(f) = frozen_since.take() {
            paused += t - f;
        }
        let tt = frozen_since.unwrap_or(t) - paused;
        let reference_at = |time: f64| match goal {
            Some((from, to, t0, duration)) => {
                let u = ((time - t0) / duration).clamp(0.0, 1.0);
                let s = quintic(u);
                let r: [f64; 6] = std::array::from_fn(|k| from[k] + (to[k] - from[k]) * s);
                (r, Some((u, to)))
            }
            None => (circle.pose(time - start), None),
        };
        // Commanded: the reference due when this command's control time
        // ends; reported (/ee_reference, the move's progress): today's.
        let (reference, _) = reference_at(tt + control_time);
        let (reference_now, progress) = reference_at(tt);
        // The exit points where the bases will be when this command's
        // control time ends (their odometry is older than now by its
        // transport; a silent base is not extrapolated at all).
        let predicted: Vec<PlanarPose> = (0..bases.len())
            .map(|b| {
                let (v, w, stamp) = twists[b];
                if t - odom_at[b] > base_timeout {
                    return bases[b];
                }
                let lead = (t - stamp).clamp(0.0, base_timeout) + control_time;
                bases[b].advanced(v, w, lead)
            })
            .collect();
        match planner
            .plan(&reference, &predicted)
            .map_err(|e| RosError::Env(e.to_string()))?
        {
            Ok(plan) => {
                last_plan = Some(plan);
                last_reference = reference;
                reported_reference = reference_now;
                // The move's progress counts only once it was commanded.
                if let Some((u, to)) = progress {
                    let r = reference_now;
                    let err =
                        ((r[0] - to[0]).powi(2) + (r[1] - to[1]).powi(2) + (r[2] - to[2]).powi(2))
                            .sqrt();
                    action::progress(&mut move_to, &server, u, err);
                }
            }
            Err(refusal) => {
                move_to.preempt(&server, &format!("aborted: {refusal}"));
                refused += 1;
                let _ = diag_pub.publish(diagnostic(
                    "/master",
                    DiagnosticStatus::ERROR,
                    &format!("reference refused: {refusal}"),
                    &[],
                ));
            }
        }
        if let Some(plan) = &last_plan {
            sequence += 1;
            for (b, cables) in groups.iter().enumerate() {
                let cmd = CableCommand {
                    header: Header::new(t, "world"),
                    sequence,
                    names: cables
                        .iter()
                        .map(|&c| format!("cable_{}", robot.cables[c].id))
                        .collect(),
                    target_lengths: cables.iter().map(|&c| plan.lengths[c]).collect(),
                    target_tensions: cables.iter().map(|&c| plan.tensions[c]).collect(),
                    control_time: taut_msgs::Duration::from_seconds(control_time),
                };
                if cmd_pubs[b].publish(cmd).is_ok() {
                    sent += 1;
                }
            }
            let pose = Pose::from_zeta(&reported_reference, EulerConvention::Xyz);
            let q = pose.quaternion();
            let _ = reference_pub.publish(PoseStamped {
                header: Header::new(t, "world"),
                pose: taut_msgs::Pose {
                    position: taut_msgs::Point {
                        x: pose.position.x,
                        y: pose.position.y,
                        z: pose.position.z,
                    },
                    orientation: taut_msgs::Quaternion {
                        x: q.i,
                        y: q.j,
                        z: q.k,
                        w: q.w,
                    },
                },
            });
        }
        pace.sleep();
    }
    println!(
        "{}",
        json!({
            "node": "master",
            "commands_sent": sent,
            "references_refused": refused,
            "odometry_refused": refused_odometry,
            "targets_refused": targets_refused,
            "final_reference": last_reference,
            "bases_lost": bases_lost,
            "bases_lost_at_end": base_lost_since.iter().enumerate().filter(|(_, s)| s.is_some()).map(|(b, _)| robot.bases[b].id).collect::<Vec<_>>(),
            "move_to": {"accepted": move_to.accepted, "rejected": move_to.rejected, "succeeded": move_to.succeeded},
        })
    );
    Ok(())
}
