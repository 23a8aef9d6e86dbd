//! Reading bags, streamed: memory stays bounded by a few chunks whatever the
//! bag's size. A file with a summary is read through the mcap crate's
//! indexed reader (chunk by chunk, in log-time order, only the chunks that
//! hold the wanted topics); one without (a recorder that was killed) through
//! its linear reader, with bounded record lengths and CRC checks. Split
//! files are merged in log-time order.
//!
//! The linear reader is given the file's top-level records whole (chunks
//! too), so every error names the byte offset of the record where the file
//! breaks; each chunk is then decoded by a second linear reader of the
//! crate, and its messages count only once the whole chunk has decoded.

use std::collections::{BTreeMap, BTreeSet};
use std::fs::File;
use std::io::{Read, Seek, SeekFrom};
use std::path::{Path, PathBuf};
use std::sync::Arc;

use mcap::records::{Record, op};
use mcap::sans_io::indexed_reader::{
    IndexedReadEvent, IndexedReader, IndexedReaderOptions, ReadOrder,
};
use mcap::sans_io::linear_reader::{LinearReadEvent, LinearReader, LinearReaderOptions};
use mcap::sans_io::summary_reader::{SummaryReadEvent, SummaryReader, SummaryReaderOptions};
use taut_core::qos::TopicQos;

use crate::BagError;
use crate::metadata::{BagMetadata, METADATA_FILE, TopicInfo, parse_qos_profiles};

/// No record of a bag we read is larger than this (a chunk compressed or
/// not, a message): a larger length field is damage, not a reason to
/// allocate.
pub const RECORD_LIMIT: usize = 256 << 20;

const RECORD_HEADER: u64 = 9;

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

/// The channels a file defines, by id.
#[derive(Default)]
struct Channels {
    schemas: BTreeMap<u16, (String, String, String)>,
    by_id: BTreeMap<u16, Arc<Channel>>,
}

impl Channels {
    fn schema(&mut self, header: mcap::records::SchemaHeader, data: &[u8]) {
        let definition = String::from_utf8_lossy(data).into_owned();
        self.schemas
            .insert(header.id, (header.name, header.encoding, definition));
    }

    fn channel(&mut self, c: mcap::records::Channel) -> Result<(), String> {
        let (type_name, schema_encoding, definition) = match c.schema_id {
            0 => Default::default(),
            id => self.schemas.get(&id).cloned().ok_or(format!(
                "channel {} names schema {id}, which is not defined",
                c.topic
            ))?,
        };
        self.by_id.insert(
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
        Ok(())
    }

    fn message(
        &self,
        header: &mcap::records::MessageHeader,
        data: &[u8],
    ) -> Result<BagMessage, String> {
        let channel = self.by_id.get(&header.channel_id).ok_or(format!(
            "message on channel {}, which is not defined",
            header.channel_id
        ))?;
        Ok(BagMessage {
            channel: channel.clone(),
            sequence: header.sequence,
            log_time_ns: header.log_time as i64,
            publish_time_ns: header.publish_time as i64,
            data: data.to_vec(),
        })
    }
}

/// Which topics to read (all when None).
type Topics = Option<Arc<BTreeSet<String>>>;

fn wanted(topics: &Topics, topic: &str) -> bool {
    topics.as_ref().is_none_or(|t| t.contains(topic))
}

/// What a stream reads: some topics (all when None), and only messages
/// logged within [from, until] [ns since the epoch].
#[derive(Debug, Clone, Default)]
pub struct Selection {
    pub topics: Option<Vec<String>>,
    pub from_ns: Option<i64>,
    pub until_ns: Option<i64>,
}

impl Selection {
    fn in_window(&self, t: i64) -> bool {
        self.from_ns.is_none_or(|f| t >= f) && self.until_ns.is_none_or(|u| t <= u)
    }
}

fn mcap_error(e: mcap::McapError) -> String {
    match e {
        mcap::McapError::UnexpectedEof => {
            "truncated: the file ends inside a record (recording interrupted?): run `taut bag reindex`".into()
        }
        mcap::McapError::BadMagic => "not an mcap file (no MCAP magic)".into(),
        // What a killed writer leaves: the record it was writing, its
        // length not patched in yet (u64::MAX), or damage.
        mcap::McapError::RecordTooLarge { opcode, len } => format!(
            "record 0x{opcode:02x} claims {len} bytes (at most {RECORD_LIMIT}): unfinished or damaged (recording interrupted?): run `taut bag reindex`"
        ),
        mcap::McapError::ChunkTooLarge(len) => format!(
            "a chunk claims {len} bytes (at most {RECORD_LIMIT}): unfinished or damaged: run `taut bag reindex`"
        ),
        e => e.to_string(),
    }
}

/// A file read record by record from its start: where the summary is
/// missing (a killed recorder), for reindexing, and for files held in
/// memory.
pub struct LinearFile<R> {
    input: R,
    path: String,
    reader: LinearReader,
    channels: Channels,
    topics: Topics,
    /// Offset of the next top-level record.
    offset: u64,
    in_summary: bool,
    finished: bool,
    /// Bytes given to the reader so far.
    fed: u64,
    /// The `rosbag2` metadata record's `serialized_metadata`, if any.
    pub rosbag2_metadata: Option<String>,
    pub has_summary: bool,
    /// Where and why the file stopped being readable, once it did.
    pub damage: Option<(u64, String)>,
}

impl<R: Read> LinearFile<R> {
    pub fn new(input: R, path: &str) -> Self {
        Self::with_topics(input, path, None)
    }

