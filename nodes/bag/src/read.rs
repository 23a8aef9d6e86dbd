//! Reading bags. The top level of an mcap file is scanned here, record by
//! record, so that every error names the byte offset where the file breaks
//! (the mcap crate parses each record's body and decompresses chunks). A
//! chunk's messages count only once the whole chunk has decoded.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::Arc;

use mcap::records::Record;
use taut_ros::raw::TopicQos;

use crate::BagError;
use crate::metadata::{BagMetadata, METADATA_FILE, TopicInfo, parse_qos_profiles};

#[derive(Debug, Clone, PartialEq)]
pub struct Channel {
    pub id: u16,
    pub topic: String,
    /// The schema's name: the ROS type, "sensor_msgs/msg/JointState".
    pub type_name: String,
    pub message_encoding: String,
    pub schema_encoding: String,
    pub definition: String,
    pub metadata: BTreeMap<String, String>,
}

impl Channel {
    pub fn qos(&self) -> Vec<TopicQos> {
        self.metadata
            .get("offered_qos_profiles")
            .and_then(|t| parse_qos_profiles(t, &self.topic).ok())
            .unwrap_or_default()
    }

    pub fn type_hash(&self) -> String {
        self.metadata
            .get("topic_type_hash")
            .cloned()
            .unwrap_or_default()
    }
}

#[derive(Debug, Clone)]
pub struct BagMessage {
    pub channel: Arc<Channel>,
    pub sequence: u32,
    pub log_time_ns: i64,
    pub publish_time_ns: i64,
    /// Encapsulation header + CDR, as recorded.
    pub data: Vec<u8>,
}

/// What a scan of one file found.
pub struct Scan {
    pub channels: BTreeMap<u16, Arc<Channel>>,
    pub messages: Vec<BagMessage>,
    /// The `rosbag2` metadata record's `serialized_metadata`, if any.
    pub rosbag2_metadata: Option<String>,
    /// Where and why a lenient scan stopped before the end of the file.
    pub stopped: Option<(u64, String)>,
    /// Offset just after the last record that was read whole.
    pub good_until: u64,
    pub has_summary: bool,
}

#[derive(Default)]
struct State {
    schemas: BTreeMap<u16, (String, String, String)>,
    channels: BTreeMap<u16, Arc<Channel>>,
    messages: Vec<BagMessage>,
    rosbag2_metadata: Option<String>,
}

impl State {
    /// Takes one record (top-level or from a chunk); Err = what is wrong.
    fn take(&mut self, record: Record<'_>) -> Result<(), String> {
        match record {
            Record::Schema { header, data } => {
                let definition = String::from_utf8_lossy(&data).into_owned();
                self.schemas
                    .insert(header.id, (header.name, header.encoding, definition));
            }
            Record::Channel(c) => {
                let (type_name, schema_encoding, definition) = match c.schema_id {
                    0 => Default::default(),
                    id => self.schemas.get(&id).cloned().ok_or(format!(
                        "channel {} names schema {id}, which is not defined",
                        c.topic
                    ))?,
                };
                self.channels.insert(
                    c.id,
                    Arc::new(Channel {
                        id: c.id,
                        topic: c.topic,
                        type_name,
                        message_encoding: c.message_encoding,
                        schema_encoding,
                        definition,
                        metadata: c.metadata,
                    }),
                );
            }
            Record::Message { header, data } => {
                let channel = self
                    .channels
                    .get(&header.channel_id)
                    .ok_or(format!(
                        "message on channel {}, which is not defined",
                        header.channel_id
                    ))?
                    .clone();
                self.messages.push(BagMessage {
                    channel,
                    sequence: header.sequence,
                    log_time_ns: header.log_time as i64,
                    publish_time_ns: header.publish_time as i64,
                    data: data.into_owned(),
                });
            }
            Record::Metadata(m) if m.name == "rosbag2" => {
                self.rosbag2_metadata = m.metadata.get("serialized_metadata").cloned();
            }
            _ => {}
        }
        Ok(())
    }
}

const RECORD_HEADER: usize = 9;

/// No chunk of a bag we can read is larger than this uncompressed; a
/// larger size field is damage, not a reason to allocate.
const MAX_CHUNK: u64 = 1 << 31;

