//! Node runtime: configuration from argv + environment, the DDS context
//! (ROS_DOMAIN_ID, localhost-only), typed publishers and subscriptions with
//! ROS name resolution and remaps, QoS presets, and SIGINT/SIGTERM.

use std::collections::BTreeMap;
use std::net::{IpAddr, Ipv4Addr};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};

pub use ros2_client::QosProfile;
use ros2_client::qos::{Durability, History, WhenFull};
use ros2_client::{Context, MessageTypeName, Name, NodeName, NodeOptions};
use rustdds::DomainParticipantBuilder;
use serde::Serialize;
use serde::de::DeserializeOwned;
use taut_core::node::ports::{Direction, Ports, Qos};
use taut_core::time::Stamp;
use taut_msgs::RosMessage;
use thiserror::Error;

use crate::action::{Action, ActionClient, ActionServer};

use crate::args::{ArgsError, split_ros_args};
use crate::params::Parameters;

#[derive(Debug, Error)]
pub enum RosError {
    #[error(transparent)]
    Args(#[from] ArgsError),
    #[error(transparent)]
    Params(#[from] taut_core::ParamsError),
    #[error("{file}: {message}")]
    File { file: String, message: String },
    #[error("environment: {0}")]
    Env(String),
    #[error("DDS: {0}")]
    Dds(String),
    #[error("name `{name}`: {message}")]
    Name { name: String, message: String },
    /// A computation that failed (no convergence, a solver): exit 1.
    #[error("{0}")]
    Compute(String),
    /// No answer in time (a service, an action server): exit 1.
    #[error("{0}")]
    Timeout(String),
}

impl RosError {
    /// Bad input (arguments, parameters, files) as opposed to a run that
    /// failed: the exit status 2 vs 1.
    pub fn is_bad_input(&self) -> bool {
        matches!(
            self,
            Self::Args(_) | Self::Params(_) | Self::File { .. } | Self::Env(_) | Self::Name { .. }
        )
    }
}

impl From<taut_core::Error> for RosError {
    fn from(e: taut_core::Error) -> Self {
        match e {
            taut_core::Error::Params(p) => Self::Params(p),
            other => Self::Compute(other.to_string()),
        }
    }
}

/// A typed publisher of message `M`.
pub struct Publisher<M: Serialize> {
    inner: ros2_client::Publisher<M>,
    topic: String,
}

impl<M: Serialize> Publisher<M> {
    pub fn publish(&self, message: M) -> Result<(), RosError> {
        self.inner
            .publish(message)
            .map_err(|e| RosError::Dds(format!("publish on {}: {e}", self.topic)))
    }

    /// The resolved topic name.
    pub fn topic(&self) -> &str {
        &self.topic
    }
}

/// A typed subscription of message `M`.
pub struct Subscription<M: DeserializeOwned + 'static> {
    inner: ros2_client::Subscription<M>,
    topic: String,
    /// Samples that could not be read or decoded (the node's
    /// [`Undecodable`] shares the count).
    undecodable: Arc<AtomicU64>,
}

impl<M: DeserializeOwned + 'static> Subscription<M> {
    /// The next received message, if any (one that cannot be decoded is
    /// skipped and counted).
    pub fn take(&self) -> Option<M> {
        loop {
            match self.inner.take() {
                Ok(Some((m, _))) => return Some(m),
                Ok(None) => return None,
                Err(_) => {
                    self.undecodable.fetch_add(1, Ordering::Relaxed);
                }
            }
        }
    }

    /// Every message received since the last call.
    pub fn drain(&self) -> Vec<M> {
        std::iter::from_fn(|| self.take()).collect()
    }

    pub fn topic(&self) -> &str {
        &self.topic
    }

    /// The ros2-client subscription, for this crate's round-trip benchmark
    /// (it waits on the reader's readiness with mio).
    #[doc(hidden)]
    pub fn inner_mut(&mut self) -> &mut ros2_client::Subscription<M> {
        &mut self.inner
    }
}

/// Everything a node needs to come up, decided before any DDS traffic.
#[derive(Debug, Clone)]
pub struct NodeConfig {
    pub name: String,
    /// Absolute namespace, "/" or "/base_1".
    pub namespace: String,
    pub remaps: Vec<(String, String)>,
    pub params: Parameters,
    pub domain_id: u16,
    /// Bind discovery and multicast to these addresses only (localhost-only
    /// mode gives 127.0.0.1); None = every interface.
    pub networks: Option<Vec<IpAddr>>,
}

impl NodeConfig {
    /// Fully qualified node name, "/base_1/base".
    pub fn fqn(&self) -> String {
        if self.namespace == "/" {
            format!("/{}", self.name)
        } else {
            format!("{}/{}", self.namespace, self.name)
        }
    }
}

