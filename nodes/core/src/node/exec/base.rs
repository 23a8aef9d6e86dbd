//! A mobile base as a node: its core ([`BaseCore`]) behind its port table.
//! The master's commands, the drive's odometry, the IMU and the fleet's
//! stop in; the cable state, the estimate, the fused odometry and its
//! transform, the drive's twist, its word on the fleet's stop and the
//! diagnostics out. The winches are the simulator's topics, or hardware
//! ([`WinchInterface`], read and written each period with `now`) whose
//! state the node shows on `winch/joint_states`.

use taut_msgs::{Bool, CableCommand, Imu, JointState, NavPath, Odometry, Twist};

use super::{Inbox, Node, Outbox, StepError};
use crate::control::cable_loop::Command;
use crate::hw::{WinchInterface, WinchRead};
use crate::model::{PlanarPose, Robot};
use crate::node::base::{BaseCore, BaseInputs, BaseOutputs, ImuIn, OdometryOut, WheelOdometry};
use crate::node::codec;
use crate::node::frames::{self, BaseFrames, Frame};
use crate::node::lifecycle::{Hook, Outcome};
use crate::node::ports::{Direction, Ports};
use crate::node::{Diagnostic, Heartbeat, Level, scene};
use crate::time::{Span, Stamp};

/// Port indices (None: not in this base's table).
struct Indices {
    commands: usize,
    winch_in: Option<usize>,
    winch_command: Option<usize>,
    winch_echo: Option<usize>,
    wheel: usize,
    imu: usize,
    stop_in: usize,
    stop_out: usize,
    plan: usize,
    cable_state: usize,
    estimate: Option<usize>,
    odom: usize,
    cmd_vel: usize,
    tf: usize,
    tf_static: usize,
    diagnostics: usize,
}

impl Indices {
    fn of(table: &Ports) -> Self {
        use Direction::{In, Out};
        let find = |topic: &str, d| table.index(topic, d);
        let at = |topic: &str, d| find(topic, d).expect("in every base's table");
        Self {
            commands: at("cable_command", In),
            winch_in: find("winch/joint_states", In),
            winch_command: find("winch/command", Out),
            winch_echo: find("winch/joint_states", Out),
            wheel: at("wheel_odom", In),
            imu: at("imu", In),
            stop_in: at("/emergency_stop", In),
            plan: at("plan", In),
            stop_out: at("/emergency_stop", Out),
            cable_state: at("cable_state", Out),
            estimate: find("tension_estimate", Out),
            odom: at("odom", Out),
            cmd_vel: at("cmd_vel", Out),
            tf: at("/tf", Out),
            tf_static: at("/tf_static", Out),
            diagnostics: at("/diagnostics", Out),
        }
    }
}

/// This period's messages, as the core's inputs.
#[derive(Default)]
struct Taken {
    commands: Vec<Command>,
    wheel: Vec<WheelOdometry>,
    imu: Vec<ImuIn>,
    emergency_stop: Option<bool>,
    plan: Option<Result<Vec<crate::control::path::Waypoint>, String>>,
}

pub struct BaseNode {
    core: BaseCore,
    table: Ports,
    at: Indices,
    namespace: String,
    frames: BaseFrames,
    fixed: Vec<Frame>,
    parked: PlanarPose,
    winches: Option<Box<dyn WinchInterface>>,
    /// Its last word on the fleet's stop.
    said: bool,
    taken: Taken,
    read: WinchRead,
    drums: Option<Drums>,
    /// `taut/base_<id>`: its diagnostics' names start so.
    prefix: String,
    heartbeat: Heartbeat,
}

/// The winch drums as the URDF's continuous joints (`drum_<id>`): angle =
/// paid-out length / drum radius, effort = tension x radius, at 50 Hz.
struct Drums {
    port: usize,
    radius: f64,
    names: Vec<String>,
    next: Stamp,
}

/// How often the drums go out on `/joint_states` (robot_state_publisher's
/// rate, not the control loop's).
const DRUM_PERIOD: Span = Span::from_millis(20);

