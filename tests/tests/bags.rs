//! Bags end to end: a recorded fleet bag read back by independent readers
//! (PyPI mcap + mcap-ros2-support, PyPI rosbags), a rosbags bag played by
//! taut, record -> play -> record, kill -9 and reindex, bad input, and the
//! real IRMA 4U logs imported with the shipped mapping. DDS runs inside
//! private network namespaces. Needs the Python of `tests/run-all`
//! ($TAUT_PYTHON or .venv); skipped with a message otherwise.

mod common;

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::{Mutex, OnceLock};

use common::{in_netns, json_lines, python, repo, scratch, taut};
use serde_json::Value;
use taut_bag::{Bag, BagMessage};

/// DDS-heavy tests one at a time, and the heavy others not beside them: on
/// two cores, parallel fleets starve.
static DDS: Mutex<()> = Mutex::new(());

fn dds_lock() -> std::sync::MutexGuard<'static, ()> {
    DDS.lock().unwrap_or_else(|e| e.into_inner())
}

/// bag_tool.py's message lines and its final counts.
fn py_read(py: &Path, how: &str, path: &Path) -> (Vec<Value>, BTreeMap<String, u64>) {
    let out = Command::new(py)
        .arg(repo().join("tests/interop/bag_tool.py"))
        .arg(how)
        .arg(path)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{how}: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    let mut lines = json_lines(&out);
    let counts = lines.pop().expect("a counts line")["counts"].clone();
    let counts = serde_json::from_value(counts).unwrap();
    (lines, counts)
}

fn counts_of(messages: &[BagMessage]) -> BTreeMap<String, u64> {
    let mut c = BTreeMap::new();
    for m in messages {
        *c.entry(m.channel.topic.clone()).or_insert(0) += 1;
    }
    c
}

/// Numbers equal as f64 (Python and Rust print floats differently only
/// in form), everything else equal.
fn same(a: &Value, b: &Value) -> bool {
    match (a, b) {
        (Value::Number(x), Value::Number(y)) => x.as_f64() == y.as_f64(),
        (Value::Array(x), Value::Array(y)) => {
            x.len() == y.len() && x.iter().zip(y).all(|(p, q)| same(p, q))
        }
        (Value::Object(x), Value::Object(y)) => {
            x.len() == y.len() && x.iter().all(|(k, v)| y.get(k).is_some_and(|w| same(v, w)))
        }
        _ => a == b,
    }
}

/// Every value a Python reader printed equals taut's own decoding of the
/// same message (per topic, in file order).
fn assert_values_match(reader: &str, py_lines: &[Value], messages: &[BagMessage]) -> usize {
    let mut ours: BTreeMap<&str, Vec<&BagMessage>> = BTreeMap::new();
    for m in messages {
        ours.entry(m.channel.topic.as_str()).or_default().push(m);
    }
    let mut seen: BTreeMap<String, usize> = BTreeMap::new();
    let mut compared = 0;
    for line in py_lines {
        let topic = line["topic"].as_str().unwrap().to_string();
        let k = seen.entry(topic.clone()).or_insert(0);
        let m = ours[topic.as_str()][*k];
        *k += 1;
        assert_eq!(
            line["log"].as_i64(),
            Some(m.log_time_ns),
            "{reader}: {topic} #{k} log time"
        );
        let Some(decoded) = taut_bag::cdr::to_json(&m.channel.type_name, &m.data) else {
            continue;
        };
        let decoded = decoded.unwrap();
        assert!(
            same(&line["value"], &decoded),
            "{reader}: {topic} #{k}:\n python {}\n taut   {decoded}",
            line["value"]
        );
        compared += 1;
    }
    compared
}

/// One fleet run recorded with `taut fleet run --record`, shared by the
/// tests: (bag dir, the fleet's summary).
fn fleet_bag() -> &'static (PathBuf, Value) {
    static BAG: OnceLock<(PathBuf, Value)> = OnceLock::new();
    BAG.get_or_init(|| {
        let _dds = dds_lock();
        let dir = scratch("fleet").join("fleet");
        let script = format!("$TAUT fleet run --duration 5 --record {}", dir.display());
        let out = in_netns(&script, &[]).expect("network namespaces are available");
        assert!(
            out.status.success(),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
        let summary = json_lines(&out).pop().expect("fleet summary");
        (dir, summary)
    })
}