/// Reads `--ros-args` (and the params files they name) and the ROS
/// environment: ROS_DOMAIN_ID (0-232), ROS_LOCALHOST_ONLY=1 or
/// ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST (loopback only), and
/// TAUT_NETWORKS (interface names or local addresses DDS may use, see
/// [`resolve_networks`]).
/// Returns the program's own arguments and the configuration.
pub fn configure(
    argv: &[String],
    default_name: &str,
    default_namespace: &str,
) -> Result<(Vec<String>, NodeConfig), RosError> {
    let (own, ros) = split_ros_args(argv)?;
    let name = ros
        .node_name
        .clone()
        .unwrap_or_else(|| default_name.to_string());
    let mut namespace = ros
        .namespace
        .clone()
        .unwrap_or_else(|| default_namespace.to_string());
    if !namespace.starts_with('/') {
        namespace.insert(0, '/');
    }
    let mut files = Vec::new();
    for path in &ros.params_files {
        let text = std::fs::read_to_string(path).map_err(|e| RosError::File {
            file: path.display().to_string(),
            message: e.to_string(),
        })?;
        files.push((path.display().to_string(), text));
    }
    let fqn = if namespace == "/" {
        format!("/{name}")
    } else {
        format!("{namespace}/{name}")
    };
    let params = Parameters::load(&files, &ros.params, &fqn)?;
    let log_level = match &ros.log_level {
        None => log::LevelFilter::Info,
        Some(text) => crate::logging::parse_level(text, &crate::logging::logger_name(&fqn))
            .map_err(|e| RosError::Args(ArgsError::BadValue(e)))?
            .unwrap_or(log::LevelFilter::Info),
    };
    crate::logging::init(&fqn, log_level, Box::new(now));
    let env = |k: &str| std::env::var(k).ok().filter(|v| !v.is_empty());
    let domain_id = match env("ROS_DOMAIN_ID") {
        None => 0,
        Some(v) => match v.parse::<u16>() {
            Ok(d) if d <= 232 => d,
            _ => {
                return Err(RosError::Env(format!(
                    "ROS_DOMAIN_ID={v} is not a domain id (0-232)"
                )));
            }
        },
    };
    let localhost = env("ROS_LOCALHOST_ONLY").is_some_and(|v| v == "1")
        || env("ROS_AUTOMATIC_DISCOVERY_RANGE")
            .is_some_and(|v| v.eq_ignore_ascii_case("LOCALHOST"));
    let networks = match env("TAUT_NETWORKS") {
        Some(list) => Some(resolve_networks(&list, &interfaces())?),
        None if localhost => Some(vec![IpAddr::V4(Ipv4Addr::LOCALHOST)]),
        None => None,
    };
    Ok((
        own,
        NodeConfig {
            name,
            namespace,
            remaps: ros.remaps,
            params,
            domain_id,
            networks,
        },
    ))
}

/// This host's interfaces: name and IPv4 addresses.
fn interfaces() -> Vec<(String, Vec<Ipv4Addr>)> {
    netdev::get_interfaces()
        .into_iter()
        .map(|i| (i.name, i.ipv4.iter().map(|n| n.addr()).collect()))
        .collect()
}

/// TAUT_NETWORKS: comma-separated interface names (`eth0`) or local
/// addresses (`10.0.0.5`); DDS sends and listens only on those. A name
/// stands for its IPv4 addresses (RustDDS's unicast transport is IPv4).
/// An unknown name, or one without an IPv4 address, is an error: a node
/// that silently bound nowhere would be invisible to the fleet.
pub fn resolve_networks(
    list: &str,
    interfaces: &[(String, Vec<Ipv4Addr>)],
) -> Result<Vec<IpAddr>, RosError> {
    let mut out = Vec::new();
    for entry in list.split(',').map(str::trim).filter(|e| !e.is_empty()) {
        if let Ok(ip) = entry.parse::<IpAddr>() {
            out.push(ip);
            continue;
        }
        let known = || {
            interfaces
                .iter()
                .map(|(n, _)| n.as_str())
                .collect::<Vec<_>>()
                .join(", ")
        };
        match interfaces.iter().find(|(n, _)| n == entry) {
            None => {
                return Err(RosError::Env(format!(
                    "TAUT_NETWORKS: `{entry}` is neither an IP address nor an interface of this host (interfaces: {})",
                    known()
                )));
            }
            Some((_, addrs)) if addrs.is_empty() => {
                return Err(RosError::Env(format!(
                    "TAUT_NETWORKS: interface `{entry}` has no IPv4 address"
                )));
            }
            Some((_, addrs)) => out.extend(addrs.iter().map(|a| IpAddr::V4(*a))),
        }
    }
    if out.is_empty() {
        return Err(RosError::Env(
            "TAUT_NETWORKS is set but names nothing".into(),
        ));
    }
    Ok(out)
}

/// QoS presets: sensor streams best effort, commands and state reliable.
pub mod qos {
    use super::*;

    /// The profile of a port table's QoS.
    pub fn of(q: Qos) -> QosProfile {
        match q {
            Qos::Sensor => sensor(),
            Qos::Command => command(),
            Qos::Latched => latched(),
            Qos::Tf => tf(),
            Qos::TfStatic => tf_static(),
            Qos::Stream => stream(),
            Qos::Lossless => lossless(),
        }
    }

