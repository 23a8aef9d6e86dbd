//! Message definitions of types taut does not know, from the node that
//! publishes them: ROS 2 Jazzy's type description service
//! (`<node>/get_type_description`, type_description_interfaces/srv/
//! GetTypeDescription, with the type sources), the writer's node found
//! through `ros_discovery_info` (rmw_dds_common/msg/ParticipantEntitiesInfo:
//! which node owns which writer GID). What the recorder stores as a
//! foreign topic's schema, as `ros2 bag record` does.

use std::collections::BTreeMap;
use std::time::{Duration, Instant};

use ros2_client::{Context, Name, NodeName, NodeOptions, ServiceMapping, ServiceTypeName};
use serde::{Deserialize, Serialize};

use crate::raw::{RawParticipant, RawReader, TopicQos};
use crate::runtime::{QosProfile, RosError};

#[derive(Debug, Clone, Deserialize)]
struct Gid {
    data: [u8; 16],
}

#[derive(Debug, Clone, Deserialize)]
struct NodeEntitiesInfo {
    node_namespace: String,
    node_name: String,
    _reader_gid_seq: Vec<Gid>,
    writer_gid_seq: Vec<Gid>,
}

#[derive(Debug, Clone, Deserialize)]
struct ParticipantEntitiesInfo {
    _gid: Gid,
    node_entities_info_seq: Vec<NodeEntitiesInfo>,
}

#[derive(Debug, Clone, Serialize, Deserialize)]
struct GetTypeDescriptionRequest {
    type_name: String,
    type_hash: String,
    include_type_sources: bool,
}
impl ros2_client::Message for GetTypeDescriptionRequest {}

#[derive(Debug, Clone, Serialize, Deserialize)]
struct FieldType {
    type_id: u8,
    capacity: u64,
    string_capacity: u64,
    nested_type_name: String,
}

#[derive(Debug, Clone, Serialize, Deserialize)]
struct Field {
    name: String,
    field_type: FieldType,
    default_value: String,
}

#[derive(Debug, Clone, Serialize, Deserialize)]
struct IndividualTypeDescription {
    type_name: String,
    fields: Vec<Field>,
}

#[derive(Debug, Clone, Serialize, Deserialize)]
struct TypeDescription {
    type_description: IndividualTypeDescription,
    referenced_type_descriptions: Vec<IndividualTypeDescription>,
}

#[derive(Debug, Clone, Serialize, Deserialize)]
struct TypeSource {
    type_name: String,
    encoding: String,
    raw_file_contents: String,
}

#[derive(Debug, Clone, Serialize, Deserialize)]
struct KeyValue {
    key: String,
    value: String,
}

#[derive(Debug, Clone, Serialize, Deserialize)]
struct GetTypeDescriptionResponse {
    successful: bool,
    failure_reason: String,
    type_description: TypeDescription,
    type_sources: Vec<TypeSource>,
    extra_information: Vec<KeyValue>,
}
impl ros2_client::Message for GetTypeDescriptionResponse {}

fn decode<T: serde::de::DeserializeOwned>(bytes: &[u8]) -> Result<T, String> {
    let (Some(header), Some(body)) = (bytes.get(..4), bytes.get(4..)) else {
        return Err("no encapsulation header".into());
    };
    let decoded = match header[1] {
        0x01 => cdr_encoding::from_bytes::<T, byteorder::LittleEndian>(body),
        0x00 => cdr_encoding::from_bytes::<T, byteorder::BigEndian>(body),
        _ => return Err(format!("encapsulation {:02x?}", &header[..2])),
    };
    decoded.map(|(v, _)| v).map_err(|e| e.to_string())
}

