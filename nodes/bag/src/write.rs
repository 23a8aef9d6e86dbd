//! The bag writer: rosbag2's directory layout over the mcap crate's writer.
//!
//! `DIR/metadata.yaml` plus `DIR/DIR_0.mcap`, `DIR_1.mcap`, ... when a size
//! or duration limit splits the bag. Each mcap file has profile `ros2`, one
//! `ros2msg` schema per type (the full definition with its dependencies),
//! one `cdr` channel per topic with `offered_qos_profiles` and
//! `topic_type_hash`, chunk indexes, a summary and the `rosbag2` metadata
//! record. `flush` ends the current chunk and syncs it to disk, so a killed
//! recorder loses at most what came after the last flush.

use std::collections::BTreeMap;
use std::fs::File;
use std::io::{BufWriter, Seek, SeekFrom, Write};
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};

use mcap::records::MessageHeader;
use taut_core::qos::TopicQos;

use crate::BagError;
use crate::metadata::{
    BagMetadata, FileInfo, METADATA_FILE, ROS_DISTRO, TopicInfo, qos_profiles_yaml,
};

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Compression {
    Zstd,
    Lz4,
    None,
}

impl std::str::FromStr for Compression {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "zstd" => Ok(Self::Zstd),
            "lz4" => Ok(Self::Lz4),
            "none" => Ok(Self::None),
            _ => Err(format!("compression `{s}`: expected zstd, lz4 or none")),
        }
    }
}

#[derive(Debug, Clone)]
pub struct WriterOptions {
    pub compression: Compression,
    /// Uncompressed bytes per chunk (rosbag2's mcap default: 768 KiB).
    pub chunk_size: u64,
    /// Split to a new file once the current one reaches this many bytes.
    pub max_bag_size: Option<u64>,
    /// Split once the current file spans this long (ns of log time).
    pub max_bag_duration_ns: Option<i64>,
    /// The zstd level (None: the mcap crate's default, 3).
    pub compression_level: Option<u32>,
}

/// `--storage-preset-profile`, as rosbag2's mcap storage names them.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum StoragePreset {
    /// zstd at level 1 (zstd's fastest non-negative level), 768 KiB
    /// chunks: for a Jetson whose cores run the nodes.
    ZstdFast,
    /// zstd at level 19 (its strongest without the long-window modes),
    /// 4 MiB chunks: the smallest files, for a recorder with CPU to spare.
    ZstdSmall,
}

impl std::str::FromStr for StoragePreset {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "zstd_fast" => Ok(Self::ZstdFast),
            "zstd_small" => Ok(Self::ZstdSmall),
            _ => Err(format!(
                "storage preset `{s}`: expected zstd_fast or zstd_small"
            )),
        }
    }
}

impl WriterOptions {
    pub fn with_preset(self, preset: StoragePreset) -> Self {
        match preset {
            StoragePreset::ZstdFast => Self {
                compression: Compression::Zstd,
                compression_level: Some(1),
                chunk_size: 768 * 1024,
                ..self
            },
            StoragePreset::ZstdSmall => Self {
                compression: Compression::Zstd,
                compression_level: Some(19),
                chunk_size: 4 * 1024 * 1024,
                ..self
            },
        }
    }
}

impl Default for WriterOptions {
    fn default() -> Self {
        Self {
            compression: Compression::Zstd,
            chunk_size: 768 * 1024,
            max_bag_size: None,
            max_bag_duration_ns: None,
            compression_level: None,
        }
    }
}

/// What the bag records about a topic.
#[derive(Debug, Clone, PartialEq)]
pub struct TopicSpec {
    pub name: String,
    pub type_name: String,
    pub qos: Vec<TopicQos>,
    pub type_hash: String,
    /// The `ros2msg` definition; None for types the writer has none for
    /// (they are recorded with an empty schema).
    pub definition: Option<String>,
}

impl TopicSpec {
    /// A topic as a bag's metadata lists it, with taut's definition of its
    /// type (none for a type taut does not know).
    pub fn of(t: &TopicInfo) -> Self {
        Self {
            name: t.name.clone(),
            type_name: t.type_name.clone(),
            qos: t.qos.clone(),
            type_hash: t.type_hash.clone(),
            definition: taut_msgs::definition_of(&t.type_name),
        }
    }
}

/// Counts the bytes that reach the file (for --max-bag-size).
struct Counted {
    inner: BufWriter<File>,
    end: Arc<AtomicU64>,
}

impl Write for Counted {
    fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
        let n = self.inner.write(buf)?;
        self.end.fetch_add(n as u64, Ordering::Relaxed);
        Ok(n)
    }
    fn flush(&mut self) -> std::io::Result<()> {
        self.inner.flush()
    }
}

impl Seek for Counted {
    fn seek(&mut self, pos: SeekFrom) -> std::io::Result<u64> {
        // The mcap writer seeks only to patch headers it already wrote.
        self.inner.seek(pos)
    }
}

