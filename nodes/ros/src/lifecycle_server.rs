//! A managed node's lifecycle services, as rclcpp's LifecycleNode serves
//! them: `~/change_state`, `~/get_state`, `~/get_available_states`,
//! `~/get_available_transitions`, `~/get_transition_graph`, and
//! `~/transition_event`. Polled on the node's own thread, so the
//! transitions' hooks run where the node steps (the executor's
//! [`Executor::change_state`]).

use ros2_client::Server;
use taut_core::node::exec::{Executor, Node};
use taut_core::node::lifecycle::{self, GRAPH, Outcome, STATES};
use taut_core::time::Stamp;
use taut_msgs::{
    ChangeStateRequest, ChangeStateResponse, EmptyRequest, GetAvailableStatesResponse,
    GetAvailableTransitionsResponse, GetStateResponse, TransitionEvent,
};

use crate::runtime::{Publisher, RosError, RosNode, service_qos};
use crate::transport::Dds;

pub struct LifecycleServer {
    change: Server<ChangeStateRequest, ChangeStateResponse>,
    get: Server<EmptyRequest, GetStateResponse>,
    states: Server<EmptyRequest, GetAvailableStatesResponse>,
    transitions: Server<EmptyRequest, GetAvailableTransitionsResponse>,
    graph: Server<EmptyRequest, GetAvailableTransitionsResponse>,
    events: Publisher<TransitionEvent>,
}

fn server<Req: ros2_client::Message + Clone + 'static, Resp: ros2_client::Message + 'static>(
    ros: &mut RosNode,
    fqn: &str,
    service: &str,
    ty: &str,
) -> Result<Server<Req, Resp>, RosError> {
    crate::runtime::node_server(ros.inner(), fqn, (service, "lifecycle_msgs", ty))
}

impl LifecycleServer {
    pub fn new(ros: &mut RosNode) -> Result<Self, RosError> {
        let fqn = ros.config.fqn();
        let events =
            ros.publisher::<TransitionEvent>(&format!("{fqn}/transition_event"), service_qos())?;
        Ok(Self {
            change: server(ros, &fqn, "change_state", "ChangeState")?,
            get: server(ros, &fqn, "get_state", "GetState")?,
            states: server(ros, &fqn, "get_available_states", "GetAvailableStates")?,
            transitions: server(
                ros,
                &fqn,
                "get_available_transitions",
                "GetAvailableTransitions",
            )?,
            graph: server(ros, &fqn, "get_transition_graph", "GetAvailableTransitions")?,
            events,
        })
    }

    /// Answers every request that came; a change of state runs `node`'s
    /// hooks now and announces each change on `~/transition_event`.
    pub fn poll(&mut self, exec: &mut Executor<Dds>, slot: usize, node: &mut dyn Node, now: Stamp) {
        while let Ok(Some((id, req))) = self.change.receive_request() {
            let t = &req.transition;
            let success = match exec.change_state(slot, node, t.id, &t.label, now) {
                Ok((outcome, changes)) => {
                    for c in &changes {
                        let _ = self.events.publish(lifecycle::event(c, now.nanos() as u64));
                    }
                    let state = lifecycle::state_label(changes.last().map_or(0, |c| c.to));
                    let asked = changes.first().map_or("", |c| c.label);
                    match &outcome {
                        Outcome::Success => log::info!("{asked}: {state}"),
                        Outcome::Failure(why) => log::warn!("{asked} failed ({why}): {state}"),
                        Outcome::Error(why) => log::error!("{asked} failed ({why}): {state}"),
                    }
                    outcome == Outcome::Success
                }
                Err(refused) => {
                    log::warn!("{refused}");
                    false
                }
            };
            let _ = self
                .change
                .send_response(id, ChangeStateResponse { success });
        }
        let state = exec.lifecycle(slot).map_or(0, |l| l.state());
        while let Ok(Some((id, _))) = self.get.receive_request() {
            let current_state = lifecycle::state_msg(state);
            let _ = self
                .get
                .send_response(id, GetStateResponse { current_state });
        }
        while let Ok(Some((id, _))) = self.states.receive_request() {
            let available_states = STATES.iter().map(|&s| lifecycle::state_msg(s)).collect();
            let _ = self
                .states
                .send_response(id, GetAvailableStatesResponse { available_states });
        }
        while let Ok(Some((id, _))) = self.transitions.receive_request() {
            let available_transitions = exec
                .lifecycle(slot)
                .map(|l| l.available().map(lifecycle::description).collect())
                .unwrap_or_default();
            let r = GetAvailableTransitionsResponse {
                available_transitions,
            };
            let _ = self.transitions.send_response(id, r);
        }
        while let Ok(Some((id, _))) = self.graph.receive_request() {
            let available_transitions = GRAPH.iter().map(lifecycle::description).collect();
            let r = GetAvailableTransitionsResponse {
                available_transitions,
            };
            let _ = self.graph.send_response(id, r);
        }
    }
}
