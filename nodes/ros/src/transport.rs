//! The DDS transport of the executor ([`taut_core::node::exec`]): each
//! port of a node's table a typed publisher or subscription with the
//! table's QoS, and [`spin`], the loop a node process runs (at the node's
//! period on its clock until Ctrl-C or SIGTERM).

use crate::lifecycle_server::LifecycleServer;
use taut_core::node::exec::{Endpoint, Executor, Inbox, Msg, Node, Payload, StepError, Transport};
use taut_core::node::ports::{Direction, Ports};
use taut_core::time::{Span, Stamp};

use crate::runtime::{Publisher, RosError, RosNode, Subscription, should_stop, shutdown_flag};

macro_rules! dds_endpoints {
    ($($variant:ident($ty:ty) = $name:expr),* $(,)?) => {
        /// A port's publisher, of its type.
        enum Writer {
            $($variant(Publisher<$ty>)),*
        }

        /// A port's subscription, of its type.
        enum Reader {
            $($variant(Subscription<$ty>)),*
        }

        fn writer(node: &mut RosNode, table: &Ports, k: usize) -> Result<Writer, RosError> {
            let p = &table.0[k];
            $(
                if p.type_name == $name {
                    return Ok(Writer::$variant(node.port_publisher(table, &p.topic)?));
                }
            )*
            Err(unknown(&p.topic, p.type_name))
        }

        fn reader(node: &mut RosNode, table: &Ports, k: usize) -> Result<Reader, RosError> {
            let p = &table.0[k];
            $(
                if p.type_name == $name {
                    return Ok(Reader::$variant(node.port_subscription(table, &p.topic)?));
                }
            )*
            Err(unknown(&p.topic, p.type_name))
        }

        impl Writer {
            fn publish(&self, msg: Msg) -> Result<(), String> {
                let type_name = msg.type_name();
                let other = || format!("a {type_name} on a port of another type");
                match self {
                    $(Self::$variant(w) => {
                        let m = <$ty as Payload>::from_msg(msg).ok_or_else(other)?;
                        w.publish(m).map_err(|e| e.to_string())
                    })*
                }
            }
        }

        impl Reader {
            fn drain_into(&self, port: usize, inbox: &mut Inbox) {
                match self {
                    $(Self::$variant(r) => {
                        for m in r.drain() {
                            inbox.push(port, Msg::from(m));
                        }
                    })*
                }
            }
        }
    };
}

taut_core::with_port_messages!(dds_endpoints);

fn unknown(topic: &str, type_name: &str) -> RosError {
    RosError::Name {
        name: topic.to_string(),
        message: format!("no DDS endpoint for type {type_name}"),
    }
}

enum Opened {
    Writer(Writer),
    Reader(Reader),
}

/// One node's ports over DDS (a process runs one node).
pub struct Dds {
    node: RosNode,
    ports: Vec<Opened>,
}

impl Dds {
    pub fn new(node: RosNode) -> Self {
        Self {
            node,
            ports: Vec::new(),
        }
    }

    pub fn ros(&self) -> &RosNode {
        &self.node
    }

    pub fn ros_mut(&mut self) -> &mut RosNode {
        &mut self.node
    }
}

impl Transport for Dds {
    type Error = RosError;

    fn open(&mut self, _: Endpoint, table: &Ports) -> Result<usize, RosError> {
        for (k, p) in table.0.iter().enumerate() {
            self.ports.push(match p.direction {
                Direction::Out => Opened::Writer(writer(&mut self.node, table, k)?),
                Direction::In => Opened::Reader(reader(&mut self.node, table, k)?),
            });
        }
        Ok(0)
    }

    fn send(&mut self, _: usize, port: usize, msg: Msg, _now: Stamp) -> Result<(), String> {
        // What goes on /diagnostics is in /rosout and on the console too.
        if let Msg::Diagnostics(d) = &msg {
            crate::logging::diagnostics(d);
        }
        match &self.ports[port] {
            Opened::Writer(w) => w.publish(msg),
            Opened::Reader(_) => Err(format!("port {port} is an input")),
        }
    }

    fn receive(&mut self, _: usize, now: Stamp, inbox: &mut Inbox) {
        for (k, p) in self.ports.iter().enumerate() {
            if let Opened::Reader(r) = p {
                r.drain_into(k, inbox);
            }
        }
        inbox
            .diagnostics
            .extend(self.node.undecodable_diagnostics(now));
    }
}

/// What a node process does around its node's periods: the parameters a
/// running node takes, the action servers. Both default to nothing.
pub trait Extras<N> {
    /// Before the node steps at `now`.
    fn before(&mut self, _node: &mut N, _ros: &mut RosNode, _now: Stamp) -> Result<(), RosError> {
        Ok(())
    }
    /// After it stepped.
    fn after(&mut self, _node: &mut N, _now: Stamp) {}
}

/// No extras.
pub struct Plain;

impl<N> Extras<N> for Plain {}

/// How a node process waits for its next period.
pub trait Pace {
    fn sleep(&mut self);
    /// How far the loop runs behind its schedule: a period it catches up
    /// is stamped with the time it stands for.
    fn behind(&self) -> std::time::Duration {
        std::time::Duration::ZERO
    }
}

impl Pace for crate::util::Rate {
    fn sleep(&mut self) {
        crate::util::Rate::sleep(self)
    }
}

impl Pace for crate::util::RealTime {
    fn sleep(&mut self) {
        crate::util::RealTime::sleep(self)
    }
    fn behind(&self) -> std::time::Duration {
        crate::util::RealTime::behind(self)
    }
}

/// Runs `node` over DDS, one period after the other at `pace`, until
/// Ctrl-C or SIGTERM; its executor afterwards (the node's summary reads
/// it). With the parameter `managed: true` the node is a lifecycle node:
/// unconfigured at start, driven through its services
/// ([`LifecycleServer`]).
pub fn spin<N: Node>(
    mut ros: RosNode,
    node: &mut N,
    extras: &mut dyn Extras<N>,
    pace: &mut dyn Pace,
) -> Result<Executor<Dds>, RosError> {
    let stop = shutdown_flag()?;
    let managed = {
        let reader = taut_core::params::Reader::new(&ros.config.params);
        reader.bool("managed", false)?
    };
    let mut lifecycle = managed
        .then(|| LifecycleServer::new(&mut ros))
        .transpose()?;
    let mut exec = Executor::new(Dds::new(ros));
    let slot = exec.add(node)?;
    if managed {
        exec.manage(slot);
    }
    let t = exec.transport().ros().now();
    exec.start(slot, node, t);
    let mut dds = crate::dds_threads::DdsThreads::new();
    while !should_stop(&stop) {
        // Ctrl-C's handler may interrupt one of those threads' poll too.
        if let Err(e) = dds.check()
            && !should_stop(&stop)
        {
            return Err(e);
        }
        let behind = Span::from_secs(pace.behind().as_secs_f64());
        let t = exec.transport().ros().now() - behind;
        if let Some(server) = &mut lifecycle {
            server.poll(&mut exec, slot, node, t);
        }
        extras.before(node, exec.transport_mut().ros_mut(), t)?;
        exec.step(slot, node, t).map_err(step_error)?;
        extras.after(node, t);
        pace.sleep();
    }
    Ok(exec)
}

fn step_error(e: StepError) -> RosError {
    match e {
        StepError::Compute(e) => e.into(),
        StepError::Sim(e) => RosError::Compute(e.to_string()),
    }
}
