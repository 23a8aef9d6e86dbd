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
//! The winches are a [`WinchInterface`]: the simulator's topics
//! ([`SimWinches`]), or with `hardware: dynamixel` Dynamixel servos and the
//! load cells' serial line (taut_hw), which the node reads and writes
//! itself each period, publishing what it read on `winch/joint_states`
//! (for bags and tools). A trip of its own supervisor raises
//! `/emergency_stop` for the fleet.

use std::time::Duration;

use taut_core::hw::{Hardware, WinchInterface, WinchRead};
use taut_core::model::{PlanarPose, Robot};
use taut_core::node::base::{
    BaseCore, BaseInputs, BaseOutputs, BaseParams, ImuIn, WheelOdometry, WinchState,
};
use taut_core::node::ports::{Direction, Ports as PortTable};
use taut_core::node::{Diagnostic, Throttle, frames};
use taut_hw::winches::Winches;
use taut_msgs::{
    Bool, CableCommand, DiagnosticArray, Header, Imu, JointState, Odometry, TfMessage, Twist,
};
use taut_ros::convert::{self, load_robot};
use taut_ros::util::{LatchedFlag, Rate};
use taut_ros::{
    LiveParameters, Publisher, RosError, RosNode, Subscription, configure, should_stop,
    shutdown_flag,
};

