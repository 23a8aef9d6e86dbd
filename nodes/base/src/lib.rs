//! `taut base`: the DDS adapter of a mobile base's core
//! ([`taut_core::node::base`]), one per base (in `/base_<i>`, on its
//! Jetson/PC). In: the master's `cable_command` (taut_msgs/CableCommand),
//! the winches' `winch/joint_states`, the drive's `wheel_odom` and the
//! `imu`. Out: `winch/command` (JointState positions = paid-out lengths),
//! `cable_state` (JointState: length [m] as position, load cell [N] as
//! effort), `tension_estimate` (JointState effort: the EE side's tension
//! the loop regulates, with `friction.estimate`), `odom` (nav_msgs/Odometry
//! of the EKF in the world frame, with covariance), `/tf` (base_<i>_odom
//! -> base_<i>), `/tf_static` (world -> base_<i>_odom, base_<i> -> its
//! pulleys; [`taut_core::node::frames`]), `cmd_vel` (geometry_msgs/Twist
//! to the drive) and `/diagnostics`. What the base does, and its parameters, are the core's.
//!
//! With `hardware: dynamixel` the winches are Dynamixel servos and the load
//! cells a microcontroller's serial line (taut_hw): the node reads them and
//! writes the goals itself each period instead of `winch/joint_states` and
//! `winch/command`, and publishes what it read on `winch/joint_states` (for
//! bags and tools). A trip of its own supervisor raises `/emergency_stop`
//! for the fleet.

use std::time::Duration;

use taut_core::hw::Hardware;
use taut_core::model::PlanarPose;
use taut_core::node::base::{BaseCore, BaseInputs, BaseParams, ImuIn, WheelOdometry, WinchState};
use taut_core::node::{Throttle, frames};
use taut_hw::winches::{WinchEvent, Winches};
use taut_msgs::{
    Bool, CableCommand, DiagnosticArray, Header, Imu, JointState, Odometry, TfMessage, Twist,
};
use taut_ros::convert::{self, load_robot};
use taut_ros::util::{LatchedFlag, Rate};
use taut_ros::{LiveParameters, RosError, RosNode, configure, qos, should_stop, shutdown_flag};

