//! A client of another node's lifecycle services (what `ros2 lifecycle`
//! does): its state, and a transition asked for.

use std::time::{Duration, Instant};

use ros2_client::{Client, Message};
use taut_msgs::{
    ChangeStateRequest, ChangeStateResponse, EmptyRequest, GetStateResponse, State, Transition,
};

use crate::param_client::call;
use crate::{RosError, RosNode};

pub struct LifecycleClient {
    target: String,
    get: Client<EmptyRequest, GetStateResponse>,
    change: Client<ChangeStateRequest, ChangeStateResponse>,
}

fn client<Req: Message + Clone + 'static, Resp: Message + 'static>(
    node: &mut RosNode,
    target: &str,
    service: &str,
    ty: &str,
) -> Result<Client<Req, Resp>, RosError> {
    crate::runtime::node_client(node.inner(), target, (service, "lifecycle_msgs", ty))
}

impl LifecycleClient {
    /// Clients of node `target`'s (`/ns/name`) lifecycle services.
    pub fn new(node: &mut RosNode, target: &str) -> Result<Self, RosError> {
        let target = target.trim_end_matches('/').to_string();
        Ok(Self {
            get: client(node, &target, "get_state", "GetState")?,
            change: client(node, &target, "change_state", "ChangeState")?,
            target,
        })
    }

    /// Its current state.
    pub fn state(&self, timeout: Duration) -> Result<State, RosError> {
        let deadline = Instant::now() + timeout;
        let r = call(
            &self.get,
            &self.target,
            "get_state",
            deadline,
            EmptyRequest::default,
        )?;
        Ok(r.current_state)
    }

    /// Asks for transition `id`, or with id 0 the one labelled `label`
    /// (sent once: a transition is not idempotent); whether it succeeded.
    pub fn change(&self, id: u8, label: &str, timeout: Duration) -> Result<bool, RosError> {
        let deadline = Instant::now() + timeout;
        let request = ChangeStateRequest {
            transition: Transition {
                id,
                label: label.to_string(),
            },
        };
        // The service may not be matched yet: wait for the first answer to
        // get_state (idempotent, resent), then send the change once.
        self.state(timeout)?;
        let sent = loop {
            if let Ok(id) = self.change.send_request(request.clone()) {
                break id;
            }
            if Instant::now() >= deadline {
                return Err(RosError::Timeout(format!(
                    "{}: change_state not sent",
                    self.target
                )));
            }
            std::thread::sleep(Duration::from_millis(20));
        };
        while Instant::now() < deadline {
            while let Ok(Some((rid, resp))) = self.change.receive_response() {
                if rid == sent {
                    return Ok(resp.success);
                }
            }
            std::thread::sleep(Duration::from_millis(2));
        }
        Err(RosError::Timeout(format!(
            "{}: no answer from change_state",
            self.target
        )))
    }
}
