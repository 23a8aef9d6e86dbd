//! Raw DDS endpoints for the bag tools: readers that hand over a message's
//! serialized bytes exactly as received (never decoded, never re-encoded),
//! writers that publish such bytes, and the discovered writers of the graph
//! with their offered QoS.
//!
//! Bytes are stored as rosbag2 stores them: the 4-byte encapsulation header
//! (representation id, options) followed by the CDR body. RustDDS hands the
//! body and the representation id to the decoder but not the 2 option bytes,
//! so those are written as 0 (what RustDDS and Fast DDS send for CDR).

use std::net::IpAddr;

use rustdds::no_key::{Decode, DefaultDecoder, DeserializerAdapter, SerializerAdapter};
use rustdds::policy::{
    Deadline, Durability, History, Lifespan, Liveliness, Reliability, ResourceLimits,
};
use rustdds::{
    DomainParticipant, DomainParticipantBuilder, QosPolicies, QosPolicyBuilder, RTPSEntity,
    RepresentationIdentifier, Timestamp, TopicKind,
};

use crate::runtime::RosError;

/// A serialized message: encapsulation header + CDR body.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct RawCdr(pub Vec<u8>);

#[derive(Debug, thiserror::Error)]
pub enum RawError {
    #[error("serialized message of {0} bytes has no 4-byte encapsulation header")]
    NoHeader(usize),
    #[error("encapsulation {0:02x?} is not little-endian CDR: cannot be republished unchanged")]
    NotCdrLe([u8; 2]),
}

/// The adapter both ways: bytes in, bytes out.
pub struct RawAdapter;

#[derive(Clone, Copy)]
pub struct RawDecoder;

/// Samples a KeepAll endpoint holds before the oldest go: 10 s of a 1 kHz
/// topic between two takes.
const KEEP_ALL_SAMPLES: i32 = 10_000;

const ENCODINGS: &[RepresentationIdentifier] = &[
    RepresentationIdentifier::CDR_LE,
    RepresentationIdentifier::CDR_BE,
    RepresentationIdentifier::PL_CDR_LE,
    RepresentationIdentifier::PL_CDR_BE,
    RepresentationIdentifier::CDR2_LE,
    RepresentationIdentifier::CDR2_BE,
    RepresentationIdentifier::D_CDR2_LE,
    RepresentationIdentifier::D_CDR2_BE,
];

impl DeserializerAdapter<RawCdr> for RawAdapter {
    type Error = RawError;
    type Decoded = RawCdr;
    fn supported_encodings() -> &'static [RepresentationIdentifier] {
        ENCODINGS
    }
    fn transform_decoded(decoded: RawCdr) -> RawCdr {
        decoded
    }
}

impl DefaultDecoder<RawCdr> for RawAdapter {
    type Decoder = RawDecoder;
    const DECODER: RawDecoder = RawDecoder;
}

impl<'de> Decode<'de, RawCdr> for RawDecoder {
    type Error = RawError;
    fn decode_bytes(
        self,
        input_bytes: &'de [u8],
        encoding: RepresentationIdentifier,
    ) -> Result<RawCdr, RawError> {
        let mut bytes = Vec::with_capacity(4 + input_bytes.len());
        bytes.extend_from_slice(&encoding.to_bytes());
        bytes.extend_from_slice(&[0, 0]);
        bytes.extend_from_slice(input_bytes);
        Ok(RawCdr(bytes))
    }
}

impl SerializerAdapter<RawCdr> for RawAdapter {
    type Error = RawError;
    fn output_encoding() -> RepresentationIdentifier {
        RepresentationIdentifier::CDR_LE
    }
    fn to_bytes(value: &RawCdr) -> Result<rustdds::bytes::Bytes, RawError> {
        check_cdr_le(&value.0)?;
        Ok(rustdds::bytes::Bytes::copy_from_slice(&value.0[4..]))
    }
}