    /// Best effort, keep-last 100. A best-effort writer's history is also
    /// its send queue: with keep-last 10 a simulator whose DDS thread lagged
    /// 10 ms behind its 1 kHz writes dropped samples it had not sent yet
    /// (the recorder counted 8-58 lost per 5 s fleet run with both cores
    /// loaded; 0 with 100). A reader takes everything and uses the newest.
    pub fn sensor() -> QosProfile {
        QosProfile::subscription_default()
            .reliability_best_effort()
            .durability(Durability::Volatile)
            .history(History::KeepLast { depth: 100 })
    }

    /// Reliable with a history a slow reader does not outrun: data that
    /// must all arrive (the calibration's samples, a bag played into a
    /// node). Not KeepAll: RustDDS bounds a KeepAll cache by resource
    /// limits, 64 samples by default, which ros2-client cannot raise; a
    /// keep-last depth raises it (10 s of a 1 kHz stream).
    pub fn lossless() -> QosProfile {
        QosProfile::subscription_default()
            .reliability_reliable(WhenFull::Wait(std::time::Duration::from_millis(100)))
            .durability(Durability::Volatile)
            .history(History::KeepLast { depth: 10_000 })
    }

    /// Reliable with a deep history (1000 samples, 10 s at 100 Hz): sensor
    /// streams that a recorder or a calibration must get whole, even from a
    /// reader that falls seconds behind on a loaded machine (keep-last 10
    /// evicts samples before a slow reader has them).
    pub fn stream() -> QosProfile {
        QosProfile::publisher_default()
            .reliability_reliable(WhenFull::Wait(std::time::Duration::from_millis(5)))
            .durability(Durability::Volatile)
            .history(History::KeepLast { depth: 1000 })
    }

    /// Reliable, transient local, keep-last 1: a latched state (the
    /// emergency stop, the robot description) a late joiner still gets.
    pub fn latched() -> QosProfile {
        QosProfile::publisher_default()
            .reliability_reliable(WhenFull::Wait(std::time::Duration::from_millis(100)))
            .durability(Durability::TransientLocal)
            .history(History::KeepLast { depth: 1 })
    }

    /// /tf as tf2_ros's broadcaster and listener use it: reliable,
    /// volatile, keep-last 100 (a best-effort writer is not heard by a
    /// tf2 listener at all).
    pub fn tf() -> QosProfile {
        QosProfile::publisher_default()
            .reliability_reliable(WhenFull::Wait(std::time::Duration::from_millis(5)))
            .durability(Durability::Volatile)
            .history(History::KeepLast { depth: 100 })
    }

    /// /tf_static as tf2_ros's static broadcaster: reliable, transient
    /// local, keep-last 1 (each writer sends all its fixed frames in one
    /// message, which a late listener still gets).
    pub fn tf_static() -> QosProfile {
        latched()
    }

    /// /clock as rclcpp's time source reads it: best effort (it matches
    /// any writer), the newest only.
    pub fn clock() -> QosProfile {
        QosProfile::subscription_default()
            .reliability_best_effort()
            .durability(Durability::Volatile)
            .history(History::KeepLast { depth: 1 })
    }

    /// /rosout as rcl writes it: reliable, transient local, keep-last
    /// 1000, lifespan 10 s (a late `ros2 topic echo` sees the start-up).
    pub fn rosout() -> QosProfile {
        QosProfile::publisher_default()
            .reliability_reliable(WhenFull::Wait(std::time::Duration::from_millis(5)))
            .durability(Durability::TransientLocal)
            .history(History::KeepLast { depth: 1000 })
            .lifespan(Some(std::time::Duration::from_secs(10)))
    }

    pub fn command() -> QosProfile {
        QosProfile::publisher_default()
            .reliability_reliable(WhenFull::Wait(std::time::Duration::from_millis(5)))
            .durability(Durability::Volatile)
            .history(History::KeepLast { depth: 10 })
    }
}

/// Once a node has done its work and printed its summary: if tearing
/// down DDS (RustDDS joins its discovery and event-loop threads) takes
/// longer than `grace`, the process exits anyway, with status 0. Seen
/// once: a base that took over 5 s to exit after SIGTERM and was killed,
/// its summary lost. A teardown cut short costs peers a lease period.
pub fn exit_within(grace: std::time::Duration) {
    use std::io::Write;
    let _ = std::io::stdout().flush();
    let _ = std::thread::Builder::new()
        .name("exit-guard".into())
        .spawn(move || {
            std::thread::sleep(grace);
            // Not through the logger: /rosout may be what hangs.
            eprintln!("DDS teardown took over {grace:?}: exiting without it");
            let _ = std::io::stdout().flush();
            std::process::exit(0);
        });
}

/// How long a finished node waits for DDS to tear down ([`exit_within`]).
pub const TEARDOWN_GRACE: std::time::Duration = std::time::Duration::from_secs(2);