pub fn run(argv: &[String]) -> Result<(), RosError> {
    let (_, cfg) = configure(argv, "base", "/")?;
    let params = BaseParams::from_params(&cfg.params)?;
    let robot = load_robot(&params.robot)?;
    let period = Duration::from_secs_f64(1.0 / params.rate);
    let mut core = BaseCore::new(params, &robot).map_err(|e| match e {
        taut_core::node::base::SetupError::Compute(e) => RosError::from(e),
        e => RosError::Params(cfg.params.error(e.field(), e.to_string())),
    })?;
    let frames = core.params().frames.clone();
    let fixed_frames = frames::base_static(&robot, core.params().base_id, &frames)
        .expect("checked by BaseCore::new");
    let parked = robot
        .bases
        .iter()
        .find(|b| b.id == core.params().base_id)
        .expect("checked by BaseCore::new")
        .pose;
    let names = core.names().to_vec();

    // The hardware opens first: a wrong port, baud, id or model stops the
    // node here, naming the parameter, before anything moves.
    let mut hardware = match &core.params().hardware {
        Hardware::Sim => None,
        Hardware::Dynamixel { bus, load_cells } => {
            let winch = robot.winch.as_ref().expect("checked by BaseCore::new");
            let hw = Winches::open(bus, load_cells, winch, core.params().reading_timeout)
                .map_err(|e| RosError::Params(cfg.params.error(e.field, e.message)))?;
            Some(hw)
        }
    };

    let stop = shutdown_flag()?;
    let name = cfg.fqn();
    let mut node = RosNode::with_live(
        cfg,
        Some(LiveParameters::new(
            BaseParams::LIVE,
            BaseParams::from_params,
        )),
    )?;
    let commands = node.subscription::<CableCommand>("cable_command", qos::command())?;
    let winch_states = hardware
        .is_none()
        .then(|| node.subscription::<JointState>("winch/joint_states", qos::sensor()))
        .transpose()?;
    let hardware_states = hardware
        .is_some()
        .then(|| node.publisher::<JointState>("winch/joint_states", qos::sensor()))
        .transpose()?;
    let raise = node.publisher::<Bool>("/emergency_stop", qos::latched())?;
    let (mut raised, mut raise_failed) = (LatchedFlag::default(), Throttle::default());
    let wheel_odom = node.subscription::<Odometry>("wheel_odom", qos::sensor())?;
    let imu = node.subscription::<Imu>("imu", qos::sensor())?;
    let emergency_stop = node.subscription::<Bool>("/emergency_stop", qos::latched())?;
    // The winch goals are a 500 Hz stream: best effort, as a servo bus
    // would drop a frame rather than resend it. Reliable, each loss waited
    // for a repair a few ms later; between hosts (the LAN rehearsal) goals
    // reached the sim 3-13 ms late on average, and the fleet's mean tension
    // error rose with that delay from 0.024 to 0.043 N (docs/EXPERIMENTS.md).
    let winch_command = hardware
        .is_none()
        .then(|| node.publisher::<JointState>("winch/command", qos::sensor()))
        .transpose()?;
    let cable_state = node.publisher::<JointState>("cable_state", qos::sensor())?;
    let estimate = core
        .params()
        .friction_estimate
        .then(|| node.publisher::<JointState>("tension_estimate", qos::sensor()))
        .transpose()?;
    let odom = node.publisher::<Odometry>("odom", qos::sensor())?;
    let cmd_vel = node.publisher::<Twist>("cmd_vel", qos::command())?;
    let tf = node.publisher::<TfMessage>("/tf", qos::tf())?;
    let tf_static = node.publisher::<TfMessage>("/tf_static", qos::tf_static())?;
    let _ = tf_static.publish(convert::tf(
        fixed_frames
            .iter()
            .map(|f| convert::transform(&f.pose, node.now(), &f.parent, &f.child))
            .collect(),
    ));
    let diagnostics = node.publisher::<DiagnosticArray>("/diagnostics", qos::command())?;

    log::info!(
        "base {}: cables {:?}, {} Hz, HTLCA {}, hardware {}",
        core.params().base_id,
        names,
        core.params().rate,
        if core.params().htlca { "on" } else { "off" },
        match core.params().hardware {
            Hardware::Sim => "sim",
            Hardware::Dynamixel { .. } => "dynamixel",
        }
    );
    let mut pace = Rate::new(period);
    while !should_stop(&stop) {
        let t = node.now();
        if let Some(p) = node.parameter_changes() {
            // Checked by the validator; a failure here is a bug, not input.
            match BaseParams::from_params(&p) {
                Ok(p) => {
                    core.set_live(&p);
                    log::info!(
                        "HTLCA retuned: tau {} s, max correction {} m, ramp {} s",
                        p.htlca_tau,
                        p.htlca_max_correction,
                        p.htlca_ramp_time
                    );
                }
                Err(e) => log::error!("parameters refused after the check: {e}"),
            }
        }
        let cmds: Vec<_> = commands.drain().iter().map(convert::command).collect();
        let mut hw_diagnostics = Vec::new();
        let mut bus_lost = None;
        let states: Vec<WinchState> = match (&mut hardware, &winch_states) {
            (Some(hw), _) => {
                let (state, events) = hw.read(t);
                for e in &events {
                    if let WinchEvent::BusLost(why) = e {
                        bus_lost = Some(why.clone());
                    }
                    hw_diagnostics.extend(e.diagnostics());
                }
                if let (Some(p), Some(s)) = (&hardware_states, &state) {
                    let _ = p.publish(JointState {
                        header: Header::new(t, ""),
                        name: names.clone(),
                        position: s.position.clone(),
                        velocity: vec![],
                        effort: s.effort.clone(),
                    });
                }
                state.into_iter().collect()
            }
            (None, Some(sub)) => sub
                .drain()
                .into_iter()
                .map(|m| WinchState {
                    stamp: m.header.stamp.seconds(),
                    position: m.position,
                    effort: m.effort,
                })
                .collect(),
            (None, None) => Vec::new(),
        };
        let wheel: Vec<WheelOdometry> = wheel_odom
            .drain()
            .iter()
            .map(|m| WheelOdometry {
                stamp: m.header.stamp.seconds(),
                v: m.twist.twist.linear.x,
                w: m.twist.twist.angular.z,
            })
            .collect();
        let gyro: Vec<ImuIn> = imu
            .drain()
            .iter()
            .map(|m| ImuIn {
                stamp: m.header.stamp.seconds(),
                gyro_z: m.angular_velocity.z,
                // REP-145: a covariance of -1 says there is no orientation.
                orientation: (m.orientation_covariance[0] >= 0.0).then_some([
                    m.orientation.x,
                    m.orientation.y,
                    m.orientation.z,
                    m.orientation.w,
                ]),
            })
            .collect();
        let out = core.step(
            BaseInputs {
                commands: &cmds,
                winch: &states,
                wheel: &wheel,
                imu: &gyro,
                emergency_stop: emergency_stop.drain().last().map(|m| m.data),
                bus_lost: bus_lost.as_deref(),
            },
            t,
        );
        if let Some(sp) = &out.winch {
            match (&mut hardware, &winch_command) {
                (Some(hw), _) => hw.write(sp),
                (None, Some(p)) => {
                    let _ = p.publish(JointState {
                        header: Header::new(t, ""),
                        name: names.clone(),
                        position: sp.clone(),
                        ..Default::default()
                    });
                }
                (None, None) => {}
            }
        }
        // The core's word on the fleet's stop (late joiners get every
        // writer's last sample); a failed publish is tried again next step.
        if let Err(e) = raised.update(out.raised_stop, |data| raise.publish(Bool { data }))
            && raise_failed.hit(t)
        {
            log::error!("/emergency_stop: {e}");
        }
        if let Some(s) = &out.cable_state {
            let _ = cable_state.publish(JointState {
                header: Header::new(t, ""),
                name: names.clone(),
                position: s.lengths.clone(),
                velocity: vec![],
                effort: s.tensions.clone(),
            });
            if let Some(p) = &estimate {
                let _ = p.publish(JointState {
                    header: Header::new(t, ""),
                    name: names.clone(),
                    effort: s.estimates.clone(),
                    ..Default::default()
                });
            }
        }
        if let Some(o) = &out.odometry {
            // The EKF runs in world coordinates (it starts at the parked
            // pose); TF hangs the base from where it started.
            let world_pose = PlanarPose::new(o.x, o.y, o.yaw);
            let pose = frames::planar(&world_pose);
            let mut msg = Odometry {
                header: Header::new(t, &frames.world),
                child_frame_id: frames.base.clone(),
                ..Default::default()
            };
            msg.pose.pose = convert::pose(&pose);
            msg.pose.covariance = o.covariance;
            msg.twist.twist.linear.x = o.v;
            msg.twist.twist.angular.z = o.w;
            let _ = tf.publish(convert::tf(vec![convert::transform(
                &frames::planar(&frames::relative(&parked, &world_pose)),
                t,
                &frames.odom,
                &frames.base,
            )]));
            let _ = odom.publish(msg);
        }
        if let Some((v, w)) = out.drive {
            let mut twist = Twist::default();
            twist.linear.x = v;
            twist.angular.z = w;
            let _ = cmd_vel.publish(twist);
        }
        hw_diagnostics.extend(node.undecodable_diagnostics(t));
        if !out.events.is_empty() || !hw_diagnostics.is_empty() {
            let mut d: Vec<_> = out.events.iter().map(|e| e.diagnostic()).collect();
            d.append(&mut hw_diagnostics);
            taut_ros::logging::diagnostics(&d);
            let _ = diagnostics.publish(convert::diagnostics(&name, t, &d));
        }
        pace.sleep();
    }
    // Ctrl-C / SIGTERM: the servos hold where they are (torque stays on
    // unless dynamixel.torque_off_at_exit: the EE hangs on its cables).
    if let Some(hw) = &mut hardware
        && let Err(e) = hw.shut_down()
    {
        log::error!("holding at exit failed: {e}");
    }
    let mut summary = convert::summary(&name, &core.summary(node.now()));
    summary["undecodable"] = serde_json::json!(node.undecodable());
    println!("{summary}");
    taut_ros::exit_within(taut_ros::TEARDOWN_GRACE);
    Ok(())
}