/// Only little-endian CDR can go out through a writer whose encoding is
/// fixed at compile time; everything ROS 2 sends on x86 and ARM is that.
pub fn check_cdr_le(bytes: &[u8]) -> Result<(), RawError> {
    if bytes.len() < 4 {
        return Err(RawError::NoHeader(bytes.len()));
    }
    if bytes[0..2] != RepresentationIdentifier::CDR_LE.to_bytes() {
        return Err(RawError::NotCdrLe([bytes[0], bytes[1]]));
    }
    Ok(())
}

pub use taut_core::qos::TopicQos;

fn finite_ns(d: rustdds::Duration) -> Option<i64> {
    // RTPS durations are 32.32 fixed point: ns -> fraction -> ns truncates
    // by a nanosecond; snap such values back to the whole microsecond.
    (d != rustdds::Duration::INFINITE).then(|| {
        let ns = d.to_nanoseconds();
        let us = (ns + 500).div_euclid(1000) * 1000;
        if (ns - us).abs() <= 2 { us } else { ns }
    })
}

/// [`TopicQos`] to and from RustDDS's policies.
pub trait DdsQos: Sized {
    fn from_dds(q: &QosPolicies) -> Self;
    /// The policies a writer offering this QoS (or a reader requesting it)
    /// uses. Readers get a deep history so that a burst is never dropped
    /// between two polls.
    fn to_dds(&self, reader: bool) -> QosPolicies;
}

impl DdsQos for TopicQos {
    fn from_dds(q: &QosPolicies) -> Self {
        let (liveliness_manual, lease_ns) = match q.liveliness() {
            Some(Liveliness::Automatic { lease_duration }) => (false, finite_ns(lease_duration)),
            Some(
                Liveliness::ManualByTopic { lease_duration }
                | Liveliness::ManualByParticipant { lease_duration },
            ) => (true, finite_ns(lease_duration)),
            None => (false, None),
        };
        Self {
            reliable: matches!(q.reliability(), Some(Reliability::Reliable { .. })),
            transient_local: matches!(
                q.durability(),
                Some(Durability::TransientLocal | Durability::Transient | Durability::Persistent)
            ),
            depth: match q.history() {
                Some(History::KeepAll) => None,
                Some(History::KeepLast { depth }) => Some(depth.max(1) as u32),
                None => Some(1),
            },
            deadline_ns: q.deadline().and_then(|Deadline(d)| finite_ns(d)),
            lifespan_ns: q.lifespan().and_then(|l| finite_ns(l.duration)),
            liveliness_manual,
            lease_ns,
        }
    }

    fn to_dds(&self, reader: bool) -> QosPolicies {
        let ns =
            |v: Option<i64>| v.map_or(rustdds::Duration::INFINITE, rustdds::Duration::from_nanos);
        let mut b = QosPolicyBuilder::new()
            .durability(if self.transient_local {
                Durability::TransientLocal
            } else {
                Durability::Volatile
            })
            .history(match (reader, self.depth) {
                (true, _) | (false, None) => History::KeepAll,
                (false, Some(d)) => History::KeepLast { depth: d as i32 },
            });
        if reader || self.depth.is_none() {
            // RustDDS bounds a KeepAll topic cache by the resource limits,
            // 64 samples when none are given: a recorder starved for 64 ms
            // lost 1 kHz samples (115 of 54 000 under load, tests/bags.rs).
            b = b.resource_limits(ResourceLimits {
                max_samples: KEEP_ALL_SAMPLES,
                max_instances: 1,
                max_samples_per_instance: KEEP_ALL_SAMPLES,
            });
        }
        b = if self.reliable {
            b.reliable(rustdds::Duration::from_millis(100))
        } else {
            b.best_effort()
        };
        if self.deadline_ns.is_some() {
            b = b.deadline(Deadline(ns(self.deadline_ns)));
        }
        if self.lifespan_ns.is_some() {
            b = b.lifespan(Lifespan {
                duration: ns(self.lifespan_ns),
            });
        }
        let lease_duration = ns(self.lease_ns);
        b = b.liveliness(if self.liveliness_manual {
            Liveliness::ManualByTopic { lease_duration }
        } else {
            Liveliness::Automatic { lease_duration }
        });
        b.build()
    }
}