/// Decompresses a chunk (checking its size and CRC) and parses its
/// records, each bounded by what is left of the chunk. The mcap crate's
/// chunk reader trusts the length fields and allocates what they say.
fn chunk_records(
    header: &mcap::records::ChunkHeader,
    data: &[u8],
) -> Result<Vec<Record<'static>>, String> {
    if header.uncompressed_size > MAX_CHUNK {
        return Err(format!(
            "claims {} bytes uncompressed",
            header.uncompressed_size
        ));
    }
    let size = header.uncompressed_size as usize;
    let content: Vec<u8> = match header.compression.as_str() {
        "" => data.to_vec(),
        "zstd" => zstd::bulk::decompress(data, size).map_err(|e| format!("zstd: {e}"))?,
        "lz4" => {
            use std::io::Read;
            let mut out = Vec::with_capacity(size);
            lz4::Decoder::new(data)
                .map_err(|e| format!("lz4: {e}"))?
                .take(size as u64 + 1)
                .read_to_end(&mut out)
                .map_err(|e| format!("lz4: {e}"))?;
            out
        }
        other => return Err(format!("unsupported compression `{other}`")),
    };
    if content.len() != size {
        return Err(format!(
            "{} bytes uncompressed, the header says {size}",
            content.len()
        ));
    }
    if header.uncompressed_crc != 0 && crc32fast::hash(&content) != header.uncompressed_crc {
        return Err("CRC mismatch".into());
    }
    let mut records = Vec::new();
    let mut at = 0;
    while at < content.len() {
        if content.len() - at < RECORD_HEADER {
            return Err(format!("record header cut at byte {at} of the chunk"));
        }
        let op = content[at];
        let len = u64::from_le_bytes(content[at + 1..at + 9].try_into().expect("8 bytes"));
        let body_start = at + RECORD_HEADER;
        if len > (content.len() - body_start) as u64 {
            return Err(format!(
                "record at byte {at} of the chunk is longer than the chunk"
            ));
        }
        let body = &content[body_start..body_start + len as usize];
        let record = mcap::read::parse_record(op, body)
            .map_err(|e| format!("record at byte {at} of the chunk: {e}"))?;
        records.push(record.into_owned());
        at = body_start + len as usize;
    }
    Ok(records)
}

/// Scans a whole mcap file held in memory. `lenient`: stop at the first
/// damage and return what came before (reindex); otherwise damage is an
/// error naming its offset.
pub fn scan(bytes: &[u8], path: &str, lenient: bool) -> Result<Scan, BagError> {
    let corrupt = |offset: usize, message: String| BagError::Corrupt {
        path: path.to_string(),
        offset: offset as u64,
        message,
    };
    if bytes.len() < mcap::MAGIC.len() || &bytes[..mcap::MAGIC.len()] != mcap::MAGIC {
        return Err(corrupt(0, "not an mcap file (no MCAP magic)".into()));
    }
    let mut state = State::default();
    let mut offset = mcap::MAGIC.len();
    let mut stopped = None;
    let mut has_summary = false;
    let mut in_summary = false;
    loop {
        if offset == bytes.len() {
            stopped = Some((
                offset as u64,
                "file ends without a footer (recording interrupted?): run `taut bag reindex`"
                    .into(),
            ));
            break;
        }
        if bytes.len() - offset < RECORD_HEADER {
            stopped = Some((
                offset as u64,
                format!(
                    "truncated record header ({} of 9 bytes): run `taut bag reindex`",
                    bytes.len() - offset
                ),
            ));
            break;
        }
        let op = bytes[offset];
        let len = u64::from_le_bytes(bytes[offset + 1..offset + 9].try_into().expect("8 bytes"));
        let body_start = offset + RECORD_HEADER;
        let available = (bytes.len() - body_start) as u64;
        if len > available {
            stopped = Some((
                offset as u64,
                format!(
                    "truncated record (opcode 0x{op:02x}: {len} bytes, {available} in the file): run `taut bag reindex`"
                ),
            ));
            break;
        }
        let body = &bytes[body_start..body_start + len as usize];
        let record = match mcap::read::parse_record(op, body) {
            Ok(r) => r,
            Err(e) => {
                stopped = Some((
                    offset as u64,
                    format!("record 0x{op:02x} does not parse: {e}"),
                ));
                break;
            }
        };
        let next = body_start + len as usize;
        match record {
            Record::Footer(_) => {
                if next + mcap::MAGIC.len() > bytes.len()
                    || &bytes[next..next + mcap::MAGIC.len()] != mcap::MAGIC
                {
                    stopped = Some((next as u64, "no closing MCAP magic after the footer".into()));
                }
                offset = next;
                break;
            }
            Record::DataEnd(_) => {
                in_summary = true;
                has_summary = true;
            }
            Record::Chunk { header, data } => {
                // Decode the whole chunk before taking any of its records.
                let records = chunk_records(&header, &data);
                let mut failure = records.as_ref().err().cloned();
                if let Ok(records) = records {
                    let before = state.messages.len();
                    for r in records {
                        if let Err(e) = state.take(r) {
                            state.messages.truncate(before);
                            failure = Some(e);
                            break;
                        }
                    }
                }
                if let Some(e) = failure {
                    stopped = Some((offset as u64, format!("chunk: {e}")));
                    break;
                }
            }
            other => {
                // Schemas and channels repeat in the summary: the data
                // section's are the ones messages refer to.
                if (!in_summary || matches!(other, Record::Metadata(_)))
                    && let Err(e) = state.take(other)
                {
                    stopped = Some((offset as u64, e));
                    break;
                }
            }
        }
        offset = next;
    }
    if let (false, Some((at, why))) = (lenient, &stopped) {
        return Err(corrupt(*at as usize, why.clone()));
    }
    Ok(Scan {
        channels: state.channels,
        messages: state.messages,
        rosbag2_metadata: state.rosbag2_metadata,
        good_until: stopped.as_ref().map_or(offset as u64, |(at, _)| *at),
        stopped,
        has_summary,
    })
}