/// Set by SIGINT or SIGTERM; nodes poll it and shut down cleanly.
pub fn shutdown_flag() -> Result<Arc<AtomicBool>, RosError> {
    let flag = Arc::new(AtomicBool::new(false));
    for sig in [signal_hook::consts::SIGINT, signal_hook::consts::SIGTERM] {
        signal_hook::flag::register(sig, flag.clone())
            .map_err(|e| RosError::Env(format!("signal handler: {e}")))?;
    }
    Ok(flag)
}

pub fn should_stop(flag: &AtomicBool) -> bool {
    flag.load(Ordering::Relaxed)
}

/// The parameters a running node takes (ROS 2 set_parameters): their
/// names, and the check of a whole new set (the node's `from_params`; its
/// error is the reason the caller gets).
pub struct LiveParameters {
    pub names: &'static [&'static str],
    pub check: ParamsCheck,
}

impl LiveParameters {
    /// `names`, checked by the node's own reader (`from_params`).
    pub fn new<T: 'static, E: std::fmt::Display + 'static>(
        names: &'static [&'static str],
        read: fn(&Parameters) -> Result<T, E>,
    ) -> Self {
        Self {
            names,
            check: Box::new(move |p| read(p).map(|_| ()).map_err(|e| e.to_string())),
        }
    }
}

/// Reads a whole parameter set as the node would: Err is the reason.
pub type ParamsCheck = Box<dyn Fn(&Parameters) -> Result<(), String> + Send + Sync>;

/// Simulated time: the newest /clock (rosgraph_msgs/Clock), 0 until one
/// arrives, as in rclcpp. Whoever reads the time takes what has arrived.
struct SimClock {
    sub: std::sync::Mutex<Subscription<taut_msgs::Clock>>,
    time: std::sync::atomic::AtomicU64,
}

impl SimClock {
    fn now(&self) -> Stamp {
        if let Ok(sub) = self.sub.try_lock()
            && let Some(c) = sub.drain().last()
        {
            self.time.store(c.clock.nanos() as u64, Ordering::Relaxed);
        }
        Stamp::from_nanos(self.time.load(Ordering::Relaxed) as i64)
    }
}

pub struct RosNode {
    pub config: NodeConfig,
    node: ros2_client::Node,
    /// The parameters, with every set taken (served by param_server).
    store: Arc<std::sync::Mutex<crate::param_server::Store>>,
    /// Stops the parameter thread when the node goes.
    stop: Arc<AtomicBool>,
    /// With use_sim_time: /clock.
    sim_clock: Option<Arc<SimClock>>,
    /// Every subscription's count of samples it could not decode.
    undecodable: Undecodable,
    // Keeps the participant alive as long as the node.
    _context: Context,
}

impl RosNode {
    /// A node whose parameters are all read at start-up.
    pub fn new(config: NodeConfig) -> Result<Self, RosError> {
        Self::with_live(config, None)
    }

    /// The parameters after sets accepted since the last call (None if
    /// there were none): the node re-reads its struct from them.
    pub fn parameter_changes(&self) -> Option<Parameters> {
        self.store.lock().ok()?.take_changed()
    }

    /// The node's clock: the newest /clock with `use_sim_time` (0 before
    /// the first), else the wall clock. Stamps and the cores' `now`.
    pub fn now(&self) -> Stamp {
        match &self.sim_clock {
            None => wall_clock(),
            Some(c) => c.now(),
        }
    }

    /// [`RosNode::now`] for the threads that stamp (logger, parameters).
    fn clock(&self) -> crate::logging::Clock {
        match &self.sim_clock {
            None => Box::new(now),
            Some(c) => {
                let c = c.clone();
                Box::new(move || c.now().secs())
            }
        }
    }

    /// A node that takes sets of its `live` parameters while it runs.
    pub fn with_live(config: NodeConfig, live: Option<LiveParameters>) -> Result<Self, RosError> {
        let dds = |e: &dyn std::fmt::Display| RosError::Dds(e.to_string());
        let mut builder = DomainParticipantBuilder::new(config.domain_id);
        if let Some(nets) = &config.networks {
            builder = builder.with_only_networks(nets.clone());
        }
        let participant = builder.build().map_err(|e| dds(&e))?;
        let context = Context::from_domain_participant(participant).map_err(|e| dds(&e))?;
        let node_name =
            NodeName::new(&config.namespace, &config.name).map_err(|e| RosError::Name {
                name: config.fqn(),
                message: format!("{e:?}"),
            })?;
        // taut serves the parameter services itself (param_server): no
        // ros2-client spinner, whose /clock reader has the wrong type.
        let options = NodeOptions::new()
            .enable_rosout(false)
            .start_parameter_services(false);
        let node = context.new_node(node_name, options).map_err(|e| dds(&e))?;
        let use_sim_time = config.params.bool_or("use_sim_time", false)?;
        let (names, check) = match live {
            Some(l) => (l.names, Some(l.check)),
            None => (&[][..], None),
        };
        let store = Arc::new(std::sync::Mutex::new(crate::param_server::Store::new(
            config.params.clone(),
            names,
            check,
        )));
        let stop = Arc::new(AtomicBool::new(false));
        let mut node = Self {
            config,
            node,
            store: store.clone(),
            stop: stop.clone(),
            sim_clock: None,
            undecodable: Undecodable::default(),
            _context: context.clone(),
        };
        if use_sim_time {
            let sub = node.subscription::<taut_msgs::Clock>("/clock", qos::clock())?;
            node.sim_clock = Some(Arc::new(SimClock {
                sub: std::sync::Mutex::new(sub),
                time: std::sync::atomic::AtomicU64::new(0f64.to_bits()),
            }));
        }
        let fqn = node.config.fqn();
        let clock = node.clock();
        crate::param_server::serve(node.inner(), &context, &fqn, store, stop, clock)?;
        let rosout = node.publisher::<taut_msgs::Log>("/rosout", qos::rosout())?;
        let clock = node.clock();
        crate::logging::attach(rosout, clock);
        Ok(node)
    }

