//! `taut bag reindex DIR`: rebuilds a bag whose recorder died (kill -9,
//! power loss). Every file is scanned up to its first damage; what was read
//! whole (every complete chunk) is written again with chunk indexes and a
//! summary, and metadata.yaml is rebuilt from the files themselves.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use crate::BagError;
use crate::metadata::BagMetadata;
use crate::read::LinearFile;
use crate::write::{BagWriter, TopicSpec, WriterOptions, write_metadata_file};

/// What reindexing found in one file.
#[derive(Debug, Clone)]
pub struct FileReport {
    pub path: PathBuf,
    pub messages: u64,
    /// Where the file was cut, and why; None for an intact file.
    pub damage: Option<(u64, String)>,
}

/// The bag's mcap files in split order (`NAME_0.mcap`, `NAME_1.mcap`, ...).
fn mcap_files(dir: &Path) -> Result<Vec<PathBuf>, BagError> {
    let mut files: Vec<(u64, PathBuf)> = Vec::new();
    for entry in std::fs::read_dir(dir).map_err(|e| BagError::io(dir, e))? {
        let path = entry.map_err(|e| BagError::io(dir, e))?.path();
        if path.extension().is_some_and(|e| e == "mcap") {
            let stem = path
                .file_stem()
                .map(|s| s.to_string_lossy().into_owned())
                .unwrap_or_default();
            let index = stem
                .rsplit('_')
                .next()
                .and_then(|n| n.parse().ok())
                .unwrap_or(u64::MAX);
            files.push((index, path));
        }
    }
    files.sort();
    Ok(files.into_iter().map(|(_, p)| p).collect())
}

pub fn reindex(
    dir: &Path,
    opts: WriterOptions,
) -> Result<(BagMetadata, Vec<FileReport>), BagError> {
    if !dir.is_dir() {
        return Err(BagError::io(dir, "not a bag directory"));
    }
    let inputs = mcap_files(dir)?;
    if inputs.is_empty() {
        return Err(BagError::io(dir, "has no .mcap file to reindex"));
    }
    let stem = dir
        .file_name()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_else(|| "bag".into());
    let work = dir.join(format!(".reindex-{}", std::process::id()));
    let staged = work.join(&stem);
    let _ = std::fs::remove_dir_all(&work);
    std::fs::create_dir_all(&work).map_err(|e| BagError::io(&work, e))?;
    let mut writer = BagWriter::create(&staged, opts)?;
    let mut topic_ids: BTreeMap<(String, String), usize> = BTreeMap::new();
    let mut reports = Vec::new();
    for input in &inputs {
        // Streamed from the start of the file up to its first damage.
        let file = std::fs::File::open(input).map_err(|e| BagError::io(input, e))?;
        let mut found = LinearFile::new(
            std::io::BufReader::with_capacity(1 << 16, file),
            &input.display().to_string(),
        );
        let mut messages = 0u64;
        loop {
            let batch = match found.next_batch() {
                Ok(Some(batch)) => batch,
                Ok(None) => break,
                // Not an mcap file at all: nothing to keep.
                Err(e) if found.good_until() == 0 => return Err(e),
                Err(_) => break,
            };
            for m in &batch {
                let c = &m.channel;
                let key = (c.topic.clone(), c.type_name.clone());
                let id = match topic_ids.get(&key) {
                    Some(id) => *id,
                    None => {
                        let id = writer.add_topic(TopicSpec {
                            name: c.topic.clone(),
                            type_name: c.type_name.clone(),
                            qos: c.qos(),
                            type_hash: c.type_hash(),
                            definition: (!c.definition.is_empty()).then(|| c.definition.clone()),
                        });
                        topic_ids.insert(key, id);
                        id
                    }
                };
                writer.write(id, m.log_time_ns, m.publish_time_ns, &m.data)?;
            }
            messages += batch.len() as u64;
        }
        writer.split()?;
        reports.push(FileReport {
            path: input.clone(),
            messages,
            damage: found.damage.clone(),
        });
    }
    let metadata = writer.metadata();
    // Swap the rebuilt files in only now that all of them are written.
    for input in &inputs {
        std::fs::remove_file(input).map_err(|e| BagError::io(input, e))?;
    }
    for f in &metadata.files {
        let from = staged.join(&f.path);
        let to = dir.join(&f.path);
        std::fs::rename(&from, &to).map_err(|e| BagError::io(&to, e))?;
    }
    write_metadata_file(dir, &metadata)?;
    let _ = std::fs::remove_dir_all(&work);
    Ok((metadata, reports))
}