    fn with_topics(input: R, path: &str, topics: Topics) -> Self {
        let options = LinearReaderOptions::default()
            .with_emit_chunks(true)
            .with_record_length_limit(RECORD_LIMIT);
        Self {
            input,
            path: path.to_string(),
            reader: LinearReader::new_with_options(options),
            channels: Channels::default(),
            topics,
            offset: mcap::MAGIC.len() as u64,
            in_summary: false,
            finished: false,
            fed: 0,
            rosbag2_metadata: None,
            has_summary: false,
            damage: None,
        }
    }

    /// Offset just after the last record read whole.
    pub fn good_until(&self) -> u64 {
        self.damage.as_ref().map_or(self.offset, |(at, _)| *at)
    }

    fn corrupt(&mut self, offset: u64, message: String) -> BagError {
        self.finished = true;
        self.damage = Some((offset, message.clone()));
        BagError::Corrupt {
            path: self.path.clone(),
            offset,
            message,
        }
    }

    /// The next messages: one chunk's, or one top-level message (None at
    /// the end of the file). A damaged record is an error naming its
    /// offset, and ends the file.
    pub fn next_batch(&mut self) -> Result<Option<Vec<BagMessage>>, BagError> {
        while !self.finished {
            let event = match self.reader.next_event() {
                None => {
                    self.finished = true;
                    return Ok(None);
                }
                Some(Err(e)) => {
                    let magic = mcap::MAGIC.len() as u64;
                    let no_magic = matches!(e, mcap::McapError::BadMagic) && self.offset == magic
                        || matches!(e, mcap::McapError::UnexpectedEof) && self.fed < magic;
                    let (at, message) = match e {
                        _ if no_magic => (0, "not an mcap file (no MCAP magic)".to_string()),
                        mcap::McapError::UnexpectedEof if !self.in_summary => (
                            self.offset,
                            "truncated: the file ends without a footer (recording interrupted?): run `taut bag reindex`"
                                .into(),
                        ),
                        e => (self.offset, mcap_error(e)),
                    };
                    return Err(self.corrupt(at, message));
                }
                Some(Ok(e)) => e,
            };
            match event {
                LinearReadEvent::ReadRequest(n) => {
                    let buf = self.reader.insert(n);
                    let read = match self.input.read(buf) {
                        Ok(k) => k,
                        Err(e) => {
                            let at = self.offset;
                            return Err(self.corrupt(at, format!("read: {e}")));
                        }
                    };
                    self.fed += read as u64;
                    self.reader.notify_read(read);
                }
                LinearReadEvent::Record { data, opcode } => {
                    let at = self.offset;
                    let next = at + RECORD_HEADER + data.len() as u64;
                    let taken = take_record(
                        opcode,
                        data,
                        &mut self.channels,
                        &self.topics,
                        self.in_summary,
                        &mut self.rosbag2_metadata,
                    );
                    match taken {
                        Err(e) => {
                            return Err(self.corrupt(at, e));
                        }
                        Ok(batch) => {
                            self.offset = next;
                            match opcode {
                                op::DATA_END => {
                                    self.in_summary = true;
                                    self.has_summary = true;
                                }
                                op::FOOTER => self.in_summary = true,
                                _ => {}
                            }
                            if let Some(batch) = batch {
                                return Ok(Some(batch));
                            }
                        }
                    }
                }
            }
        }
        Ok(None)
    }
}

/// Takes one top-level record; Some(messages) for a message or a chunk.
fn take_record(
    opcode: u8,
    data: &[u8],
    channels: &mut Channels,
    topics: &Topics,
    in_summary: bool,
    rosbag2: &mut Option<String>,
) -> Result<Option<Vec<BagMessage>>, String> {
    if opcode == op::CHUNK {
        return chunk_messages(data, channels, topics).map(Some);
    }
    let record = mcap::parse_record(opcode, data)
        .map_err(|e| format!("record 0x{opcode:02x} does not parse: {e}"))?;
    // Schemas and channels repeat in the summary: the data section's are
    // the ones messages refer to.
    if in_summary {
        return Ok(None);
    }
    match record {
        Record::Schema { header, data } => channels.schema(header, &data),
        Record::Channel(c) => channels.channel(c)?,
        Record::Message { header, data } => {
            let m = channels.message(&header, &data)?;
            return Ok(Some(if wanted(topics, &m.channel.topic) {
                vec![m]
            } else {
                Vec::new()
            }));
        }
        Record::Metadata(m) if m.name == "rosbag2" => {
            *rosbag2 = m.metadata.get("serialized_metadata").cloned();
        }
        _ => {}
    }
    Ok(None)
}

/// Decodes a whole chunk record (its body in `data`) with the mcap crate's
/// linear reader: decompression, bounded lengths and the CRC; the chunk's
/// schemas and channels are taken, its wanted messages returned in
/// log-time order (stable).
fn chunk_messages(
    data: &[u8],
    channels: &mut Channels,
    topics: &Topics,
) -> Result<Vec<BagMessage>, String> {
    let options = LinearReaderOptions::default()
        .with_skip_start_magic(true)
        .with_skip_end_magic(true)
        .with_validate_chunk_crcs(true)
        .with_record_length_limit(RECORD_LIMIT);
    let mut reader = LinearReader::new_with_options(options);
    let mut header = [0u8; 9];
    header[0] = op::CHUNK;
    header[1..].copy_from_slice(&(data.len() as u64).to_le_bytes());
    let mut input = std::io::Cursor::new(&header[..]).chain(data);
    let mut messages = Vec::new();
    while let Some(event) = reader.next_event() {
        match event.map_err(|e| format!("chunk: {}", mcap_error(e)))? {
            LinearReadEvent::ReadRequest(n) => {
                let k = input
                    .read(reader.insert(n))
                    .map_err(|e| format!("chunk: {e}"))?;
                reader.notify_read(k);
            }
            LinearReadEvent::Record { data, opcode } => {
                let record = mcap::parse_record(opcode, data)
                    .map_err(|e| format!("chunk: record 0x{opcode:02x}: {e}"))?;
                match record {
                    Record::Schema { header, data } => channels.schema(header, &data),
                    Record::Channel(c) => channels.channel(c).map_err(|e| format!("chunk: {e}"))?,
                    Record::Message { header, data } => {
                        let m = channels
                            .message(&header, &data)
                            .map_err(|e| format!("chunk: {e}"))?;
                        if wanted(topics, &m.channel.topic) {
                            messages.push(m);
                        }
                    }
                    _ => {}
                }
            }
        }
    }
    messages.sort_by_key(|m| m.log_time_ns);
    Ok(messages)
}

/// What a scan of a file held in memory found (tests, small files).
pub struct Scan {
    pub channels: BTreeMap<u16, Arc<Channel>>,
    pub messages: Vec<BagMessage>,
    pub rosbag2_metadata: Option<String>,
    /// Where and why a lenient scan stopped before the end of the file.
    pub stopped: Option<(u64, String)>,
    /// Offset just after the last record that was read whole.
    pub good_until: u64,
    pub has_summary: bool,
}

/// Scans a whole mcap file held in memory. `lenient`: stop at the first
/// damage and return what came before; otherwise damage is an error
/// naming its offset.
pub fn scan(bytes: &[u8], path: &str, lenient: bool) -> Result<Scan, BagError> {
    let mut file = LinearFile::new(bytes, path);
    let mut messages = Vec::new();
    loop {
        match file.next_batch() {
            Ok(Some(batch)) => messages.extend(batch),
            Ok(None) => break,
            Err(e) if lenient && file.good_until() >= mcap::MAGIC.len() as u64 => {
                let _ = e;
                break;
            }
            Err(e) => return Err(e),
        }
    }
    Ok(Scan {
        channels: file.channels.by_id.clone(),
        messages,
        rosbag2_metadata: file.rosbag2_metadata.clone(),
        good_until: file.good_until(),
        stopped: file.damage.clone(),
        has_summary: file.has_summary,
    })
}

/// Drives a summary reader over a file: None where the file has no
/// summary (or no footer: a killed recorder).
fn read_summary(file: &mut File, size: u64) -> Option<mcap::Summary> {
    let options = SummaryReaderOptions::default()
        .with_file_size(size)
        .with_record_length_limit(RECORD_LIMIT);
    // A file that does not start as mcap is not one, whatever its end says
    // (the linear reader then names offset 0).
    let mut magic = [0u8; 8];
    file.seek(SeekFrom::Start(0)).ok()?;
    file.read_exact(&mut magic).ok()?;
    if magic != *mcap::MAGIC {
        return None;
    }
    let mut reader = SummaryReader::new_with_options(options);
    while let Some(event) = reader.next_event() {
        match event.ok()? {
            SummaryReadEvent::ReadRequest(n) => {
                let k = file.read(reader.insert(n)).ok()?;
                reader.notify_read(k);
            }
            SummaryReadEvent::SeekRequest(to) => {
                reader.notify_seeked(file.seek(to).ok()?);
            }
        }
    }
    reader.finish()
}

/// Schemas, channels and statistics only, through the summary offsets the
/// footer points at (what `bag info` needs: the chunk indexes, most of a
/// long bag's summary, are not read). None where the file has no summary
/// offsets or they do not parse (the caller falls back to the whole
/// summary).
fn read_info_summary(
    file: &mut File,
    size: u64,
) -> Option<(BTreeMap<u16, Arc<Channel>>, mcap::records::Statistics)> {
    // Footer record (opcode, length, 20 bytes) and the closing magic.
    const TAIL: u64 = 1 + 8 + 20 + 8;
    if size < TAIL + mcap::MAGIC.len() as u64 {
        return None;
    }
    let read_at = |file: &mut File, at: u64, len: u64| -> Option<Vec<u8>> {
        if len > RECORD_LIMIT as u64 || at.checked_add(len)? > size {
            return None;
        }
        let mut buf = vec![0; len as usize];
        file.seek(SeekFrom::Start(at)).ok()?;
        file.read_exact(&mut buf).ok()?;
        Some(buf)
    };
    // A file that does not start as mcap is not one, whatever its end says.
    if read_at(file, 0, mcap::MAGIC.len() as u64)? != mcap::MAGIC {
        return None;
    }
    let tail = read_at(file, size - TAIL, TAIL)?;
    if tail[0] != op::FOOTER || &tail[29..] != mcap::MAGIC {
        return None;
    }
    let Ok(Record::Footer(footer)) = mcap::parse_record(op::FOOTER, &tail[9..29]) else {
        return None;
    };
    if footer.summary_offset_start == 0 || footer.summary_offset_start >= size - TAIL {
        return None;
    }
    let offsets = read_at(
        file,
        footer.summary_offset_start,
        size - TAIL - footer.summary_offset_start,
    )?;
    let mut groups = BTreeMap::new();
    for record in records_in(&offsets)? {
        if let Record::SummaryOffset(o) = record {
            groups.insert(o.group_opcode, (o.group_start, o.group_length));
        }
    }
    let mut channels = Channels::default();
    let mut stats = None;
    for group in [op::SCHEMA, op::CHANNEL, op::STATISTICS] {
        let Some(&(start, len)) = groups.get(&group) else {
            continue;
        };
        let bytes = read_at(file, start, len)?;
        for record in records_in(&bytes)? {
            match record {
                Record::Schema { header, data } => channels.schema(header, &data),
                Record::Channel(c) => channels.channel(c).ok()?,
                Record::Statistics(s) => stats = Some(s),
                _ => {}
            }
        }
    }
    Some((channels.by_id, stats?))
}

/// Parses each record of `bytes` (a group of the summary) with the mcap
/// crate's linear reader; None if one is cut or does not parse.
fn records_in(bytes: &[u8]) -> Option<Vec<Record<'static>>> {
    let options = LinearReaderOptions::default()
        .with_skip_start_magic(true)
        .with_skip_end_magic(true)
        .with_record_length_limit(RECORD_LIMIT);
    let mut reader = LinearReader::new_with_options(options);
    let mut input = bytes;
    let mut out = Vec::new();
    while let Some(event) = reader.next_event() {
        match event.ok()? {
            LinearReadEvent::ReadRequest(n) => {
                let k = input.read(reader.insert(n)).ok()?;
                reader.notify_read(k);
            }
            LinearReadEvent::Record { data, opcode } => {
                out.push(mcap::parse_record(opcode, data).ok()?.into_owned());
            }
        }
    }
    Some(out)
}