impl BaseNode {
    /// The base of `core` in `robot`; `winches` the hardware (None: the
    /// simulator's topics).
    pub fn new(core: BaseCore, robot: &Robot, winches: Option<Box<dyn WinchInterface>>) -> Self {
        let p = core.params();
        let fixed = frames::base_static(robot, p.base_id, &p.frames).expect("checked by BaseCore");
        let parked = robot
            .bases
            .iter()
            .find(|b| b.id == p.base_id)
            .expect("checked by BaseCore")
            .pose;
        let table = core.ports();
        let drums = core.drum_radius().map(|radius| Drums {
            port: table
                .index("/joint_states", Direction::Out)
                .expect("declared with a drum radius"),
            radius,
            names: core
                .cable_ids()
                .iter()
                .map(|id| scene::drum_joint(*id))
                .collect(),
            next: Stamp::MIN,
        });
        Self {
            drums,
            prefix: format!("taut/base_{}", p.base_id),
            heartbeat: Heartbeat::default(),
            at: Indices::of(&table),
            table,
            namespace: format!("/base_{}", p.base_id),
            frames: p.frames.clone(),
            fixed,
            parked,
            winches,
            said: false,
            taken: Taken::default(),
            read: WinchRead::default(),
            core,
        }
    }

    pub fn core(&self) -> &BaseCore {
        &self.core
    }

    pub fn core_mut(&mut self) -> &mut BaseCore {
        &mut self.core
    }

    /// Its hardware, to leave holding at exit.
    pub fn winches(&mut self) -> Option<&mut Box<dyn WinchInterface>> {
        self.winches.as_mut()
    }

    fn take(&mut self, inbox: &mut Inbox, now: Stamp) {
        // The same buffers every period: no allocation in the loop for them.
        let t = &mut self.taken;
        t.commands.clear();
        t.commands.extend(
            inbox
                .take::<CableCommand>(self.at.commands)
                .map(|m| codec::command(&m)),
        );
        t.wheel.clear();
        t.wheel.extend(
            inbox
                .take::<Odometry>(self.at.wheel)
                .map(|m| codec::wheel_odometry(&m)),
        );
        t.imu.clear();
        t.imu
            .extend(inbox.take::<Imu>(self.at.imu).map(|m| codec::imu(&m)));
        t.emergency_stop = inbox.newest::<Bool>(self.at.stop_in).map(|m| m.data);
        t.plan = (inbox.newest::<NavPath>(self.at.plan)).map(|m| codec::plan_waypoints(&m));
        self.read = match (&mut self.winches, self.at.winch_in) {
            (Some(hw), _) => hw.read(now),
            (None, Some(port)) => WinchRead {
                states: inbox
                    .take::<JointState>(port)
                    .map(codec::winch_state)
                    .collect(),
                ..Default::default()
            },
            (None, None) => WinchRead::default(),
        };
    }

    fn joints(&self, now: Stamp, position: &[f64], effort: &[f64]) -> JointState {
        codec::joints(now, self.core.names(), position, effort)
    }

    fn publish(&mut self, now: Stamp, out: &mut Outbox) {
        let o: &BaseOutputs = self.core.outputs();
        // Hardware holds each set-point until the next; the simulator's
        // winches play the goal on at its rate (JointState velocity).
        match (
            &mut self.winches,
            self.at.winch_command,
            &o.winch,
            &o.winch_goal,
        ) {
            (Some(hw), _, Some(sp), _) => hw.write(sp, now),
            (None, Some(port), _, Some(goal)) => {
                let mut msg = self.joints(now, &goal.positions, &[]);
                msg.velocity.clone_from(&goal.rates);
                out.publish(port, msg)
            }
            _ => {}
        }
        if let (Some(port), Some(s)) = (self.at.winch_echo, self.read.states.last()) {
            out.publish(port, self.joints(now, &s.position, &s.effort));
        }
        if let (Some(d), Some(s)) = (&mut self.drums, self.read.states.last())
            && now >= d.next
            && out.wants(d.port)
        {
            d.next = now + DRUM_PERIOD;
            let angle: Vec<f64> = s.position.iter().map(|l| l / d.radius).collect();
            let torque: Vec<f64> = s.effort.iter().map(|t| t * d.radius).collect();
            out.publish(d.port, codec::joints(now, &d.names, &angle, &torque));
        }
        // The core's word on the fleet's stop, at each change (the
        // executor sends a failed one again).
        if o.raised_stop != self.said {
            self.said = o.raised_stop;
            out.publish(self.at.stop_out, Bool { data: self.said });
        }
        if let Some(s) = &o.cable_state {
            // Stamped when measured (the master's pose feedback compares
            // the lengths with its plans at that time).
            out.publish(
                self.at.cable_state,
                self.joints(s.stamp, &s.lengths, &s.tensions),
            );
            if let Some(port) = self.at.estimate {
                out.publish(port, self.joints(s.stamp, &[], &s.estimates));
            }
        }
        if let Some(odometry) = &o.odometry {
            self.odometry(odometry, now, out);
        }
        if let Some((v, w)) = o.drive {
            let mut twist = Twist::default();
            twist.linear.x = v;
            twist.angular.z = w;
            out.publish(self.at.cmd_vel, twist);
        }
    }