/// A writer seen on the graph.
#[derive(Debug, Clone)]
pub struct DiscoveredWriter {
    /// ROS name, "/base_1/joint_states".
    pub topic: String,
    /// ROS type, "sensor_msgs/msg/JointState" (the DDS name if it does not
    /// follow the ROS mangling).
    pub type_name: String,
    pub qos: TopicQos,
    /// RIHS01 type hash from the writer's USER_DATA ("typehash=...;"), as
    /// ROS 2 Iron and later announce it; empty when not announced.
    pub type_hash: String,
    /// The writer's GUID (its ROS 2 GID: which node owns it).
    pub guid: [u8; 16],
}

/// "rt/base_1/cmd" -> "/base_1/cmd"; None for services, actions' internal
/// request/reply topics and DDS-only topics.
pub fn ros_topic_name(dds: &str) -> Option<String> {
    dds.strip_prefix("rt/").map(|rest| format!("/{rest}"))
}

/// "sensor_msgs::msg::dds_::JointState_" -> "sensor_msgs/msg/JointState".
pub fn ros_type_name(dds: &str) -> String {
    let parts: Vec<&str> = dds.split("::").collect();
    match parts.as_slice() {
        [pkg, kind, "dds_", name] if name.ends_with('_') => {
            format!("{pkg}/{kind}/{}", &name[..name.len() - 1])
        }
        _ => dds.to_string(),
    }
}

/// "sensor_msgs/msg/JointState" -> "sensor_msgs::msg::dds_::JointState_".
pub fn dds_type_name(ros: &str) -> String {
    let parts: Vec<&str> = ros.split('/').collect();
    match parts.as_slice() {
        [pkg, kind, name] => format!("{pkg}::{kind}::dds_::{name}_"),
        _ => ros.to_string(),
    }
}

fn type_hash(user_data: &[u8]) -> String {
    // The parameter's value as sent: an octet sequence, its length first.
    let text = String::from_utf8_lossy(user_data);
    text.split(';')
        .find_map(|kv| kv.find("typehash=").map(|at| &kv[at + "typehash=".len()..]))
        .map(|h| h.trim_end_matches('\0').trim())
        .unwrap_or("")
        .to_string()
}

/// Nanoseconds since the Unix epoch <-> RTPS timestamps (32.32 fixed point).
pub fn timestamp_ns(t: Timestamp) -> i64 {
    let ticks = t.to_ticks();
    let secs = (ticks >> 32) as i64;
    let frac = ticks & 0xFFFF_FFFF;
    secs * 1_000_000_000 + ((frac * 1_000_000_000) >> 32) as i64
}

pub fn timestamp_from_ns(ns: i64) -> Timestamp {
    let ns = ns.max(0) as u64;
    let secs = ns / 1_000_000_000;
    // Round up so that a value read back with `timestamp_ns` is the same ns.
    let frac = ((ns % 1_000_000_000) << 32).div_ceil(1_000_000_000);
    Timestamp::from_ticks((secs << 32) + frac)
}

pub struct RawSample {
    pub data: RawCdr,
    /// The writer's source timestamp, ns since the epoch.
    pub source_ns: Option<i64>,
    /// The writer's GUID and this sample's RTPS sequence number: a gap
    /// between two samples of one writer is a lost message.
    pub writer: [u8; 16],
    pub sequence: i64,
}

pub struct RawReader {
    reader: rustdds::no_key::DataReader<RawCdr, RawAdapter>,
}

impl RawReader {
    /// The next sample, if one has arrived. Never blocks.
    pub fn take(&mut self) -> Result<Option<RawSample>, RosError> {
        match self.reader.take_next_sample() {
            Ok(Some(sample)) => {
                let info = sample.sample_info();
                let source_ns = info.source_timestamp().map(timestamp_ns);
                let id = info.sample_identity();
                Ok(Some(RawSample {
                    source_ns,
                    writer: id.writer_guid.to_bytes(),
                    sequence: i64::from(id.sequence_number),
                    data: sample.into_value(),
                }))
            }
            Ok(None) => Ok(None),
            Err(e) => Err(RosError::Dds(format!("take: {e}"))),
        }
    }
}

pub struct RawWriter {
    writer: rustdds::no_key::DataWriter<RawCdr, RawAdapter>,
}