#[test]
fn a_fleet_bag_reads_back_in_mcap_and_rosbags_with_the_right_values() {
    let Some(py) = python("mcap_ros2.decoder, rosbags.highlevel") else {
        return;
    };
    if in_netns("true", &[]).is_none() {
        return;
    }
    let (dir, summary) = fleet_bag();
    let bag = &summary["bag"];
    // Zero loss: no gap in any writer's sequence numbers.
    assert_eq!(bag["lost"], 0, "{bag}");
    let messages = Bag::open(dir).unwrap().messages().unwrap();
    let ours = counts_of(&messages);
    assert!(messages.len() > 20_000, "{} messages", messages.len());
    for base in 1..=4 {
        for topic in [
            "winch/joint_states",
            "cable_command",
            "cable_state",
            "odom",
            "imu",
        ] {
            let t = format!("/base_{base}/{topic}");
            assert!(
                ours.get(&t).copied().unwrap_or(0) > 0,
                "{t} was not recorded"
            );
        }
    }
    // Commands are reliable: every one sent after the recorder matched the
    // master is in the bag, so each base's sequence numbers run on without
    // a gap (those before the match are not: how many depends on how fast
    // discovery went, 0.3-0.6 s of the 5 s on a loaded machine).
    let sent = summary["commands_sent"].as_u64().unwrap();
    let mut recorded = 0u64;
    for b in 1..=4 {
        let topic = format!("/base_{b}/cable_command");
        let seqs: Vec<u64> = messages
            .iter()
            .filter(|m| m.channel.topic == topic)
            .map(|m| {
                taut_bag::cdr::decode::<taut_msgs::CableCommand>(&m.data)
                    .unwrap()
                    .sequence
            })
            .collect();
        assert!(
            seqs.windows(2).all(|w| w[1] == w[0] + 1),
            "{topic}: a gap in {seqs:?}"
        );
        recorded += seqs.len() as u64;
    }
    assert!(
        recorded <= sent && recorded * 2 >= sent,
        "{recorded} of {sent} commands"
    );

    let file = dir.join("fleet_0.mcap");
    let (lines, counts) = py_read(&py, "read-mcap", &file);
    assert_eq!(counts, ours, "mcap counts");
    let n = assert_values_match("mcap", &lines, &messages);
    assert!(n > 20_000, "{n} values compared");
    for path in [dir.clone(), file] {
        let (lines, counts) = py_read(&py, "read-rosbags", &path);
        assert_eq!(counts, ours, "rosbags counts on {}", path.display());
        let n = assert_values_match("rosbags", &lines, &messages);
        assert!(n > 20_000, "{n} values compared");
    }
    // taut bag info agrees with the bag.
    let out = taut(&["bag", "info", dir.to_str().unwrap(), "--json"]);
    assert!(out.status.success());
    let info: Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(info["message_count"], messages.len() as u64);
    let js = info["topics"]
        .as_array()
        .unwrap()
        .iter()
        .find(|t| t["name"] == "/base_1/winch/joint_states")
        .unwrap();
    assert_eq!(js["type"], "sensor_msgs/msg/JointState");
    assert_eq!(js["qos"][0]["reliability"], "best_effort");
    let cmd = info["topics"]
        .as_array()
        .unwrap()
        .iter()
        .find(|t| t["name"] == "/base_1/cable_command")
        .unwrap();
    assert_eq!(cmd["qos"][0]["reliability"], "reliable");
    // A type taut has no definition for is still recorded (empty schema).
    let pe = info["topics"]
        .as_array()
        .unwrap()
        .iter()
        .find(|t| t["name"] == "/parameter_events")
        .unwrap();
    assert_eq!(pe["type"], "rcl_interfaces/msg/ParameterEvent");
}

/// Records `topics` while `play` runs, inside one namespace; returns the
/// recorder's JSON line.
fn record_while(out: &Path, topics: &str, play: &str) -> Value {
    let script = format!(
        "$TAUT bag record {topics} -o {out} > {out}.json 2> {out}.err &\nrec=$!\nsleep 1\n{play}\nplay_rc=$?\nsleep 1\nkill -INT $rec; wait $rec\necho \"{{\\\"play_rc\\\": $play_rc, \\\"rec_rc\\\": $?}}\"\ncat {out}.json",
        out = out.display()
    );
    let run = in_netns(&script, &[]).expect("namespaces");
    let lines = json_lines(&run);
    let rcs = &lines[0];
    let err = std::fs::read_to_string(format!("{}.err", out.display())).unwrap_or_default();
    assert_eq!(
        rcs["play_rc"],
        0,
        "{}\n{err}",
        String::from_utf8_lossy(&run.stderr)
    );
    assert_eq!(rcs["rec_rc"], 0, "{err}");
    lines[1].clone()
}

