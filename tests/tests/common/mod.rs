//! Shared by the end-to-end tests: the taut binary, the repo, and private
//! network namespaces for everything that opens a DDS participant.
#![allow(dead_code)]

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

/// A test whose real part cannot run here (no network namespace, no
/// Python peer, no ../shared data): it fails where TAUT_REQUIRE_ALL=1 (CI
/// sets it), and elsewhere says SKIPPED and returns.
pub fn cannot_run(why: &str) {
    assert!(
        std::env::var("TAUT_REQUIRE_ALL").as_deref() != Ok("1"),
        "cannot run its real part: {why} (TAUT_REQUIRE_ALL=1)"
    );
    eprintln!("SKIPPED: {why}");
}

pub fn repo() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("..")
}

/// The `taut` binary of this build (target/<profile>/taut, next to deps/).
pub fn taut_bin() -> PathBuf {
    let exe = std::env::current_exe().unwrap();
    let bin = exe.parent().unwrap().parent().unwrap().join("taut");
    assert!(
        bin.exists(),
        "{} is missing: run `cargo test --workspace`",
        bin.display()
    );
    bin
}

/// Runs the taut binary (no DDS: model, sim run and friends).
pub fn taut(args: &[&str]) -> Output {
    Command::new(taut_bin())
        .args(args)
        .output()
        .expect("taut runs")
}

/// Runs `script` with bash inside a new network namespace whose only
/// interface is a multicast-capable loopback, so DDS discovery and data
/// cannot leave the machine. `$TAUT` is the binary; the cwd is the repo.
/// None (with a message) where namespaces cannot be created here.
pub fn in_netns(script: &str, envs: &[(&str, &str)]) -> Option<Output> {
    let mut flags = vec!["--net"];
    if !is_root() {
        flags.push("--map-root-user");
    }
    let probe = Command::new("unshare")
        .args(&flags)
        .args(["--", "true"])
        .output();
    if !probe.map(|o| o.status.success()).unwrap_or(false) {
        cannot_run(&format!(
            "cannot create a network namespace here (unshare {flags:?}); DDS tests never run on a real network"
        ));
        return None;
    }
    let full = format!(
        "set -e\nip link set lo up\nip link set lo multicast on\nip route add 224.0.0.0/4 dev lo\nset +e\n{script}"
    );
    let mut cmd = Command::new("unshare");
    cmd.args(&flags)
        .args(["--", "bash", "-c", &full])
        .current_dir(repo())
        .env("TAUT", taut_bin());
    for (k, v) in envs {
        cmd.env(k, v);
    }
    Some(cmd.output().expect("unshare runs"))
}

fn is_root() -> bool {
    Command::new("id")
        .arg("-u")
        .output()
        .map(|o| String::from_utf8_lossy(&o.stdout).trim() == "0")
        .unwrap_or(false)
}

/// A CSV file's rows after its header, split at the commas.
pub fn csv_rows(path: &Path) -> Vec<Vec<String>> {
    let text = std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    text.lines()
        .skip(1)
        .map(|l| l.split(',').map(str::to_string).collect())
        .collect()
}

/// The JSON documents a script printed, one per line.
pub fn json_lines(out: &Output) -> Vec<serde_json::Value> {
    String::from_utf8_lossy(&out.stdout)
        .lines()
        .filter_map(|l| serde_json::from_str(l).ok())
        .collect()
}