fn channels_of(summary: &mcap::Summary) -> BTreeMap<u16, Arc<Channel>> {
    summary
        .channels
        .iter()
        .map(|(id, c)| {
            let (type_name, schema_encoding, definition) =
                c.schema.as_ref().map_or_else(Default::default, |s| {
                    (
                        s.name.clone(),
                        s.encoding.clone(),
                        String::from_utf8_lossy(&s.data).into_owned(),
                    )
                });
            (
                *id,
                Arc::new(Channel {
                    id: *id,
                    topic: c.topic.clone(),
                    type_name,
                    message_encoding: c.message_encoding.clone(),
                    schema_encoding,
                    definition,
                    metadata: c.metadata.clone(),
                }),
            )
        })
        .collect()
}

/// A file read through its summary's chunk indexes.
struct IndexedFile {
    file: File,
    path: String,
    reader: IndexedReader,
    channels: BTreeMap<u16, Arc<Channel>>,
    buf: Vec<u8>,
    /// The chunk data last read, for errors.
    chunk_at: u64,
    finished: bool,
}

impl IndexedFile {
    fn next_message(&mut self) -> Result<Option<BagMessage>, BagError> {
        let corrupt = |path: &str, offset: u64, message: String| BagError::Corrupt {
            path: path.to_string(),
            offset,
            message,
        };
        while !self.finished {
            let Some(event) = self.reader.next_event() else {
                self.finished = true;
                return Ok(None);
            };
            match event {
                Err(e) => {
                    self.finished = true;
                    return Err(corrupt(&self.path, self.chunk_at, mcap_error(e)));
                }
                Ok(IndexedReadEvent::ReadChunkRequest { offset, length }) => {
                    self.chunk_at = offset;
                    self.buf.resize(length, 0);
                    let read = self
                        .file
                        .seek(SeekFrom::Start(offset))
                        .and_then(|_| self.file.read_exact(&mut self.buf));
                    if let Err(e) = read {
                        self.finished = true;
                        return Err(corrupt(&self.path, offset, format!("chunk: {e}")));
                    }
                    if let Err(e) = self.reader.insert_chunk_record_data(offset, &self.buf) {
                        self.finished = true;
                        return Err(corrupt(
                            &self.path,
                            offset,
                            format!("chunk: {}", mcap_error(e)),
                        ));
                    }
                }
                Ok(IndexedReadEvent::Message { header, data }) => {
                    let Some(channel) = self.channels.get(&header.channel_id) else {
                        self.finished = true;
                        return Err(corrupt(
                            &self.path,
                            self.chunk_at,
                            format!(
                                "message on channel {}, which is not defined",
                                header.channel_id
                            ),
                        ));
                    };
                    return Ok(Some(BagMessage {
                        channel: channel.clone(),
                        sequence: header.sequence,
                        log_time_ns: header.log_time as i64,
                        publish_time_ns: header.publish_time as i64,
                        data: data.to_vec(),
                    }));
                }
            }
        }
        Ok(None)
    }
}