#[test]
fn a_rosbags_bag_is_read_and_played_by_taut() {
    let Some(py) = python("mcap_ros2.decoder, rosbags.highlevel") else {
        return;
    };
    if in_netns("true", &[]).is_none() {
        return;
    }
    let root = scratch("rosbags");
    let src = root.join("from_rosbags");
    let out = Command::new(&py)
        .arg(repo().join("tests/interop/bag_tool.py"))
        .args(["write-rosbags", src.to_str().unwrap(), "150"])
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let written = json_lines(&out);
    assert_eq!(written.len(), 300);
    let messages = Bag::open(&src).unwrap().messages().unwrap();
    assert_eq!(messages.len(), 300);
    for (w, m) in written.iter().zip(&messages) {
        assert_eq!(w["topic"], m.channel.topic.as_str());
        assert_eq!(w["log"].as_i64(), Some(m.log_time_ns));
        assert_eq!(w["hex"].as_str().unwrap(), hex(&m.data));
    }
    let js = taut_bag::cdr::to_json("sensor_msgs/msg/JointState", &messages[2].data)
        .unwrap()
        .unwrap();
    assert_eq!(js["position"][0], 0.1);
    assert_eq!(js["effort"][1], 3.5);

    let _dds = dds_lock();
    let rec = root.join("replayed");
    let report = record_while(
        &rec,
        "/rosbags/joints /remapped/pose /clock",
        &format!(
            "$TAUT bag play {} --delay 1.5 --rate 4 --remap /rosbags/pose:=/remapped/pose --clock 50",
            src.display()
        ),
    );
    assert_eq!(report["lost"], 0, "{report}");
    let again = Bag::open(&rec).unwrap().messages().unwrap();
    let per_topic = |ms: &[BagMessage], t: &str| -> Vec<Vec<u8>> {
        ms.iter()
            .filter(|m| m.channel.topic == t)
            .map(|m| m.data.clone())
            .collect()
    };
    assert_eq!(
        per_topic(&again, "/rosbags/joints"),
        per_topic(&messages, "/rosbags/joints")
    );
    assert_eq!(
        per_topic(&again, "/remapped/pose"),
        per_topic(&messages, "/rosbags/pose")
    );
    // --rate 4: 1.49 s of bag in about 0.37 s.
    let joints: Vec<&BagMessage> = again
        .iter()
        .filter(|m| m.channel.topic == "/rosbags/joints")
        .collect();
    let span = (joints[149].log_time_ns - joints[0].log_time_ns) as f64 * 1e-9;
    assert!(
        (0.3..0.6).contains(&span),
        "played 1.49 s of bag in {span} s"
    );
    // /clock carries the bag's time, within its span, at about 50 Hz.
    let clocks: Vec<i64> = again
        .iter()
        .filter(|m| m.channel.topic == "/clock")
        .map(|m| {
            let c = taut_bag::cdr::to_json("rosgraph_msgs/msg/Clock", &m.data)
                .unwrap()
                .unwrap();
            c["clock"]["sec"].as_i64().unwrap() * 1_000_000_000
                + c["clock"]["nanosec"].as_i64().unwrap()
        })
        .collect();
    assert!(clocks.len() >= 10, "{} clock messages", clocks.len());
    let (t0, t1) = (messages[0].log_time_ns, messages[299].log_time_ns);
    assert!(
        clocks.iter().all(|c| (t0..=t1 + 100_000_000).contains(c)),
        "{clocks:?}"
    );
    assert!(clocks.windows(2).all(|w| w[1] >= w[0]));
    let _ = std::fs::remove_dir_all(&root);
}

fn hex(b: &[u8]) -> String {
    b.iter().map(|x| format!("{x:02x}")).collect()
}