    /// Resolves a topic name as ROS does (relative to the namespace, `~` to
    /// the node) and applies the remaps.
    pub fn resolve(&self, topic: &str) -> String {
        let ns = self.config.namespace.trim_end_matches('/');
        let resolved = if topic.starts_with('/') {
            topic.to_string()
        } else if let Some(rest) = topic.strip_prefix("~/") {
            format!("{}/{rest}", self.config.fqn())
        } else {
            format!("{ns}/{topic}")
        };
        for (from, to) in &self.config.remaps {
            if from == topic || *from == resolved {
                return if to.starts_with('/') {
                    to.clone()
                } else {
                    format!("{ns}/{to}")
                };
            }
        }
        resolved
    }

    /// `name` resolved (namespace, `~`, remaps) and parsed.
    fn resolved_name(&self, name: &str) -> Result<(String, Name), RosError> {
        let full = self.resolve(name);
        let parsed = Name::parse(&full).map_err(|e| RosError::Name {
            name: full.clone(),
            message: format!("{e:?}"),
        })?;
        Ok((full, parsed))
    }

    fn topic<M: RosMessage>(
        &mut self,
        name: &str,
        qos: &QosProfile,
    ) -> Result<rustdds::Topic, RosError> {
        let (full, parsed) = self.resolved_name(name)?;
        self.node
            .create_topic(&parsed, MessageTypeName::new(M::PACKAGE, M::NAME), qos)
            .map_err(|e| RosError::Dds(format!("topic {full}: {e}")))
    }

    pub fn publisher<M: RosMessage + Serialize>(
        &mut self,
        name: &str,
        qos: QosProfile,
    ) -> Result<Publisher<M>, RosError> {
        let topic = self.topic::<M>(name, &qos)?;
        let inner = self
            .node
            .create_publisher(&topic, Some(qos))
            .map_err(|e| RosError::Dds(format!("publisher {name}: {e}")))?;
        Ok(Publisher {
            inner,
            topic: self.resolve(name),
        })
    }

    /// The server of action `A`; `name` resolves like a topic.
    pub fn action_server<A: Action>(&mut self, name: &str) -> Result<ActionServer<A>, RosError> {
        let (full, parsed) = self.resolved_name(name)?;
        let server = self
            .node
            .create_action_server(
                ros2_client::ServiceMapping::Enhanced,
                &parsed,
                &ros2_client::ActionTypeName::new(A::PACKAGE, A::NAME),
                action_server_qos(),
            )
            .map_err(|e| RosError::Dds(format!("action server {full}: {e}")))?;
        Ok(ActionServer::new(server))
    }

    /// A client of action `A`.
    pub fn action_client<A: Action>(&mut self, name: &str) -> Result<ActionClient<A>, RosError> {
        let (full, parsed) = self.resolved_name(name)?;
        let client = self
            .node
            .create_action_client(
                ros2_client::ServiceMapping::Enhanced,
                &parsed,
                &ros2_client::ActionTypeName::new(A::PACKAGE, A::NAME),
                action_client_qos(),
            )
            .map_err(|e| RosError::Dds(format!("action client {full}: {e}")))?;
        Ok(ActionClient::new(client, full))
    }

    /// The ros2-client node, for the clients in this crate.
    pub(crate) fn inner(&mut self) -> &mut ros2_client::Node {
        &mut self.node
    }