enum FileSource {
    /// None of the wanted topics is in the file.
    Empty,
    Indexed(Box<IndexedFile>),
    Linear {
        file: Box<LinearFile<std::io::BufReader<File>>>,
        pending: std::collections::VecDeque<BagMessage>,
    },
}

impl FileSource {
    fn open(path: &Path, topics: &Topics, selection: &Selection) -> Result<Self, BagError> {
        if let (Some(f), Some(u)) = (selection.from_ns, selection.until_ns)
            && f > u
        {
            return Ok(Self::Empty);
        }
        let name = path.display().to_string();
        let mut file = File::open(path).map_err(|e| BagError::io(path, e))?;
        let size = file.metadata().map_err(|e| BagError::io(path, e))?.len();
        let summary = read_summary(&mut file, size).filter(|s| {
            !s.chunk_indexes.is_empty() || s.stats.as_ref().is_some_and(|s| s.message_count == 0)
        });
        if let Some(mut summary) = summary {
            if let Some(t) = topics
                && !summary.channels.values().any(|c| t.contains(&c.topic))
            {
                // The reader takes "no channel" as every channel.
                return Ok(Self::Empty);
            }
            let mut options = IndexedReaderOptions::new()
                .with_order(ReadOrder::LogTime)
                .with_record_length_limit(RECORD_LIMIT);
            if let Some(t) = topics {
                options = options.include_topics(t.iter().cloned());
            }
            // Chunks outside the window are not read.
            if let Some(f) = selection.from_ns {
                options = options.starting_at(f.max(0) as u64);
            }
            if let Some(u) = selection.until_ns {
                options = options.ending_at(u.max(0) as u64);
            }
            let reader = IndexedReader::new_with_options(&summary, options).map_err(|e| {
                BagError::Corrupt {
                    path: name.clone(),
                    offset: 0,
                    message: format!("summary: {}", mcap_error(e)),
                }
            })?;
            // The reader keeps its own copy of the chunk indexes.
            summary.chunk_indexes = Vec::new();
            return Ok(Self::Indexed(Box::new(IndexedFile {
                file,
                channels: channels_of(&summary),
                path: name,
                reader,
                buf: Vec::new(),
                chunk_at: 0,
                finished: false,
            })));
        }
        file.seek(SeekFrom::Start(0))
            .map_err(|e| BagError::io(path, e))?;
        Ok(Self::Linear {
            file: Box::new(LinearFile::with_topics(
                std::io::BufReader::with_capacity(1 << 16, file),
                &name,
                topics.clone(),
            )),
            pending: Default::default(),
        })
    }