/// The `ros2msg` text of a type from its node's sources: the type's own
/// .msg, then each type it uses after a line of `=` and `MSG: pkg/Name`
/// (what rosbag2 writes). Err where the node has no .msg sources.
fn ros2msg(type_name: &str, sources: &[TypeSource]) -> Result<String, String> {
    let msg_name = |t: &str| t.replacen("/msg/", "/", 1);
    let main = sources
        .iter()
        .find(|s| s.type_name == type_name)
        .ok_or_else(|| format!("the node gave no source for {type_name}"))?;
    let mut text = String::new();
    for s in std::iter::once(main).chain(sources.iter().filter(|s| s.type_name != type_name)) {
        if s.encoding != "msg" {
            return Err(format!(
                "{} is defined as `{}`, not .msg",
                s.type_name, s.encoding
            ));
        }
        if !text.is_empty() {
            text.push_str(&"=".repeat(80));
            text.push_str(&format!("\nMSG: {}\n", msg_name(&s.type_name)));
        }
        text.push_str(&s.raw_file_contents);
        if !text.ends_with('\n') {
            text.push('\n');
        }
    }
    Ok(text)
}

type Client = ros2_client::Client<GetTypeDescriptionRequest, GetTypeDescriptionResponse>;

/// Where a question for one type stands.
enum Step {
    /// Waiting for ros_discovery_info to say which node owns the writer.
    FindingOwner,
    /// Waiting for the node's answer (the request resent every 300 ms).
    Calling {
        service: String,
        client: Box<Client>,
        sent: Option<(ros2_client::RmwRequestId, Instant)>,
    },
}

/// A question for the definition of one type, answered by polling (the
/// recorder goes on meanwhile).
pub struct Question {
    guid: [u8; 16],
    type_name: String,
    type_hash: String,
    deadline: Instant,
    step: Step,
}

/// Asks the nodes of the graph for the definitions of their types.
pub struct TypeDescriptions {
    discovery: RawReader,
    /// Writer GID -> the fully qualified name of the node that owns it.
    owners: BTreeMap<[u8; 16], String>,
    node: ros2_client::Node,
    _context: Context,
}

impl TypeDescriptions {
    pub fn new(participant: &RawParticipant) -> Result<Self, RosError> {
        let dds = |e: &dyn std::fmt::Display| RosError::Dds(e.to_string());
        let discovery = participant.dds_reader(
            "ros_discovery_info",
            "rmw_dds_common::msg::dds_::ParticipantEntitiesInfo_",
            &TopicQos {
                reliable: true,
                transient_local: true,
                depth: Some(1000),
                ..TopicQos::default()
            },
        )?;
        let context = Context::from_domain_participant(participant.dds()).map_err(|e| dds(&e))?;
        let node = context
            .new_node(
                NodeName::new("/", "taut_type_descriptions").map_err(|e| dds(&format!("{e:?}")))?,
                NodeOptions::new().enable_rosout(false),
            )
            .map_err(|e| dds(&e))?;
        Ok(Self {
            discovery,
            owners: BTreeMap::new(),
            node,
            _context: context,
        })
    }

    fn poll_discovery(&mut self) {
        while let Ok(Some(sample)) = self.discovery.take() {
            let Ok(info) = decode::<ParticipantEntitiesInfo>(&sample.data.0) else {
                continue;
            };
            for n in info.node_entities_info_seq {
                let fqn = format!("{}/{}", n.node_namespace.trim_end_matches('/'), n.node_name);
                for w in n.writer_gid_seq {
                    self.owners.insert(w.data, fqn.clone());
                }
            }
        }
    }

    /// A question for the `ros2msg` definition of `type_name`, to the node
    /// that owns writer `guid`, given up after `timeout`.
    pub fn ask(
        &self,
        guid: [u8; 16],
        type_name: &str,
        type_hash: &str,
        timeout: Duration,
    ) -> Question {
        Question {
            guid,
            type_name: type_name.to_string(),
            type_hash: type_hash.to_string(),
            deadline: Instant::now() + timeout,
            step: Step::FindingOwner,
        }
    }