#[test]
fn record_play_record_keeps_bytes_order_and_timestamps() {
    if python("mcap_ros2.decoder, rosbags.highlevel").is_none() || in_netns("true", &[]).is_none() {
        return;
    }
    let (dir, _) = fleet_bag();
    let original = Bag::open(dir).unwrap().messages().unwrap();
    let topics = [
        "/base_1/winch/joint_states",
        "/base_2/cable_command",
        "/sim/tensions",
        "/tf",
    ];
    let _dds = dds_lock();
    let root = scratch("replay");
    let rec = root.join("second");
    let report = record_while(
        &rec,
        &topics.join(" "),
        &format!(
            "$TAUT bag play {} --topics {} --delay 1.5",
            dir.display(),
            topics.join(" ")
        ),
    );
    assert_eq!(report["lost"], 0, "{report}");
    let second = Bag::open(&rec).unwrap().messages().unwrap();
    for t in topics {
        let a: Vec<&BagMessage> = original.iter().filter(|m| m.channel.topic == t).collect();
        let b: Vec<&BagMessage> = second.iter().filter(|m| m.channel.topic == t).collect();
        assert_eq!(a.len(), b.len(), "{t}: message count");
        assert!(
            a.iter().zip(&b).all(|(x, y)| x.data == y.data),
            "{t}: bytes or order differ"
        );
        // The writer's source timestamps travel with the messages.
        assert!(
            a.iter()
                .zip(&b)
                .all(|(x, y)| x.publish_time_ns == y.publish_time_ns),
            "{t}: publish times"
        );
        // Log times keep the recorded spacing (played on schedule): each
        // message's delay against the original, less the median delay (the
        // first message's discovery latency must not count for all).
        let mut delay: Vec<i64> = a
            .iter()
            .zip(&b)
            .map(|(x, y)| y.log_time_ns - x.log_time_ns)
            .collect();
        delay.sort();
        let offset = delay[delay.len() / 2];
        let mut jitter: Vec<i64> = delay.iter().map(|d| (d - offset).abs()).collect();
        jitter.sort();
        let (median, p95) = (jitter[jitter.len() / 2], jitter[jitter.len() * 95 / 100]);
        assert!(
            median < 3_000_000 && p95 < 25_000_000,
            "{t}: timing error median {median} ns, 95th percentile {p95} ns"
        );
    }
    // Types and definitions travel through DDS discovery and back.
    let tf = second.iter().find(|m| m.channel.topic == "/tf").unwrap();
    assert_eq!(tf.channel.type_name, "tf2_msgs/msg/TFMessage");
    assert!(
        tf.channel
            .definition
            .starts_with("geometry_msgs/TransformStamped[] transforms")
    );
    let _ = std::fs::remove_dir_all(&root);
}

#[test]
fn kill_9_while_recording_then_reindex_keeps_every_flushed_message() {
    let Some(py) = python("mcap_ros2.decoder, rosbags.highlevel") else {
        return;
    };
    if in_netns("true", &[]).is_none() {
        return;
    }
    let (dir, _) = fleet_bag();
    let _dds = dds_lock();
    let root = scratch("kill9");
    let rec = root.join("killed");
    let script = format!(
        "$TAUT bag record -a -o {rec} --flush-interval 0.5 2> {rec}.err &\nrec=$!\n$TAUT bag play {src} --loop --delay 1 --topics /base_1/winch/joint_states /sim/tensions /tf 2>/dev/null &\nplay=$!\nsleep 5\nkill -9 $rec\nwait $rec\necho \"{{\\\"rec_rc\\\": $?}}\"\nkill -INT $play; wait $play",
        rec = rec.display(),
        src = dir.display()
    );
    let out = in_netns(&script, &[]).expect("namespaces");
    assert_eq!(json_lines(&out)[0]["rec_rc"], 137, "killed by SIGKILL");
    assert!(
        !rec.join("metadata.yaml").exists(),
        "a killed recorder wrote no metadata"
    );
    let file = rec.join("killed_0.mcap");
    let info = taut(&["bag", "info", file.to_str().unwrap()]);
    assert_eq!(info.status.code(), Some(2));
    let err = String::from_utf8_lossy(&info.stderr);
    assert!(err.contains("offset") && err.contains("reindex"), "{err}");

    let re = taut(&["bag", "reindex", rec.to_str().unwrap()]);
    assert!(
        re.status.success(),
        "{}",
        String::from_utf8_lossy(&re.stderr)
    );
    let messages = Bag::open(&rec).unwrap().messages().unwrap();
    // 3.5 s of play at ~1.6 kHz, less what came after the last flush.
    assert!(
        messages.len() > 2_000,
        "{} messages recovered",
        messages.len()
    );
    let (_, counts) = py_read(&py, "read-rosbags", &rec);
    assert_eq!(counts, counts_of(&messages));
    let (_, counts) = py_read(&py, "read-mcap", &file);
    assert_eq!(counts, counts_of(&messages));
    let _ = std::fs::remove_dir_all(&root);
}

#[test]
fn an_unknown_topic_warns_and_nothing_to_record_is_refused() {
    if in_netns("true", &[]).is_none() {
        return;
    }
    let _dds = dds_lock();
    let root = scratch("unknown");
    let rec = root.join("empty");
    let script = format!(
        "$TAUT bag record /no_such_topic -o {rec} &\nrec=$!\nsleep 4.5\nkill -INT $rec; wait $rec\necho \"{{\\\"rc\\\": $?}}\"\n$TAUT bag record -o {rec}2\necho \"{{\\\"rc\\\": $?}}\"",
        rec = rec.display()
    );
    let out = in_netns(&script, &[]).expect("namespaces");
    let lines = json_lines(&out);
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("topic /no_such_topic: no publisher found"),
        "{err}"
    );
    assert!(err.contains("nothing to record"), "{err}");
    let rcs: Vec<&Value> = lines.iter().filter(|l| l.get("rc").is_some()).collect();
    assert_eq!(rcs[0]["rc"], 0);
    assert_eq!(rcs[1]["rc"], 2);
    assert_eq!(Bag::open(&rec).unwrap().summary().unwrap().message_count, 0);
    let _ = std::fs::remove_dir_all(&root);
}