    fn next_message(&mut self) -> Result<Option<BagMessage>, BagError> {
        match self {
            Self::Empty => Ok(None),
            Self::Indexed(f) => f.next_message(),
            Self::Linear { file, pending } => loop {
                if let Some(m) = pending.pop_front() {
                    return Ok(Some(m));
                }
                match file.next_batch()? {
                    Some(batch) => pending.extend(batch),
                    None => return Ok(None),
                }
            },
        }
    }
}

/// A bag's messages in log-time order across its files (equal stamps keep
/// the files' order), read as they are needed.
pub struct MessageStream {
    files: Vec<FileSource>,
    heads: Vec<Option<BagMessage>>,
    /// Files whose end was reached.
    done: Vec<bool>,
    failed: bool,
    /// The window (the indexed reader skips chunks outside it; the linear
    /// one reads them, and their messages are dropped here).
    selection: Selection,
}

impl Iterator for MessageStream {
    type Item = Result<BagMessage, BagError>;

    fn next(&mut self) -> Option<Self::Item> {
        if self.failed {
            return None;
        }
        for k in 0..self.files.len() {
            while self.heads[k].is_none() && !self.done[k] {
                match self.files[k].next_message() {
                    Ok(Some(m)) if self.selection.in_window(m.log_time_ns) => {
                        self.heads[k] = Some(m);
                    }
                    Ok(Some(_)) => {}
                    Ok(None) => self.done[k] = true,
                    Err(e) => {
                        self.failed = true;
                        return Some(Err(e));
                    }
                }
            }
        }
        let k = (0..self.heads.len())
            .filter(|&k| self.heads[k].is_some())
            .min_by_key(|&k| self.heads[k].as_ref().map(|m| m.log_time_ns))?;
        self.heads[k].take().map(Ok)
    }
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

