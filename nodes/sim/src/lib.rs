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

use taut_core::model::Robot;
use taut_core::node::frames;
use taut_core::node::sim::{
    DriveIn, SimCore, SimEvent, SimInputs, SimNodeParams, SimOutputs, TensionCommandIn,
    WinchCommandIn, group_namespaces,
};
use taut_core::sim::parse_scenario;
use taut_msgs::{
    DiagnosticArray, Header, Imu, JointState, Odometry, PoseArray, PoseStamped, TfMessage, Twist,
};
use taut_ros::convert::{self, load_robot};
use taut_ros::util::RealTime;
use taut_ros::{Publisher, RosError, RosNode, Subscription, configure, should_stop, shutdown_flag};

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
    let frames = (params.frame_world.clone(), params.frame_ee_true.clone());
    let mut core = SimCore::new(params, &scenario, &robot).map_err(input)?;
    let dt = core.time_step();
    let stop = shutdown_flag()?;
    let mut node = RosNode::new(cfg)?;
    let mut ports = Ports::open(&mut node, &core, &robot, frames)?;
    // Simulated time kept on the wall clock the nodes stamp with: a sim
    // starved of CPU for a moment catches up instead of falling behind the
    // master's plan (the bases' and winches' motion would part).
    let mut rate = RealTime::new(
        Duration::from_secs_f64(dt / rtf),
        Duration::from_millis(500),
    );
    while !should_stop(&stop) {
        let t = node.now();
        ports.take();
        let out = core.step(ports.taken.inputs(), t).map_err(input)?;
        let undecodable = node.undecodable_diagnostics(t);
        ports.publish(out, t, undecodable);
        rate.sleep();
    }
    let mut summary = convert::summary("sim", &core.summary());
    summary["realtime_lag_max"] = rate.lag_max.as_secs_f64().into();
    summary["realtime_resyncs"] = rate.resyncs.into();
    summary["joint_states_published"] = ports.joint_states_published.into();
    summary["calibration_publish_failures"] = ports.calibration_publish_failures.into();
    summary["undecodable"] = serde_json::json!(node.undecodable());
    println!("{summary}");
    taut_ros::exit_within(taut_ros::TEARDOWN_GRACE);
    Ok(())
}

/// One group's hardware topics: a base's (`/base_<i>`), or a fixed-frame
/// robot's winches (`/winches`).
struct GroupPorts {
    ns: String,
    names: Vec<String>,
    joint_states: Publisher<JointState>,
    wheel_odom: Publisher<Odometry>,
    imu: Publisher<Imu>,
    command: Subscription<JointState>,
    cmd_vel: Subscription<Twist>,
}

/// The self-calibration's sensors and force control (fixed-frame robots).
struct CalibrationPorts {
    cables: Publisher<JointState>,
    swivels: Publisher<JointState>,
    ahrs: Publisher<Imu>,
    tension_command: Subscription<JointState>,
}

/// This period's messages, as the core's inputs.
#[derive(Default)]
struct Taken {
    winch: Vec<WinchCommandIn>,
    tension: Vec<TensionCommandIn>,
    drive: Vec<DriveIn>,
    reference: Option<(f64, [f64; 3])>,
}

impl Taken {
    fn inputs(&self) -> SimInputs<'_> {
        SimInputs {
            winch: &self.winch,
            tension: &self.tension,
            drive: &self.drive,
            reference: self.reference,
        }
    }
}

struct Ports {
    groups: Vec<GroupPorts>,
    calibration: Option<CalibrationPorts>,
    ee_pose: Publisher<PoseStamped>,
    tf: Publisher<TfMessage>,
    tensions: Publisher<JointState>,
    base_poses: Publisher<PoseArray>,
    tipping: Publisher<JointState>,
    diagnostics: Publisher<DiagnosticArray>,
    reference: Subscription<PoseStamped>,
    cable_names: Vec<String>,
    swivel_names: Vec<String>,
    base_names: Vec<String>,
    world: String,
    ee_true: String,
    taken: Taken,
    joint_states_published: u64,
    calibration_publish_failures: u64,
}