    pub fn subscription<M: RosMessage + DeserializeOwned + 'static>(
        &mut self,
        name: &str,
        qos: QosProfile,
    ) -> Result<Subscription<M>, RosError> {
        let topic = self.topic::<M>(name, &qos)?;
        let inner = self
            .node
            .create_subscription(&topic, Some(qos))
            .map_err(|e| RosError::Dds(format!("subscription {name}: {e}")))?;
        let topic = self.resolve(name);
        let undecodable = self.undecodable.counter(&topic);
        Ok(Subscription {
            inner,
            topic,
            undecodable,
        })
    }

    /// The publisher of `topic` as the node's port table declares it: its
    /// QoS from the table; a topic not in the table, or of another type,
    /// is refused (the table is what the node opens).
    pub fn port_publisher<M: RosMessage + Serialize>(
        &mut self,
        ports: &Ports,
        topic: &str,
    ) -> Result<Publisher<M>, RosError> {
        let q = port::<M>(ports, topic, Direction::Out)?;
        self.publisher(topic, qos::of(q))
    }

    /// The subscription of `topic` as the port table declares it.
    pub fn port_subscription<M: RosMessage + DeserializeOwned + 'static>(
        &mut self,
        ports: &Ports,
        topic: &str,
    ) -> Result<Subscription<M>, RosError> {
        let q = port::<M>(ports, topic, Direction::In)?;
        self.subscription(topic, qos::of(q))
    }

    /// Samples each topic's subscriptions could not decode (topics with
    /// any), for the node's summary.
    pub fn undecodable(&self) -> BTreeMap<String, u64> {
        self.undecodable.counts()
    }

    /// A warning for /diagnostics when a topic's undecodable count rose,
    /// at most once a second.
    pub fn undecodable_diagnostics(&mut self, now: Stamp) -> Vec<taut_core::node::Diagnostic> {
        self.undecodable.news(now)
    }
}

/// The QoS of `topic` in the table, if it is there in `direction` with
/// the type of `M`.
fn port<M: RosMessage>(ports: &Ports, topic: &str, direction: Direction) -> Result<Qos, RosError> {
    let name = |message: String| RosError::Name {
        name: topic.to_string(),
        message,
    };
    let p = ports
        .find(topic, direction)
        .ok_or_else(|| name(format!("not in the node's port table as {direction:?}")))?;
    let type_name = format!("{}/msg/{}", M::PACKAGE, M::NAME);
    if p.type_name != type_name {
        return Err(name(format!(
            "{} in the node's port table, not {type_name}",
            p.type_name
        )));
    }
    Ok(p.qos)
}

/// Per topic, the samples a node's subscriptions could not decode: a peer
/// sending a wrong type or a broken encoding is named, not silently lost.
#[derive(Default)]
pub struct Undecodable {
    counters: Vec<(String, Arc<AtomicU64>)>,
    /// What the last diagnostic reported, per topic, and in all.
    reported: BTreeMap<String, u64>,
    reported_total: u64,
    throttle: taut_core::node::Throttle,
}

impl Undecodable {
    /// The counter of one more subscription on `topic`.
    pub fn counter(&mut self, topic: &str) -> Arc<AtomicU64> {
        let c = Arc::new(AtomicU64::new(0));
        self.counters.push((topic.to_string(), c.clone()));
        c
    }

    pub fn counts(&self) -> BTreeMap<String, u64> {
        let mut counts = BTreeMap::new();
        for (topic, c) in &self.counters {
            let n = c.load(Ordering::Relaxed);
            if n > 0 {
                *counts.entry(topic.clone()).or_insert(0) += n;
            }
        }
        counts
    }

    /// One WARN per topic whose count rose since the last report; nothing
    /// within a second of the last report (the rise waits for the next).
    pub fn news(&mut self, now: Stamp) -> Vec<taut_core::node::Diagnostic> {
        use taut_core::node::{Diagnostic, Level};
        // Every period of a control loop asks: nothing is built unless a
        // count rose (counts only rise).
        let total: u64 = self
            .counters
            .iter()
            .map(|(_, c)| c.load(Ordering::Relaxed))
            .sum();
        if total == self.reported_total {
            return Vec::new();
        }
        let counts = self.counts();
        let rose: Vec<_> = counts
            .iter()
            .filter(|(t, n)| self.reported.get(*t).is_none_or(|r| r < *n))
            .collect();
        if rose.is_empty() || !self.throttle.hit(now) {
            return Vec::new();
        }
        let news = rose
            .iter()
            .map(|(topic, n)| {
                Diagnostic::new(Level::Warn, format!("undecodable samples on {topic}"))
                    .with("topic", topic)
                    .with("undecodable", n)
                    .of("transport")
            })
            .collect();
        self.reported = counts;
        self.reported_total = total;
        news
    }
}

impl Drop for RosNode {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
    }
}

/// Services' QoS as rclcpp's: reliable, volatile, keep-last 10 (the
/// parameter, lifecycle and action services).
pub fn service_qos() -> QosProfile {
    QosProfile::publisher_default()
        .durability(Durability::Volatile)
        .history(History::KeepLast { depth: 10 })
}

/// Node `fqn`'s service `~/service` of type `package/ty` (a parameter or
/// lifecycle service), as rclcpp names and serves it: its full name for
/// errors, its DDS name, type and QoS.
fn node_service(
    fqn: &str,
    (service, package, ty): (&str, &str, &str),
) -> Result<
    (
        String,
        ros2_client::Name,
        ros2_client::ServiceTypeName,
        QosProfile,
    ),
    RosError,