    /// Every message, streamed in log-time order.
    pub fn stream(&self) -> Result<MessageStream, BagError> {
        self.stream_selected(&Selection::default())
    }

    /// The messages of these topics only, streamed in log-time order
    /// (chunks without them are not read).
    pub fn stream_topics<S: AsRef<str>>(&self, topics: &[S]) -> Result<MessageStream, BagError> {
        self.stream_selected(&Selection {
            topics: Some(topics.iter().map(|t| t.as_ref().to_string()).collect()),
            ..Selection::default()
        })
    }

    /// The messages `selection` names, streamed in log-time order.
    pub fn stream_selected(&self, selection: &Selection) -> Result<MessageStream, BagError> {
        let topics = selection
            .topics
            .as_ref()
            .map(|t| Arc::new(t.iter().cloned().collect()));
        let files = self
            .files
            .iter()
            .map(|f| FileSource::open(f, &topics, selection))
            .collect::<Result<Vec<_>, _>>()?;
        let n = files.len();
        Ok(MessageStream {
            files,
            heads: vec![None; n],
            done: vec![false; n],
            failed: false,
            selection: selection.clone(),
        })
    }

    /// Every message in memory, in log-time order: for small bags (tests).
    pub fn messages(&self) -> Result<Vec<BagMessage>, BagError> {
        self.stream()?.collect()
    }

