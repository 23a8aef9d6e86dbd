//! `taut master`: the DDS adapter of the master's core
//! ([`taut_core::node::master`]): every base's odometry (`/base_<i>/odom`)
//! and the targets (`/ee_target`, geometry_msgs/PoseStamped; the `/move_to`
//! action, taut_msgs/action/MoveTo) in, one `cable_command` per base out
//! at `rate` Hz, with `/ee_reference`, `/tf` (world -> ee), the robot's
//! picture (`/robot_description`, URDF, latched; `/robot_markers`,
//! visualization_msgs/MarkerArray at 10 Hz) and `/diagnostics`. What the master
//! does, and its parameters, are the core's.

use std::time::Duration;

use taut_core::node::master::{
    CableStateIn, EstimateIn, MasterCore, MasterInputs, MasterParams, MoveUpdate, OdometryIn,
};
use taut_msgs::{
    Bool, CableCommand, DiagnosticArray, Header, JointState, MarkerArray, MoveTo, MoveToFeedback,
    MoveToResult, Odometry, PoseStamped, StdString, TfMessage,
};
use taut_ros::convert::{self, load_robot, pose_q};
use taut_ros::util::Rate;
use taut_ros::{LiveParameters, RosError, RosNode, configure, qos, should_stop, shutdown_flag};

/// /robot_markers [Hz]: what a viewer needs, at little cost.
const MARKER_RATE: f64 = 10.0;

