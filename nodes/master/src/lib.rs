//! `taut master`: the DDS adapter of the master's core
//! ([`taut_core::node::master`]): every base's odometry (`/base_<i>/odom`)
//! and the targets (`/ee_target`, geometry_msgs/PoseStamped; the `/move_to`
//! action, taut_msgs/action/MoveTo) in, one `cable_command` per base out
//! at `rate` Hz, with `/ee_reference`, `/tf` (world -> ee), the robot's
//! picture (`/robot_description`, URDF, latched; `/robot_markers`,
//! visualization_msgs/MarkerArray at 10 Hz) and `/diagnostics`. What the master
//! does, and its parameters, are the core's.

use std::time::Duration;

use taut_core::model::Robot;
use taut_core::node::master::{
    CableStateIn, EstimateIn, MasterCore, MasterInputs, MasterOutputs, MasterParams, MoveUpdate,
    OdometryIn,
};
use taut_core::node::{Diagnostic, PoseQ};
use taut_msgs::{
    Bool, CableCommand, DiagnosticArray, Header, JointState, MarkerArray, MoveTo, MoveToFeedback,
    MoveToResult, Odometry, PoseStamped, StdString, TfMessage,
};
use taut_ros::convert::{self, load_robot, pose_q};
use taut_ros::util::Rate;
use taut_ros::{
    ActionServer, LiveParameters, Publisher, RosError, RosNode, Subscription, configure,
    should_stop, shutdown_flag,
};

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
    let mut ports = Ports::open(&mut node, &core, &robot)?;
    log::info!(
        "{} bases, {} Hz, control time {} s",
        robot.bases.len(),
        core.params().rate,
        core.params().control_time
    );
    let mut pace = Rate::new(period);
    while !should_stop(&stop) {
        let t = node.now();
        retune(&node, &mut core, t);
        ports.take();
        // Goals first: an accepted move starts in this period.
        while let Some(request) = ports.move_to.next_goal() {
            let goal = &request.goal;
            match core.request_move(&pose_q(&goal.target), goal.duration, t)? {
                Ok(()) => ports.move_to.accept(request),
                Err(_) => ports.move_to.reject(request),
            }
        }
        let out = core.step(ports.taken.inputs(), t)?;
        let mut d: Vec<_> = out.events.iter().map(|e| e.diagnostic()).collect();
        d.extend(node.undecodable_diagnostics(t));
        ports.publish(out, &d, &name, t);
        if t >= ports.next_markers {
            ports.next_markers = t + 1.0 / MARKER_RATE;
            let _ = ports
                .markers
                .publish(convert::markers(&core.scene(), t, &ports.world));
        }
        ports.move_to.serve();
        pace.sleep();
    }
    let mut summary = convert::summary("master", &core.summary());
    summary["undecodable"] = serde_json::json!(node.undecodable());
    println!("{summary}");
    taut_ros::exit_within(taut_ros::TEARDOWN_GRACE);
    Ok(())
}

