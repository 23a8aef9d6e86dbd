//! The services `ros2 bag play` offers to pause and resume it,
//! `/rosbag2_player/{pause,resume,toggle_paused,is_paused}`
//! (rosbag2_interfaces/srv/Pause, Resume, TogglePaused, IsPaused), served
//! on the player's own DDS participant with ROS 2's request/reply mapping
//! for rmw_fastrtps (the request's id in its sample identity), and a client
//! of them (`taut service call`).

use std::time::{Duration, Instant};

use ros2_client::{Context, Name, NodeName, NodeOptions, Server, ServiceMapping, ServiceTypeName};
use serde::{Deserialize, Serialize};

use crate::raw::RawParticipant;
use crate::runtime::{QosProfile, RosError};

/// The player's node, as rosbag2 names it.
pub const PLAYER_NODE: &str = "/rosbag2_player";

/// A request or response with no fields: IDL gives such a structure one
/// byte, `structure_needs_at_least_one_member`.
#[derive(Debug, Clone, Default, Serialize, Deserialize)]
pub struct NoFields {
    structure_needs_at_least_one_member: u8,
}
impl ros2_client::Message for NoFields {}

/// rosbag2_interfaces/srv/IsPaused's response.
#[derive(Debug, Clone, Default, Serialize, Deserialize)]
pub struct IsPausedResponse {
    pub paused: bool,
}
impl ros2_client::Message for IsPausedResponse {}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PlayerRequest {
    Pause,
    Resume,
    TogglePaused,
    IsPaused,
}

impl PlayerRequest {
    pub const ALL: [Self; 4] = [
        Self::Pause,
        Self::Resume,
        Self::TogglePaused,
        Self::IsPaused,
    ];

    /// The service's name under the player's node.
    pub fn service(self) -> &'static str {
        match self {
            Self::Pause => "pause",
            Self::Resume => "resume",
            Self::TogglePaused => "toggle_paused",
            Self::IsPaused => "is_paused",
        }
    }

    /// The type's name in rosbag2_interfaces/srv.
    pub fn type_name(self) -> &'static str {
        match self {
            Self::Pause => "Pause",
            Self::Resume => "Resume",
            Self::TogglePaused => "TogglePaused",
            Self::IsPaused => "IsPaused",
        }
    }

    /// From a ROS type name, `rosbag2_interfaces/srv/Pause`.
    pub fn from_type(ros: &str) -> Option<Self> {
        let name = ros.strip_prefix("rosbag2_interfaces/srv/")?;
        Self::ALL.into_iter().find(|r| r.type_name() == name)
    }

    fn type_of(self) -> ServiceTypeName {
        ServiceTypeName::new("rosbag2_interfaces", self.type_name())
    }
}

/// What rclpy's services use: reliable, volatile, keep-last 10.
fn qos() -> QosProfile {
    use ros2_client::qos::{Durability, History};
    QosProfile::publisher_default()
        .durability(Durability::Volatile)
        .history(History::KeepLast { depth: 10 })
}

fn dds(e: &dyn std::fmt::Display) -> RosError {
    RosError::Dds(e.to_string())
}

fn service_name(full: &str) -> Result<Name, RosError> {
    Name::parse(full).map_err(|e| RosError::Name {
        name: full.to_string(),
        message: format!("{e:?}"),
    })
}

/// The player's four services.
pub struct PlayerServices {
    plain: Vec<(PlayerRequest, Server<NoFields, NoFields>)>,
    is_paused: Server<NoFields, IsPausedResponse>,
    _node: ros2_client::Node,
    _context: Context,
}

