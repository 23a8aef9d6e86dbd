//! Interop with Cyclone DDS (PyPI `cyclonedds`, ROS 2 type names): a Cyclone
//! reader receives a base's cable state with the right values, and a Cyclone
//! writer's EE target is followed by the master. Inside a private network
//! namespace. Needs a Python with cyclonedds: $TAUT_PYTHON, or the repo's
//! .venv that `tests/run-all` creates; skipped with a message otherwise.

mod common;

use common::{in_netns, json_lines, repo};
use serde_json::Value;

fn model(args: &[&str]) -> Value {
    let out = common::taut(args);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout).unwrap()
}

#[test]
fn cyclone_reads_cable_state_and_drives_the_master() {
    let Some(py) = common::python("cyclonedds.domain") else {
        return;
    };
    let script = r#"
robot=params/robots/mcdpr_4base_8cable.yaml
tmp=$(mktemp -d)
$TAUT sim --ros-args -p scenario:=params/scenarios/mcdpr_exact_geometry.yaml > $tmp/sim.out &
for b in 1 2 3 4; do
  $TAUT base --ros-args -r __ns:=/base_$b -p robot:=$robot -p base_id:=$b -p cable_ea:=1000.0 -p home_pose:=[0.0,0.0,0.5,0.0,0.0,0.0] > $tmp/base_$b.out &
done
$TAUT master --ros-args -p robot:=$robot -p circle.radius:=0.0 > $tmp/master.out &
master=$!
sleep 1
$PY tests/interop/cyclone_peer.py read-cable-state /base_1/cable_state 5 10
echo "{\"reader_exit\": $?}"
$PY tests/interop/cyclone_peer.py write-target 0.05 0.03 0.52 3.5
kill -INT $master; wait $master
sleep 0.3
kill -INT $(jobs -p); wait
cat $tmp/master.out $tmp/sim.out
"#;
    let py = py.display().to_string();
    let Some(out) = in_netns(script, &[("PY", &py)]) else {
        return;
    };
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let docs = json_lines(&out);
    let states: Vec<&Value> = docs
        .iter()
        .filter(|d| d.get("position").is_some())
        .collect();
    assert!(
        docs.iter().any(|d| d["reader_exit"] == 0),
        "{docs:?}\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert_eq!(states.len(), 5);

    // Independent values from the model at the home pose: lengths from the
    // IK, tensions from the exact TDA, for base 1's cables (1 and 2).
    let robot = repo()
        .join("params/robots/mcdpr_4base_8cable.yaml")
        .display()
        .to_string();
    let ik = model(&[
        "model",
        "ik",
        "--robot",
        &robot,
        "--pose",
        "0,0,0.5,0,0,0",
        "--json",
    ]);
    let tda = model(&[
        "model",
        "tda",
        "--robot",
        &robot,
        "--pose",
        "0,0,0.5,0,0,0",
        "--method",
        "exact",
        "--json",
    ]);
    for s in states {
        assert_eq!(s["name"], serde_json::json!(["cable_1", "cable_2"]));
        for k in 0..2 {
            let (l, t) = (
                s["position"][k].as_f64().unwrap(),
                s["effort"][k].as_f64().unwrap(),
            );
            let (l_ref, t_ref) = (
                ik["lengths"][k].as_f64().unwrap(),
                tda["tensions"][k].as_f64().unwrap(),
            );
            assert!(
                (l - l_ref).abs() < 2e-3,
                "cable {k}: length {l} vs model {l_ref}"
            );
            assert!(
                (t - t_ref).abs() < 0.2,
                "cable {k}: tension {t} vs TDA {t_ref}"
            );
        }
    }
    let master = docs
        .iter()
        .find(|d| d["node"] == "master")
        .expect("master summary");
    let r: Vec<f64> = master["final_reference"]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v.as_f64().unwrap())
        .collect();
    assert!(
        (r[0] - 0.05).abs() < 1e-9 && (r[1] - 0.03).abs() < 1e-9 && (r[2] - 0.52).abs() < 1e-9,
        "{r:?}"
    );
    let sim = docs
        .iter()
        .find(|d| d["node"] == "sim")
        .expect("sim summary");
    assert!(
        sim["ee_tracking_error"]["max"].as_f64().unwrap() < 0.005,
        "{sim}"
    );
}