pub fn run(argv: &[String]) -> Result<(), RosError> {
    let (_, cfg) = configure(argv, "master", "/")?;
    let params = MasterParams::from_params(&cfg.params)?;
    let robot = load_robot(&params.robot)?;
    let period = Duration::from_secs_f64(1.0 / params.rate);
    let mut core = MasterCore::new(params, robot.clone())?;

    let stop = shutdown_flag()?;
    let name = cfg.fqn();
    let mut node = RosNode::with_live(
        cfg,
        Some(LiveParameters::new(
            MasterParams::LIVE,
            MasterParams::from_params,
        )),
    )?;
    let (mut commands, mut odometry, mut states, mut estimates) =
        (Vec::new(), Vec::new(), Vec::new(), Vec::new());
    for base in &robot.bases {
        let ns = format!("/base_{}", base.id);
        commands
            .push(node.publisher::<CableCommand>(&format!("{ns}/cable_command"), qos::command())?);
        odometry.push(node.subscription::<Odometry>(&format!("{ns}/odom"), qos::sensor())?);
        // The core takes both: a base's tension is its estimate where it
        // sends one.
        states.push(node.subscription::<JointState>(&format!("{ns}/cable_state"), qos::sensor())?);
        estimates.push(
            node.subscription::<JointState>(&format!("{ns}/tension_estimate"), qos::sensor())?,
        );
    }
    let targets = node.subscription::<PoseStamped>("/ee_target", qos::command())?;
    let emergency_stop = node.subscription::<Bool>("/emergency_stop", qos::latched())?;
    let reference = node.publisher::<PoseStamped>("/ee_reference", qos::sensor())?;
    let tf = node.publisher::<TfMessage>("/tf", qos::tf())?;
    let description = node.publisher::<StdString>("/robot_description", qos::latched())?;
    let _ = description.publish(StdString {
        data: taut_core::node::scene::urdf(
            &robot,
            &core.params().frame_world,
            &core.params().frame_ee,
        ),
    });
    let markers = node.publisher::<MarkerArray>("/robot_markers", qos::command())?;
    let mut next_markers = 0.0;
    let (world, ee) = (
        core.params().frame_world.clone(),
        core.params().frame_ee.clone(),
    );
    let diagnostics = node.publisher::<DiagnosticArray>("/diagnostics", qos::command())?;
    let mut move_to = node.action_server::<MoveTo>("/move_to")?;

    log::info!(
        "{} bases, {} Hz, control time {} s",
        robot.bases.len(),
        core.params().rate,
        core.params().control_time
    );
    let mut pace = Rate::new(period);
    let (mut heard, mut aimed) = (Vec::new(), Vec::new());
    let (mut cable_states, mut estimated) = (Vec::new(), Vec::new());
    while !should_stop(&stop) {
        let t = node.now();
        if let Some(p) = node.parameter_changes() {
            match MasterParams::from_params(&p) {
                Ok(p) => {
                    core.set_live(&p, t);
                    log::info!(
                        "circle centre {:?} radius {} m period {} s, move time {} s",
                        p.circle.centre,
                        p.circle.radius,
                        p.circle.period,
                        p.move_time
                    );
                }
                Err(e) => log::error!("parameters refused after the check: {e}"),
            }
        }
        heard.clear();
        for (b, sub) in odometry.iter().enumerate() {
            heard.extend(sub.drain().into_iter().map(|o| OdometryIn {
                base: b,
                stamp: o.header.stamp.seconds(),
                x: o.pose.pose.position.x,
                y: o.pose.pose.position.y,
                orientation: [
                    o.pose.pose.orientation.x,
                    o.pose.pose.orientation.y,
                    o.pose.pose.orientation.z,
                    o.pose.pose.orientation.w,
                ],
                v: o.twist.twist.linear.x,
                w: o.twist.twist.angular.z,
            }));
        }
        aimed.clear();
        aimed.extend(targets.drain().iter().map(|m| pose_q(&m.pose)));
        cable_states.clear();
        estimated.clear();
        for b in 0..robot.bases.len() {
            // The newest of the period: the core samples, it does not filter.
            if let Some(m) = states[b].drain().pop() {
                cable_states.push(CableStateIn {
                    base: b,
                    tensions: m.effort,
                    lengths: m.position,
                });
            }
            if let Some(m) = estimates[b].drain().pop() {
                estimated.push(EstimateIn {
                    base: b,
                    tensions: m.effort,
                });
            }
        }
        while let Some(request) = move_to.next_goal() {
            let goal = &request.goal;
            match core.request_move(&pose_q(&goal.target), goal.duration, t)? {
                Ok(()) => move_to.accept(request),
                Err(_) => move_to.reject(request),
            }
        }
        let out = core.step(
            MasterInputs {
                odometry: &heard,
                targets: &aimed,
                cable_states: &cable_states,
                estimates: &estimated,
                emergency_stop: emergency_stop.drain().last().map(|m| m.data),
            },
            t,
        )?;
        for c in &out.commands {
            let _ = commands[c.base].publish(CableCommand {
                header: Header::new(c.stamp, &world),
                sequence: c.sequence,
                names: c.names.clone(),
                target_lengths: c.lengths.clone(),
                target_tensions: c.tensions.clone(),
                control_time: taut_msgs::Duration::from_seconds(c.control_time),
                drive_from: c
                    .drive_from
                    .map(taut_msgs::Time::from_seconds)
                    .unwrap_or_default(),
            });
        }
        if let Some(r) = &out.reference {
            let pose = taut_core::node::PoseQ::from_zeta(r);
            let _ = reference.publish(convert::pose_stamped(&pose, t, &world));
            // The master's EE: where its IK puts it (length control holds
            // the EE there; the sim's ee_true says how well).
            let _ = tf.publish(convert::tf(vec![convert::transform(&pose, t, &world, &ee)]));
        }
        match &out.move_update {
            Some(MoveUpdate::Progress(progress)) => move_to.feedback(MoveToFeedback {
                progress: *progress,
            }),
            Some(MoveUpdate::Succeeded { position_error }) => {
                move_to.feedback(MoveToFeedback { progress: 1.0 });
                move_to.succeed(MoveToResult {
                    success: true,
                    message: format!("reached within {position_error:.2e} m"),
                    position_error: *position_error,
                });
            }
            Some(MoveUpdate::Aborted(why)) => move_to.preempt(why),
            None => {}
        }
        let mut d: Vec<_> = out.events.iter().map(|e| e.diagnostic()).collect();
        d.extend(node.undecodable_diagnostics(t));
        if !d.is_empty() {
            taut_ros::logging::diagnostics(&d);
            let _ = diagnostics.publish(convert::diagnostics(&name, t, &d));
        }
        if t >= next_markers {
            next_markers = t + 1.0 / MARKER_RATE;
            let _ = markers.publish(convert::markers(&core.scene(), t, &world));
        }
        move_to.serve();
        pace.sleep();
    }
    let mut summary = convert::summary("master", &core.summary());
    summary["undecodable"] = serde_json::json!(node.undecodable());
    println!("{summary}");
    taut_ros::exit_within(taut_ros::TEARDOWN_GRACE);
    Ok(())
}
