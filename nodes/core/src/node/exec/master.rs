//! The master as a node: its core ([`MasterCore`]) behind its port table,
//! every base's odometry, cable state and estimate in, one cable command
//! per base out, with the reference, its transform, the robot's picture and
//! the diagnostics.

use taut_msgs::{Bool, Odometry, PoseStamped, StdString};

use super::{Inbox, Node, Outbox, StepError};
use crate::model::Robot;
use crate::node::codec;
use crate::node::lifecycle::{Hook, Outcome};
use crate::node::master::{
    CableStateIn, EstimateIn, MasterCore, MasterInputs, MasterOutputs, OdometryIn,
};
use crate::node::ports::{Direction, Ports};
use crate::node::{Diagnostic, Heartbeat, PoseQ};
use crate::time::{Span, Stamp};

/// /robot_markers [Hz]: what a viewer needs, at little cost.
pub const MARKER_RATE: f64 = 10.0;

/// Port indices of one base's topics.
struct BasePorts {
    command: usize,
    odom: usize,
    cable_state: usize,
    estimate: usize,
    plan: usize,
}

/// Port indices of the master's own topics.
struct Own {
    targets: usize,
    emergency_stop: usize,
    reference: usize,
    path: usize,
    tf: usize,
    description: usize,
    markers: usize,
    diagnostics: usize,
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

pub struct MasterNode {
    core: MasterCore,
    table: Ports,
    bases: Vec<BasePorts>,
    own: Own,
    robot: Robot,
    heartbeat: Heartbeat,
    next_markers: Stamp,
    taken: Taken,
}

fn index(table: &Ports, topic: &str, direction: Direction) -> usize {
    table
        .index(topic, direction)
        .unwrap_or_else(|| panic!("{topic} is not in the master's table"))
}

impl MasterNode {
    pub fn new(core: MasterCore, robot: Robot) -> Self {
        use Direction::{In, Out};
        let table = core.ports();
        let at = |topic: &str, d| index(&table, topic, d);
        let bases = robot
            .bases
            .iter()
            .map(|b| {
                let ns = format!("/base_{}", b.id);
                BasePorts {
                    command: at(&format!("{ns}/cable_command"), Out),
                    odom: at(&format!("{ns}/odom"), In),
                    cable_state: at(&format!("{ns}/cable_state"), In),
                    estimate: at(&format!("{ns}/tension_estimate"), In),
                    plan: at(&format!("{ns}/plan"), Out),
                }
            })
            .collect();
        let own = Own {
            targets: at("/ee_target", In),
            emergency_stop: at("/emergency_stop", In),
            reference: at("/ee_reference", Out),
            path: at("/ee_path", Out),
            tf: at("/tf", Out),
            description: at("/robot_description", Out),
            markers: at("/robot_markers", Out),
            diagnostics: at("/diagnostics", Out),
        };
        Self {
            core,
            table,
            bases,
            own,
            robot,
            heartbeat: Heartbeat::default(),
            next_markers: Stamp::MIN,
            taken: Taken::default(),
        }
    }

    pub fn core(&self) -> &MasterCore {
        &self.core
    }

    pub fn core_mut(&mut self) -> &mut MasterCore {
        &mut self.core
    }

    pub fn robot(&self) -> &Robot {
        &self.robot
    }

    /// Everything that came since the last period; of a base's cable
    /// states and estimates the newest (the core samples, it does not
    /// filter).
    fn take(&mut self, inbox: &mut Inbox) {
        let t = &mut self.taken;
        t.odometry.clear();
        t.cable_states.clear();
        t.estimates.clear();
        for (b, p) in self.bases.iter().enumerate() {
            t.odometry.extend(
                inbox
                    .take::<Odometry>(p.odom)
                    .map(|o| codec::odometry(b, &o)),
            );
            if let Some(m) = inbox.newest::<taut_msgs::JointState>(p.cable_state) {
                t.cable_states.push(CableStateIn {
                    base: b,
                    stamp: codec::stamp(&m.header.stamp),
                    tensions: m.effort,
                    lengths: m.position,
                });
            }
            if let Some(m) = inbox.newest::<taut_msgs::JointState>(p.estimate) {
                t.estimates.push(EstimateIn {
                    base: b,
                    tensions: m.effort,
                });
            }
        }
        t.targets = inbox
            .take::<PoseStamped>(self.own.targets)
            .map(|m| codec::pose_q(&m.pose))
            .collect();
        t.emergency_stop = inbox
            .newest::<Bool>(self.own.emergency_stop)
            .map(|m| m.data);
    }

