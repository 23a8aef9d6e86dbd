//! One executor for every node: a node is its core, its port table and
//! the codecs between the two ([`Node`]); a [`Transport`] carries the
//! messages of the table's ports. The DDS nodes (taut_ros's transport) and
//! the in-process fleet ([`InProcess`]: the scenario's link model on
//! simulated time) run the same nodes through the same [`Executor`], so a
//! port is written once and both fleets wire it the same way: by topic.
//!
//! Each period of a node: what arrived since its last period goes into
//! its [`Inbox`], the node steps, and what it published in its
//! [`Outbox`] goes out. A message on a latched port that the transport
//! could not send is sent again next period (a state a late joiner must
//! hear, such as a base's word on `/emergency_stop`).

mod base;
mod in_process;
mod master;
mod operator;
mod sim;

pub use base::BaseNode;
pub use in_process::{InProcess, Route};
pub use master::MasterNode;
pub use operator::EstopSchedule;
pub use sim::SimNode;

use super::Diagnostic;
use super::lifecycle::{self, Edge, Hook, Lifecycle, Outcome, Refused};
use super::ports::{Direction, Ports, Qos};
use crate::error::Error;
use crate::sim::SimError;
use crate::time::{Span, Stamp};

/// Calls `$m!` with every message type the nodes' ports carry, as
/// `Variant(type) = ROS name`: one list for [`Msg`] here and for the DDS
/// transport's typed endpoints in taut_ros.
#[macro_export]
macro_rules! with_port_messages {
    ($m:ident) => {
        $m! {
            Bool(taut_msgs::Bool) = $crate::node::ports::types::BOOL,
            Text(taut_msgs::StdString) = $crate::node::ports::types::STRING,
            JointState(taut_msgs::JointState) = $crate::node::ports::types::JOINT_STATE,
            Imu(taut_msgs::Imu) = $crate::node::ports::types::IMU,
            Odometry(taut_msgs::Odometry) = $crate::node::ports::types::ODOMETRY,
            Twist(taut_msgs::Twist) = $crate::node::ports::types::TWIST,
            PoseStamped(taut_msgs::PoseStamped) = $crate::node::ports::types::POSE_STAMPED,
            PoseArray(taut_msgs::PoseArray) = $crate::node::ports::types::POSE_ARRAY,
            PoseWithCovariance(taut_msgs::PoseWithCovarianceStamped) =
                $crate::node::ports::types::POSE_WITH_COVARIANCE,
            Tf(taut_msgs::TfMessage) = $crate::node::ports::types::TF,
            Diagnostics(taut_msgs::DiagnosticArray) = $crate::node::ports::types::DIAGNOSTICS,
            Markers(taut_msgs::MarkerArray) = $crate::node::ports::types::MARKERS,
            Path(taut_msgs::NavPath) = $crate::node::ports::types::PATH,
            CableCommand(taut_msgs::CableCommand) = $crate::node::ports::types::CABLE_COMMAND,
            CalibrationResult(taut_msgs::CalibrationResult) =
                $crate::node::ports::types::CALIBRATION_RESULT,
        }
    };
}

macro_rules! define_msg {
    ($($variant:ident($ty:ty) = $name:expr),* $(,)?) => {
        /// A message on one of the nodes' ports, boxed: it moves through
        /// outbox, transport and inbox, and unboxed the enum was as large as
        /// its largest (736 bytes, Odometry's covariances), which made the
        /// in-process fleet 1.7x slower than its hand wiring in copies.
        #[derive(Debug, Clone, PartialEq)]
        pub enum Msg {
            $($variant(Box<$ty>)),*
        }

        impl Msg {
            /// Its ROS type ("sensor_msgs/msg/JointState").
            pub fn type_name(&self) -> &'static str {
                match self {
                    $(Self::$variant(_) => $name),*
                }
            }
        }

        $(
            impl From<$ty> for Msg {
                fn from(m: $ty) -> Self {
                    Self::$variant(Box::new(m))
                }
            }

            impl Payload for $ty {
                fn from_msg(m: Msg) -> Option<Self> {
                    match m {
                        Msg::$variant(m) => Some(*m),
                        #[allow(unreachable_patterns)]
                        _ => None,
                    }
                }
            }
        )*
    };
}