> {
    let (full, name) = crate::param_server::parameter_service(fqn, service)?;
    let ty = ros2_client::ServiceTypeName::new(package, ty);
    Ok((full, name, ty, service_qos()))
}

/// The server of node `fqn`'s service `spec` ([`node_service`]).
pub(crate) fn node_server<Req, Resp>(
    node: &mut ros2_client::Node,
    fqn: &str,
    spec: (&str, &str, &str),
) -> Result<ros2_client::Server<Req, Resp>, RosError>
where
    Req: ros2_client::Message + Clone + 'static,
    Resp: ros2_client::Message + 'static,
{
    let (full, name, ty, qos) = node_service(fqn, spec)?;
    let mapping = ros2_client::ServiceMapping::Enhanced;
    node.create_server::<Req, Resp>(mapping, &name, &ty, qos.clone(), qos)
        .map_err(|e| RosError::Dds(format!("{full}: {e}")))
}

/// A client of node `fqn`'s service `spec` ([`node_service`]).
pub(crate) fn node_client<Req, Resp>(
    node: &mut ros2_client::Node,
    fqn: &str,
    spec: (&str, &str, &str),
) -> Result<ros2_client::Client<Req, Resp>, RosError>
where
    Req: ros2_client::Message + Clone + 'static,
    Resp: ros2_client::Message + 'static,
{
    let (full, name, ty, qos) = node_service(fqn, spec)?;
    let mapping = ros2_client::ServiceMapping::Enhanced;
    node.create_client::<Req, Resp>(mapping, &name, &ty, qos.clone(), qos)
        .map_err(|e| RosError::Dds(format!("{full}: {e}")))
}

/// Action QoS as ROS 2 clients expect it (status transient-local).
pub fn action_server_qos() -> ros2_client::action::ActionServerQosPolicies {
    let service = service_qos();
    ros2_client::action::ActionServerQosPolicies {
        goal_service: service.clone(),
        result_service: service.clone(),
        cancel_service: service.clone(),
        feedback_publisher: service,
        status_publisher: QosProfile::publisher_default()
            .durability(Durability::TransientLocal)
            .history(History::KeepLast { depth: 1 }),
    }
}

pub fn action_client_qos() -> ros2_client::action::ActionClientQosPolicies {
    let service = service_qos();
    ros2_client::action::ActionClientQosPolicies {
        goal_service: service.clone(),
        result_service: service.clone(),
        cancel_service: service.clone(),
        feedback_subscription: service,
        status_subscription: QosProfile::subscription_default()
            .durability(Durability::TransientLocal)
            .history(History::KeepLast { depth: 1 }),
    }
}

pub(crate) fn to_ros_value(v: &crate::params::ParamValue) -> ros2_client::ParameterValue {
    use crate::params::ParamValue as P;
    use ros2_client::ParameterValue as R;
    match v {
        P::Bool(b) => R::Boolean(*b),
        P::Integer(i) => R::Integer(*i),
        P::Double(d) => R::Double(*d),
        P::String(s) => R::String(s.clone()),
        P::BoolArray(a) => R::BooleanArray(a.clone()),
        P::IntegerArray(a) => R::IntegerArray(a.clone()),
        P::DoubleArray(a) => R::DoubleArray(a.clone()),
        P::StringArray(a) => R::StringArray(a.clone()),
    }
}

pub(crate) fn from_ros_value(v: &ros2_client::ParameterValue) -> Option<crate::params::ParamValue> {
    use crate::params::ParamValue as P;
    use ros2_client::ParameterValue as R;
    Some(match v {
        R::Boolean(b) => P::Bool(*b),
        R::Integer(i) => P::Integer(*i),
        R::Double(d) => P::Double(*d),
        R::String(s) => P::String(s.clone()),
        R::BooleanArray(a) => P::BoolArray(a.clone()),
        R::IntegerArray(a) => P::IntegerArray(a.clone()),
        R::DoubleArray(a) => P::DoubleArray(a.clone()),
        R::StringArray(a) => P::StringArray(a.clone()),
        _ => return None,
    })
}

/// Wall-clock time [s since the epoch], for the edges (log records, a
/// CLI's JSON).
pub fn now() -> f64 {
    wall_clock().secs()
}