#[test]
fn corrupt_and_truncated_files_are_named_with_their_offset() {
    let root = scratch("corrupt");
    let src = root.join("src");
    let csv = root.join("log.csv");
    std::fs::write(&csv, "t,seg,x\n0.1,1,3\n0.2,1,4\n").unwrap();
    let mapping = root.join("map.yaml");
    std::fs::write(
        &mapping,
        "time_column: t\ntopics:\n  - topic: /j\n    type: sensor_msgs/msg/JointState\n    names: [a]\n    position: [x]\n",
    )
    .unwrap();
    let out = common::import_csv(&mapping, &csv, &src);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let bytes = std::fs::read(src.join("src_0.mcap")).unwrap();
    let cut = root.join("cut.mcap");
    std::fs::write(&cut, &bytes[..bytes.len() / 2]).unwrap();
    let bad = root.join("bad.mcap");
    let mut flipped = bytes.clone();
    flipped[..8].copy_from_slice(b"NOTMCAP!");
    std::fs::write(&bad, &flipped).unwrap();
    for (file, what) in [(&cut, "truncated"), (&bad, "not an mcap file")] {
        for cmd in [
            vec!["bag", "info", file.to_str().unwrap()],
            vec!["bag", "play", file.to_str().unwrap()],
        ] {
            let out = taut(&cmd);
            let err = String::from_utf8_lossy(&out.stderr);
            assert_eq!(out.status.code(), Some(2), "{cmd:?}: {err}");
            assert!(
                err.contains(&format!("{}: offset ", file.display())) && err.contains(what),
                "{cmd:?}: {err}"
            );
        }
    }
    // A CSV row that does not parse names its line; nothing is left behind.
    std::fs::write(&csv, "t,seg,x\n0.1,1,3\n0.2,1,four\n").unwrap();
    let out_dir = root.join("never");
    let out = common::import_csv(&mapping, &csv, &out_dir);
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2));
    assert!(
        err.contains(&format!("{}:3: column `x`: `four`", csv.display())),
        "{err}"
    );
    assert!(!out_dir.exists());
    // A mapping error names the mapping's line.
    std::fs::write(
        &mapping,
        "time_column: t\ntopics:\n  - topic: /j\n    type: std_msgs/msg/String\n",
    )
    .unwrap();
    let out = common::import_csv(&mapping, &csv, &out_dir);
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2));
    assert!(
        err.contains(&format!("{}:4:", mapping.display())) && err.contains("std_msgs/msg/String"),
        "{err}"
    );
    let _ = std::fs::remove_dir_all(&root);
}

