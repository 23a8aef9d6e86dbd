//! A bag larger than 1 GB is read in bounded memory: the real IRMA 4U log
//! (../shared/data) with a 5 Hz camera's 1 MiB frames between its samples,
//! as a lab's calibration run with a camera on would record it. `taut bag
//! info` (on the directory and on the bare .mcap: its summary), the offline
//! calibration and a replay into the calibration node each peak under
//! 64 MB of RSS (getrusage of the child, tests/interop/peak_rss.py) and give
//! what the small bag gives. TAUT_BIG_BAG_MB sets the size (1100 by
//! default; docs/PERFORMANCE.md has the 4 GB figures from it). The bag is
//! removed after.

mod common;

use common::{in_netns, json_lines, scratch};
use serde_json::Value;
use taut_bag::{Bag, BagWriter, Compression, TopicSpec, WriterOptions};

const LIMIT_KB: u64 = 64 * 1024;

const FRAMES: &str = "/camera/image/compressed";

const COMPRESSED_IMAGE: &str = "std_msgs/Header header\nstring format\nuint8[] data\n\
================================================================================\n\
MSG: std_msgs/Header\nbuiltin_interfaces/Time stamp\nstring frame_id\n\
================================================================================\n\
MSG: builtin_interfaces/Time\nint32 sec\nuint32 nanosec\n";

/// A sensor_msgs/CompressedImage in little-endian CDR: `size` bytes of
/// "jpeg" (not compressible by much: a counter's bytes).
fn frame(stamp_ns: i64, size: usize, k: u64) -> Vec<u8> {
    let mut b = vec![0, 1, 0, 0];
    b.extend_from_slice(&((stamp_ns / 1_000_000_000) as i32).to_le_bytes());
    b.extend_from_slice(&((stamp_ns % 1_000_000_000) as u32).to_le_bytes());
    for s in ["camera", "jpeg"] {
        while (b.len() - 4) % 4 != 0 {
            b.push(0);
        }
        b.extend_from_slice(&(s.len() as u32 + 1).to_le_bytes());
        b.extend_from_slice(s.as_bytes());
        b.push(0);
    }
    while (b.len() - 4) % 4 != 0 {
        b.push(0);
    }
    b.extend_from_slice(&(size as u32).to_le_bytes());
    let mut x = k.wrapping_mul(0x9e37_79b9_7f4a_7c15) | 1;
    b.extend((0..size).map(|_| {
        x ^= x << 13;
        x ^= x >> 7;
        x ^= x << 17;
        x as u8
    }));
    b
}

/// The small bag's messages with `mb` MiB of camera frames spread over its
/// time span, uncompressed (as images are recorded).
fn write_big(small: &std::path::Path, big: &std::path::Path, mb: u64) -> u64 {
    let bag = Bag::open(small).unwrap();
    let summary = bag.summary().unwrap();
    let mut w = BagWriter::create(
        big,
        WriterOptions {
            compression: Compression::None,
            ..WriterOptions::default()
        },
    )
    .unwrap();
    let mut ids = std::collections::BTreeMap::new();
    for t in &summary.topics {
        let id = w.add_topic(TopicSpec::of(t));
        ids.insert(t.name.clone(), id);
    }
    let camera = w.add_topic(TopicSpec {
        name: FRAMES.into(),
        type_name: "sensor_msgs/msg/CompressedImage".into(),
        qos: vec![],
        type_hash: String::new(),
        definition: Some(COMPRESSED_IMAGE.into()),
    });
    let frames = mb;
    let (start, span) = (summary.start_ns, summary.duration_ns.max(1));
    let mut next = 0u64;
    let mut write_frames_until = |w: &mut BagWriter, t: i64| {
        while next < frames && start + (span as i128 * next as i128 / frames as i128) as i64 <= t {
            let at = start + (span as i128 * next as i128 / frames as i128) as i64;
            w.write(camera, at, at, &frame(at, 1 << 20, next)).unwrap();
            next += 1;
        }
    };
    for m in bag.stream().unwrap() {
        let m = m.unwrap();
        write_frames_until(&mut w, m.log_time_ns);
        w.write(
            ids[&m.channel.topic],
            m.log_time_ns,
            m.publish_time_ns,
            &m.data,
        )
        .unwrap();
    }
    write_frames_until(&mut w, i64::MAX);
    w.finish().unwrap().message_count
}