struct OpenFile {
    writer: mcap::Writer<Counted>,
    /// For fsync: the same file as the writer's.
    sync: File,
    path: PathBuf,
    rel: String,
    bytes: Arc<AtomicU64>,
    start_ns: Option<i64>,
    end_ns: i64,
    count: u64,
    /// Channel id of each topic in this file (schemas and channels are added
    /// on a topic's first message in the file).
    channels: Vec<Option<u16>>,
}

struct Topic {
    spec: TopicSpec,
    count: u64,
    sequence: u32,
}

pub struct BagWriter {
    dir: PathBuf,
    stem: String,
    opts: WriterOptions,
    topics: Vec<Topic>,
    file: Option<OpenFile>,
    files: Vec<FileInfo>,
    start_ns: Option<i64>,
    end_ns: i64,
    /// Bytes of closed files.
    closed_bytes: u64,
}

pub type TopicId = usize;

impl BagWriter {
    /// Creates `dir` (which must not exist: a bag is never overwritten).
    pub fn create(dir: impl AsRef<Path>, opts: WriterOptions) -> Result<Self, BagError> {
        let dir = dir.as_ref().to_path_buf();
        if dir.exists() {
            return Err(BagError::io(
                &dir,
                "already exists: choose another output directory",
            ));
        }
        std::fs::create_dir_all(&dir).map_err(|e| BagError::io(&dir, e))?;
        let stem = dir
            .file_name()
            .map(|s| s.to_string_lossy().into_owned())
            .filter(|s| !s.is_empty())
            .unwrap_or_else(|| "bag".into());
        Ok(Self {
            dir,
            stem,
            opts,
            topics: Vec::new(),
            file: None,
            files: Vec::new(),
            start_ns: None,
            end_ns: 0,
            closed_bytes: 0,
        })
    }

    pub fn dir(&self) -> &Path {
        &self.dir
    }

    /// Declares a topic; messages are then written with the returned id.
    pub fn add_topic(&mut self, spec: TopicSpec) -> TopicId {
        self.topics.push(Topic {
            spec,
            count: 0,
            sequence: 0,
        });
        if let Some(f) = &mut self.file {
            f.channels.push(None);
        }
        self.topics.len() - 1
    }

    pub fn message_count(&self) -> u64 {
        self.topics.iter().map(|t| t.count).sum()
    }

    /// Bytes on disk so far (closed files and what the open one has flushed).
    pub fn bytes(&self) -> u64 {
        self.closed_bytes
            + self
                .file
                .as_ref()
                .map_or(0, |f| f.bytes.load(Ordering::Relaxed))
    }

    pub fn topic_count(&self) -> usize {
        self.topics.len()
    }

    /// Writes one serialized message (encapsulation header + CDR).
    pub fn write(
        &mut self,
        topic: TopicId,
        log_time_ns: i64,
        publish_time_ns: i64,
        data: &[u8],
    ) -> Result<(), BagError> {
        if topic >= self.topics.len() {
            return Err(BagError::Usage(format!("topic id {topic} was never added")));
        }
        if self.must_split(log_time_ns) {
            self.close_file()?;
        }
        if self.file.is_none() {
            self.open_file()?;
        }
        let channel = self.channel(topic)?;
        let t = &mut self.topics[topic];
        t.sequence = t.sequence.wrapping_add(1);
        t.count += 1;
        let header = MessageHeader {
            channel_id: channel,
            sequence: t.sequence,
            log_time: log_time_ns.max(0) as u64,
            publish_time: publish_time_ns.max(0) as u64,
        };
        let f = self.file.as_mut().expect("opened above");
        f.writer.write_to_known_channel(&header, data)?;
        f.start_ns = Some(f.start_ns.map_or(log_time_ns, |s| s.min(log_time_ns)));
        f.end_ns = f.end_ns.max(log_time_ns);
        f.count += 1;
        self.start_ns = Some(self.start_ns.map_or(log_time_ns, |s| s.min(log_time_ns)));
        self.end_ns = self.end_ns.max(log_time_ns);
        Ok(())
    }

    fn must_split(&self, log_time_ns: i64) -> bool {
        let Some(f) = &self.file else { return false };
        if f.count == 0 {
            return false;
        }
        let too_big = self
            .opts
            .max_bag_size
            .is_some_and(|max| f.bytes.load(Ordering::Relaxed) >= max);
        let too_long = match (self.opts.max_bag_duration_ns, f.start_ns) {
            (Some(max), Some(start)) => log_time_ns - start >= max,
            _ => false,
        };
        too_big || too_long
    }

    fn open_file(&mut self) -> Result<(), BagError> {
        let rel = format!("{}_{}.mcap", self.stem, self.files.len());
        let path = self.dir.join(&rel);
        let file = File::create(&path).map_err(|e| BagError::io(&path, e))?;
        let sync = file.try_clone().map_err(|e| BagError::io(&path, e))?;
        let bytes = Arc::new(AtomicU64::new(0));
        let counted = Counted {
            inner: BufWriter::with_capacity(1 << 20, file),
            end: bytes.clone(),
        };
        let compression = match self.opts.compression {
            Compression::Zstd => Some(mcap::Compression::Zstd),
            Compression::Lz4 => Some(mcap::Compression::Lz4),
            Compression::None => None,
        };
        let mut options = mcap::WriteOptions::new();
        if let Some(level) = self.opts.compression_level {
            options = options.compression_level(level);
        }
        let writer = options
            .profile("ros2")
            .library(concat!("taut ", env!("CARGO_PKG_VERSION")))
            .compression(compression)
            // Compress in this thread: the recorder shares a Jetson's cores
            // with the nodes, and the benchmark figure is for one core.
            .compression_threads(0)
            .chunk_size(Some(self.opts.chunk_size))
            .create(counted)?;
        self.file = Some(OpenFile {
            writer,
            sync,
            path,
            rel,
            bytes,
            start_ns: None,
            end_ns: 0,
            count: 0,
            channels: vec![None; self.topics.len()],
        });
        Ok(())
    }