#[test]
fn the_real_irma4u_logs_import_with_exact_stamps_and_incremental_values() {
    let Some(csv) = common::irma4u_log("sc_8_medium_a.csv") else {
        return;
    };
    // Not beside a recording: on two cores, its import would starve the
    // fleet's best-effort writers.
    let _dds = dds_lock();
    let root = scratch("irma");
    let out_dir = root.join("sc8");
    let mapping = repo().join("params/import/irma4u_csv.yaml");
    let out = common::import_csv(&mapping, &csv, &out_dir);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    // The CSV, read here independently.
    let text = std::fs::read_to_string(&csv).unwrap();
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    let col = |name: &str| header.iter().position(|h| *h == name).unwrap();
    let rows: Vec<Vec<&str>> = lines
        .map(|l| l.split(',').collect())
        .filter(|r: &Vec<&str>| r[col("segment")] == "1")
        .collect();
    let messages = Bag::open(&out_dir).unwrap().messages().unwrap();
    let of = |t: &str| -> Vec<&BagMessage> {
        messages.iter().filter(|m| m.channel.topic == t).collect()
    };
    let cables = of("/irma4u/cable_joints");
    let swivels = of("/irma4u/swivel_joints");
    let ahrs = of("/irma4u/ahrs");
    let setpoints = of("/irma4u/tension_setpoints");
    for list in [&cables, &swivels, &ahrs, &setpoints] {
        assert_eq!(list.len(), rows.len());
    }
    let k = -2.676436866832799e-8;
    let first_counts: Vec<f64> = (1..=4)
        .map(|i| rows[0][col(&format!("motor_pos_{i}"))].parse().unwrap())
        .collect();
    for (r, row) in rows.iter().enumerate().step_by(97) {
        let js = taut_bag::cdr::to_json("sensor_msgs/msg/JointState", &cables[r].data)
            .unwrap()
            .unwrap();
        // Stamps are the CSV's time, exactly: "102.611" -> 102 s 611000000 ns.
        let t = row[col("t")];
        let (s, frac) = t.split_once('.').unwrap_or((t, ""));
        let nanos: i64 = format!("{frac:0<9}").parse().unwrap();
        assert_eq!(
            js["header"]["stamp"]["sec"].as_i64().unwrap(),
            s.parse::<i64>().unwrap()
        );
        assert_eq!(js["header"]["stamp"]["nanosec"].as_i64().unwrap(), nanos);
        assert_eq!(
            cables[r].log_time_ns,
            s.parse::<i64>().unwrap() * 1_000_000_000 + nanos
        );
        for i in 0..4 {
            let counts: f64 = row[col(&format!("motor_pos_{}", i + 1))].parse().unwrap();
            let expected = (counts - first_counts[i]) * k;
            assert!((js["position"][i].as_f64().unwrap() - expected).abs() < 1e-15);
            let tau: f64 = row[col(&format!("tau_{}", i + 1))].parse().unwrap();
            assert_eq!(js["effort"][i].as_f64().unwrap(), tau);
        }
        let imu = taut_bag::cdr::to_json("sensor_msgs/msg/Imu", &ahrs[r].data)
            .unwrap()
            .unwrap();
        let q = &imu["orientation"];
        let norm: f64 = ["x", "y", "z", "w"]
            .iter()
            .map(|c| q[c].as_f64().unwrap().powi(2))
            .sum();
        assert!((norm - 1.0).abs() < 1e-12);
        // Roll from the quaternion (R = Rz Ry Rx) is the CSV's roll.
        let (x, y, z, w) = (
            q["x"].as_f64().unwrap(),
            q["y"].as_f64().unwrap(),
            q["z"].as_f64().unwrap(),
            q["w"].as_f64().unwrap(),
        );
        let roll = (2.0 * (w * x + y * z)).atan2(1.0 - 2.0 * (x * x + y * y));
        assert!((roll - row[col("roll")].parse::<f64>().unwrap()).abs() < 1e-12);
    }
    let sw = taut_bag::cdr::to_json("sensor_msgs/msg/JointState", &swivels[0].data)
        .unwrap()
        .unwrap();
    assert_eq!(
        sw["position"],
        serde_json::json!([0.0, 0.0, 0.0, 0.0]),
        "increments start at 0"
    );
    if let Some(py) = python("mcap_ros2.decoder, rosbags.highlevel") {
        let (lines, counts) = py_read(&py, "read-rosbags", &out_dir);
        assert_eq!(counts, counts_of(&messages));
        assert_eq!(
            assert_values_match("rosbags", &lines, &messages),
            messages.len()
        );
    }
    let _ = std::fs::remove_dir_all(&root);
}