fn zeta(v: &Value) -> Vec<f64> {
    v["zeta0"]
        .as_array()
        .unwrap_or_else(|| panic!("no zeta0 in {v}"))
        .iter()
        .map(|x| x.as_f64().unwrap())
        .collect()
}

#[test]
fn a_bag_over_a_gigabyte_is_read_played_and_calibrated_from_in_64_mb() {
    let Some(csv) = common::irma4u_log("sc_8_medium_a.csv") else {
        return;
    };
    let Some(python) = common::python("resource") else {
        return;
    };
    if in_netns("true", &[]).is_none() {
        return;
    }
    let mb: u64 = std::env::var("TAUT_BIG_BAG_MB")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(1100);
    let root = scratch("big-bag");
    let small = root.join("sc8");
    let mapping = common::repo().join("params/import/irma4u_csv.yaml");
    assert!(common::import_csv(&mapping, &csv, &small).status.success());
    let robot = common::repo().join("params/robots/uacdpr_irma4u.yaml");
    let offline = common::calibrate("initial-pose", &robot, &small, &[]);
    let offline: Value = serde_json::from_slice(&offline.stdout).unwrap();

    let big = root.join("big");
    let messages = write_big(&small, &big, mb);
    let size: u64 = std::fs::read_dir(&big)
        .unwrap()
        .map(|e| e.unwrap().metadata().unwrap().len())
        .sum();
    assert!(size > mb << 20, "{size} bytes");
    eprintln!("bag of {:.2} GB, {messages} messages", size as f64 / 1e9);

    let peak = format!("{} tests/interop/peak_rss.py", python.display());
    let (b, r) = (big.display(), robot.display());
    let script = format!(
        "{peak} info $TAUT bag info {b} --json\n\
         {peak} info-mcap $TAUT bag info {b}/big_0.mcap --json\n\
         {peak} calibrate $TAUT calibrate initial-pose --robot {r} --bag {b} --json\n\
         $TAUT calibration --ros-args -r __ns:=/irma4u -p robot:={r} > /dev/null 2>&1 &\ncal=$!\nsleep 1\n\
         {peak} play $TAUT bag play {b} --exclude-topics {FRAMES} --rate 25 --delay 1.5 2>/dev/null\nsleep 0.5\n\
         $TAUT action calibrate --name /irma4u/calibrate --timeout 30\nkill -INT $cal; wait $cal"
    );
    let out = in_netns(&script, &[]).expect("namespaces");
    let lines = json_lines(&out);
    let err = String::from_utf8_lossy(&out.stderr);
    let _ = std::fs::remove_dir_all(&root);
    let peak_of = |what: &str| -> u64 {
        let l = lines
            .iter()
            .find(|l| l["peak_rss_of"] == what)
            .unwrap_or_else(|| panic!("no {what} in {lines:?}\n{err}"));
        assert_eq!(l["rc"], 0, "{what}: {l}\n{err}");
        l["peak_rss_kb"].as_u64().unwrap()
    };
    for what in ["info", "info-mcap", "calibrate", "play"] {
        let kb = peak_of(what);
        eprintln!("{what}: peak RSS {:.1} MB", kb as f64 / 1024.0);
        assert!(kb <= LIMIT_KB, "{what}: {kb} kB");
    }
    // Both infos count every message, the camera's too.
    let infos: Vec<&Value> = lines
        .iter()
        .filter(|l| l.get("message_count").is_some())
        .collect();
    assert_eq!(infos.len(), 2, "{lines:?}");
    for i in infos {
        assert_eq!(i["message_count"], messages, "{i}");
    }
    // The estimates: from the big bag offline and through the node, the
    // small bag's.
    let estimates: Vec<&Value> = lines.iter().filter(|l| l.get("zeta0").is_some()).collect();
    assert_eq!(estimates.len(), 2, "{lines:?}\n{err}");
    for e in estimates {
        assert_eq!(e["k"], offline["k"], "{e}");
        assert_eq!(e["t0"], offline["t0"], "{e}");
        for (a, b) in zeta(e).iter().zip(zeta(&offline)) {
            assert!((a - b).abs() < 1e-12, "{e}\noffline {offline}");
        }
    }
}
