//! The simulator as a node: its core ([`SimCore`]) behind its port table.
//! Per group (a base's `/base_<i>`, a fixed-frame robot's `/winches`): the
//! winch goals and the drive's twist in, the winch state, the wheel
//! odometry and the gyro out; a fixed-frame robot's self-calibration
//! streams and force control; the ground truth (`/sim/...`, `/tf` world ->
//! ee_true).

use taut_msgs::{Imu, JointState, Odometry, PoseArray, PoseStamped, Twist};

use super::{Inbox, Node, Outbox, StepError};
use crate::model::Robot;
use crate::node::codec;
use crate::node::frames;
use crate::node::ports::{Direction, Ports};
use crate::node::sim::{
    DriveIn, SimCore, SimEvent, SimInputs, SimOutputs, TensionCommandIn, WinchCommandIn,
    group_namespaces,
};
use crate::node::{Diagnostic, Heartbeat, Level};
use crate::time::{Span, Stamp};

/// One group's port indices.
struct Group {
    ns: String,
    names: Vec<String>,
    joint_states: usize,
    wheel_odom: usize,
    imu: usize,
    command: usize,
    cmd_vel: usize,
}

/// A fixed-frame robot's self-calibration ports.
struct Calibration {
    cables: usize,
    swivels: usize,
    ahrs: usize,
    tension_command: usize,
}

struct Truth {
    ee_pose: usize,
    tf: usize,
    tensions: usize,
    base_poses: usize,
    tipping: usize,
    diagnostics: usize,
    reference: usize,
}

/// This period's messages, as the core's inputs.
#[derive(Default)]
struct Taken {
    winch: Vec<WinchCommandIn>,
    tension: Vec<TensionCommandIn>,
    drive: Vec<DriveIn>,
    reference: Option<(Stamp, [f64; 3])>,
}

pub struct SimNode {
    core: SimCore,
    table: Ports,
    groups: Vec<Group>,
    calibration: Option<Calibration>,
    truth: Truth,
    cable_names: Vec<String>,
    swivel_names: Vec<String>,
    base_names: Vec<String>,
    taken: Taken,
    heartbeat: Heartbeat,
    /// Winch states handed to the transport.
    pub joint_states_published: u64,
}

fn names(robot: &Robot, prefix: &str) -> Vec<String> {
    robot
        .cables
        .iter()
        .map(|c| format!("{prefix}_{}", c.id))
        .collect()
}

impl SimNode {
    pub fn new(core: SimCore, robot: &Robot) -> Self {
        use Direction::{In, Out};
        let table = core.ports(robot);
        let at = |topic: &str, d| {
            table
                .index(topic, d)
                .unwrap_or_else(|| panic!("{topic} is not in the sim's table"))
        };
        let cable_names = names(robot, "cable");
        let groups = group_namespaces(robot)
            .into_iter()
            .zip(core.groups())
            .map(|(n, g)| Group {
                names: g.iter().map(|&c| cable_names[c].clone()).collect(),
                joint_states: at(&format!("{n}/winch/joint_states"), Out),
                wheel_odom: at(&format!("{n}/wheel_odom"), Out),
                imu: at(&format!("{n}/imu"), Out),
                command: at(&format!("{n}/winch/command"), In),
                cmd_vel: at(&format!("{n}/cmd_vel"), In),
                ns: n,
            })
            .collect();
        let calibration = robot.bases.is_empty().then(|| Calibration {
            cables: at("/winches/cable_joints", Out),
            swivels: at("/winches/swivel_joints", Out),
            ahrs: at("/winches/ahrs", Out),
            tension_command: at("/winches/tension_command", In),
        });
        let truth = Truth {
            ee_pose: at("/sim/ee_pose", Out),
            tf: at("/tf", Out),
            tensions: at("/sim/tensions", Out),
            base_poses: at("/sim/base_poses", Out),
            tipping: at("/sim/tipping_margins", Out),
            diagnostics: at("/diagnostics", Out),
            reference: at("/ee_reference", In),
        };
        Self {
            heartbeat: Heartbeat::default(),
            groups,
            calibration,
            truth,
            swivel_names: names(robot, "swivel"),
            cable_names,
            base_names: robot
                .bases
                .iter()
                .map(|b| format!("base_{}", b.id))
                .collect(),
            table,
            core,
            taken: Taken::default(),
            joint_states_published: 0,
        }
    }

