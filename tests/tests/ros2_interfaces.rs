//! msgs/ as a ROS 2 interface package: built by rosidl from the Jazzy
//! wheels (ament_cmake, rosidl_default_generators; Debian's cmake and g++),
//! then used from rclpy (rmw_fastrtps_cpp) against the running taut nodes:
//! a MoveTo goal to the master, /base_1/cable_command echoed, a FollowPath
//! goal with its feedback, a cancel and /ee_path, a Calibrate goal to the
//! calibration node. Private network namespaces throughout.

mod common;

use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::OnceLock;

use common::{cannot_run, in_netns, json_lines, repo};
use serde_json::Value;

/// The venv that `tests/run-all` makes is the ROS 2 prefix (share/, lib/).
fn prefix(py: &Path) -> PathBuf {
    py.parent()
        .and_then(Path::parent)
        .expect("<venv>/bin/python")
        .to_path_buf()
}

/// `<prefix>/lib/python3.X/site-packages`.
fn site_packages(prefix: &Path) -> PathBuf {
    std::fs::read_dir(prefix.join("lib"))
        .ok()
        .and_then(|d| {
            d.flatten().map(|e| e.path()).find(|p| {
                p.file_name()
                    .is_some_and(|n| n.to_string_lossy().starts_with("python3"))
            })
        })
        .map(|p| p.join("site-packages"))
        .unwrap_or_else(|| panic!("no lib/python3*/site-packages in {}", prefix.display()))
}

/// Builds and installs msgs/ once for the tests of this file: the install
/// prefix, or None (with a message) where a tool is missing.
fn built(py: &Path) -> Option<PathBuf> {
    static BUILT: OnceLock<Option<PathBuf>> = OnceLock::new();
    BUILT
        .get_or_init(|| {
            for tool in ["cmake", "make", "g++"] {
                if Command::new(tool).arg("--version").output().is_err() {
                    cannot_run(&format!("no {tool} to build msgs/ as a ROS 2 package"));
                    return None;
                }
            }
            let venv = prefix(py);
            let root = std::env::temp_dir().join(format!("taut-msgs-{}", std::process::id()));
            let (build, install) = (root.join("build"), root.join("install"));
            let _ = std::fs::remove_dir_all(&root);
            let site = site_packages(&venv);
            let env = |c: &mut Command| {
                c.env("AMENT_PREFIX_PATH", &venv)
                    .env("PYTHONPATH", &site)
                    .env(
                        "PATH",
                        format!(
                            "{}:{}",
                            venv.join("bin").display(),
                            std::env::var("PATH").unwrap_or_default()
                        ),
                    );
            };
            let mut configure = Command::new("cmake");
            configure
                .arg("-S")
                .arg(repo().join("msgs"))
                .arg("-B")
                .arg(&build)
                .arg(format!("-DCMAKE_PREFIX_PATH={}", venv.display()))
                .arg(format!("-DCMAKE_INSTALL_PREFIX={}", install.display()))
                .arg(format!("-DPython3_EXECUTABLE={}", py.display()))
                .arg(format!(
                    "-DCMAKE_PROJECT_INCLUDE={}",
                    repo().join("tests/interop/pypi_ros_fixups.cmake").display()
                ))
                .arg("-DBUILD_TESTING=OFF");
            env(&mut configure);
            let out = configure.output().expect("cmake runs");
            assert!(
                out.status.success(),
                "cmake configure of msgs/ failed:\n{}\n{}",
                String::from_utf8_lossy(&out.stdout),
                String::from_utf8_lossy(&out.stderr)
            );
            let mut make = Command::new("make");
            make.arg("-C").arg(&build).args(["-j2", "install"]);
            env(&mut make);
            let out = make.output().expect("make runs");
            assert!(
                out.status.success(),
                "building msgs/ failed:\n{}",
                String::from_utf8_lossy(&out.stderr)
            );
            Some(install)
        })
        .clone()
}

/// `script` in a private network namespace with the built package on the
/// paths rclpy and the type supports are found by.
fn run(py: &Path, install: &Path, script: &str) -> Option<(Vec<Value>, String)> {
    let venv = prefix(py);
    let env = format!(
        "export RMW_IMPLEMENTATION=rmw_fastrtps_cpp\nexport AMENT_PREFIX_PATH={i}:{v}\nexport LD_LIBRARY_PATH={i}/lib\nexport PYTHONPATH={site}\n",
        i = install.display(),
        v = venv.display(),
        site = site_packages(install).display()
    );
    let out = in_netns(
        &format!("{env}{script}"),
        &[("PY", &py.display().to_string())],
    )?;
    Some((
        json_lines(&out),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    ))
}

/// A shell script that starts the simulated fleet over DDS (exact geometry,
/// the master holding home with `master_args`), runs the rclpy peer's
/// `mode` against it and prints the peer's exit code.
fn with_fleet(master_args: &str, mode: &str) -> String {
    format!(
        r#"
robot=params/robots/mcdpr_4base_8cable.yaml
$TAUT sim --ros-args -p scenario:=params/scenarios/mcdpr_exact_geometry.yaml > /dev/null 2>&1 &
for b in 1 2 3 4; do
  $TAUT base --ros-args -r __ns:=/base_$b -p robot:=$robot -p base_id:=$b -p cable_ea:=1000.0 > /dev/null 2>&1 &
done
$TAUT master --ros-args -p robot:=$robot -p circle.radius:=0.0 {master_args} > /dev/null 2>&1 &
sleep 2
$PY tests/interop/ros2_taut_msgs.py {mode}
echo "{{\"peer_exit\": $?}}"
kill -INT $(jobs -p); wait
"#
    )
}

