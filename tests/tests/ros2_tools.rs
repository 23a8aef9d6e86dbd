//! taut as ROS 2's tools see it, through independent peers in private
//! network namespaces: a tf2-style listener (Cyclone DDS with tf2_ros's
//! QoS; PyPI has no tf2_msgs for rclpy) hears one connected TF tree.

mod common;

use std::collections::BTreeMap;

use common::{in_netns, json_lines, repo};
use serde_json::Value;

fn f(v: &Value) -> f64 {
    v.as_f64().unwrap_or_else(|| panic!("not a number: {v}"))
}

fn vec_of(v: &Value) -> Vec<f64> {
    v.as_array().unwrap().iter().map(f).collect()
}

fn yaw(q: &[f64]) -> f64 {
    (2.0 * (q[3] * q[2] + q[0] * q[1])).atan2(1.0 - 2.0 * (q[1] * q[1] + q[2] * q[2]))
}

#[test]
fn a_tf2_listener_hears_one_connected_tree() {
    let Some(py) = common::python("cyclonedds.domain") else {
        return;
    };
    // The listener joins 4 s into the run: the fixed frames reach it only
    // if /tf_static is transient local.
    let script = r#"
tmp=$(mktemp -d)
$TAUT fleet run --scenario params/scenarios/mcdpr_parked_hold.yaml --duration 8 > $tmp/fleet.out &
fleet=$!
sleep 4
$PY tests/interop/tf_listener.py 2
echo "{\"listener_exit\": $?}"
wait $fleet
echo "{\"fleet_exit\": $?}"
"#;
    let py = py.display().to_string();
    let Some(out) = in_netns(script, &[("PY", &py)]) else {
        return;
    };
    let docs = json_lines(&out);
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        docs.iter().any(|d| d["listener_exit"] == 0),
        "{docs:?}\n{err}"
    );
    assert!(docs.iter().any(|d| d["fleet_exit"] == 0), "{docs:?}\n{err}");
    let tree = docs
        .iter()
        .find(|d| d.get("static").is_some())
        .expect("the listener's tree");

    let path = repo().join("params/robots/mcdpr_4base_8cable.yaml");
    let robot = taut_core::model::parse_robot(
        &std::fs::read_to_string(&path).unwrap(),
        &path.display().to_string(),
    )
    .unwrap();

    // Every frame has one parent; each chain ends at world.
    let mut parent: BTreeMap<String, String> = BTreeMap::new();
    let fixed = tree["static"].as_array().unwrap();
    let moving = tree["dynamic"].as_object().unwrap();
    for t in fixed.iter().chain(moving.values().map(|d| &d["last"])) {
        let (p, c) = (t["parent"].as_str().unwrap(), t["child"].as_str().unwrap());
        if let Some(old) = parent.insert(c.to_string(), p.to_string()) {
            assert_eq!(old, p, "{c} has two parents");
        }
    }
    for child in parent.keys() {
        let mut at = child.as_str();
        for _ in 0..10 {
            match parent.get(at) {
                Some(p) => at = p,
                None => break,
            }
        }
        assert_eq!(at, "world", "{child} does not hang from world: {parent:?}");
    }
    // 4 odom + 8 pulleys fixed; 4 bases + ee + ee_true moving.
    assert_eq!(fixed.len(), 12, "{fixed:?}");
    assert_eq!(moving.len(), 6, "{:?}", moving.keys());

    let find = |p: &str, c: &str| {
        fixed
            .iter()
            .find(|t| t["parent"] == p && t["child"] == c)
            .unwrap_or_else(|| panic!("no fixed {p} -> {c}"))
    };
    for base in &robot.bases {
        let t = find("world", &format!("base_{}_odom", base.id));
        let (xyz, q) = (vec_of(&t["t"]), vec_of(&t["q"]));
        assert!((xyz[0] - base.pose.x).abs() < 1e-9 && (xyz[1] - base.pose.y).abs() < 1e-9);
        assert!((yaw(&q) - base.pose.yaw).abs() < 1e-9);
        // Parked: the base stays within 2 cm and 1 deg of where it started.
        let m = &moving[&format!("base_{0}_odom>base_{0}", base.id)];
        assert!(m["count"].as_u64().unwrap() >= 40, "{m}");
        let (xyz, q) = (vec_of(&m["last"]["t"]), vec_of(&m["last"]["q"]));
        assert!(xyz[0].hypot(xyz[1]) < 0.02 && yaw(&q).abs() < 0.0175, "{m}");
    }
    for c in &robot.cables {
        let b = robot.bases[c.base.unwrap()].id;
        let t = find(&format!("base_{b}"), &format!("base_{b}_pulley_{}", c.id));
        let xyz = vec_of(&t["t"]);
        for (a, want) in xyz.iter().zip(c.pulley.d.iter()) {
            assert!((a - want).abs() < 1e-9, "{t}");
        }
    }
    // The master's EE and the simulator's agree within 5 mm.
    let (ee, truth) = (&moving["world>ee"], &moving["world>ee_true"]);
    assert!(ee["count"].as_u64().unwrap() >= 100, "{ee}");
    assert!(truth["count"].as_u64().unwrap() >= 100, "{truth}");
    let (a, b) = (vec_of(&ee["last"]["t"]), vec_of(&truth["last"]["t"]));
    let d = ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2)).sqrt();
    assert!(d < 0.005, "ee {a:?} vs ee_true {b:?}");
}