/// `ros2 bag play`'s flags: --exclude-topics and --exclude-regex leave
/// topics out, --start-offset and --playback-duration bound the window,
/// --qos-profile-overrides-path changes what the player offers, and
/// --start-paused publishes nothing until resumed.
#[test]
fn play_flags_choose_the_topics_the_window_and_the_qos() {
    if in_netns("true", &[]).is_none() {
        return;
    }
    let (dir, _) = fleet_bag();
    let _dds = dds_lock();
    let root = scratch("play-flags");
    let overrides = root.join("qos.yaml");
    std::fs::write(
        &overrides,
        "/sim/tensions:\n  history: keep_last\n  depth: 50\n  reliability: reliable\n  durability: transient_local\n",
    )
    .unwrap();
    // The recorder's own override: a reliable reader cannot match the
    // player's best-effort joint states, so none are recorded.
    let rec_qos = root.join("rec_qos.yaml");
    std::fs::write(
        &rec_qos,
        "/base_1/winch/joint_states:\n  reliability: reliable\n",
    )
    .unwrap();
    let (rec, paused) = (root.join("rec"), root.join("paused"));
    let script = format!(
        "$TAUT bag record -a -o {rec} --qos-profile-overrides-path {rec_qos} 2> /dev/null &\nr=$!\n\
         $TAUT bag play {src} --delay 1.5 --start-offset 1 --playback-duration 2 --exclude-topics /tf /base_1/imu --exclude-regex '^/base_[2-4]/' --qos-profile-overrides-path {overrides} 2> /dev/null\n\
         sleep 0.5\nkill -INT $r; wait $r\n\
         $TAUT bag record -a -o {paused} 2> /dev/null &\nr=$!\n\
         $TAUT bag play {src} --start-paused < /dev/null 2> /dev/null &\np=$!\nsleep 3\nkill -INT $p $r; wait $p $r",
        rec = rec.display(),
        paused = paused.display(),
        src = dir.display(),
        overrides = overrides.display(),
        rec_qos = rec_qos.display()
    );
    let out = in_netns(&script, &[]).expect("namespaces");
    let err = String::from_utf8_lossy(&out.stderr);
    let source = Bag::open(dir).unwrap().messages().unwrap();
    let got = Bag::open(&rec)
        .unwrap_or_else(|e| panic!("{e}: {err}"))
        .messages()
        .unwrap();
    let counts = counts_of(&got);
    assert!(
        counts.get("/sim/tensions").copied().unwrap_or(0) > 100,
        "{counts:?}"
    );
    assert!(counts.contains_key("/base_1/odom"), "{counts:?}");
    assert!(
        !counts.contains_key("/base_1/winch/joint_states"),
        "{counts:?}"
    );
    for t in counts.keys() {
        assert!(
            t != "/tf" && t != "/base_1/imu" && !t.starts_with("/base_2/"),
            "{t} was excluded: {counts:?}"
        );
    }
    // Two seconds of the source's time from 1 s in: as many /sim/tensions
    // as the source has there (reliable now: none lost).
    let t0 = source[0].log_time_ns + 1_000_000_000;
    let in_window = source
        .iter()
        .filter(|m| {
            m.channel.topic == "/sim/tensions"
                && m.log_time_ns >= t0
                && m.log_time_ns <= t0 + 2_000_000_000
        })
        .count() as u64;
    assert_eq!(counts["/sim/tensions"], in_window);
    let tensions = got
        .iter()
        .find(|m| m.channel.topic == "/sim/tensions")
        .unwrap();
    // (Discovery carries reliability and durability, not the history.)
    let offered = tensions.channel.qos();
    assert!(
        !offered.is_empty() && offered.iter().all(|q| q.reliable && q.transient_local),
        "{offered:?}"
    );
    let span = got.last().unwrap().log_time_ns - got[0].log_time_ns;
    assert!(span < 2_300_000_000, "played {span} ns");
    // Paused from the start: the writers are there, nothing was sent.
    let summary = Bag::open(&paused).unwrap().summary().unwrap();
    assert!(!summary.topics.is_empty(), "the player's writers were seen");
    assert_eq!(summary.message_count, 0);
    let _ = std::fs::remove_dir_all(&root);
}

/// `ros2 bag record`'s storage flags: mcap is the only storage; a preset
/// or a QoS file that is wrong is named before anything is recorded.
#[test]
fn record_refuses_other_storages_and_bad_presets_and_qos_files() {
    let root = scratch("record-flags");
    let out = root.join("never");
    let o = out.to_str().unwrap();
    let e = taut(&["bag", "record", "-a", "-s", "sqlite3", "-o", o]);
    assert_eq!(e.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&e.stderr).contains("only mcap"));
    let e = taut(&[
        "bag",
        "record",
        "-a",
        "--storage-preset-profile",
        "fastest",
        "-o",
        o,
    ]);
    assert_eq!(e.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&e.stderr).contains("zstd_fast or zstd_small"));
    let qos = root.join("qos.yaml");
    std::fs::write(&qos, "/a:\n  durability: forever\n").unwrap();
    let e = taut(&[
        "bag",
        "record",
        "-a",
        "--qos-profile-overrides-path",
        qos.to_str().unwrap(),
        "-o",
        o,
    ]);
    assert_eq!(e.status.code(), Some(2));
    let err = String::from_utf8_lossy(&e.stderr);
    assert!(
        err.contains(&format!("{}:2", qos.display())) && err.contains("durability"),
        "{err}"
    );
    assert!(!out.exists());
    let _ = std::fs::remove_dir_all(&root);
}

