//! taut_bag: rosbag2 bags in mcap storage.
//!
//! Files (no DDS): `write` (the rosbag2 layout: a directory with
//! metadata.yaml and DIR_0.mcap, ...), `read` (streamed reads in bounded
//! memory through the mcap crate's indexed and linear readers; a truncated
//! or corrupt file is named at the offset where it breaks), `reindex`
//! (rebuilds a bag cut by kill -9),
//! `metadata`, `import` (CSV logs to bags). DDS adapters, with the feature
//! `dds`: `record`, `play`.

pub mod cdr;
pub mod import;
pub mod metadata;
#[cfg(feature = "dds")]
pub mod play;
pub mod read;
#[cfg(feature = "dds")]
pub mod record;
pub mod reindex;
pub mod write;

pub use metadata::{BagMetadata, FileInfo, TopicInfo};
pub use read::{Bag, BagMessage, Channel};
pub use write::{BagWriter, Compression, TopicSpec, WriterOptions};

#[derive(Debug, thiserror::Error)]
pub enum BagError {
    #[error(transparent)]
    Params(#[from] taut_core::ParamsError),
    #[error("{path}: {message}")]
    Io { path: String, message: String },
    /// A file that does not parse: where, and what is wrong there.
    #[error("{path}: offset {offset}: {message}")]
    Corrupt {
        path: String,
        offset: u64,
        message: String,
    },
    #[error("{0}")]
    Usage(String),
    #[error("mcap: {0}")]
    Mcap(String),
    #[cfg(feature = "dds")]
    #[error(transparent)]
    Ros(#[from] taut_ros::RosError),
}

impl BagError {
    pub fn io(path: impl AsRef<std::path::Path>, e: impl std::fmt::Display) -> Self {
        Self::Io {
            path: path.as_ref().display().to_string(),
            message: e.to_string(),
        }
    }
}

impl From<mcap::McapError> for BagError {
    fn from(e: mcap::McapError) -> Self {
        Self::Mcap(e.to_string())
    }
}

/// Nanoseconds since the Unix epoch, from the system clock.
pub fn now_ns() -> i64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map(|d| d.as_nanos() as i64)
        .unwrap_or(0)
}