pub fn run(argv: &[String]) -> Result<(), RosError> {
    let (_, cfg) = configure(argv, "base", "/")?;
    let params = BaseParams::from_params(&cfg.params)?;
    let robot = load_robot(&params.robot)?;
    let period = Duration::from_secs_f64(1.0 / params.rate);
    let mut core = BaseCore::new(params, &robot).map_err(|e| match e {
        taut_core::node::base::SetupError::Compute(e) => RosError::from(e),
        e => RosError::Params(cfg.params.error(e.field(), e.to_string())),
    })?;
    // The hardware opens first: a wrong port, baud, id or model stops the
    // node here, naming the parameter, before anything moves.
    let hardware = match &core.params().hardware {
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
    let mut winches: Box<dyn WinchInterface> = match hardware {
        Some(hw) => Box::new(hw),
        None => Box::new(SimWinches::open(&mut node, &core.ports(), core.names())?),
    };
    let mut ports = Ports::open(&mut node, &core, &robot)?;
    log::info!(
        "base {}: cables {:?}, {} Hz, HTLCA {}, hardware {}",
        core.params().base_id,
        core.names(),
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
        retune(&node, &mut core);
        let mut read = winches.read(t);
        let inputs = ports.take();
        let out = core.step(inputs.with(&read), t);
        if let Some(sp) = &out.winch {
            winches.write(sp, t);
        }
        let mut hw_diagnostics = std::mem::take(&mut read.diagnostics);
        hw_diagnostics.extend(node.undecodable_diagnostics(t));
        ports.publish(out, read.states.last(), &hw_diagnostics, &name, t);
        pace.sleep();
    }
    // Ctrl-C / SIGTERM: the servos hold where they are (torque stays on
    // unless dynamixel.torque_off_at_exit: the EE hangs on its cables).
    if let Err(e) = winches.shut_down() {
        log::error!("holding at exit failed: {e}");
    }
    let mut summary = convert::summary(&name, &core.summary(node.now()));
    summary["undecodable"] = serde_json::json!(node.undecodable());
    println!("{summary}");
    taut_ros::exit_within(taut_ros::TEARDOWN_GRACE);
    Ok(())
}

/// Takes a parameter set the node accepted since the last period.
fn retune(node: &RosNode, core: &mut BaseCore) {
    let Some(p) = node.parameter_changes() else {
        return;
    };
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

/// The simulator's winches: its `winch/joint_states` in (position =
/// paid-out length since power-on, effort = load cell), `winch/command`
/// out. The winch goals are a 500 Hz stream: best effort, as a servo bus
/// would drop a frame rather than resend it. Reliable, each loss waited
/// for a repair a few ms later; between hosts (the LAN rehearsal) goals
/// reached the sim 3-13 ms late on average, and the fleet's mean tension
/// error rose with that delay from 0.024 to 0.043 N (docs/EXPERIMENTS.md).
pub struct SimWinches {
    states: Subscription<JointState>,
    command: Publisher<JointState>,
    names: Vec<String>,
}

impl SimWinches {
    pub fn open(node: &mut RosNode, table: &PortTable, names: &[String]) -> Result<Self, RosError> {
        Ok(Self {
            states: node.port_subscription(table, "winch/joint_states")?,
            command: node.port_publisher(table, "winch/command")?,
            names: names.to_vec(),
        })
    }
}

impl WinchInterface for SimWinches {
    fn read(&mut self, _now: f64) -> WinchRead {
        let states = self.states.drain().into_iter().map(winch_state).collect();
        WinchRead {
            states,
            ..Default::default()
        }
    }

    fn write(&mut self, setpoints: &[f64], now: f64) {
        let _ = self.command.publish(JointState {
            header: Header::new(now, ""),
            name: self.names.clone(),
            position: setpoints.to_vec(),
            ..Default::default()
        });
    }
}

/// sensor_msgs/JointState -> the core's winch state.
pub fn winch_state(m: JointState) -> WinchState {
    WinchState {
        stamp: m.header.stamp.seconds(),
        position: m.position,
        effort: m.effort,
    }
}

/// nav_msgs/Odometry (the drive's) -> the core's wheel odometry.
pub fn wheel_odometry(m: &Odometry) -> WheelOdometry {
    WheelOdometry {
        stamp: m.header.stamp.seconds(),
        v: m.twist.twist.linear.x,
        w: m.twist.twist.angular.z,
    }
}

/// sensor_msgs/Imu -> the core's gyro and (REP-145: a covariance of -1
/// says there is none) orientation.
pub fn imu(m: &Imu) -> ImuIn {
    ImuIn {
        stamp: m.header.stamp.seconds(),
        gyro_z: m.angular_velocity.z,
        orientation: (m.orientation_covariance[0] >= 0.0).then_some([
            m.orientation.x,
            m.orientation.y,
            m.orientation.z,
            m.orientation.w,
        ]),
    }
}

/// The base's topics other than the winches'.
struct Ports {
    commands: Subscription<CableCommand>,
    wheel_odom: Subscription<Odometry>,
    imu: Subscription<Imu>,
    emergency_stop: Subscription<Bool>,
    /// Its word on `/emergency_stop`, and failures to say it.
    raise: Publisher<Bool>,
    raised: LatchedFlag,
    raise_failed: Throttle,
    /// A hardware base shows what it read where the simulator's state
    /// would be; a simulated one leaves that topic to the sim.
    hardware_states: Option<Publisher<JointState>>,
    cable_state: Publisher<JointState>,
    estimate: Option<Publisher<JointState>>,
    odom: Publisher<Odometry>,
    cmd_vel: Publisher<Twist>,
    tf: Publisher<TfMessage>,
    diagnostics: Publisher<DiagnosticArray>,
    /// Latched: kept for the late joiners of /tf_static.
    _tf_static: Publisher<TfMessage>,
    names: Vec<String>,
    frames: frames::BaseFrames,
    parked: PlanarPose,
    /// This period's messages, as the core's inputs.
    taken: Taken,
}

#[derive(Default)]
struct Taken {
    commands: Vec<taut_core::control::cable_loop::Command>,
    wheel: Vec<WheelOdometry>,
    imu: Vec<ImuIn>,
    emergency_stop: Option<bool>,
}

impl Taken {
    fn with<'a>(&'a self, winches: &'a WinchRead) -> BaseInputs<'a> {
        BaseInputs {
            commands: &self.commands,
            winch: &winches.states,
            wheel: &self.wheel,
            imu: &self.imu,
            emergency_stop: self.emergency_stop,
            bus_lost: winches.bus_lost.as_deref(),
        }
    }
}

impl Ports {
    fn open(node: &mut RosNode, core: &BaseCore, robot: &Robot) -> Result<Self, RosError> {
        let table = &core.ports();
        let p = core.params();
        let fixed =
            frames::base_static(robot, p.base_id, &p.frames).expect("checked by BaseCore::new");
        let tf_static = node.port_publisher::<TfMessage>(table, "/tf_static")?;
        let _ = tf_static.publish(convert::tf(
            fixed
                .iter()
                .map(|f| convert::transform(&f.pose, node.now(), &f.parent, &f.child))
                .collect(),
        ));
        let parked = robot
            .bases
            .iter()
            .find(|b| b.id == p.base_id)
            .expect("checked by BaseCore::new")
            .pose;
        let echo = table.find("winch/joint_states", Direction::Out).is_some();
        Ok(Self {
            commands: node.port_subscription(table, "cable_command")?,
            wheel_odom: node.port_subscription(table, "wheel_odom")?,
            imu: node.port_subscription(table, "imu")?,
            emergency_stop: node.port_subscription(table, "/emergency_stop")?,
            raise: node.port_publisher(table, "/emergency_stop")?,
            raised: LatchedFlag::default(),
            raise_failed: Throttle::default(),
            hardware_states: echo
                .then(|| node.port_publisher(table, "winch/joint_states"))
                .transpose()?,
            cable_state: node.port_publisher(table, "cable_state")?,
            estimate: p
                .friction_estimate
                .then(|| node.port_publisher(table, "tension_estimate"))
                .transpose()?,
            odom: node.port_publisher(table, "odom")?,
            cmd_vel: node.port_publisher(table, "cmd_vel")?,
            tf: node.port_publisher(table, "/tf")?,
            diagnostics: node.port_publisher(table, "/diagnostics")?,
            _tf_static: tf_static,
            names: core.names().to_vec(),
            frames: p.frames.clone(),
            parked,
            taken: Taken::default(),
        })
    }

    /// Everything that came since the last period.
    fn take(&mut self) -> &Taken {
        let t = &mut self.taken;
        t.commands = self.commands.drain().iter().map(convert::command).collect();
        t.wheel = self.wheel_odom.drain().iter().map(wheel_odometry).collect();
        t.imu = self.imu.drain().iter().map(imu).collect();
        t.emergency_stop = self.emergency_stop.drain().last().map(|m| m.data);
        &self.taken
    }

    /// The core's outputs, and the winch state read where the table has
    /// the node publish it (a hardware base).
    fn publish(
        &mut self,
        out: &BaseOutputs,
        read: Option<&WinchState>,
        hw: &[Diagnostic],
        name: &str,
        t: f64,
    ) {
        if let (Some(p), Some(s)) = (&self.hardware_states, read) {
            let _ = p.publish(self.joints(t, &s.position, &s.effort));
        }
        // The core's word on the fleet's stop (late joiners get every
        // writer's last sample); a failed publish is tried again next step.
        let raise = &self.raise;
        if let Err(e) = self
            .raised
            .update(out.raised_stop, |data| raise.publish(Bool { data }))
            && self.raise_failed.hit(t)
        {
            log::error!("/emergency_stop: {e}");
        }
        if let Some(s) = &out.cable_state {
            let _ = self
                .cable_state
                .publish(self.joints(t, &s.lengths, &s.tensions));
            if let Some(p) = &self.estimate {
                let _ = p.publish(self.joints(t, &[], &s.estimates));
            }
        }
        if let Some(o) = &out.odometry {
            self.odometry(o, t);
        }
        if let Some((v, w)) = out.drive {
            let mut twist = Twist::default();
            twist.linear.x = v;
            twist.angular.z = w;
            let _ = self.cmd_vel.publish(twist);
        }
        let mut d: Vec<_> = out.events.iter().map(|e| e.diagnostic()).collect();
        d.extend_from_slice(hw);
        if !d.is_empty() {
            taut_ros::logging::diagnostics(&d);
            let _ = self.diagnostics.publish(convert::diagnostics(name, t, &d));
        }
    }

    fn joints(&self, t: f64, position: &[f64], effort: &[f64]) -> JointState {
        JointState {
            header: Header::new(t, ""),
            name: self.names.clone(),
            position: position.to_vec(),
            velocity: vec![],
            effort: effort.to_vec(),
        }
    }

    /// The EKF runs in world coordinates (it starts at the parked pose); TF
    /// hangs the base from where it started.
    fn odometry(&self, o: &taut_core::node::base::OdometryOut, t: f64) {
        let world_pose = PlanarPose::new(o.x, o.y, o.yaw);
        let mut msg = Odometry {
            header: Header::new(t, &self.frames.world),
            child_frame_id: self.frames.base.clone(),
            ..Default::default()
        };
        msg.pose.pose = convert::pose(&frames::planar(&world_pose));
        msg.pose.covariance = o.covariance;
        msg.twist.twist.linear.x = o.v;
        msg.twist.twist.angular.z = o.w;
        let _ = self.tf.publish(convert::tf(vec![convert::transform(
            &frames::planar(&frames::relative(&self.parked, &world_pose)),
            t,
            &self.frames.odom,
            &self.frames.base,
        )]));
        let _ = self.odom.publish(msg);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_imu_codec_takes_an_orientation_only_where_rep_145_says_one_is_there() {
        let mut m = Imu {
            header: Header::new(3.25, "base_1"),
            ..Default::default()
        };
        m.angular_velocity.z = 0.02;
        m.orientation.w = 1.0;
        m.orientation_covariance[0] = -1.0;
        let i = imu(&m);
        assert_eq!((i.stamp, i.gyro_z, i.orientation), (3.25, 0.02, None));
        m.orientation_covariance[0] = 0.01;
        assert_eq!(imu(&m).orientation, Some([0.0, 0.0, 0.0, 1.0]));
    }

    #[test]
    fn the_winch_and_wheel_codecs_keep_stamps_and_values() {
        let s = winch_state(JointState {
            header: Header::new(7.5, ""),
            name: vec!["cable_1".into()],
            position: vec![0.01],
            velocity: vec![],
            effort: vec![2.5],
        });
        assert_eq!(
            (s.stamp, s.position, s.effort),
            (7.5, vec![0.01], vec![2.5])
        );
        let mut o = Odometry {
            header: Header::new(8.0, "world"),
            ..Default::default()
        };
        o.twist.twist.linear.x = 0.1;
        o.twist.twist.angular.z = 0.2;
        let w = wheel_odometry(&o);
        assert_eq!((w.stamp, w.v, w.w), (8.0, 0.1, 0.2));
    }
}