/// Wall-clock time since the epoch, to the ns.
pub fn wall_clock() -> Stamp {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map(|d| Stamp::from_nanos(d.as_nanos() as i64))
        .unwrap_or(Stamp::ZERO)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn argv(s: &str) -> Vec<String> {
        s.split_whitespace().map(String::from).collect()
    }

    #[test]
    fn each_port_qos_opens_the_dds_policies_it_declares() {
        use crate::raw::{DdsQos, TopicQos};
        for q in [
            Qos::Sensor,
            Qos::Command,
            Qos::Latched,
            Qos::Tf,
            Qos::TfStatic,
            Qos::Stream,
            Qos::Lossless,
        ] {
            let dds = TopicQos::from_dds(&qos::of(q).into());
            let declared = q.topic_qos();
            assert_eq!(
                (dds.reliable, dds.transient_local, dds.depth),
                (declared.reliable, declared.transient_local, declared.depth),
                "{q:?}"
            );
        }
    }

    #[test]
    fn a_port_outside_the_table_or_of_another_type_is_refused() {
        use taut_msgs::{Bool, JointState};
        let table = Ports::default()
            .input("cable_state", "sensor_msgs/msg/JointState", Qos::Sensor)
            .output("/emergency_stop", "std_msgs/msg/Bool", Qos::Latched);
        assert_eq!(
            port::<JointState>(&table, "cable_state", Direction::In).unwrap(),
            Qos::Sensor
        );
        assert_eq!(
            port::<Bool>(&table, "/emergency_stop", Direction::Out).unwrap(),
            Qos::Latched
        );
        let e = port::<JointState>(&table, "cable_state", Direction::Out).unwrap_err();
        assert!(
            e.to_string()
                .contains("not in the node's port table as Out"),
            "{e}"
        );
        let e = port::<Bool>(&table, "cable_state", Direction::In).unwrap_err();
        assert!(
            e.to_string().contains(
                "sensor_msgs/msg/JointState in the node's port table, not std_msgs/msg/Bool"
            ),
            "{e}"
        );
    }

    #[test]
    fn undecodable_samples_are_counted_per_topic_and_reported_once_a_second() {
        let mut u = Undecodable::default();
        let (a, a2, b) = (u.counter("/a"), u.counter("/a"), u.counter("/b"));
        assert!(u.counts().is_empty() && u.news(Stamp::from_secs(0.0)).is_empty());
        a.fetch_add(2, Ordering::Relaxed);
        a2.fetch_add(1, Ordering::Relaxed);
        assert_eq!(u.counts(), BTreeMap::from([("/a".to_string(), 3)]));
        let news = u.news(Stamp::from_secs(1.0));
        assert_eq!(news.len(), 1);
        assert_eq!(news[0].message, "undecodable samples on /a");
        assert!(news[0].values.contains(&("undecodable".into(), "3".into())));
        // No rise, no news; a rise within the second waits for the next.
        assert!(u.news(Stamp::from_secs(1.5)).is_empty());
        b.fetch_add(1, Ordering::Relaxed);
        assert!(u.news(Stamp::from_secs(1.9)).is_empty());
        let news = u.news(Stamp::from_secs(2.0));
        assert_eq!(news.len(), 1);
        assert_eq!(news[0].message, "undecodable samples on /b");
        assert_eq!(u.counts().len(), 2);
    }

    #[test]
    fn networks_by_interface_name_or_address() {
        let ifs = vec![
            ("lo".to_string(), vec![Ipv4Addr::LOCALHOST]),
            (
                "eth0".to_string(),
                vec![Ipv4Addr::new(10, 0, 0, 5), Ipv4Addr::new(10, 0, 1, 5)],
            ),
            ("wg0".to_string(), vec![]),
        ];
        let ip = |a, b, c, d| IpAddr::V4(Ipv4Addr::new(a, b, c, d));
        assert_eq!(
            resolve_networks("eth0", &ifs).unwrap(),
            vec![ip(10, 0, 0, 5), ip(10, 0, 1, 5)]
        );
        assert_eq!(
            resolve_networks(" 192.168.1.2 , lo", &ifs).unwrap(),
            vec![ip(192, 168, 1, 2), ip(127, 0, 0, 1)]
        );
        let e = resolve_networks("eth9", &ifs).unwrap_err().to_string();
        assert!(e.contains("`eth9`") && e.contains("lo, eth0, wg0"), "{e}");
        let e = resolve_networks("wg0", &ifs).unwrap_err().to_string();
        assert!(e.contains("no IPv4 address"), "{e}");
        assert!(matches!(
            resolve_networks(" , ", &ifs),
            Err(RosError::Env(m)) if m.contains("names nothing")
        ));
    }

    #[test]
    fn configure_names_and_namespaces() {
        let (own, cfg) = configure(
            &argv("taut base --ros-args -r __ns:=base_3 -p rate:=500"),
            "base",
            "/",
        )
        .unwrap();
        assert_eq!(own, argv("taut base"));
        assert_eq!(
            (
                cfg.name.as_str(),
                cfg.namespace.as_str(),
                cfg.fqn().as_str()
            ),
            ("base", "/base_3", "/base_3/base")
        );
        assert_eq!(cfg.params.i64_or("rate", 0).unwrap(), 500);
    }

    #[test]
    fn a_missing_params_file_is_named() {
        let e = configure(
            &argv("taut --ros-args --params-file /nonexistent/p.yaml"),
            "n",
            "/",
        )
        .unwrap_err();
        assert!(e.to_string().starts_with("/nonexistent/p.yaml:"), "{e}");
    }
}