/// An empty scratch directory for one test (removed and made again).
pub fn scratch(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("taut-test-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

/// The Python of `tests/run-all` ($TAUT_PYTHON, or the repo's .venv) if it
/// can import `modules`; None (with a message) otherwise.
pub fn python(modules: &str) -> Option<PathBuf> {
    let candidate = std::env::var_os("TAUT_PYTHON")
        .map(PathBuf::from)
        .unwrap_or_else(|| repo().join(".venv/bin/python"));
    let ok = Command::new(&candidate)
        .args(["-c", &format!("import {modules}")])
        .output()
        .map(|o| o.status.success())
        .unwrap_or(false);
    if ok {
        Some(candidate)
    } else {
        cannot_run(&format!(
            "no Python with {modules} at {} (run tests/run-all, or set TAUT_PYTHON)",
            candidate.display()
        ));
        None
    }
}

/// One of the real IRMA 4U logs in ../shared/data (None, with a message,
/// where they are absent).
pub fn irma4u_log(name: &str) -> Option<PathBuf> {
    let csv = repo().join("../shared/data/uacdpr-irma4u").join(name);
    if csv.exists() {
        Some(csv)
    } else {
        cannot_run(&format!(
            "{} is absent (the real IRMA 4U logs)",
            csv.display()
        ));
        None
    }
}

/// `taut bag import-csv --mapping MAPPING CSV OUT`.
pub fn import_csv(
    mapping: &std::path::Path,
    csv: &std::path::Path,
    out: &std::path::Path,
) -> Output {
    taut(&[
        "bag",
        "import-csv",
        "--mapping",
        mapping.to_str().unwrap(),
        csv.to_str().unwrap(),
        out.to_str().unwrap(),
    ])
}

/// A sensor_msgs/JointState topic of a bag written with taut_bag.
pub fn joint_state_topic(name: &str) -> taut_bag::TopicSpec {
    taut_bag::TopicSpec {
        name: name.into(),
        type_name: "sensor_msgs/msg/JointState".into(),
        qos: vec![],
        type_hash: String::new(),
        definition: taut_msgs::definition_of("sensor_msgs/msg/JointState"),
    }
}

/// A bag of the CDSM's motor and joint encoders (exact readings of the
/// paper's calibrated values, motor counts rounded), written with taut_bag.
pub fn cdsm_bag(dir: &std::path::Path, poses: usize) -> std::path::PathBuf {
    use taut_core::cdsm::{motor_positions, parse_cdsm};
    let text = std::fs::read_to_string(repo().join("params/robots/cdsm_3dof_6cable.yaml")).unwrap();
    let r = parse_cdsm(&text, "cdsm").unwrap();
    let truth = r.reference.clone().unwrap();
    let bag = dir.join("cdsm");
    let mut w = taut_bag::BagWriter::create(&bag, taut_bag::WriterOptions::default()).unwrap();
    let spec = joint_state_topic;
    let (mt, jt) = (
        w.add_topic(spec("/cdsm/motor_positions")),
        w.add_topic(spec("/cdsm/joint_states")),
    );
    for i in 0..poses {
        let x = i as f64;
        let q = [
            0.2 + 0.3 * (x * 0.37).sin(),
            0.4 + 0.35 * (x * 0.23).cos(),
            0.2 * (x * 0.51).sin(),
        ];
        let (m, _) = motor_positions(&r, &truth, &q, false);
        let header = taut_msgs::Header::new(1.0 + 0.1 * x, "");
        let motors = taut_msgs::JointState {
            header: header.clone(),
            name: (1..=6).map(|c| format!("motor_{c}")).collect(),
            position: m.iter().map(|v| v.round()).collect(),
            ..Default::default()
        };
        let joints = taut_msgs::JointState {
            header,
            name: (1..=3).map(|k| format!("joint_{k}")).collect(),
            position: q.to_vec(),
            ..Default::default()
        };
        let t = 1_000_000_000 + i as i64 * 100_000_000;
        w.write(mt, t, t, &taut_bag::cdr::encode(&motors)).unwrap();
        w.write(jt, t, t, &taut_bag::cdr::encode(&joints)).unwrap();
    }
    w.finish().unwrap();
    bag
}

/// `taut calibrate KIND --robot ROBOT --bag BAG --json EXTRA...` (KIND:
/// initial-pose or routing).
pub fn calibrate(
    kind: &str,
    robot: &std::path::Path,
    bag: &std::path::Path,
    extra: &[&str],
) -> Output {
    let mut args = vec![
        "calibrate",
        kind,
        "--robot",
        robot.to_str().unwrap(),
        "--bag",
        bag.to_str().unwrap(),
        "--json",
    ];
    args.extend_from_slice(extra);
    taut(&args)
}