    fn channel(&mut self, topic: TopicId) -> Result<u16, BagError> {
        let f = self.file.as_mut().expect("file is open");
        if let Some(id) = f.channels[topic] {
            return Ok(id);
        }
        let spec = &self.topics[topic].spec;
        // A type without a definition gets the empty encoding (what readers
        // take as "no schema") rather than an invalid ros2msg text.
        let (encoding, definition) = match &spec.definition {
            Some(d) => ("ros2msg", d.as_str()),
            None => ("", ""),
        };
        let schema = f
            .writer
            .add_schema(&spec.type_name, encoding, definition.as_bytes())?;
        let metadata = BTreeMap::from([
            (
                "offered_qos_profiles".to_string(),
                qos_profiles_yaml(&spec.qos, ""),
            ),
            ("topic_type_hash".to_string(), spec.type_hash.clone()),
        ]);
        let id = f.writer.add_channel(schema, &spec.name, "cdr", &metadata)?;
        f.channels[topic] = Some(id);
        Ok(id)
    }

    /// Closes the current file: the next message starts `DIR_{n+1}.mcap`.
    pub fn split(&mut self) -> Result<(), BagError> {
        self.close_file()
    }

    /// Ends the current chunk and syncs the file: everything written so far
    /// survives a kill or a power loss (`taut bag reindex` recovers it).
    pub fn flush(&mut self) -> Result<(), BagError> {
        if let Some(f) = &mut self.file {
            f.writer.flush()?;
            f.sync.sync_data().map_err(|e| BagError::io(&f.path, e))?;
        }
        Ok(())
    }

    fn close_file(&mut self) -> Result<(), BagError> {
        let Some(mut f) = self.file.take() else {
            return Ok(());
        };
        let start = f.start_ns.unwrap_or(0);
        self.files.push(FileInfo {
            path: f.rel.clone(),
            start_ns: start,
            duration_ns: f.end_ns - start,
            message_count: f.count,
        });
        let record = mcap::records::Metadata {
            name: "rosbag2".into(),
            metadata: BTreeMap::from([
                (
                    "serialized_metadata".to_string(),
                    self.metadata().to_record_yaml(),
                ),
                ("ROS_DISTRO".to_string(), ROS_DISTRO.to_string()),
            ]),
        };
        f.writer.write_metadata(&record)?;
        f.writer.finish()?;
        let mut inner = f.writer.into_inner();
        inner.flush().map_err(|e| BagError::io(&f.path, e))?;
        f.sync.sync_all().map_err(|e| BagError::io(&f.path, e))?;
        self.closed_bytes += f.bytes.load(Ordering::Relaxed);
        Ok(())
    }

    /// The metadata of what is written so far (files closed so far).
    pub fn metadata(&self) -> BagMetadata {
        let start = self.start_ns.unwrap_or(0);
        BagMetadata {
            version: 9,
            storage_identifier: "mcap".into(),
            start_ns: start,
            duration_ns: self.end_ns - start,
            message_count: self.message_count(),
            topics: self
                .topics
                .iter()
                .map(|t| TopicInfo {
                    name: t.spec.name.clone(),
                    type_name: t.spec.type_name.clone(),
                    serialization_format: "cdr".into(),
                    qos: t.spec.qos.clone(),
                    type_hash: t.spec.type_hash.clone(),
                    message_count: t.count,
                })
                .collect(),
            files: self.files.clone(),
            ros_distro: ROS_DISTRO.into(),
        }
    }

    /// Closes the last file and writes metadata.yaml.
    pub fn finish(mut self) -> Result<BagMetadata, BagError> {
        if self.file.is_none() && self.files.is_empty() {
            // An empty bag is still a valid bag: one file without messages.
            self.open_file()?;
        }
        self.close_file()?;
        let metadata = self.metadata();
        write_metadata_file(&self.dir, &metadata)?;
        Ok(metadata)
    }
}

/// Writes DIR/metadata.yaml through a temporary file, so that a crash never
/// leaves half a metadata file.
pub fn write_metadata_file(dir: &Path, metadata: &BagMetadata) -> Result<(), BagError> {
    let path = dir.join(METADATA_FILE);
    let tmp = dir.join(".metadata.yaml.tmp");
    std::fs::write(&tmp, metadata.to_yaml()).map_err(|e| BagError::io(&tmp, e))?;
    std::fs::rename(&tmp, &path).map_err(|e| BagError::io(&path, e))
}