#[test]
fn rclpy_moves_the_ee_through_the_built_move_to_and_echoes_cable_commands() {
    let Some(py) = common::python("rclpy, action_msgs.msg") else {
        return;
    };
    let Some(install) = built(&py) else {
        return;
    };
    let script = with_fleet("", "move 0.04 0.02 0.53 1.5");
    let Some((docs, err)) = run(&py, &install, &script) else {
        return;
    };
    assert!(docs.iter().any(|d| d["peer_exit"] == 0), "{docs:?}\n{err}");
    let m = docs
        .iter()
        .find(|d| d.get("commands").is_some())
        .expect("the peer's report");
    assert_eq!(m["accepted"], true, "{m}");
    assert_eq!(m["result"]["success"], true, "{m}");
    assert!(
        m["result"]["position_error"].as_f64().unwrap() < 1e-6,
        "{m}"
    );
    assert!(m["feedback"].as_u64().unwrap() > 0, "{m}");
    // 100 Hz while the move runs: well over a hundred, in order.
    assert!(m["commands"].as_u64().unwrap() > 100, "{m}");
    assert_eq!(m["names"], serde_json::json!(["cable_1", "cable_2"]));
    assert_eq!(m["sequences_increase"], true, "{m}");
    let t = &m["tensions"];
    assert!(
        t[0].as_f64().unwrap() >= 0.5 && t[1].as_f64().unwrap() <= 5.0,
        "{m}"
    );
}

#[test]
fn rclpy_follows_a_path_through_the_built_follow_path_with_feedback_and_a_cancel() {
    let Some(py) = common::python("rclpy, action_msgs.msg, nav_msgs.msg") else {
        return;
    };
    let Some(install) = built(&py) else {
        return;
    };
    let script = with_fleet("-p hold_time:=0.0", "follow 1.5");
    let Some((docs, err)) = run(&py, &install, &script) else {
        return;
    };
    assert!(docs.iter().any(|d| d["peer_exit"] == 0), "{docs:?}\n{err}");
    let m = docs
        .iter()
        .find(|d| d.get("accepted").is_some())
        .expect("the peer's report");
    // The NaN goal: ended at once with the refusal as its result (ABORTED).
    assert_eq!(m["refused"]["status"], 6, "{m}");
    assert_eq!(m["refused"]["result"], "refused", "{m}");
    let why = m["refused"]["message"].as_str().unwrap();
    assert!(why.contains("pose 1 is not finite"), "{m}");
    // The L: accepted, feedback at 10 Hz until the cancel, which the
    // master took (ERROR_NONE) and ended as CANCELED after its stop.
    assert_eq!(m["accepted"], true, "{m}");
    assert_eq!(m["cancel_code"], 0, "{m}");
    assert_eq!(m["status"], 5, "{m}");
    assert_eq!(m["result"]["result"], "canceled", "{m}");
    assert!(m["result"]["duration"].as_f64().unwrap() > 4.0, "{m}");
    let n = m["feedback"].as_u64().unwrap();
    assert!((10..=40).contains(&n), "{m}");
    let f = &m["last_feedback"];
    assert_eq!(f["pose_index"], 0, "canceled on the first side: {m}");
    assert!(f["time"].as_f64().unwrap() > 0.5, "{m}");
    assert!(f["min_margin"].as_f64().unwrap() > 0.2, "{m}");
    assert!(f["tracking_error"].as_f64().unwrap() < 0.01, "{m}");
    // /ee_path: the task's path at 0.1 s, latched, in the world frame.
    assert!(m["ee_path"].as_u64().unwrap() > 40, "{m}");
    assert_eq!(m["ee_path_frame"], "world", "{m}");
}

#[test]
fn rclpy_calibrates_a_real_log_through_the_built_calibrate_action() {
    let Some(py) = common::python("rclpy, action_msgs.msg") else {
        return;
    };
    let Some(csv) = common::irma4u_log("sc_8_medium_a.csv") else {
        return;
    };
    let Some(install) = built(&py) else {
        return;
    };
    let root = common::scratch("interface-calibrate");
    let bag = root.join("sc8");
    let out = common::import_csv(&repo().join("params/import/irma4u_csv.yaml"), &csv, &bag);
    assert!(out.status.success());
    let robot = repo().join("params/robots/uacdpr_irma4u.yaml");
    let offline = common::calibrate("initial-pose", &robot, &bag, &[]);
    let offline: Value = serde_json::from_slice(&offline.stdout).expect("offline estimate");
    let script = format!(
        "$TAUT calibration --ros-args -r __ns:=/irma4u -p robot:=params/robots/uacdpr_irma4u.yaml > /dev/null 2>&1 &\nsleep 1\n\
         $TAUT bag play {bag} --rate 25 --delay 1.5 2>/dev/null\nsleep 0.5\n\
         $PY tests/interop/ros2_taut_msgs.py calibrate /irma4u/calibrate\necho \"{{\\\"peer_exit\\\": $?}}\"\n\
         kill -INT $(jobs -p); wait",
        bag = bag.display()
    );
    let Some((docs, err)) = run(&py, &install, &script) else {
        return;
    };
    assert!(docs.iter().any(|d| d["peer_exit"] == 0), "{docs:?}\n{err}");
    let r = docs
        .iter()
        .find(|d| d.get("accepted").is_some())
        .expect("the peer's result");
    assert_eq!(r["success"], true, "{r}");
    assert_eq!(r["samples_used"], offline["k"], "{r}");
    let (a, b) = (
        r["zeta0"].as_array().unwrap(),
        offline["zeta0"].as_array().unwrap(),
    );
    for (x, y) in a.iter().zip(b) {
        assert!(
            (x.as_f64().unwrap() - y.as_f64().unwrap()).abs() < 1e-12,
            "{r}\n{offline}"
        );
    }
    let _ = std::fs::remove_dir_all(&root);
}