    /// Moves `q` on without waiting: None while it is open, then the
    /// definition, or why there is none (no node owns the writer, the node
    /// serves no type descriptions, has no .msg source, or no answer in
    /// time).
    pub fn poll(
        &mut self,
        participant: &RawParticipant,
        q: &mut Question,
    ) -> Option<Result<String, String>> {
        let late = Instant::now() >= q.deadline;
        if let Step::FindingOwner = q.step {
            self.poll_discovery();
            let Some(node) = self.owners.get(&q.guid).cloned() else {
                return late.then(|| {
                    Err("its writer belongs to no ROS 2 node in ros_discovery_info".into())
                });
            };
            let service = format!("{}/get_type_description", node.trim_end_matches('/'));
            // A node without the service (taut's own) is not asked.
            if !participant.has_writer_on(&format!("rr{service}Reply")) {
                return late.then(|| Err(format!("{node} serves no type descriptions")));
            }
            let name = match Name::parse(&service) {
                Ok(n) => n,
                Err(e) => return Some(Err(format!("{service}: {e:?}"))),
            };
            let qos = QosProfile::publisher_default()
                .durability(ros2_client::qos::Durability::Volatile)
                .history(ros2_client::qos::History::KeepLast { depth: 10 });
            let client = match self.node.create_client(
                ServiceMapping::Enhanced,
                &name,
                &ServiceTypeName::new("type_description_interfaces", "GetTypeDescription"),
                qos.clone(),
                qos,
            ) {
                Ok(c) => c,
                Err(e) => return Some(Err(format!("{service}: {e}"))),
            };
            q.step = Step::Calling {
                service,
                client: Box::new(client),
                sent: None,
            };
        }
        let Step::Calling {
            service,
            client,
            sent,
        } = &mut q.step
        else {
            return None;
        };
        if let Some((id, _)) = sent {
            while let Ok(Some((rid, resp))) = client.receive_response() {
                if rid != *id {
                    continue;
                }
                if !resp.successful {
                    return Some(Err(format!("{service}: {}", resp.failure_reason)));
                }
                return Some(
                    ros2msg(&q.type_name, &resp.type_sources)
                        .map_err(|e| format!("{service}: {e}")),
                );
            }
        }
        if late {
            return Some(Err(format!("{service}: no answer in time")));
        }
        // (Re)send: the server's reader may not have matched ours yet.
        if sent.is_none_or(|(_, at)| at.elapsed() >= Duration::from_millis(300)) {
            let request = GetTypeDescriptionRequest {
                type_name: q.type_name.clone(),
                type_hash: q.type_hash.clone(),
                include_type_sources: true,
            };
            if let Ok(id) = client.send_request(request) {
                *sent = Some((id, Instant::now()));
            }
        }
        None
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn source(t: &str, text: &str) -> TypeSource {
        TypeSource {
            type_name: t.into(),
            encoding: "msg".into(),
            raw_file_contents: text.into(),
        }
    }

    #[test]
    fn sources_make_the_ros2msg_text_rosbag2_writes() {
        let sources = [
            source("builtin_interfaces/msg/Time", "int32 sec\nuint32 nanosec"),
            source(
                "rcl_interfaces/msg/Log",
                "builtin_interfaces/Time stamp\nstring msg\n",
            ),
        ];
        let text = ros2msg("rcl_interfaces/msg/Log", &sources).unwrap();
        assert_eq!(
            text,
            format!(
                "builtin_interfaces/Time stamp\nstring msg\n{}\nMSG: builtin_interfaces/Time\nint32 sec\nuint32 nanosec\n",
                "=".repeat(80)
            )
        );
        assert!(ros2msg("std_msgs/msg/String", &sources).is_err());
        let idl = [TypeSource {
            encoding: "idl".into(),
            ..source("a/msg/B", "struct B {};")
        }];
        assert!(ros2msg("a/msg/B", &idl).unwrap_err().contains("idl"));
    }
}