    pub fn core(&self) -> &SimCore {
        &self.core
    }

    fn take(&mut self, inbox: &mut Inbox) {
        let t = &mut self.taken;
        t.winch.clear();
        t.tension.clear();
        t.drive.clear();
        for (b, g) in self.groups.iter().enumerate() {
            t.winch
                .extend(inbox.take::<JointState>(g.command).map(|m| WinchCommandIn {
                    base: b,
                    stamp: codec::stamp(&m.header.stamp),
                    positions: m.position,
                    rates: m.velocity,
                }));
            t.drive
                .extend(inbox.take::<Twist>(g.cmd_vel).map(|m| DriveIn {
                    base: b,
                    v: m.linear.x,
                    w: m.angular.z,
                }));
        }
        if let Some(c) = &self.calibration {
            let commands = inbox.take::<JointState>(c.tension_command);
            t.tension.extend(commands.map(|m| TensionCommandIn {
                stamp: codec::stamp(&m.header.stamp),
                efforts: m.effort,
            }));
        }
        // The newest; one already taken stays (the tracking's reference).
        if let Some(m) = inbox.newest::<PoseStamped>(self.truth.reference) {
            let p = &m.pose.position;
            t.reference = Some((codec::stamp(&m.header.stamp), [p.x, p.y, p.z]));
        }
    }

    /// The winches', the drives' and the gyros' streams.
    fn hardware(&self, o: &SimOutputs, now: Stamp, out: &mut Outbox) {
        let world = &self.core.params().frame_world;
        for w in &o.winch_states {
            let g = &self.groups[w.base];
            out.publish(
                g.joint_states,
                JointState {
                    header: codec::header(now, &g.ns),
                    name: g.names.clone(),
                    position: w.position.clone(),
                    velocity: vec![],
                    effort: w.effort.clone(),
                },
            );
        }
        for od in &o.odometry {
            let mut msg = Odometry {
                // Dead reckoning from the parked pose, in world coordinates.
                header: codec::header(now, world),
                child_frame_id: self.base_names[od.base].clone(),
                ..Default::default()
            };
            msg.pose.pose = codec::pose(&frames::planar(&od.pose));
            msg.twist.twist.linear.x = od.v;
            msg.twist.twist.angular.z = od.w;
            out.publish(self.groups[od.base].wheel_odom, msg);
        }
        for &(b, g) in &o.gyro {
            let mut imu = Imu {
                header: codec::header(now, &self.base_names[b]),
                ..Default::default()
            };
            imu.orientation_covariance[0] = -1.0; // no orientation (REP-145)
            imu.angular_velocity.z = g;
            out.publish(self.groups[b].imu, imu);
        }
    }

    /// A fixed-frame robot's self-calibration sensors, one stamp for all.
    fn calibration_streams(&self, o: &SimOutputs, now: Stamp, out: &mut Outbox) {
        let (Some(p), Some(c)) = (&self.calibration, &o.calibration) else {
            return;
        };
        let header = codec::header(now, &self.core.params().frame_world);
        let mut ahrs = Imu {
            header: header.clone(),
            orientation: codec::quaternion(c.ahrs),
            ..Default::default()
        };
        ahrs.angular_velocity_covariance[0] = -1.0; // orientation only (REP-145)
        ahrs.linear_acceleration_covariance[0] = -1.0;
        let cables = JointState {
            header: header.clone(),
            name: self.cable_names.clone(),
            position: c.lengths.clone(),
            velocity: vec![],
            effort: c.tensions.clone(),
        };
        let swivels = JointState {
            header,
            name: self.swivel_names.clone(),
            position: c.swivels.clone(),
            ..Default::default()
        };
        out.publish(p.cables, cables);
        out.publish(p.swivels, swivels);
        out.publish(p.ahrs, ahrs);
    }