/// A message type a port carries: taken out of a [`Msg`] of its kind.
pub trait Payload: Into<Msg> + Sized {
    fn from_msg(m: Msg) -> Option<Self>;
}

with_port_messages!(define_msg);

/// What arrived on a node's input ports since its last period, and what
/// its transport has to say (undecodable samples, failed publishes).
#[derive(Debug, Default)]
pub struct Inbox {
    ports: Vec<Vec<Msg>>,
    pub diagnostics: Vec<Diagnostic>,
}

impl Inbox {
    pub fn new(ports: usize) -> Self {
        Self {
            ports: vec![Vec::new(); ports],
            diagnostics: Vec::new(),
        }
    }

    pub fn push(&mut self, port: usize, msg: Msg) {
        self.ports[port].push(msg);
    }

    /// Everything on `port`, oldest first (the port's type: another is a
    /// transport's bug, dropped).
    pub fn take<T: Payload + 'static>(&mut self, port: usize) -> impl Iterator<Item = T> + '_ {
        self.ports[port].drain(..).filter_map(T::from_msg)
    }

    /// The newest on `port`; the others go.
    pub fn newest<T: Payload + 'static>(&mut self, port: usize) -> Option<T> {
        self.take(port).last()
    }

    fn clear(&mut self) {
        self.ports.iter_mut().for_each(Vec::clear);
        self.diagnostics.clear();
    }
}

/// What a node publishes in one period, by port index.
#[derive(Debug, Default)]
pub struct Outbox {
    msgs: Vec<(usize, Msg)>,
    wanted: Vec<bool>,
}

impl Outbox {
    /// Someone reads `port`: a message that no one would read is not
    /// worth building (in process, the ground truth nobody subscribes to).
    pub fn wants(&self, port: usize) -> bool {
        self.wanted.get(port).copied().unwrap_or(true)
    }

    pub fn publish(&mut self, port: usize, msg: impl Into<Msg>) {
        self.msgs.push((port, msg.into()));
    }

    /// What is queued, by port (tests and observers).
    pub fn messages(&self) -> &[(usize, Msg)] {
        &self.msgs
    }
}

/// Why a node's period failed.
#[derive(Debug, Clone, PartialEq)]
pub enum StepError {
    Compute(Error),
    Sim(SimError),
}

impl std::fmt::Display for StepError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::Compute(e) => e.fmt(f),
            Self::Sim(e) => e.fmt(f),
        }
    }
}

impl std::error::Error for StepError {}

impl From<Error> for StepError {
    fn from(e: Error) -> Self {
        Self::Compute(e)
    }
}

impl From<SimError> for StepError {
    fn from(e: SimError) -> Self {
        Self::Sim(e)
    }
}

/// A core with its port table and codecs.
pub trait Node {
    /// Its name ("master", "base", "sim").
    fn name(&self) -> &str;
    /// Where its relative topics live ("/base_1"; "/" at the root).
    fn namespace(&self) -> &str;
    fn ports(&self) -> &Ports;
    /// Its period.
    fn period(&self) -> Span;
    /// What it publishes once, before its first period (the latched
    /// descriptions, the static transforms).
    fn start(&mut self, _now: Stamp, _out: &mut Outbox) {}
    /// One period at `now`: its inputs in, its outputs out.
    fn step(&mut self, now: Stamp, inbox: &mut Inbox, out: &mut Outbox) -> Result<(), StepError>;
    /// A managed node's work in a lifecycle transition ([`lifecycle`]),
    /// and what it publishes then (a deactivating base's stopped drive):
    /// by default nothing to do, a success.
    fn transition(&mut self, _hook: Hook, _now: Stamp, _out: &mut Outbox) -> Outcome {
        Outcome::Success
    }
}

/// `topic` of a node in `namespace`, absolute.
pub fn resolve(namespace: &str, topic: &str) -> String {
    if topic.starts_with('/') {
        topic.to_string()
    } else {
        format!("{}/{topic}", namespace.trim_end_matches('/'))
    }
}

/// A node as a transport knows it.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Endpoint {
    pub name: String,
    pub namespace: String,
}