impl RawWriter {
    pub fn write(&self, data: RawCdr, source_ns: Option<i64>) -> Result<(), RosError> {
        self.writer
            .write(data, source_ns.map(timestamp_from_ns))
            .map_err(|e| RosError::Dds(format!("write: {e}")))
    }
}

/// A DDS participant for raw endpoints (the recorder and the player).
pub struct RawParticipant {
    participant: DomainParticipant,
    publisher: rustdds::Publisher,
    subscriber: rustdds::Subscriber,
}

impl RawParticipant {
    pub fn new(domain_id: u16, networks: Option<Vec<IpAddr>>) -> Result<Self, RosError> {
        let dds = |e: &dyn std::fmt::Display| RosError::Dds(e.to_string());
        let mut builder = DomainParticipantBuilder::new(domain_id);
        if let Some(nets) = networks {
            builder = builder.with_only_networks(nets);
        }
        let participant = builder.build().map_err(|e| dds(&e))?;
        let qos = QosPolicyBuilder::new().build();
        let publisher = participant.create_publisher(&qos).map_err(|e| dds(&e))?;
        let subscriber = participant.create_subscriber(&qos).map_err(|e| dds(&e))?;
        Ok(Self {
            participant,
            publisher,
            subscriber,
        })
    }

    /// The DDS participant (for ROS 2 services on it: `player`).
    pub(crate) fn dds(&self) -> DomainParticipant {
        self.participant.clone()
    }

    /// Whether some other participant has a writer on this DDS topic
    /// (`rr/NODE/SERVICEReply`: the node serves SERVICE).
    pub(crate) fn has_writer_on(&self, dds_topic: &str) -> bool {
        let own = self.participant.guid().prefix;
        self.participant.discovered_writers().iter().any(|w| {
            w.writer_proxy.remote_writer_guid.prefix != own
                && w.publication_topic_data.topic_name == dds_topic
        })
    }

    /// Every ROS topic writer discovered so far, except this participant's own.
    pub fn discovered_writers(&self) -> Vec<DiscoveredWriter> {
        let own = self.participant.guid().prefix;
        self.participant
            .discovered_writers()
            .into_iter()
            .filter(|w| w.writer_proxy.remote_writer_guid.prefix != own)
            .filter_map(|w| {
                let topic = ros_topic_name(&w.publication_topic_data.topic_name)?;
                Some(DiscoveredWriter {
                    topic,
                    type_name: ros_type_name(&w.publication_topic_data.type_name),
                    qos: TopicQos::from_dds(&w.publication_topic_data.qos()),
                    type_hash: type_hash(&w.user_data),
                    guid: w.writer_proxy.remote_writer_guid.to_bytes(),
                })
            })
            .collect()
    }

    fn topic(
        &self,
        topic: &str,
        type_name: &str,
        qos: &QosPolicies,
    ) -> Result<rustdds::Topic, RosError> {
        let dds_topic = format!("rt{topic}");
        self.participant
            .create_topic(dds_topic, dds_type_name(type_name), qos, TopicKind::NoKey)
            .map_err(|e| RosError::Dds(format!("topic {topic}: {e}")))
    }

    pub fn reader(
        &self,
        topic: &str,
        type_name: &str,
        qos: &TopicQos,
    ) -> Result<RawReader, RosError> {
        let policies = qos.to_dds(true);
        let t = self.topic(topic, type_name, &policies)?;
        self.reader_of(&t, policies, topic)
    }

    /// A reader of a DDS topic that is not a ROS topic (no "rt" prefix):
    /// `ros_discovery_info`.
    pub(crate) fn dds_reader(
        &self,
        dds_topic: &str,
        dds_type: &str,
        qos: &TopicQos,
    ) -> Result<RawReader, RosError> {
        let policies = qos.to_dds(true);
        let t = self
            .participant
            .create_topic(
                dds_topic.to_string(),
                dds_type.to_string(),
                &policies,
                TopicKind::NoKey,
            )
            .map_err(|e| RosError::Dds(format!("topic {dds_topic}: {e}")))?;
        self.reader_of(&t, policies, dds_topic)
    }