    /// The EKF runs in world coordinates (it starts at the parked pose); TF
    /// hangs the base from where it started.
    fn odometry(&self, o: &OdometryOut, now: Stamp, out: &mut Outbox) {
        let world_pose = PlanarPose::new(o.x, o.y, o.yaw);
        let mut msg = Odometry {
            header: codec::header(now, &self.frames.world),
            child_frame_id: self.frames.base.clone(),
            ..Default::default()
        };
        msg.pose.pose = codec::pose(&frames::planar(&world_pose));
        msg.pose.covariance = o.covariance;
        msg.twist.twist.linear.x = o.v;
        msg.twist.twist.angular.z = o.w;
        if out.wants(self.at.tf) {
            let relative = frames::planar(&frames::relative(&self.parked, &world_pose));
            let (odom, base) = (&self.frames.odom, &self.frames.base);
            let tf = codec::tf(vec![codec::transform(&relative, now, odom, base)]);
            out.publish(self.at.tf, tf);
        }
        out.publish(self.at.odom, msg);
    }
}

impl Node for BaseNode {
    fn name(&self) -> &str {
        "base"
    }

    fn namespace(&self) -> &str {
        &self.namespace
    }

    fn ports(&self) -> &Ports {
        &self.table
    }

    fn period(&self) -> Span {
        Span::period(self.core.params().rate)
    }

    fn start(&mut self, now: Stamp, out: &mut Outbox) {
        let transforms = self
            .fixed
            .iter()
            .map(|f| codec::transform(&f.pose, now, &f.parent, &f.child))
            .collect();
        out.publish(self.at.tf_static, codec::tf(transforms));
    }

    fn step(&mut self, now: Stamp, inbox: &mut Inbox, out: &mut Outbox) -> Result<(), StepError> {
        self.take(inbox, now);
        let t = &self.taken;
        let inputs = BaseInputs {
            commands: &t.commands,
            winch: &self.read.states,
            wheel: &t.wheel,
            imu: &t.imu,
            emergency_stop: t.emergency_stop,
            bus_lost: self.read.bus_lost.as_deref(),
            plan: t.plan.as_ref(),
        };
        let events = self.core.step(inputs, now).events.iter();
        let mut d: Vec<_> = events.map(|e| e.diagnostic()).collect();
        d.append(&mut self.read.diagnostics);
        d.append(&mut inbox.diagnostics);
        self.publish(now, out);
        if self.heartbeat.due(now) {
            d.extend(self.core.status(now));
        }
        if !d.is_empty() {
            let msg = codec::diagnostics(&self.prefix, now, &d);
            out.publish(self.at.diagnostics, msg);
        }
        Ok(())
    }

    /// A managed base's stages: configure opens and checks the hardware
    /// (the torque as found); activate arms it holding where it is, and
    /// the supervisor, and takes commands; deactivate stops the drive and
    /// holds the winches; cleanup and shutdown hold and close the bus (the
    /// torque as `dynamixel.torque_off_at_exit`); errorprocessing closes it
    /// too, so that a configure can try again. A failure is an error
    /// (errorprocessing, as ROS 2 has it) and goes to /diagnostics.
    fn transition(&mut self, hook: Hook, now: Stamp, out: &mut Outbox) -> Outcome {
        // The drive stops: a deactivated base must not roll on its last twist.
        let cmd_vel = self.at.cmd_vel;
        let stop_drive = |out: &mut Outbox| out.publish(cmd_vel, Twist::default());
        let mut hw = self.winches.as_deref_mut();
        let done = match hook {
            Hook::Configure => hw.map_or(Ok(()), |w| w.configure()),
            Hook::Activate => hw.map_or(Ok(()), |w| w.activate()).map(|()| {
                self.core.arm();
            }),
            Hook::Deactivate => {
                stop_drive(out);
                hw.map_or(Ok(()), |w| w.deactivate())
            }
            Hook::Cleanup | Hook::Shutdown => {
                stop_drive(out);
                hw.map_or(Ok(()), |w| w.cleanup())
            }
            Hook::Error => {
                stop_drive(out);
                if let Some(w) = hw.as_mut() {
                    // Whatever it says, the ports are closed now.
                    let _ = w.cleanup();
                }
                Ok(())
            }
        };
        match done {
            Ok(()) => Outcome::Success,
            Err(why) => {
                let d = Diagnostic::new(Level::Error, format!("{hook:?} failed: {why}"))
                    .of("supervisor");
                out.publish(
                    self.at.diagnostics,
                    codec::diagnostics(&self.prefix, now, &[d]),
                );
                Outcome::Error(why)
            }
        }
    }
}