/// Carries the messages of the nodes' ports.
pub trait Transport {
    type Error;
    /// Opens every port of a node; its handle for the calls below.
    fn open(&mut self, node: Endpoint, ports: &Ports) -> Result<usize, Self::Error>;
    /// Someone reads output `port` of `node` (a DDS transport cannot know:
    /// true).
    fn wanted(&self, _node: usize, _port: usize) -> bool {
        true
    }
    /// Publishes `msg` on output `port` of `node` at `now`.
    fn send(&mut self, node: usize, port: usize, msg: Msg, now: Stamp) -> Result<(), String>;
    /// What reached `node` by `now`, into `inbox` (and the transport's
    /// diagnostics: undecodable samples).
    fn receive(&mut self, node: usize, now: Stamp, inbox: &mut Inbox);
}

/// A node's place in the executor.
struct Slot {
    handle: usize,
    latched: Vec<bool>,
    inbox: Inbox,
    out: Outbox,
    /// Latched messages not sent yet, newest per port.
    retry: Vec<(usize, Msg)>,
    failures: super::Throttle,
    /// For the next period's inbox: the publishes that failed.
    notes: Vec<Diagnostic>,
    /// A managed node's state (None: unmanaged, always running).
    lifecycle: Option<Lifecycle>,
    /// Its start publishes went out (a managed node's at activation).
    started: bool,
}

/// Steps nodes over one transport.
pub struct Executor<T: Transport> {
    transport: T,
    slots: Vec<Slot>,
}

impl<T: Transport> Executor<T> {
    pub fn new(transport: T) -> Self {
        Self {
            transport,
            slots: Vec::new(),
        }
    }

    pub fn transport(&self) -> &T {
        &self.transport
    }

    pub fn transport_mut(&mut self) -> &mut T {
        &mut self.transport
    }

    /// Opens `node`'s ports; its slot for [`Executor::step`].
    pub fn add(&mut self, node: &mut dyn Node) -> Result<usize, T::Error> {
        let ports = node.ports();
        let endpoint = Endpoint {
            name: node.name().to_string(),
            namespace: node.namespace().to_string(),
        };
        let handle = self.transport.open(endpoint, ports)?;
        let latched = ports
            .0
            .iter()
            .map(|p| matches!(p.qos, Qos::Latched | Qos::TfStatic))
            .collect();
        self.slots.push(Slot {
            handle,
            latched,
            inbox: Inbox::new(ports.0.len()),
            out: Outbox::default(),
            retry: Vec::new(),
            failures: super::Throttle::default(),
            notes: Vec::new(),
            lifecycle: None,
            started: false,
        });
        Ok(self.slots.len() - 1)
    }

    /// Makes `slot` a managed node: unconfigured, it neither steps nor
    /// publishes until activated (`change_state`).
    pub fn manage(&mut self, slot: usize) {
        self.slots[slot].lifecycle = Some(Lifecycle::default());
    }

    /// A managed node's lifecycle (None: unmanaged).
    pub fn lifecycle(&self, slot: usize) -> Option<&Lifecycle> {
        self.slots[slot].lifecycle.as_ref()
    }

    /// Runs lifecycle transition `id` (or `label`) of managed `node`, its
    /// hooks on this thread: the hook's outcome and the changes for
    /// `~/transition_event`. What the hooks publish goes out now; its start
    /// publishes at its first activation.
    pub fn change_state(
        &mut self,
        slot: usize,
        node: &mut dyn Node,
        id: u8,
        label: &str,
        now: Stamp,
    ) -> Result<(Outcome, Vec<Edge>), Refused> {
        if self.slots[slot].lifecycle.is_none() {
            return Err(Refused {
                transition: if id != 0 {
                    id.to_string()
                } else {
                    label.to_string()
                },
                state: "unmanaged",
            });
        }
        self.prepare(slot, node.ports());
        let s = &mut self.slots[slot];
        let lifecycle = s.lifecycle.as_mut().expect("managed");
        let result = lifecycle.change(id, label, |hook| node.transition(hook, now, &mut s.out));
        self.flush(slot, now);
        let result = result?;
        let s = &self.slots[slot];
        if s.lifecycle.is_some_and(|l| l.state() == lifecycle::ACTIVE) && !s.started {
            self.start(slot, node, now);
        }
        Ok(result)
    }