/// Takes a parameter set the node accepted since the last period.
fn retune(node: &RosNode, core: &mut MasterCore, t: f64) {
    let Some(p) = node.parameter_changes() else {
        return;
    };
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

/// nav_msgs/Odometry of base `b` -> the core's odometry.
pub fn odometry(b: usize, o: &Odometry) -> OdometryIn {
    let q = &o.pose.pose.orientation;
    OdometryIn {
        base: b,
        stamp: o.header.stamp.seconds(),
        x: o.pose.pose.position.x,
        y: o.pose.pose.position.y,
        orientation: [q.x, q.y, q.z, q.w],
        v: o.twist.twist.linear.x,
        w: o.twist.twist.angular.z,
    }
}

/// A base command of the core -> taut_msgs/CableCommand.
pub fn cable_command(c: &taut_core::node::master::BaseCommand, world: &str) -> CableCommand {
    CableCommand {
        header: Header::new(c.stamp, world),
        sequence: c.sequence,
        names: c.names.clone(),
        target_lengths: c.lengths.clone(),
        target_tensions: c.tensions.clone(),
        control_time: taut_msgs::Duration::from_seconds(c.control_time),
        drive_from: c
            .drive_from
            .map(taut_msgs::Time::from_seconds)
            .unwrap_or_default(),
    }
}

/// One base's topics, in `/base_<i>`.
struct BasePorts {
    command: Publisher<CableCommand>,
    odom: Subscription<Odometry>,
    cable_state: Subscription<JointState>,
    estimate: Subscription<JointState>,
}

/// This period's messages, as the core's inputs.
#[derive(Default)]
struct Taken {
    odometry: Vec<OdometryIn>,
    targets: Vec<PoseQ>,
    cable_states: Vec<CableStateIn>,
    estimates: Vec<EstimateIn>,
    emergency_stop: Option<bool>,
}

impl Taken {
    fn inputs(&self) -> MasterInputs<'_> {
        MasterInputs {
            odometry: &self.odometry,
            targets: &self.targets,
            cable_states: &self.cable_states,
            estimates: &self.estimates,
            emergency_stop: self.emergency_stop,
        }
    }
}

struct Ports {
    bases: Vec<BasePorts>,
    targets: Subscription<PoseStamped>,
    emergency_stop: Subscription<Bool>,
    reference: Publisher<PoseStamped>,
    tf: Publisher<TfMessage>,
    /// Latched: kept for the late joiners.
    _description: Publisher<StdString>,
    markers: Publisher<MarkerArray>,
    next_markers: f64,
    diagnostics: Publisher<DiagnosticArray>,
    move_to: ActionServer<MoveTo>,
    world: String,
    ee: String,
    taken: Taken,
}

impl Ports {
    fn open(node: &mut RosNode, core: &MasterCore, robot: &Robot) -> Result<Self, RosError> {
        let table = &core.ports();
        let mut bases = Vec::new();
        for base in &robot.bases {
            let ns = format!("/base_{}", base.id);
            // The core takes both: a base's tension is its estimate where
            // it sends one.
            bases.push(BasePorts {
                command: node.port_publisher(table, &format!("{ns}/cable_command"))?,
                odom: node.port_subscription(table, &format!("{ns}/odom"))?,
                cable_state: node.port_subscription(table, &format!("{ns}/cable_state"))?,
                estimate: node.port_subscription(table, &format!("{ns}/tension_estimate"))?,
            });
        }
        let (world, ee) = (
            core.params().frame_world.clone(),
            core.params().frame_ee.clone(),
        );
        let description = node.port_publisher::<StdString>(table, "/robot_description")?;
        let _ = description.publish(StdString {
            data: taut_core::node::scene::urdf(robot, &world, &ee),
        });
        Ok(Self {
            bases,
            targets: node.port_subscription(table, "/ee_target")?,
            emergency_stop: node.port_subscription(table, "/emergency_stop")?,
            reference: node.port_publisher(table, "/ee_reference")?,
            tf: node.port_publisher(table, "/tf")?,
            _description: description,
            markers: node.port_publisher(table, "/robot_markers")?,
            next_markers: 0.0,
            diagnostics: node.port_publisher(table, "/diagnostics")?,
            move_to: node.action_server("/move_to")?,
            world,
            ee,
            taken: Taken::default(),
        })
    }

    /// Everything that came since the last period; of a base's cable
    /// states and estimates the newest (the core samples, it does not
    /// filter).
    fn take(&mut self) {
        let t = &mut self.taken;
        t.odometry.clear();
        t.cable_states.clear();
        t.estimates.clear();
        for (b, base) in self.bases.iter().enumerate() {
            t.odometry
                .extend(base.odom.drain().iter().map(|o| odometry(b, o)));
            if let Some(m) = base.cable_state.drain().pop() {
                t.cable_states.push(CableStateIn {
                    base: b,
                    tensions: m.effort,
                    lengths: m.position,
                });
            }
            if let Some(m) = base.estimate.drain().pop() {
                t.estimates.push(EstimateIn {
                    base: b,
                    tensions: m.effort,
                });
            }
        }
        t.targets = self
            .targets
            .drain()
            .iter()
            .map(|m| pose_q(&m.pose))
            .collect();
        t.emergency_stop = self.emergency_stop.drain().last().map(|m| m.data);
    }

