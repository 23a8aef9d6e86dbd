//! `taut base`: the DDS adapter of a mobile base's core
//! ([`taut_core::node::base`]), one per base (in `/base_<i>`, on its
//! Jetson/PC). In: the master's `cable_command` (taut_msgs/CableCommand),
//! the winches' `winch/joint_states`, the drive's `wheel_odom` and the
//! `imu`. Out: `winch/command` (JointState positions = paid-out lengths),
//! `cable_state` (JointState: length [m] as position, load cell [N] as
//! effort), `tension_estimate` (JointState effort: the EE side's tension
//! the loop regulates, with `friction.estimate`), `odom` (nav_msgs/Odometry of the EKF, with covariance), `/tf`
//! (odom -> base_<i>), `cmd_vel` (geometry_msgs/Twist to the drive) and
//! `/diagnostics`. What the base does, and its parameters, are the core's.

use std::time::Duration;

use taut_core::node::base::{BaseCore, BaseInputs, BaseParams, ImuIn, WheelOdometry, WinchState};
use taut_core::node::{PoseQ, yaw_quaternion};
use taut_msgs::{
    CableCommand, DiagnosticArray, Header, Imu, JointState, Odometry, TfMessage, Twist,
};
use taut_ros::convert::{self, load_robot};
use taut_ros::util::Rate;
use taut_ros::{RosError, RosNode, configure, now, qos, should_stop, shutdown_flag};

pub fn run(argv: &[String]) -> Result<(), RosError> {
    let (_, cfg) = configure(argv, "base", "/")?;
    let params = BaseParams::from_params(&cfg.params)?;
    let robot = load_robot(&params.robot)?;
    let period = Duration::from_secs_f64(1.0 / params.rate);
    let mut core = BaseCore::new(params, &robot).map_err(|e| match e {
        taut_core::node::base::SetupError::Compute(e) => RosError::from(e),
        e => RosError::Params(cfg.params.error(e.field(), e.to_string())),
    })?;
    let frame = format!("base_{}", core.params().base_id);
    let names = core.names().to_vec();

    let stop = shutdown_flag()?;
    let name = cfg.fqn();
    let mut node = RosNode::new(cfg)?;
    let commands = node.subscription::<CableCommand>("cable_command", qos::command())?;
    let winch_states = node.subscription::<JointState>("winch/joint_states", qos::sensor())?;
    let wheel_odom = node.subscription::<Odometry>("wheel_odom", qos::sensor())?;
    let imu = node.subscription::<Imu>("imu", qos::sensor())?;
    let winch_command = node.publisher::<JointState>("winch/command", qos::command())?;
    let cable_state = node.publisher::<JointState>("cable_state", qos::sensor())?;
    let estimate = core
        .params()
        .friction_estimate
        .then(|| node.publisher::<JointState>("tension_estimate", qos::sensor()))
        .transpose()?;
    let odom = node.publisher::<Odometry>("odom", qos::sensor())?;
    let cmd_vel = node.publisher::<Twist>("cmd_vel", qos::command())?;
    let tf = node.publisher::<TfMessage>("/tf", qos::sensor())?;
    let diagnostics = node.publisher::<DiagnosticArray>("/diagnostics", qos::command())?;

    let mut pace = Rate::new(period);
    while !should_stop(&stop) {
        let t = now();
        let cmds: Vec<_> = commands.drain().iter().map(convert::command).collect();
        let states: Vec<WinchState> = winch_states
            .drain()
            .into_iter()
            .map(|m| WinchState {
                stamp: m.header.stamp.seconds(),
                position: m.position,
                effort: m.effort,
            })
            .collect();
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
            })
            .collect();
        let out = core.step(
            BaseInputs {
                commands: &cmds,
                winch: &states,
                wheel: &wheel,
                imu: &gyro,
            },
            t,
        );
        if let Some(sp) = &out.winch {
            let _ = winch_command.publish(JointState {
                header: Header::new(t, ""),
                name: names.clone(),
                position: sp.clone(),
                ..Default::default()
            });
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
            let pose = PoseQ {
                position: [o.x, o.y, 0.0],
                orientation: yaw_quaternion(o.yaw),
            };
            let mut msg = Odometry {
                header: Header::new(t, "odom"),
                child_frame_id: frame.clone(),
                ..Default::default()
            };
            msg.pose.pose = convert::pose(&pose);
            msg.pose.covariance = o.covariance;
            msg.twist.twist.linear.x = o.v;
            msg.twist.twist.angular.z = o.w;
            let _ = tf.publish(convert::tf(vec![convert::transform(
                &pose, t, "odom", &frame,
            )]));
            let _ = odom.publish(msg);
        }
        if let Some((v, w)) = out.drive {
            let mut twist = Twist::default();
            twist.linear.x = v;
            twist.angular.z = w;
            let _ = cmd_vel.publish(twist);
        }
        if !out.events.is_empty() {
            let d: Vec<_> = out.events.iter().map(|e| e.diagnostic()).collect();
            let _ = diagnostics.publish(convert::diagnostics(&name, t, &d));
        }
        pace.sleep();
    }
    println!("{}", convert::summary(&name, &core.summary(now())));
    Ok(())
}
