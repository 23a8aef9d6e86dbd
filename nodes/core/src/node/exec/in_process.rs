//! The in-process transport: topics matched by name as DDS would, each
//! message handed to every reader of its topic. Between hosts (the route
//! says which pairs of nodes a network separates) a message crosses one of
//! the scenario's links (delay, jitter, loss); on one host, and on latched
//! ports (reliable: a state is never lost), it is there at the reader's
//! next period. Unlike DDS's transient-local durability, a latched state
//! reaches only the readers open when it is sent: open every node first.

use std::collections::HashMap;

use super::{Endpoint, Inbox, Msg, Transport, resolve};
use crate::node::ports::{Direction, Ports, Qos};
use crate::sim::link::Link;
use crate::time::Stamp;

/// Which link, if any, carries messages from one node to another.
pub type Route = Box<dyn Fn(&Endpoint, &Endpoint) -> Option<usize>>;

struct Opened {
    endpoint: Endpoint,
    /// Per port: its topic's index in `readers`.
    topics: Vec<usize>,
    reliable_state: Vec<bool>,
    pending: Vec<(usize, Msg)>,
}

/// A reader of a topic: (node, port).
type Reader = (usize, usize);

pub struct InProcess {
    nodes: Vec<Opened>,
    /// Topics by name, each an index into `readers` (a message looks up
    /// no name).
    topics: HashMap<String, usize>,
    readers: Vec<Vec<Reader>>,
    /// `routes[from][to]`: the link between two nodes, if any (the route's
    /// answers, asked once per pair).
    routes: Vec<Vec<Option<usize>>>,
    links: Vec<Link<(Reader, Msg)>>,
    route: Route,
    arrived: Vec<(Reader, Msg)>,
}

impl InProcess {
    /// `links` between hosts, chosen per pair of nodes by `route`.
    pub fn new(links: Vec<Link<((usize, usize), Msg)>>, route: Route) -> Self {
        Self {
            nodes: Vec::new(),
            topics: HashMap::new(),
            readers: Vec::new(),
            routes: Vec::new(),
            links,
            route,
            arrived: Vec::new(),
        }
    }

    /// One host: no links.
    pub fn local() -> Self {
        Self::new(Vec::new(), Box::new(|_, _| None))
    }

    /// Messages each link lost so far.
    pub fn lost(&self) -> Vec<u64> {
        self.links.iter().map(Link::lost).collect()
    }
}

impl Transport for InProcess {
    type Error = std::convert::Infallible;

    fn open(&mut self, endpoint: Endpoint, ports: &Ports) -> Result<usize, Self::Error> {
        let k = self.nodes.len();
        let mut topics = Vec::new();
        for (port, p) in ports.0.iter().enumerate() {
            let name = resolve(&endpoint.namespace, &p.topic);
            let next = self.readers.len();
            let topic = *self.topics.entry(name).or_insert(next);
            if topic == next {
                self.readers.push(Vec::new());
            }
            if p.direction == Direction::In {
                self.readers[topic].push((k, port));
            }
            topics.push(topic);
        }
        for (from, row) in self.routes.iter_mut().enumerate() {
            row.push((self.route)(&self.nodes[from].endpoint, &endpoint));
        }
        let mut row: Vec<Option<usize>> = self
            .nodes
            .iter()
            .map(|to| (self.route)(&endpoint, &to.endpoint))
            .collect();
        row.push((self.route)(&endpoint, &endpoint));
        self.routes.push(row);
        self.nodes.push(Opened {
            endpoint,
            reliable_state: ports
                .0
                .iter()
                .map(|p| matches!(p.qos, Qos::Latched | Qos::TfStatic))
                .collect(),
            topics,
            pending: Vec::new(),
        });
        Ok(k)
    }

    fn wanted(&self, node: usize, port: usize) -> bool {
        !self.readers[self.nodes[node].topics[port]].is_empty()
    }

    fn send(&mut self, node: usize, port: usize, msg: Msg, now: Stamp) -> Result<(), String> {
        let readers = &self.readers[self.nodes[node].topics[port]];
        let state = self.nodes[node].reliable_state[port];
        let n = readers.len();
        let mut msg = Some(msg);
        for (i, &(to, to_port)) in readers.iter().enumerate() {
            // The last reader takes the message itself; the others a copy.
            let m = if i + 1 == n {
                msg.take().expect("taken once")
            } else {
                msg.clone().expect("there until the last")
            };
            let link = self.routes[node][to].filter(|_| !state);
            match link {
                Some(l) => self.links[l].send(now, ((to, to_port), m)),
                None => self.nodes[to].pending.push((to_port, m)),
            }
        }
        Ok(())
    }

    fn receive(&mut self, node: usize, now: Stamp, inbox: &mut Inbox) {
        for link in &mut self.links {
            link.receive(now, &mut self.arrived);
        }
        for ((to, port), m) in self.arrived.drain(..) {
            self.nodes[to].pending.push((port, m));
        }
        for (port, m) in self.nodes[node].pending.drain(..) {
            inbox.push(port, m);
        }
    }
}