    /// What `node` publishes before its first period.
    pub fn start(&mut self, slot: usize, node: &mut dyn Node, now: Stamp) {
        let s = &self.slots[slot];
        if s.started || s.lifecycle.is_some_and(|l| l.state() != lifecycle::ACTIVE) {
            return;
        }
        self.slots[slot].started = true;
        self.prepare(slot, node.ports());
        node.start(now, &mut self.slots[slot].out);
        self.flush(slot, now);
    }

    /// One period of `node` (the one added as `slot`) at `now`. A managed
    /// node that is not active drops what came and does nothing.
    pub fn step(&mut self, slot: usize, node: &mut dyn Node, now: Stamp) -> Result<(), StepError> {
        let s = &mut self.slots[slot];
        s.inbox.clear();
        s.inbox.diagnostics.append(&mut s.notes);
        self.transport.receive(s.handle, now, &mut s.inbox);
        if s.lifecycle.is_some_and(|l| l.state() != lifecycle::ACTIVE) {
            s.inbox.clear();
            return Ok(());
        }
        self.prepare(slot, node.ports());
        let s = &mut self.slots[slot];
        let result = node.step(now, &mut s.inbox, &mut s.out);
        self.flush(slot, now);
        result
    }

    fn prepare(&mut self, slot: usize, ports: &Ports) {
        let s = &mut self.slots[slot];
        s.out.msgs.clear();
        s.out.wanted.clear();
        let t = &self.transport;
        s.out.wanted.extend(
            ports
                .0
                .iter()
                .enumerate()
                .map(|(k, p)| p.direction == Direction::Out && t.wanted(s.handle, k)),
        );
    }

    /// Sends what a latched port still owes (unless this period has a
    /// newer one), then the outbox.
    fn flush(&mut self, slot: usize, now: Stamp) {
        let s = &mut self.slots[slot];
        if !s.retry.is_empty() {
            for (port, msg) in std::mem::take(&mut s.retry) {
                if !s.out.msgs.iter().any(|(q, _)| *q == port) {
                    send(&mut self.transport, s, port, msg, now);
                }
            }
        }
        let mut msgs = std::mem::take(&mut s.out.msgs);
        for (port, msg) in msgs.drain(..) {
            send(&mut self.transport, s, port, msg, now);
        }
        // The outbox keeps its room for the next period.
        s.out.msgs = msgs;
    }

    /// Publishes of `slot` that failed so far.
    pub fn publish_failures(&self, slot: usize) -> u64 {
        self.slots[slot].failures.count
    }

    /// Diagnostics the executor kept for `slot`'s next period (failed
    /// publishes): they reach the node with its next inbox.
    pub fn pending_diagnostics(&self, slot: usize) -> &[Diagnostic] {
        &self.slots[slot].notes
    }
}

/// Sends one message of `s`; a latched one that failed waits for the
/// next period, and the failure is reported (once a second at most).
fn send<T: Transport>(transport: &mut T, s: &mut Slot, port: usize, msg: Msg, now: Stamp) {
    let keep = s.latched[port].then(|| msg.clone());
    if let Err(e) = transport.send(s.handle, port, msg, now) {
        if let Some(m) = keep {
            s.retry.retain(|(p, _)| *p != port);
            s.retry.push((port, m));
        }
        if s.failures.hit(now) {
            s.notes.push(
                Diagnostic::new(super::Level::Error, format!("publish failed: {e}"))
                    .with("failures", s.failures.count)
                    .of("transport"),
            );
        }
    }
}

/// The in-process fleet's clock: node `k` steps every `every[k]`-th tick
/// of `dt`.
#[derive(Debug, Clone, PartialEq)]
pub struct Schedule {
    pub dt: Span,
    every: Vec<u64>,
}

impl Schedule {
    pub fn new(dt: Span) -> Self {
        Self {
            dt,
            every: Vec::new(),
        }
    }

    /// A node of `period`: the ticks between its steps (at least 1).
    pub fn add(&mut self, period: Span) {
        let ticks = (period.nanos() as f64 / self.dt.nanos() as f64).round();
        self.every.push((ticks as u64).max(1));
    }

    pub fn due(&self, slot: usize, tick: u64) -> bool {
        tick.is_multiple_of(self.every[slot])
    }

    /// Tick `tick`'s time, from zero.
    pub fn time(&self, tick: u64) -> Stamp {
        Stamp::ZERO + self.dt * tick as i64
    }
}

#[cfg(test)]
mod tests;
