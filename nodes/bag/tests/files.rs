//! The bag files without DDS: write -> read round trips, splits, damage
//! (truncation, corruption) and recovery by reindex.

use std::path::{Path, PathBuf};

use taut_bag::read::scan;
use taut_bag::reindex::reindex;
use taut_bag::{Bag, BagError, BagWriter, Compression, TopicSpec, WriterOptions};
use taut_core::qos::TopicQos;
use taut_msgs::{JointState, RosMessage};

fn temp(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("taut-bag-test-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

/// Deterministic payloads of varying size with a valid CDR header.
fn payload(i: usize) -> Vec<u8> {
    let mut v = vec![0x00, 0x01, 0x00, 0x00];
    v.extend((0..(8 + (i * 37) % 300)).map(|k| ((i * 31 + k * 7) % 251) as u8));
    v
}

fn topics(w: &mut BagWriter) -> [usize; 2] {
    let a = w.add_topic(TopicSpec {
        name: "/base_1/winch/joint_states".into(),
        type_name: JointState::ros_name(),
        qos: vec![TopicQos {
            reliable: false,
            ..TopicQos::default()
        }],
        type_hash: String::new(),
        definition: Some(JointState::definition()),
    });
    let b = w.add_topic(TopicSpec {
        name: "/unknown".into(),
        type_name: "vendor_msgs/msg/Thing".into(),
        qos: vec![
            TopicQos::default(),
            TopicQos {
                transient_local: true,
                ..TopicQos::default()
            },
        ],
        type_hash: "RIHS01_1234".into(),
        definition: None,
    });
    [a, b]
}

const T0: i64 = 1_765_000_000_000_000_000;

fn write_bag(dir: &Path, n: usize, opts: WriterOptions) -> taut_bag::BagMetadata {
    let mut w = BagWriter::create(dir, opts).unwrap();
    let ids = topics(&mut w);
    for i in 0..n {
        let t = T0 + i as i64 * 1_000_000;
        w.write(ids[i % 2], t, t - 5_000, &payload(i)).unwrap();
    }
    w.finish().unwrap()
}

#[test]
fn every_message_reads_back_with_its_topic_bytes_and_times() {
    for compression in [Compression::Zstd, Compression::Lz4, Compression::None] {
        let root = temp(&format!("roundtrip-{compression:?}"));
        let dir = root.join("run");
        let meta = write_bag(
            &dir,
            3000,
            WriterOptions {
                compression,
                chunk_size: 64 * 1024,
                ..WriterOptions::default()
            },
        );
        assert_eq!(meta.message_count, 3000);
        assert_eq!(meta.files.len(), 1);
        assert_eq!(meta.files[0].path, "run_0.mcap");
        assert_eq!(meta.duration_ns, 2999 * 1_000_000);
        let bag = Bag::open(&dir).unwrap();
        let msgs = bag.messages().unwrap();
        assert_eq!(msgs.len(), 3000);
        for (i, m) in msgs.iter().enumerate() {
            assert_eq!(m.data, payload(i), "message {i}");
            assert_eq!(m.log_time_ns, T0 + i as i64 * 1_000_000);
            assert_eq!(m.publish_time_ns, m.log_time_ns - 5_000);
            let topic = if i % 2 == 0 {
                "/base_1/winch/joint_states"
            } else {
                "/unknown"
            };
            assert_eq!(m.channel.topic, topic);
        }
        // Schemas, encodings and QoS as recorded.
        let js = &msgs[0].channel;
        assert_eq!(js.type_name, "sensor_msgs/msg/JointState");
        assert_eq!(
            (js.schema_encoding.as_str(), js.message_encoding.as_str()),
            ("ros2msg", "cdr")
        );
        assert_eq!(js.definition, JointState::definition());
        assert!(!js.qos()[0].reliable);
        let unknown = &msgs[1].channel;
        assert_eq!(unknown.schema_encoding, "");
        assert_eq!(unknown.qos().len(), 2);
        assert!(unknown.qos()[1].transient_local);
        assert_eq!(unknown.type_hash(), "RIHS01_1234");
        // metadata.yaml and the bare file agree.
        let from_dir = bag.summary().unwrap();
        let from_file = Bag::open(dir.join("run_0.mcap"))
            .unwrap()
            .summary()
            .unwrap();
        assert_eq!(from_dir.topics, from_file.topics);
        assert_eq!(from_dir.message_count, from_file.message_count);
        // The rosbag2 record in the file holds the bag's metadata.
        let bytes = std::fs::read(dir.join("run_0.mcap")).unwrap();
        let s = scan(&bytes, "run_0.mcap", false).unwrap();
        assert!(s.has_summary);
        let record = s.rosbag2_metadata.expect("rosbag2 metadata record");
        assert!(
            record.starts_with("version: 9\n") && record.contains("message_count: 3000"),
            "{record}"
        );
        let _ = std::fs::remove_dir_all(&root);
    }
}

#[test]
fn size_and_duration_limits_split_the_bag() {
    let root = temp("split");
    let dir = root.join("sized");
    let meta = write_bag(
        &dir,
        4000,
        WriterOptions {
            compression: Compression::None,
            chunk_size: 16 * 1024,
            max_bag_size: Some(100 * 1024),
            ..WriterOptions::default()
        },
    );
    assert!(meta.files.len() >= 3, "{} files", meta.files.len());
    assert_eq!(
        meta.files.iter().map(|f| f.message_count).sum::<u64>(),
        4000
    );
    for (k, f) in meta.files.iter().enumerate() {
        assert_eq!(f.path, format!("sized_{k}.mcap"));
    }
    let msgs = Bag::open(&dir).unwrap().messages().unwrap();
    assert!(msgs.iter().enumerate().all(|(i, m)| m.data == payload(i)));

    let dir = root.join("timed");
    let meta = write_bag(
        &dir,
        1000,
        WriterOptions {
            max_bag_duration_ns: Some(250_000_000),
            ..WriterOptions::default()
        },
    );
    assert_eq!(meta.files.len(), 4);
    assert!(
        meta.files
            .iter()
            .all(|f| f.duration_ns < 250_000_000 && f.message_count == 250)
    );
    let _ = std::fs::remove_dir_all(&root);
}

#[test]
fn a_bag_is_never_overwritten() {
    let root = temp("exists");
    let e = BagWriter::create(&root, WriterOptions::default())
        .err()
        .unwrap()
        .to_string();
    assert!(e.contains("already exists"), "{e}");
    let _ = std::fs::remove_dir_all(&root);
}

#[test]
fn truncation_and_corruption_name_the_offset_and_never_panic() {
    let root = temp("damage");
    let dir = root.join("bag");
    write_bag(
        &dir,
        2000,
        WriterOptions {
            chunk_size: 8 * 1024,
            ..WriterOptions::default()
        },
    );
    let bytes = std::fs::read(dir.join("bag_0.mcap")).unwrap();
    let total = scan(&bytes, "f", false).unwrap().messages.len();
    let mut last = 0;
    for cut in (0..bytes.len()).step_by(53) {
        let part = &bytes[..cut];
        match scan(part, "f.mcap", false) {
            Err(BagError::Corrupt {
                path,
                offset,
                message,
            }) => {
                assert_eq!(path, "f.mcap");
                assert!(offset as usize <= cut, "offset {offset} past the cut {cut}");
                assert!(!message.is_empty());
            }
            other => panic!(
                "cut at {cut}: expected a Corrupt error, got {:?}",
                other.map(|s| s.messages.len())
            ),
        }
        // What a lenient scan keeps is a prefix of the messages, growing
        // with the cut, chunk by chunk.
        if cut >= 8 {
            let s = scan(part, "f.mcap", true).unwrap();
            let n = s.messages.len();
            assert!(
                n >= last && n <= total,
                "cut {cut}: {n} messages after {last}"
            );
            assert!(
                s.messages
                    .iter()
                    .enumerate()
                    .all(|(i, m)| m.data == payload(i))
            );
            last = n;
        }
    }
    assert!(
        last > total / 2,
        "the chunks before the summary are all readable ({last} of {total})"
    );
    let e = scan(b"not an mcap file", "x.mcap", false)
        .err()
        .unwrap()
        .to_string();
    assert!(e.contains("x.mcap: offset 0") && e.contains("magic"), "{e}");
    // Flipped bytes: an error or (in padding / unchecked fields) a clean read,
    // never a panic.
    let mut corrupt_errors = 0;
    for at in (8..bytes.len()).step_by(211) {
        let mut bad = bytes.clone();
        bad[at] ^= 0x5a;
        if let Err(e) = scan(&bad, "f.mcap", false) {
            assert!(e.to_string().contains("offset"), "{e}");
            corrupt_errors += 1;
        }
    }
    assert!(corrupt_errors > 0);
    let _ = std::fs::remove_dir_all(&root);
}

#[test]
fn reindex_recovers_everything_before_the_last_flush() {
    let root = temp("reindex");
    let dir = root.join("killed");
    let mut w = BagWriter::create(&dir, WriterOptions::default()).unwrap();
    let ids = topics(&mut w);
    for i in 0..700 {
        w.write(ids[i % 2], T0 + i as i64, T0 + i as i64, &payload(i))
            .unwrap();
        if i == 299 || i == 599 {
            w.flush().unwrap();
        }
    }
    // A kill -9 now leaves the file as it is on disk: no summary, no
    // metadata.yaml, the last 100 messages still in the writer's memory.
    let on_disk = std::fs::read(dir.join("killed_0.mcap")).unwrap();
    drop(w);
    std::fs::remove_dir_all(&dir).unwrap();
    std::fs::create_dir_all(&dir).unwrap();
    std::fs::write(dir.join("killed_0.mcap"), &on_disk).unwrap();
    let e = Bag::open(&dir).err().unwrap().to_string();
    assert!(e.contains("metadata.yaml") && e.contains("reindex"), "{e}");
    let e = Bag::open(dir.join("killed_0.mcap"))
        .unwrap()
        .messages()
        .err()
        .unwrap()
        .to_string();
    assert!(e.contains("offset") && e.contains("reindex"), "{e}");

    let (meta, reports) = reindex(&dir, WriterOptions::default()).unwrap();
    assert_eq!(meta.message_count, 600);
    assert_eq!(reports.len(), 1);
    assert_eq!(reports[0].messages, 600);
    assert!(reports[0].damage.is_some());
    let msgs = Bag::open(&dir).unwrap().messages().unwrap();
    assert_eq!(msgs.len(), 600);
    assert!(
        msgs.iter()
            .enumerate()
            .all(|(i, m)| m.data == payload(i) && m.log_time_ns == T0 + i as i64)
    );
    assert_eq!(msgs[0].channel.definition, JointState::definition());
    // Reindexing an intact bag changes nothing.
    let (again, reports) = reindex(&dir, WriterOptions::default()).unwrap();
    assert_eq!(again.message_count, 600);
    assert!(reports[0].damage.is_none());
    let _ = std::fs::remove_dir_all(&root);
}

#[test]
fn storage_presets_trade_speed_for_size_and_read_back() {
    use taut_bag::write::StoragePreset;
    let root = temp("presets");
    let mut sizes = Vec::new();
    for preset in [StoragePreset::ZstdFast, StoragePreset::ZstdSmall] {
        let dir = root.join(format!("{preset:?}"));
        let opts = WriterOptions::default().with_preset(preset);
        let meta = write_bag(&dir, 20_000, opts);
        let msgs = Bag::open(&dir).unwrap().messages().unwrap();
        assert_eq!(msgs.len() as u64, meta.message_count);
        assert!(msgs.iter().enumerate().all(|(i, m)| m.data == payload(i)));
        sizes.push(
            std::fs::metadata(dir.join(&meta.files[0].path))
                .unwrap()
                .len(),
        );
    }
    assert!(
        sizes[1] < sizes[0],
        "zstd_small {} vs zstd_fast {}",
        sizes[1],
        sizes[0]
    );
    assert_eq!(
        "zstd_small".parse::<StoragePreset>(),
        Ok(StoragePreset::ZstdSmall)
    );
    assert!("fastwrite".parse::<StoragePreset>().is_err());
    let _ = std::fs::remove_dir_all(&root);
}

/// Bag files need no DDS: the crate without its `dds` feature (record,
/// play) depends on no DDS implementation, as `cargo tree` resolves it.
#[test]
fn reading_and_writing_bag_files_links_no_dds() {
    let tree = |features: &[&str]| {
        let out = std::process::Command::new(env!("CARGO"))
            .args([
                "tree",
                "-p",
                "taut_bag",
                "-e",
                "normal",
                "--prefix",
                "none",
                "--offline",
            ])
            .args(features)
            .current_dir(env!("CARGO_MANIFEST_DIR"))
            .output()
            .unwrap();
        assert!(
            out.status.success(),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
        String::from_utf8(out.stdout).unwrap()
    };
    let files = tree(&[]);
    assert!(files.contains("mcap v"), "{files}");
    for dds in ["rustdds", "ros2-client", "taut_ros"] {
        assert!(!files.contains(&format!("{dds} v")), "{dds} in:\n{files}");
    }
    // The DDS adapters do bring it.
    assert!(tree(&["-F", "dds"]).contains("rustdds v"));
}