impl Ports {
    fn open(
        node: &mut RosNode,
        core: &SimCore,
        robot: &Robot,
        (world, ee_true): (String, String),
    ) -> Result<Self, RosError> {
        let table = &core.ports(robot);
        let fixed = robot.bases.is_empty();
        let ns = group_namespaces(robot);
        let names = |p: &str| -> Vec<String> {
            robot
                .cables
                .iter()
                .map(|c| format!("{p}_{}", c.id))
                .collect()
        };
        let cable_names = names("cable");
        let mut groups = Vec::new();
        for (n, g) in ns.into_iter().zip(core.groups()) {
            groups.push(GroupPorts {
                names: g.iter().map(|&c| cable_names[c].clone()).collect(),
                joint_states: node.port_publisher(table, &format!("{n}/winch/joint_states"))?,
                wheel_odom: node.port_publisher(table, &format!("{n}/wheel_odom"))?,
                imu: node.port_publisher(table, &format!("{n}/imu"))?,
                command: node.port_subscription(table, &format!("{n}/winch/command"))?,
                cmd_vel: node.port_subscription(table, &format!("{n}/cmd_vel"))?,
                ns: n,
            });
        }
        let calibration = fixed
            .then(|| -> Result<_, RosError> {
                Ok(CalibrationPorts {
                    cables: node.port_publisher(table, "/winches/cable_joints")?,
                    swivels: node.port_publisher(table, "/winches/swivel_joints")?,
                    ahrs: node.port_publisher(table, "/winches/ahrs")?,
                    tension_command: node.port_subscription(table, "/winches/tension_command")?,
                })
            })
            .transpose()?;
        Ok(Self {
            groups,
            calibration,
            ee_pose: node.port_publisher(table, "/sim/ee_pose")?,
            tf: node.port_publisher(table, "/tf")?,
            tensions: node.port_publisher(table, "/sim/tensions")?,
            base_poses: node.port_publisher(table, "/sim/base_poses")?,
            tipping: node.port_publisher(table, "/sim/tipping_margins")?,
            diagnostics: node.port_publisher(table, "/diagnostics")?,
            reference: node.port_subscription(table, "/ee_reference")?,
            swivel_names: names("swivel"),
            cable_names,
            base_names: robot
                .bases
                .iter()
                .map(|b| format!("base_{}", b.id))
                .collect(),
            world,
            ee_true,
            taken: Taken::default(),
            joint_states_published: 0,
            calibration_publish_failures: 0,
        })
    }

    /// Everything that came since the last step.
    fn take(&mut self) {
        let t = &mut self.taken;
        t.winch.clear();
        t.tension.clear();
        t.drive.clear();
        for (b, g) in self.groups.iter().enumerate() {
            t.winch
                .extend(g.command.drain().into_iter().map(|m| WinchCommandIn {
                    base: b,
                    stamp: m.header.stamp.seconds(),
                    positions: m.position,
                }));
            t.drive.extend(g.cmd_vel.drain().iter().map(|m| DriveIn {
                base: b,
                v: m.linear.x,
                w: m.angular.z,
            }));
        }
        if let Some(c) = &self.calibration {
            t.tension.extend(
                c.tension_command
                    .drain()
                    .into_iter()
                    .map(|m| TensionCommandIn {
                        stamp: m.header.stamp.seconds(),
                        efforts: m.effort,
                    }),
            );
        }
        // The newest; one already taken stays (the tracking's reference).
        if let Some(m) = self.reference.drain().last() {
            let p = &m.pose.position;
            t.reference = Some((m.header.stamp.seconds(), [p.x, p.y, p.z]));
        }
    }