    fn publish(&self, out: &MasterOutputs, d: &[Diagnostic], now: Stamp, to: &mut Outbox) {
        let (world, ee) = (
            &self.core.params().frame_world,
            &self.core.params().frame_ee,
        );
        for c in &out.commands {
            to.publish(self.bases[c.base].command, codec::cable_command(c, world));
        }
        if let Some(r) = &out.reference {
            let pose = PoseQ::from_zeta(r);
            to.publish(self.own.reference, codec::pose_stamped(&pose, now, world));
            // The master's EE: where its IK puts it (length control holds
            // the EE there; the sim's ee_true says how well).
            if to.wants(self.own.tf) {
                let tf = codec::tf(vec![codec::transform(&pose, now, world, ee)]);
                to.publish(self.own.tf, tf);
            }
        }
        if let Some(path) = &out.path {
            to.publish(self.own.path, codec::path(path, now, world));
        }
        for (b, plan) in &out.plans {
            to.publish(self.bases[*b].plan, codec::base_plan(plan, world));
        }
        if !d.is_empty() {
            to.publish(
                self.own.diagnostics,
                codec::diagnostics("taut/master", now, d),
            );
        }
    }
}

impl Node for MasterNode {
    fn name(&self) -> &str {
        "master"
    }

    fn namespace(&self) -> &str {
        "/"
    }

    fn ports(&self) -> &Ports {
        &self.table
    }

    fn period(&self) -> Span {
        Span::period(self.core.params().rate)
    }

    fn start(&mut self, _now: Stamp, out: &mut Outbox) {
        let p = self.core.params();
        let urdf = crate::node::scene::urdf(&self.robot, &p.frame_world, &p.frame_ee);
        out.publish(self.own.description, StdString { data: urdf });
    }

    fn step(&mut self, now: Stamp, inbox: &mut Inbox, out: &mut Outbox) -> Result<(), StepError> {
        self.take(inbox);
        let t = &self.taken;
        let inputs = MasterInputs {
            odometry: &t.odometry,
            targets: &t.targets,
            cable_states: &t.cable_states,
            estimates: &t.estimates,
            emergency_stop: t.emergency_stop,
        };
        let result = self.core.step(inputs, now)?;
        let mut d: Vec<_> = result.events.iter().map(|e| e.diagnostic()).collect();
        d.append(&mut inbox.diagnostics);
        if self.heartbeat.due(now) {
            d.extend(self.core.status(now));
        }
        // The core's outputs stay its own until its next step.
        let result = self.core.outputs();
        self.publish(result, &d, now, out);
        if now >= self.next_markers && out.wants(self.own.markers) {
            self.next_markers = now + Span::period(MARKER_RATE);
            let world = &self.core.params().frame_world;
            out.publish(
                self.own.markers,
                codec::markers(&self.core.scene(), now, world),
            );
        }
        Ok(())
    }

    /// A managed master: the robot was read and checked at start, and
    /// activation's pretensioning waits for every base's cables (within
    /// `pretension_timeout`); deactivate freezes the trajectory and sends
    /// the bases one last command where the EE is due now, which they hold
    /// (an inactive node publishes nothing more); activate resumes it once
    /// the bases are heard again.
    fn transition(&mut self, hook: Hook, now: Stamp, out: &mut Outbox) -> Outcome {
        match hook {
            Hook::Deactivate => {
                self.core.deactivate(now);
                let mut inbox = Inbox::new(self.table.0.len());
                if let Err(e) = self.step(now, &mut inbox, out) {
                    return Outcome::Error(e.to_string());
                }
            }
            Hook::Activate => self.core.activate(),
            // Shut down from any state: the bases hold on their own once
            // the commands stop (their command timeout).
            Hook::Shutdown => self.core.deactivate(now),
            Hook::Configure | Hook::Cleanup | Hook::Error => {}
        }
        Outcome::Success
    }
}