    /// Topics with counts and QoS: from metadata.yaml, or from the file's
    /// summary (its statistics), or, without one, by reading it through.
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
        let mut file = File::open(&self.path).map_err(|e| BagError::io(&self.path, e))?;
        let size = file
            .metadata()
            .map_err(|e| BagError::io(&self.path, e))?
            .len();
        let topic = |c: &Channel, count: u64| TopicInfo {
            name: c.topic.clone(),
            type_name: c.type_name.clone(),
            serialization_format: c.message_encoding.clone(),
            qos: c.qos(),
            type_hash: c.type_hash(),
            message_count: count,
        };
        let found = read_info_summary(&mut file, size).or_else(|| {
            read_summary(&mut file, size)
                .and_then(|s| s.stats.clone().map(|st| (channels_of(&s), st)))
        });
        if let Some((channels, stats)) = found {
            let n = stats.message_count;
            return Ok(BagSummary {
                topics: channels
                    .values()
                    .map(|c| {
                        let count = stats.channel_message_counts.get(&c.id).copied();
                        topic(c, count.unwrap_or(0))
                    })
                    .collect(),
                start_ns: if n == 0 {
                    0
                } else {
                    stats.message_start_time as i64
                },
                duration_ns: if n == 0 {
                    0
                } else {
                    (stats.message_end_time - stats.message_start_time) as i64
                },
                message_count: n,
                files: vec![self.path.display().to_string()],
                size_bytes: size,
            });
        }
        // No summary: count through the file (streamed).
        let mut counts: BTreeMap<u16, (Arc<Channel>, u64)> = BTreeMap::new();
        let (mut start, mut end, mut n) = (i64::MAX, i64::MIN, 0u64);
        for m in self.stream()? {
            let m = m?;
            counts
                .entry(m.channel.id)
                .or_insert((m.channel.clone(), 0))
                .1 += 1;
            start = start.min(m.log_time_ns);
            end = end.max(m.log_time_ns);
            n += 1;
        }
        Ok(BagSummary {
            topics: counts.values().map(|(c, k)| topic(c, *k)).collect(),
            start_ns: if n == 0 { 0 } else { start },
            duration_ns: if n == 0 { 0 } else { end - start },
            message_count: n,
            files: vec![self.path.display().to_string()],
            size_bytes: size,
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