    /// The ground truth: the tensions, the EE's pose, the bases' and their
    /// tipping (each where someone reads it).
    fn truth(&self, o: &SimOutputs, now: Stamp, out: &mut Outbox) {
        let p = &self.truth;
        let w = &self.core.params().frame_world;
        if out.wants(p.tensions) {
            out.publish(
                p.tensions,
                JointState {
                    header: codec::header(now, w),
                    name: self.cable_names.clone(),
                    effort: o.tensions.clone(),
                    ..Default::default()
                },
            );
        }
        let Some(truth) = &o.truth else {
            return;
        };
        if out.wants(p.tf) {
            let ee_true = &self.core.params().frame_ee_true;
            let tf = codec::tf(vec![codec::transform(&truth.ee, now, w, ee_true)]);
            out.publish(p.tf, tf);
        }
        if out.wants(p.ee_pose) {
            out.publish(p.ee_pose, codec::pose_stamped(&truth.ee, now, w));
        }
        // A fixed-frame robot (the calibration's) has no bases.
        if self.calibration.is_some() {
            return;
        }
        if out.wants(p.base_poses) {
            let poses = truth.bases.iter().map(|b| codec::pose(&frames::planar(b)));
            let poses = PoseArray {
                header: codec::header(now, w),
                poses: poses.collect(),
            };
            out.publish(p.base_poses, poses);
        }
        if out.wants(p.tipping) {
            out.publish(
                p.tipping,
                JointState {
                    header: codec::header(now, w),
                    name: self.base_names.clone(),
                    position: truth.tipping_margins.clone(),
                    ..Default::default()
                },
            );
        }
    }

    /// Its events, and with `beat` its status: the physics (simulated
    /// time, the EE's true position; WARN where a base's tipping margin is
    /// gone).
    fn diagnostics(
        &self,
        o: &SimOutputs,
        inbox: &mut Inbox,
        beat: bool,
        now: Stamp,
        out: &mut Outbox,
    ) {
        let mut d: Vec<_> = o
            .events
            .iter()
            .map(|e| {
                let group = match e {
                    SimEvent::StaleCommand { base, .. }
                    | SimEvent::RejectedWinchCommand { base, .. } => self.groups[*base].ns.as_str(),
                    _ => "",
                };
                e.diagnostic(group)
            })
            .collect();
        d.append(&mut inbox.diagnostics);
        if beat {
            let sim = self.core.simulator();
            let p = sim.pose().position;
            let tipping = o.truth.as_ref().map_or(f64::INFINITY, |t| {
                t.tipping_margins
                    .iter()
                    .copied()
                    .fold(f64::INFINITY, f64::min)
            });
            let status = if tipping < 0.0 {
                Diagnostic::new(
                    Level::Warn,
                    format!("a base is tipping: margin {tipping:.3} m"),
                )
            } else {
                Diagnostic::new(Level::Ok, format!("simulating, t = {:.3} s", sim.time()))
            };
            d.push(
                status
                    .with(
                        "ee_position_m",
                        format!("[{:.4}, {:.4}, {:.4}]", p.x, p.y, p.z),
                    )
                    .of("physics"),
            );
        }
        if !d.is_empty() {
            let msg = codec::diagnostics("taut/sim", now, &d);
            out.publish(self.truth.diagnostics, msg);
        }
    }
}

impl Node for SimNode {
    fn name(&self) -> &str {
        "sim"
    }

    fn namespace(&self) -> &str {
        "/"
    }

    fn ports(&self) -> &Ports {
        &self.table
    }

    fn period(&self) -> Span {
        Span::from_secs(self.core.time_step())
    }

    fn step(&mut self, now: Stamp, inbox: &mut Inbox, out: &mut Outbox) -> Result<(), StepError> {
        self.take(inbox);
        let t = &self.taken;
        let inputs = SimInputs {
            winch: &t.winch,
            tension: &t.tension,
            drive: &t.drive,
            reference: t.reference,
        };
        let o = self.core.step(inputs, now)?;
        let states = o.winch_states.len() as u64;
        let beat = self.heartbeat.due(now);
        let o = self.core.outputs();
        self.hardware(o, now, out);
        self.calibration_streams(o, now, out);
        self.truth(o, now, out);
        self.diagnostics(o, inbox, beat, now, out);
        self.joint_states_published += states;
        Ok(())
    }
}