    fn publish(&mut self, out: &MasterOutputs, d: &[Diagnostic], name: &str, t: f64) {
        for c in &out.commands {
            let _ = self.bases[c.base]
                .command
                .publish(cable_command(c, &self.world));
        }
        if let Some(r) = &out.reference {
            let pose = PoseQ::from_zeta(r);
            let _ = self
                .reference
                .publish(convert::pose_stamped(&pose, t, &self.world));
            // The master's EE: where its IK puts it (length control holds
            // the EE there; the sim's ee_true says how well).
            let _ = self.tf.publish(convert::tf(vec![convert::transform(
                &pose,
                t,
                &self.world,
                &self.ee,
            )]));
        }
        match &out.move_update {
            Some(MoveUpdate::Progress(progress)) => self.move_to.feedback(MoveToFeedback {
                progress: *progress,
            }),
            Some(MoveUpdate::Succeeded { position_error }) => {
                self.move_to.feedback(MoveToFeedback { progress: 1.0 });
                self.move_to.succeed(MoveToResult {
                    success: true,
                    message: format!("reached within {position_error:.2e} m"),
                    position_error: *position_error,
                });
            }
            Some(MoveUpdate::Aborted(why)) => self.move_to.preempt(why),
            None => {}
        }
        if !d.is_empty() {
            taut_ros::logging::diagnostics(d);
            let _ = self.diagnostics.publish(convert::diagnostics(name, t, d));
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use taut_core::node::master::BaseCommand;

    /// The master's command as the base's codec reads it back: what one
    /// core sends is what the other takes (stamps to the microsecond).
    #[test]
    fn a_cable_command_goes_through_its_message_and_back() {
        for drive_from in [None, Some(1_798_000_000.25)] {
            let sent = BaseCommand {
                base: 2,
                stamp: 1_798_000_000.123_456,
                sequence: 42,
                names: vec!["cable_5".into(), "cable_6".into()],
                lengths: vec![1.25, 1.5],
                tensions: vec![2.5, 2.75],
                control_time: 0.1,
                drive_from,
            };
            let msg = cable_command(&sent, "world");
            assert_eq!(msg.header.frame_id, "world");
            let got = convert::command(&msg);
            assert!((got.stamp - sent.stamp).abs() < 1e-6, "{}", got.stamp);
            assert_eq!(got.sequence, 42);
            assert_eq!((got.lengths, got.tensions), (sent.lengths, sent.tensions));
            assert!((got.control_time - 0.1).abs() < 1e-9);
            match (got.drive_from, drive_from) {
                (Some(a), Some(b)) => assert!((a - b).abs() < 1e-6),
                (a, b) => assert_eq!(a, b),
            }
        }
    }

    #[test]
    fn odometry_reads_the_pose_quaternion_and_twist() {
        let mut m = Odometry {
            header: Header::new(12.5, "world"),
            ..Default::default()
        };
        m.pose.pose.position.x = 1.0;
        m.pose.pose.position.y = -0.5;
        m.pose.pose.orientation.z = 0.6;
        m.pose.pose.orientation.w = 0.8;
        m.twist.twist.linear.x = 0.05;
        m.twist.twist.angular.z = -0.1;
        let o = odometry(3, &m);
        assert_eq!((o.base, o.stamp, o.x, o.y), (3, 12.5, 1.0, -0.5));
        assert_eq!(o.orientation, [0.0, 0.0, 0.6, 0.8]);
        assert_eq!((o.v, o.w), (0.05, -0.1));
    }
}