    fn reader_of(
        &self,
        t: &rustdds::Topic,
        policies: QosPolicies,
        topic: &str,
    ) -> Result<RawReader, RosError> {
        let reader = self
            .subscriber
            .create_datareader_no_key::<RawCdr, RawAdapter>(t, Some(policies))
            .map_err(|e| RosError::Dds(format!("reader {topic}: {e}")))?;
        Ok(RawReader { reader })
    }

    pub fn writer(
        &self,
        topic: &str,
        type_name: &str,
        qos: &TopicQos,
    ) -> Result<RawWriter, RosError> {
        let policies = qos.to_dds(false);
        let t = self.topic(topic, type_name, &policies)?;
        let writer = self
            .publisher
            .create_datawriter_no_key::<RawCdr, RawAdapter>(&t, Some(policies))
            .map_err(|e| RosError::Dds(format!("writer {topic}: {e}")))?;
        Ok(RawWriter { writer })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_map_between_ros_and_dds() {
        assert_eq!(
            ros_topic_name("rt/base_1/cmd").as_deref(),
            Some("/base_1/cmd")
        );
        assert_eq!(ros_topic_name("rq/master/get_parametersRequest"), None);
        assert_eq!(
            ros_type_name("sensor_msgs::msg::dds_::JointState_"),
            "sensor_msgs/msg/JointState"
        );
        assert_eq!(
            dds_type_name("sensor_msgs/msg/JointState"),
            "sensor_msgs::msg::dds_::JointState_"
        );
        assert_eq!(ros_type_name("SomeDdsType"), "SomeDdsType");
        assert_eq!(type_hash(b"typehash=RIHS01_ab12;"), "RIHS01_ab12");
        assert_eq!(type_hash(b"enclave=/;"), "");
        // As PID_USER_DATA arrives from rmw_fastrtps: an octet sequence,
        // its length first.
        let mut sent = 22u32.to_le_bytes().to_vec();
        sent.extend_from_slice(b"typehash=RIHS01_ab12;\0");
        assert_eq!(type_hash(&sent), "RIHS01_ab12");
    }

    #[test]
    fn timestamps_round_trip_to_the_nanosecond() {
        for ns in [0, 1, 999_999_999, 1_765_000_000_123_456_789] {
            assert_eq!(timestamp_ns(timestamp_from_ns(ns)), ns);
        }
    }

    #[test]
    fn qos_round_trips_through_dds_policies() {
        let q = TopicQos {
            reliable: false,
            transient_local: true,
            depth: Some(7),
            deadline_ns: Some(50_000_000),
            lifespan_ns: None,
            liveliness_manual: true,
            lease_ns: Some(2_000_000_000),
        };
        assert_eq!(TopicQos::from_dds(&q.to_dds(false)), q);
        assert_eq!(
            TopicQos::from_dds(&TopicQos::default().to_dds(false)),
            TopicQos::default()
        );
    }

    #[test]
    fn keep_all_readers_hold_more_than_rustdds_default_64_samples() {
        let reader = TopicQos::default().to_dds(true);
        assert_eq!(reader.history(), Some(History::KeepAll));
        assert_eq!(
            reader.resource_limits().map(|r| r.max_samples),
            Some(KEEP_ALL_SAMPLES)
        );
        // A keep-last writer keeps its depth and RustDDS's own limits.
        assert_eq!(TopicQos::default().to_dds(false).resource_limits(), None);
    }

    #[test]
    fn the_decoder_keeps_the_encapsulation_header() {
        let raw = RawDecoder
            .decode_bytes(&[1, 2, 3], RepresentationIdentifier::CDR_LE)
            .unwrap();
        assert_eq!(raw.0, vec![0, 1, 0, 0, 1, 2, 3]);
        assert_eq!(&RawAdapter::to_bytes(&raw).unwrap()[..], &[1, 2, 3]);
        assert!(RawAdapter::to_bytes(&RawCdr(vec![0, 0, 0, 0])).is_err());
        assert!(RawAdapter::to_bytes(&RawCdr(vec![0, 1])).is_err());
    }
}