/// `ros2 bag play`'s services: started paused, the player says so, sends
/// nothing until resumed, then goes on from the bag's start; paused again,
/// it says so.
#[test]
fn the_players_services_pause_and_resume_it() {
    if in_netns("true", &[]).is_none() {
        return;
    }
    let (dir, _) = fleet_bag();
    let _dds = dds_lock();
    let root = scratch("player-services");
    let rec = root.join("rec");
    let call = |srv: &str, ty: &str| {
        format!(
            "$TAUT service call /rosbag2_player/{srv} rosbag2_interfaces/srv/{ty} --timeout 10\n"
        )
    };
    let script = format!(
        "$TAUT bag record /sim/tensions -o {rec} 2> /dev/null &\nr=$!\n\
         $TAUT bag play {src} --start-paused --topics /sim/tensions < /dev/null 2> /dev/null &\np=$!\n\
         sleep 2\n{}echo '{{\"resume_at\": '$(date +%s%N)'}}'\n{}sleep 1.5\n{}{}\
         kill -INT $p; wait $p\nsleep 0.5\nkill -INT $r; wait $r",
        call("is_paused", "IsPaused"),
        call("resume", "Resume"),
        call("toggle_paused", "TogglePaused"),
        call("is_paused", "IsPaused"),
        rec = rec.display(),
        src = dir.display()
    );
    let out = in_netns(&script, &[]).expect("namespaces");
    let lines = json_lines(&out);
    let err = String::from_utf8_lossy(&out.stderr);
    let answers: Vec<&Value> = lines
        .iter()
        .filter(|l| l.get("resume_at").is_none() && l.get("bag").is_none())
        .collect();
    assert_eq!(answers.len(), 4, "{lines:?}\n{err}");
    assert_eq!(answers[0]["paused"], true);
    assert_eq!(*answers[1], serde_json::json!({}));
    assert_eq!(answers[3]["paused"], true);
    let resume_at = lines.iter().find_map(|l| l["resume_at"].as_i64()).unwrap();
    let source: Vec<BagMessage> = Bag::open(dir)
        .unwrap()
        .messages()
        .unwrap()
        .into_iter()
        .filter(|m| m.channel.topic == "/sim/tensions")
        .collect();
    let got = Bag::open(&rec).unwrap().messages().unwrap();
    // Nothing before the resume; then the bag from its start, in order,
    // until paused again (about 1.5 s of the 5 s).
    assert!(!got.is_empty() && got[0].log_time_ns >= resume_at, "{err}");
    assert!(
        got.len() < source.len() * 3 / 4,
        "{} of {}",
        got.len(),
        source.len()
    );
    for (a, b) in got.iter().zip(&source) {
        assert_eq!(a.data, b.data);
    }
    let _ = std::fs::remove_dir_all(&root);
}

/// A type taut does not know, from a real ROS 2 Jazzy node (rclpy over
/// rmw_fastrtps_cpp): the recorder asks the node that owns the writer
/// (ros_discovery_info) for the definition (its type description service,
/// with the type's .msg source) and records it, with the RIHS01 hash the
/// writer announced; PyPI's mcap reader then decodes every message.
#[test]
fn a_foreign_type_is_recorded_with_the_definition_its_node_gives() {
    let Some(py) = python("rclpy, std_msgs.msg, mcap_ros2.decoder") else {
        return;
    };
    if in_netns("true", &[]).is_none() {
        return;
    }
    let _dds = dds_lock();
    let root = scratch("foreign");
    let rec = root.join("rec");
    let script = format!(
        "export RMW_IMPLEMENTATION=rmw_fastrtps_cpp\n\
         {py} tests/interop/ros2_talker.py 9 &\nt=$!\n\
         $TAUT bag record /chatter -o {rec} 2> {root}/rec.err &\nr=$!\n\
         sleep 8\nkill -INT $r; wait $r; wait $t\ncat {root}/rec.err >&2",
        py = py.display(),
        rec = rec.display(),
        root = root.display()
    );
    let out = in_netns(&script, &[]).expect("namespaces");
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!err.contains("no message definition"), "{err}");
    let messages = Bag::open(&rec)
        .unwrap_or_else(|e| panic!("{e}: {err}"))
        .messages()
        .unwrap();
    assert!(messages.len() > 50, "{} messages: {err}", messages.len());
    let c = &messages[0].channel;
    assert_eq!(c.type_name, "std_msgs/msg/String");
    assert_eq!(c.schema_encoding, "ros2msg");
    assert!(
        c.definition.lines().any(|l| l.trim() == "string data"),
        "{}",
        c.definition
    );
    let hash = c.type_hash();
    assert!(
        hash.len() == "RIHS01_".len() + 64 && hash.starts_with("RIHS01_"),
        "{hash}"
    );
    let (lines, counts) = py_read(&py, "read-mcap", &rec.join("rec_0.mcap"));
    assert_eq!(counts["/chatter"], messages.len() as u64);
    for l in &lines {
        let text = l["value"]["data"].as_str().unwrap_or_else(|| panic!("{l}"));
        assert!(text.starts_with("hello "), "{text}");
    }
    let _ = std::fs::remove_dir_all(&root);
}