impl PlayerServices {
    pub fn new(participant: &RawParticipant) -> Result<Self, RosError> {
        let context = Context::from_domain_participant(participant.dds()).map_err(|e| dds(&e))?;
        let (ns, name) = PLAYER_NODE.rsplit_once('/').expect("an absolute name");
        let node_name = NodeName::new(if ns.is_empty() { "/" } else { ns }, name)
            .map_err(|e| dds(&format!("{e:?}")))?;
        let mut node = context
            .new_node(node_name, NodeOptions::new().enable_rosout(false))
            .map_err(|e| dds(&e))?;
        fn server<Resp: ros2_client::Message + 'static>(
            node: &mut ros2_client::Node,
            r: PlayerRequest,
        ) -> Result<Server<NoFields, Resp>, RosError> {
            let full = format!("{PLAYER_NODE}/{}", r.service());
            node.create_server(
                ServiceMapping::Enhanced,
                &service_name(&full)?,
                &r.type_of(),
                qos(),
                qos(),
            )
            .map_err(|e| dds(&format!("service {full}: {e}")))
        }
        let plain = [
            PlayerRequest::Pause,
            PlayerRequest::Resume,
            PlayerRequest::TogglePaused,
        ]
        .into_iter()
        .map(|r| Ok((r, server(&mut node, r)?)))
        .collect::<Result<Vec<_>, RosError>>()?;
        let is_paused = server(&mut node, PlayerRequest::IsPaused)?;
        Ok(Self {
            plain,
            is_paused,
            _node: node,
            _context: context,
        })
    }

    /// Answers every request that came: `act` carries it out and says
    /// whether the player is paused after it.
    pub fn serve(&self, mut act: impl FnMut(PlayerRequest) -> bool) {
        for (r, server) in &self.plain {
            while let Ok(Some((id, _))) = server.receive_request() {
                act(*r);
                let _ = server.send_response(id, NoFields::default());
            }
        }
        while let Ok(Some((id, _))) = self.is_paused.receive_request() {
            let paused = act(PlayerRequest::IsPaused);
            let _ = self
                .is_paused
                .send_response(id, IsPausedResponse { paused });
        }
    }
}

/// Calls `request` on the player node `node` (`/rosbag2_player`), resending
/// until it answers or `timeout` passes; Some(paused) for IsPaused.
pub fn call_player(
    participant: &RawParticipant,
    node: &str,
    request: PlayerRequest,
    timeout: Duration,
) -> Result<Option<bool>, RosError> {
    let context = Context::from_domain_participant(participant.dds()).map_err(|e| dds(&e))?;
    let mut client_node = context
        .new_node(
            NodeName::new("/", "taut_service_call").map_err(|e| dds(&format!("{e:?}")))?,
            NodeOptions::new().enable_rosout(false),
        )
        .map_err(|e| dds(&e))?;
    let full = format!("{}/{}", node.trim_end_matches('/'), request.service());
    let name = service_name(&full)?;
    let deadline = Instant::now() + timeout;
    let no_answer = || RosError::Dds(format!("{full}: no answer within {timeout:?}"));
    macro_rules! call {
        ($resp:ty, $out:expr) => {{
            let client = client_node
                .create_client::<NoFields, $resp>(
                    ServiceMapping::Enhanced,
                    &name,
                    &request.type_of(),
                    qos(),
                    qos(),
                )
                .map_err(|e| dds(&format!("client {full}: {e}")))?;
            while Instant::now() < deadline {
                let Ok(id) = client.send_request(NoFields::default()) else {
                    std::thread::sleep(Duration::from_millis(50));
                    continue;
                };
                let resend = Instant::now() + Duration::from_millis(300);
                while Instant::now() < resend.min(deadline) {
                    while let Ok(Some((rid, resp))) = client.receive_response() {
                        if rid == id {
                            let f: fn($resp) -> Option<bool> = $out;
                            return Ok(f(resp));
                        }
                    }
                    std::thread::sleep(Duration::from_millis(2));
                }
            }
            Err(no_answer())
        }};
    }
    if request == PlayerRequest::IsPaused {
        call!(IsPausedResponse, |r| Some(r.paused))
    } else {
        call!(NoFields, |_| None)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn requests_are_named_as_rosbag2_names_them() {
        assert_eq!(
            PlayerRequest::from_type("rosbag2_interfaces/srv/TogglePaused"),
            Some(PlayerRequest::TogglePaused)
        );
        assert_eq!(PlayerRequest::from_type("std_srvs/srv/Empty"), None);
        assert_eq!(PlayerRequest::IsPaused.service(), "is_paused");
        assert_eq!(PlayerRequest::IsPaused.type_name(), "IsPaused");
    }
}