pub fn read_file(path: &Path) -> Result<Vec<u8>, BagError> {
    std::fs::read(path).map_err(|e| BagError::io(path, e))
}

/// A bag: a rosbag2 directory (metadata.yaml + files) or a bare .mcap.
pub struct Bag {
    pub path: PathBuf,
    pub files: Vec<PathBuf>,
    /// From metadata.yaml; None for a bare .mcap file.
    pub metadata: Option<BagMetadata>,
}

impl Bag {
    pub fn open(path: impl AsRef<Path>) -> Result<Self, BagError> {
        let path = path.as_ref().to_path_buf();
        if path.is_dir() {
            let meta_path = path.join(METADATA_FILE);
            let text = std::fs::read_to_string(&meta_path).map_err(|e| {
                BagError::io(
                    &meta_path,
                    format!(
                        "{e} (a recording that was killed? `taut bag reindex {}` rebuilds it)",
                        path.display()
                    ),
                )
            })?;
            let metadata = BagMetadata::parse(&text, &meta_path.display().to_string())?;
            if metadata.storage_identifier != "mcap" {
                return Err(BagError::Usage(format!(
                    "{}: storage `{}`: only mcap bags are supported",
                    meta_path.display(),
                    metadata.storage_identifier
                )));
            }
            let files = metadata.files.iter().map(|f| path.join(&f.path)).collect();
            Ok(Self {
                path,
                files,
                metadata: Some(metadata),
            })
        } else if path.is_file() {
            Ok(Self {
                files: vec![path.clone()],
                path,
                metadata: None,
            })
        } else {
            Err(BagError::io(
                &path,
                "no such bag (a directory with metadata.yaml, or an .mcap file)",
            ))
        }
    }

    /// Every message of every file, in log-time order (stable: equal stamps
    /// keep the file's order).
    pub fn messages(&self) -> Result<Vec<BagMessage>, BagError> {
        let mut all = Vec::new();
        for f in &self.files {
            let bytes = read_file(f)?;
            let scan = scan(&bytes, &f.display().to_string(), false)?;
            all.extend(scan.messages);
        }
        all.sort_by_key(|m| m.log_time_ns);
        Ok(all)
    }

    /// Topics with counts and QoS: from metadata.yaml, or from the file.
    pub fn summary(&self) -> Result<BagSummary, BagError> {
        if let Some(m) = &self.metadata {
            let size = self
                .files
                .iter()
                .map(|f| std::fs::metadata(f).map(|m| m.len()).unwrap_or(0))
                .sum();
            return Ok(BagSummary {
                topics: m.topics.clone(),
                start_ns: m.start_ns,
                duration_ns: m.duration_ns,
                message_count: m.message_count,
                files: m.files.iter().map(|f| f.path.clone()).collect(),
                size_bytes: size,
            });
        }
        let bytes = read_file(&self.path)?;
        let scan = scan(&bytes, &self.path.display().to_string(), false)?;
        let mut topics: Vec<TopicInfo> = Vec::new();
        let mut index: BTreeMap<u16, usize> = BTreeMap::new();
        for c in scan.channels.values() {
            index.insert(c.id, topics.len());
            topics.push(TopicInfo {
                name: c.topic.clone(),
                type_name: c.type_name.clone(),
                serialization_format: c.message_encoding.clone(),
                qos: c.qos(),
                type_hash: c.type_hash(),
                message_count: 0,
            });
        }
        let (mut start, mut end) = (i64::MAX, i64::MIN);
        for m in &scan.messages {
            topics[index[&m.channel.id]].message_count += 1;
            start = start.min(m.log_time_ns);
            end = end.max(m.log_time_ns);
        }
        let n = scan.messages.len() as u64;
        Ok(BagSummary {
            topics,
            start_ns: if n == 0 { 0 } else { start },
            duration_ns: if n == 0 { 0 } else { end - start },
            message_count: n,
            files: vec![self.path.display().to_string()],
            size_bytes: bytes.len() as u64,
        })
    }
}

#[derive(Debug, Clone)]
pub struct BagSummary {
    pub topics: Vec<TopicInfo>,
    pub start_ns: i64,
    pub duration_ns: i64,
    pub message_count: u64,
    pub files: Vec<String>,
    pub size_bytes: u64,
}