    fn publish(
        &mut self,
        out: &SimOutputs,
        t: f64,
        mut diagnostics: Vec<taut_core::node::Diagnostic>,
    ) {
        self.hardware(out, t);
        self.calibration_streams(out, t);
        let _ = self.tensions.publish(JointState {
            header: Header::new(t, &self.world),
            name: self.cable_names.clone(),
            effort: out.tensions.clone(),
            ..Default::default()
        });
        self.truth(out, t);
        let mut d: Vec<_> = out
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
        d.append(&mut diagnostics);
        if !d.is_empty() {
            taut_ros::logging::diagnostics(&d);
            let _ = self.diagnostics.publish(convert::diagnostics("sim", t, &d));
        }
    }

    /// The winches', the drives' and the gyros' streams.
    fn hardware(&mut self, out: &SimOutputs, t: f64) {
        for w in &out.winch_states {
            let g = &self.groups[w.base];
            let msg = JointState {
                header: Header::new(t, &g.ns),
                name: g.names.clone(),
                position: w.position.clone(),
                velocity: vec![],
                effort: w.effort.clone(),
            };
            if g.joint_states.publish(msg).is_ok() {
                self.joint_states_published += 1;
            }
        }
        for o in &out.odometry {
            let mut msg = Odometry {
                // Dead reckoning from the parked pose, in world coordinates.
                header: Header::new(t, &self.world),
                child_frame_id: self.base_names[o.base].clone(),
                ..Default::default()
            };
            msg.pose.pose = convert::pose(&frames::planar(&o.pose));
            msg.twist.twist.linear.x = o.v;
            msg.twist.twist.angular.z = o.w;
            let _ = self.groups[o.base].wheel_odom.publish(msg);
        }
        for &(b, g) in &out.gyro {
            let mut imu = Imu {
                header: Header::new(t, &self.base_names[b]),
                ..Default::default()
            };
            imu.orientation_covariance[0] = -1.0; // no orientation (REP-145)
            imu.angular_velocity.z = g;
            let _ = self.groups[b].imu.publish(imu);
        }
    }

    /// A fixed-frame robot's self-calibration sensors, one stamp for all.
    fn calibration_streams(&mut self, out: &SimOutputs, t: f64) {
        let (Some(p), Some(c)) = (&self.calibration, &out.calibration) else {
            return;
        };
        let header = Header::new(t, &self.world);
        let mut ahrs = Imu {
            header: header.clone(),
            orientation: convert::quaternion(c.ahrs),
            ..Default::default()
        };
        ahrs.angular_velocity_covariance[0] = -1.0; // orientation only (REP-145)
        ahrs.linear_acceleration_covariance[0] = -1.0;
        let sent = [
            p.cables.publish(JointState {
                header: header.clone(),
                name: self.cable_names.clone(),
                position: c.lengths.clone(),
                velocity: vec![],
                effort: c.tensions.clone(),
            }),
            p.swivels.publish(JointState {
                header,
                name: self.swivel_names.clone(),
                position: c.swivels.clone(),
                ..Default::default()
            }),
            p.ahrs.publish(ahrs),
        ];
        self.calibration_publish_failures += sent.iter().filter(|r| r.is_err()).count() as u64;
    }

    /// The ground truth: the EE's pose, the bases' and their tipping.
    fn truth(&self, out: &SimOutputs, t: f64) {
        let Some(truth) = &out.truth else {
            return;
        };
        let w = &self.world;
        let _ = self.tf.publish(convert::tf(vec![convert::transform(
            &truth.ee,
            t,
            w,
            &self.ee_true,
        )]));
        let _ = self.ee_pose.publish(convert::pose_stamped(&truth.ee, t, w));
        // A fixed-frame robot (the calibration's) has no bases.
        if self.calibration.is_some() {
            return;
        }
        let _ = self.base_poses.publish(PoseArray {
            header: Header::new(t, w),
            poses: truth
                .bases
                .iter()
                .map(|p| convert::pose(&frames::planar(p)))
                .collect(),
        });
        let _ = self.tipping.publish(JointState {
            header: Header::new(t, w),
            name: self.base_names.clone(),
            position: truth.tipping_margins.clone(),
            ..Default::default()
        });
    }
}