/// The fleet as rclpy sees it: its nodes in the graph, standard types on
/// the standard topics, and /rosout lines from every node at the level
/// `--log-level` gives.
#[test]
fn rclpy_sees_the_graph_and_each_nodes_rosout() {
    let Some(py) = common::python("rclpy, rcl_interfaces.msg") else {
        return;
    };
    // Base 2 logs at warn only: its start-up line (info) must not appear.
    let script = r#"
export RMW_IMPLEMENTATION=rmw_fastrtps_cpp
robot=params/robots/mcdpr_4base_8cable.yaml
tmp=$(mktemp -d)
$TAUT sim --ros-args -p scenario:=params/scenarios/mcdpr_exact_geometry.yaml > $tmp/sim.out 2>&1 &
for b in 1 2 3 4; do
  level=info; [ $b = 2 ] && level=warn
  $TAUT base --ros-args -r __ns:=/base_$b -r __node:=base -p robot:=$robot -p base_id:=$b -p cable_ea:=1000.0 --log-level $level > $tmp/base_$b.out 2>&1 &
done
$TAUT master --ros-args -p robot:=$robot -p circle.radius:=0.0 > $tmp/master.out 2>&1 &
sleep 2
$PY tests/interop/ros2_peer.py watch 3
echo "{\"peer_exit\": $?}"
kill -INT $(jobs -p); wait
cat $tmp/base_1.out >&2
"#;
    let py = py.display().to_string();
    let Some(out) = in_netns(script, &[("PY", &py)]) else {
        return;
    };
    let docs = json_lines(&out);
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(docs.iter().any(|d| d["peer_exit"] == 0), "{docs:?}\n{err}");
    let seen = docs
        .iter()
        .find(|d| d.get("nodes").is_some())
        .expect("the peer's view");
    let nodes: Vec<&str> = seen["nodes"]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v.as_str().unwrap())
        .collect();
    for n in [
        "/sim",
        "/master",
        "/base_1/base",
        "/base_2/base",
        "/base_3/base",
        "/base_4/base",
    ] {
        assert!(nodes.contains(&n), "{n} not in {nodes:?}");
    }
    let types = |t: &str| seen["topics"][t].as_array().cloned().unwrap_or_default();
    for (topic, ty) in [
        ("/tf", "tf2_msgs/msg/TFMessage"),
        ("/tf_static", "tf2_msgs/msg/TFMessage"),
        ("/rosout", "rcl_interfaces/msg/Log"),
        ("/base_1/cable_state", "sensor_msgs/msg/JointState"),
        ("/base_1/odom", "nav_msgs/msg/Odometry"),
        ("/base_1/cable_command", "taut_msgs/msg/CableCommand"),
        ("/diagnostics", "diagnostic_msgs/msg/DiagnosticArray"),
    ] {
        assert_eq!(types(topic), [Value::from(ty)], "{topic}");
    }
    let rosout = seen["rosout"].as_array().unwrap();
    let from = |name: &str| {
        rosout
            .iter()
            .filter(|l| l["name"] == name)
            .collect::<Vec<_>>()
    };
    let base_1 = from("base_1.base");
    assert!(
        base_1.iter().any(|l| l["level"] == 20
            && l["msg"]
                .as_str()
                .unwrap()
                .starts_with("base 1: cables [\"cable_1\", \"cable_2\"]")),
        "{rosout:?}"
    );
    assert!(
        from("master").iter().any(|l| l["level"] == 20),
        "{rosout:?}"
    );
    // --log-level warn: nothing below warn from base 2.
    assert!(
        from("base_2.base")
            .iter()
            .all(|l| l["level"].as_u64().unwrap() >= 30),
        "{rosout:?}"
    );
    // And the same line on the console, in ROS 2's format.
    assert!(
        err.lines()
            .any(|l| l.starts_with("[INFO] [") && l.contains("] [base_1.base]: base 1: cables")),
        "{err}"
    );
}
