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

/// Runs `script` in a private network namespace with `$PY` the venv's
/// Python; each of `exits` is a `{"<name>": $?}` line the script prints,
/// which must be 0. The JSON lines printed, and stderr.
fn run(py: &std::path::Path, script: &str, exits: &[&str]) -> Option<(Vec<Value>, String)> {
    // One at a time: the nodes run in real time on two cores.
    static ONE: std::sync::Mutex<()> = std::sync::Mutex::new(());
    let _one = ONE.lock().unwrap_or_else(|e| e.into_inner());
    // The peers are the instruments: at nice -10 (root; elsewhere nice
    // warns and runs them as they are) a loaded machine starves the fleet
    // they measure, not them (with two busy loops beside the suite, a peer
    // counted 3 marker arrays in 2 s where 8 are asked, a listener 36 TF
    // samples where 40 are).
    let py = format!("nice -n -10 {}", py.display());
    let out = in_netns(script, &[("PY", &py)])?;
    let docs = json_lines(&out);
    let err = String::from_utf8_lossy(&out.stderr).into_owned();
    for e in exits {
        assert!(docs.iter().any(|d| d[*e] == 0), "{e}: {docs:?}\n{err}");
    }
    Some((docs, err))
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
    let Some((docs, _)) = run(&py, script, &["listener_exit", "fleet_exit"]) else {
        return;
    };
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
    // The master's EE and the simulator's agree within 5 mm, plus what the
    // EE travels between their last samples' stamps (the master's circle,
    // 5 cm in 10 s: 31 mm/s; a loaded machine delivers them apart).
    let (ee, truth) = (&moving["world>ee"], &moving["world>ee_true"]);
    assert!(ee["count"].as_u64().unwrap() >= 100, "{ee}");
    assert!(truth["count"].as_u64().unwrap() >= 100, "{truth}");
    let (a, b) = (vec_of(&ee["last"]["t"]), vec_of(&truth["last"]["t"]));
    let apart =
        (ee["last"]["stamp"].as_f64().unwrap() - truth["last"]["stamp"].as_f64().unwrap()).abs();
    let d = ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2)).sqrt();
    let speed = std::f64::consts::TAU * 0.05 / 10.0;
    assert!(apart < 0.5, "stamps {apart} s apart");
    assert!(
        d < 0.005 + speed * apart,
        "ee {a:?} vs ee_true {b:?}, {apart} s apart"
    );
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
    let Some((docs, err)) = run(&py, script, &["peer_exit"]) else {
        return;
    };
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
    // The RViz config and the Foxglove layout name topics the fleet has.
    let rviz = std::fs::read_to_string(repo().join("params/viz/taut.rviz")).unwrap();
    let rviz_topics: Vec<&str> = rviz
        .lines()
        .filter_map(|l| l.trim().strip_prefix("Value: /"))
        .collect();
    assert_eq!(rviz_topics, ["robot_description", "robot_markers"]);
    let layout: Value = serde_json::from_str(
        &std::fs::read_to_string(repo().join("params/viz/foxglove_layout.json")).unwrap(),
    )
    .unwrap();
    let mut layout_topics: Vec<String> = layout["configById"]["3D!taut"]["topics"]
        .as_object()
        .unwrap()
        .keys()
        .map(|k| k.trim_start_matches('/').to_string())
        .collect();
    for p in layout["configById"]["Plot!tensions"]["paths"]
        .as_array()
        .unwrap()
    {
        let path = p["value"].as_str().unwrap();
        layout_topics.push(
            path.split('.')
                .next()
                .unwrap()
                .trim_start_matches('/')
                .to_string(),
        );
    }
    for t in rviz_topics
        .iter()
        .map(|t| t.to_string())
        .chain(layout_topics)
    {
        assert!(
            !types(&format!("/{t}")).is_empty(),
            "/{t} is not in the graph"
        );
    }
    assert_eq!(
        types("/robot_markers"),
        [Value::from("visualization_msgs/msg/MarkerArray")]
    );
    assert_eq!(
        types("/robot_description"),
        [Value::from("std_msgs/msg/String")]
    );
    // And the same line on the console, in ROS 2's format.
    assert!(
        err.lines()
            .any(|l| l.starts_with("[INFO] [") && l.contains("] [base_1.base]: base 1: cables")),
        "{err}"
    );
}

/// Live parameters through rclpy's set_parameters: a live value in range
/// is taken (and announced on /parameter_events), one out of range, of the
/// wrong type or read only at start-up is refused with the reason and
/// nothing changes; `taut param set` does the same, and `taut param dump`
/// writes a params file a new node loads back to the same values.
#[test]
fn set_parameters_takes_live_values_and_refuses_the_rest_with_a_reason() {
    let Some(py) = common::python("rclpy, rcl_interfaces.srv") else {
        return;
    };
    let script = r#"
export RMW_IMPLEMENTATION=rmw_fastrtps_cpp
robot=params/robots/mcdpr_4base_8cable.yaml
tmp=$(mktemp -d)
$TAUT base --ros-args -r __ns:=/base_1 -r __node:=base -p robot:=$robot -p base_id:=1 -p cable_ea:=1000.0 -p htlca:=true 2> $tmp/base.err > /dev/null &
sleep 1
$PY tests/interop/ros2_peer.py set /base_1/base htlca_tau=0.3 htlca_tau=-1.0 htlca_tau='"fast"' rate=100.0 htlca_max_correction=0.02
echo "{\"peer_exit\": $?}"
$TAUT param set /base_1/base htlca_ramp_time 2.5
echo "{\"set_exit\": $?}"
$TAUT param set /base_1/base htlca_ramp_time -3.0 2> $tmp/refused
echo "{\"refused_exit\": $(( $? == 1 ? 0 : 1 ))}"
printf '{"refusal": %s}\n' "$(head -c 400 $tmp/refused | python3 -c 'import json,sys; print(json.dumps(sys.stdin.read()))')"
$TAUT param dump /base_1/base -o $tmp/dump.yaml
echo "{\"dump_exit\": $?}"
$TAUT param dump /base_1/base --json
kill -INT %1; wait
# The dump loads back: a second node from it alone.
sed -i 's|^/base_1/base:|/base_9/base:|' $tmp/dump.yaml
$TAUT base --ros-args -r __ns:=/base_9 -r __node:=base --params-file $tmp/dump.yaml > /dev/null 2> $tmp/reload.err &
sleep 1
$TAUT param dump /base_9/base --json
kill -INT %1; wait
echo "{\"reload_exit\": $?}"
cat $tmp/base.err $tmp/reload.err >&2
"#;
    let Some((docs, err)) = run(
        &py,
        script,
        &[
            "peer_exit",
            "set_exit",
            "refused_exit",
            "dump_exit",
            "reload_exit",
        ],
    ) else {
        return;
    };
    let peer = docs
        .iter()
        .find(|d| d.get("results").is_some())
        .expect("the peer's sets");
    let results = peer["results"].as_array().unwrap();
    let ok: Vec<bool> = results
        .iter()
        .map(|r| r["successful"].as_bool().unwrap())
        .collect();
    assert_eq!(ok, [true, false, false, false, true], "{results:?}");
    let reason = |k: usize| results[k]["reason"].as_str().unwrap().to_string();
    assert!(reason(1).contains("htlca_tau"), "{}", reason(1));
    assert!(reason(2).to_lowercase().contains("type"), "{}", reason(2));
    assert!(reason(3).contains("read at start-up"), "{}", reason(3));
    // The refused values changed nothing.
    assert_eq!(peer["values"]["htlca_tau"], 0.3, "{peer}");
    assert_eq!(peer["values"]["rate"], 500.0, "{peer}");
    // Each accepted set is announced, the refused ones not.
    let events: Vec<&Value> = peer["events"].as_array().unwrap().iter().collect();
    assert!(
        events.iter().any(|e| e["changed"]["htlca_tau"] == 0.3),
        "{events:?}"
    );
    assert!(
        events
            .iter()
            .any(|e| e["changed"]["htlca_max_correction"] == 0.02),
        "{events:?}"
    );
    assert!(
        !events.iter().any(|e| e["changed"]["htlca_tau"] == -1.0),
        "{events:?}"
    );
    assert!(
        docs.iter().any(|d| d["refusal"]
            .as_str()
            .is_some_and(|r| r.contains("htlca_ramp_time"))),
        "{docs:?}"
    );
    // The node took them: its log says so.
    assert!(err.contains("HTLCA retuned: tau 0.3 s"), "{err}");
    // The dump of the running node and of the node loaded from it agree.
    let dumps: Vec<&Value> = docs.iter().filter(|d| d.get("base_id").is_some()).collect();
    assert_eq!(dumps.len(), 2, "{docs:?}\n{err}");
    let (a, b) = (dumps[0].as_object().unwrap(), dumps[1].as_object().unwrap());
    assert_eq!(a["htlca_ramp_time"], 2.5, "{a:?}");
    for (k, v) in a {
        assert_eq!(b.get(k), Some(v), "{k}");
    }
    assert_eq!(a.len(), b.len());
}

/// The robot as RViz or Foxglove would draw it, through rclpy: the URDF
/// names every frame of the TF tree, and the markers show each cable from
/// its pulley to the EE coloured by a tension inside its band, with its
/// label, the pulleys, the EE and the bases. The winch drums are the URDF's
/// continuous joints, and the bases publish them on /joint_states as
/// robot_state_publisher takes them.
#[test]
fn rclpy_gets_the_robot_description_and_its_markers() {
    let Some(py) = common::python("rclpy, visualization_msgs.msg, std_msgs.msg, sensor_msgs.msg")
    else {
        return;
    };
    let script = r#"
export RMW_IMPLEMENTATION=rmw_fastrtps_cpp
tmp=$(mktemp -d)
$TAUT fleet run --scenario params/scenarios/mcdpr_parked_hold.yaml --duration 8 > $tmp/fleet.out &
fleet=$!
sleep 4
$PY tests/interop/ros2_peer.py scene 2
echo "{\"peer_exit\": $?}"
wait $fleet
echo "{\"fleet_exit\": $?}"
"#;
    let Some((docs, _)) = run(&py, script, &["peer_exit", "fleet_exit"]) else {
        return;
    };
    let seen = docs
        .iter()
        .find(|d| d.get("markers").is_some())
        .expect("the peer's scene");
    // 10 Hz for 2 s: a stream, not one latched sample. The Python peer
    // spins on cores the fleet keeps busy: 11 once in a full test run.
    let arrays = seen["marker_arrays"].as_u64().unwrap();
    assert!((8..=25).contains(&arrays), "{arrays} marker arrays in 2 s");
    let links: Vec<&str> = seen["links"]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v.as_str().unwrap())
        .collect();
    for b in 1..=4 {
        assert!(links.contains(&format!("base_{b}").as_str()), "{links:?}");
    }
    for (b, c) in [
        (1, 1),
        (1, 2),
        (2, 3),
        (2, 4),
        (3, 5),
        (3, 6),
        (4, 7),
        (4, 8),
    ] {
        let l = format!("base_{b}_pulley_{c}");
        assert!(links.contains(&l.as_str()), "{l} not in {links:?}");
    }
    assert!(
        links.contains(&"ee") && links.contains(&"world"),
        "{links:?}"
    );
    // The drums: 8 continuous joints, all of them on /joint_states (4 bases
    // at 50 Hz for 2 s: 400 messages; the peer spins on busy cores), each
    // angle the length paid out since power-on over the 10 mm drum: parked
    // and holding, within 1 m of it.
    let drums: Vec<String> = (1..=8).map(|c| format!("drum_{c}")).collect();
    assert_eq!(
        seen["continuous_joints"],
        serde_json::json!(drums),
        "{seen}"
    );
    let js = &seen["joint_states"];
    let messages = js["messages"].as_u64().unwrap();
    assert!(
        (150..=450).contains(&messages),
        "{messages} joint states in 2 s"
    );
    for d in &drums {
        let angle = js["last"][d].as_f64().unwrap_or(f64::NAN);
        assert!(angle.abs() < 100.0, "{d}: {angle} rad");
    }

    let markers = seen["markers"].as_array().unwrap();
    let of = |ns: &str| markers.iter().filter(|m| m["ns"] == ns).collect::<Vec<_>>();
    assert!(markers.iter().all(|m| m["frame"] == "world"), "{markers:?}");
    let cables = of("cables");
    assert_eq!(cables.len(), 1);
    let points = cables[0]["points"].as_array().unwrap();
    let colors = cables[0]["colors"].as_array().unwrap();
    assert_eq!((points.len(), colors.len()), (16, 16));
    let ee = of("ee")[0]["points"].clone();
    assert!(ee.as_array().unwrap().is_empty());
    for k in 0..8 {
        let (p, a) = (&points[2 * k], &points[2 * k + 1]);
        // Pulleys at 1.0 or 0.1 m on the masts, anchors on the EE near 0.5 m.
        let pz = p[2].as_f64().unwrap();
        assert!((pz - 1.0).abs() < 0.01 || (pz - 0.1).abs() < 0.01, "{p}");
        assert!((a[2].as_f64().unwrap() - 0.5).abs() < 0.08, "{a}");
        // Parked under HTLCA every tension is inside [T_min, T_max]: not
        // red, not grey.
        let c = &colors[2 * k];
        assert!(
            c != &serde_json::json!([1.0, 0.0, 0.0, 1.0]),
            "cable {}: {c}",
            k + 1
        );
        assert!(
            c != &serde_json::json!([
                0.6000000238418579,
                0.6000000238418579,
                0.6000000238418579,
                1.0
            ]),
            "cable {}: {c}",
            k + 1
        );
    }
    let labels = of("tensions");
    assert_eq!(labels.len(), 8);
    for l in labels {
        let t = l["text"].as_str().unwrap();
        let n: f64 = t
            .rsplit(": ")
            .next()
            .and_then(|v| v.strip_suffix(" N"))
            .and_then(|v| v.parse().ok())
            .unwrap_or_else(|| panic!("{t}"));
        assert!((0.5..=5.0).contains(&n), "{t}");
    }
    assert_eq!(of("pulleys")[0]["points"].as_array().unwrap().len(), 8);
    assert_eq!(of("bases").len(), 4);
    assert_eq!(of("ee").len(), 1);
}

/// use_sim_time: a real log played with `--clock` into the calibration
/// node runs it on the bag's time (its log lines are stamped with the
/// bag's last /clock, not today), its estimate is the offline one, and the
/// only /clock type in the graph is rosgraph_msgs/msg/Clock.
#[test]
fn a_bag_played_with_clock_runs_the_calibration_node_on_the_bags_time() {
    let Some(py) = common::python("rclpy, rcl_interfaces.msg") else {
        return;
    };
    let Some(csv) = common::irma4u_log("sc_8_medium_a.csv") else {
        return;
    };
    let root = common::scratch("sim-time");
    let bag = root.join("sc8");
    let out = common::import_csv(&repo().join("params/import/irma4u_csv.yaml"), &csv, &bag);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let info = common::taut(&["bag", "info", &bag.display().to_string(), "--json"]);
    let info: Value = serde_json::from_slice(&info.stdout).unwrap();
    let end =
        (info["start_ns"].as_i64().unwrap() + (f(&info["duration_s"]) * 1e9) as i64) as f64 * 1e-9;
    let script = format!(
        "export RMW_IMPLEMENTATION=rmw_fastrtps_cpp\n\
         $TAUT calibration --ros-args -r __ns:=/irma4u -p robot:=params/robots/uacdpr_irma4u.yaml -p use_sim_time:=true > /dev/null 2>&1 &\ncal=$!\n\
         $PY tests/interop/ros2_peer.py watch 14 > {root}/peer.json &\npeer=$!\nsleep 1\n\
         $TAUT bag play {bag} --rate 25 --clock 100 --delay 1.5 2>/dev/null\nsleep 0.5\n\
         $TAUT action calibrate --name /irma4u/calibrate --timeout 30\n\
         $TAUT param dump /irma4u/calibration --json\n\
         wait $peer\necho \"{{\\\"peer_exit\\\": $?}}\"\ncat {root}/peer.json\nkill -INT $cal; wait $cal",
        root = root.display(),
        bag = bag.display()
    );
    let Some((docs, err)) = run(&py, &script, &["peer_exit"]) else {
        return;
    };
    assert!(
        docs.iter().any(|d| d.get("zeta0").is_some()),
        "no estimate: {docs:?}\n{err}"
    );
    let params = docs
        .iter()
        .find(|d| d.get("use_sim_time").is_some())
        .expect("the node's parameters");
    assert_eq!(params["use_sim_time"], true);
    let seen = docs
        .iter()
        .find(|d| d.get("rosout").is_some())
        .expect("the peer's view");
    assert_eq!(
        seen["topics"]["/clock"],
        serde_json::json!(["rosgraph_msgs/msg/Clock"])
    );
    let estimated = seen["rosout"]
        .as_array()
        .unwrap()
        .iter()
        .find(|l| {
            l["name"] == "irma4u.calibration"
                && l["msg"].as_str().unwrap().starts_with("estimated:")
        })
        .unwrap_or_else(|| panic!("no estimate in /rosout: {seen}"));
    // The player's clock stands at the bag's last message for its tail
    // (a 100 Hz clock at --rate 25 otherwise steps 0.25 s of bag time, and
    // best effort may lose the last ticks). Today is far from it.
    let stamp = f(&estimated["stamp"]);
    assert!(
        (stamp - end).abs() < 1e-3,
        "stamped {stamp}, the bag ends at {end}"
    );
    let wall = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .unwrap()
        .as_secs_f64();
    assert!(
        (wall - end).abs() > 3600.0,
        "the bag's time is today's: the test shows nothing"
    );
    let _ = std::fs::remove_dir_all(&root);
}

/// Foxglove live: `taut fleet run --foxglove` serves the fleet's topics
/// over the Foxglove WebSocket protocol with their ros2msg schemas, and a
/// client that speaks it decodes the cable states, the markers and TF; a
/// node's own `--foxglove` does the same.
#[test]
fn a_foxglove_client_gets_the_fleets_topics_with_their_schemas() {
    let Some(py) = common::python("websockets, mcap_ros2._dynamic") else {
        return;
    };
    let script = r#"
tmp=$(mktemp -d)
$TAUT fleet run --scenario params/scenarios/mcdpr_parked_hold.yaml --duration 8 --foxglove 127.0.0.1:8765 > $tmp/fleet.out &
fleet=$!
sleep 3
$PY tests/interop/foxglove_client.py ws://127.0.0.1:8765 3 /base_1/cable_state /robot_markers /tf
echo "{\"client_exit\": $?}"
wait $fleet
echo "{\"fleet_exit\": $?}"
$TAUT sim --foxglove 127.0.0.1:8766 --ros-args -p scenario:=params/scenarios/mcdpr_parked_hold.yaml > /dev/null 2>&1 &
sleep 2
$PY tests/interop/foxglove_client.py ws://127.0.0.1:8766 2 /base_1/winch/joint_states
echo "{\"node_client_exit\": $?}"
kill -INT %1; wait
"#;
    let Some((docs, _)) = run(
        &py,
        script,
        &["client_exit", "fleet_exit", "node_client_exit"],
    ) else {
        return;
    };
    let views: Vec<&Value> = docs
        .iter()
        .filter(|d| d.get("channels").is_some())
        .collect();
    assert_eq!(views.len(), 2, "{docs:?}");
    let fleet = views[0];
    assert_eq!(fleet["server"], "taut");
    for (topic, ty) in [
        ("/base_1/cable_state", "sensor_msgs/msg/JointState"),
        ("/robot_markers", "visualization_msgs/msg/MarkerArray"),
        ("/tf", "tf2_msgs/msg/TFMessage"),
        ("/base_1/cable_command", "taut_msgs/msg/CableCommand"),
    ] {
        let c = &fleet["channels"][topic];
        assert_eq!(c["schemaName"], ty, "{topic}: {c}");
        assert_eq!(
            (c["encoding"].as_str(), c["schemaEncoding"].as_str()),
            (Some("cdr"), Some("ros2msg")),
            "{topic}"
        );
    }
    let m = &fleet["messages"];
    // cable_state at the base's 500 Hz, the markers at 10 Hz, for ~2-3 s.
    assert!(
        m["/base_1/cable_state"]["count"].as_u64().unwrap() > 300,
        "{m}"
    );
    assert!(m["/robot_markers"]["count"].as_u64().unwrap() >= 10, "{m}");
    assert!(m["/tf"]["count"].as_u64().unwrap() > 100, "{m}");
    let state = &m["/base_1/cable_state"]["last"];
    assert_eq!(
        state["name"],
        serde_json::json!(["cable_1", "cable_2"]),
        "{state}"
    );
    for t in state["effort"].as_array().unwrap() {
        assert!((0.5..=5.0).contains(&f(t)), "{state}");
    }
    let node = views[1];
    assert!(
        node["messages"]["/base_1/winch/joint_states"]["count"]
            .as_u64()
            .unwrap()
            > 100,
        "{node}"
    );
}

fn load_robot(name: &str) -> taut_core::model::Robot {
    let path = repo().join(format!("params/robots/{name}.yaml"));
    let text = std::fs::read_to_string(&path).unwrap();
    taut_core::model::parse_robot(&text, &path.display().to_string()).unwrap()
}

/// The port table of a node in namespace `ns`: (absolute topic, port).
fn resolved(ns: &str, ports: taut_core::node::ports::Ports) -> Vec<(String, Port)> {
    ports
        .0
        .into_iter()
        .map(|p| {
            let topic = if p.topic.starts_with('/') {
                p.topic.clone()
            } else {
                format!("{}/{}", ns.trim_end_matches('/'), p.topic)
            };
            (topic, p)
        })
        .collect()
}

/// Every node's port table as its core declares it, for the nodes the
/// script below starts with these parameters.
fn declared_tables() -> Vec<(String, Vec<(String, Port)>)> {
    use taut_core::node::base::{BaseCore, BaseParams};
    use taut_core::node::master::{MasterCore, MasterParams};
    use taut_core::node::sim::{SimCore, SimNodeParams};
    use taut_core::params::{ParamValue, Parameters};
    let given = |kv: &[(&str, ParamValue)], fqn: &str| {
        let kv: Vec<(String, ParamValue)> =
            kv.iter().map(|(k, v)| (k.to_string(), v.clone())).collect();
        Parameters::load(&[], &kv, fqn).unwrap()
    };
    let robot = load_robot("mcdpr_4base_8cable");
    let path = |p: &str| ParamValue::String(repo().join(p).display().to_string());
    let mut tables = Vec::new();
    let scenario_path = repo().join("params/scenarios/mcdpr_exact_geometry.yaml");
    let scenario = taut_core::sim::parse_scenario(
        &std::fs::read_to_string(&scenario_path).unwrap(),
        &scenario_path.display().to_string(),
    )
    .unwrap();
    let sim_params = SimNodeParams::from_params(&given(
        &[(
            "scenario",
            path("params/scenarios/mcdpr_exact_geometry.yaml"),
        )],
        "/sim",
    ))
    .unwrap();
    let sim = SimCore::new(sim_params, &scenario, &robot).unwrap();
    tables.push(("/sim".to_string(), resolved("/", sim.ports(&robot))));
    for b in 1..=4 {
        let fqn = format!("/base_{b}/base");
        let p = BaseParams::from_params(&given(
            &[
                ("robot", path("params/robots/mcdpr_4base_8cable.yaml")),
                ("base_id", ParamValue::Integer(b)),
                ("cable_ea", ParamValue::Double(1000.0)),
            ],
            &fqn,
        ))
        .unwrap();
        let core = BaseCore::new(p, &robot).unwrap();
        tables.push((fqn, resolved(&format!("/base_{b}"), core.ports())));
    }
    let p = MasterParams::from_params(&given(
        &[("robot", path("params/robots/mcdpr_4base_8cable.yaml"))],
        "/master",
    ))
    .unwrap();
    let master = MasterCore::new(p, robot.clone()).unwrap();
    tables.push(("/master".to_string(), resolved("/", master.ports())));
    let irma = load_robot("uacdpr_irma4u");
    let p = taut_calibration_node::params::InitialPoseParams::from_params(&given(
        &[],
        "/cal/calibration",
    ))
    .unwrap();
    let cal = taut_calibration_node::CalibrationCore::new(&p, irma).unwrap();
    tables.push((
        "/cal/calibration".to_string(),
        resolved("/cal", cal.ports()),
    ));
    tables
}

use taut_core::node::ports::{Direction, Port};

/// The transport test: every port of every node (sim, bases, master,
/// calibration), as its core's table declares it, is on the graph as a
/// ROS 2 peer (rclpy over Fast DDS) sees it: that node's endpoint on the
/// topic, of the table's type, reliability and durability. And no node has
/// an endpoint outside its table (its /rosout, parameter events and
/// actions aside, which the runtime serves for every node).
#[test]
fn every_node_opens_its_port_table_as_a_ros2_peer_sees_it() {
    let Some(py) = common::python("rclpy") else {
        return;
    };
    let script = r#"
export RMW_IMPLEMENTATION=rmw_fastrtps_cpp
robot=params/robots/mcdpr_4base_8cable.yaml
tmp=$(mktemp -d)
$TAUT sim --ros-args -p scenario:=params/scenarios/mcdpr_exact_geometry.yaml > $tmp/sim.out 2>&1 &
for b in 1 2 3 4; do
  $TAUT base --ros-args -r __ns:=/base_$b -p robot:=$robot -p base_id:=$b -p cable_ea:=1000.0 > $tmp/base_$b.out 2>&1 &
done
$TAUT master --ros-args -p robot:=$robot -p circle.radius:=0.0 > $tmp/master.out 2>&1 &
$TAUT calibration --ros-args -r __ns:=/cal -p robot:=params/robots/uacdpr_irma4u.yaml > $tmp/cal.out 2>&1 &
sleep 2
$PY tests/interop/ros2_peer.py endpoints 3
echo "{\"peer_exit\": $?}"
kill -INT $(jobs -p); wait
"#;
    let Some((docs, err)) = run(&py, script, &["peer_exit"]) else {
        return;
    };
    let seen = &docs
        .iter()
        .find(|d| d.get("endpoints").is_some())
        .unwrap_or_else(|| panic!("{docs:?}\n{err}"))["endpoints"];
    let mut checked = 0;
    for (node, table) in declared_tables() {
        for (topic, port) in &table {
            let side = match port.direction {
                Direction::In => "sub",
                Direction::Out => "pub",
            };
            let q = port.qos.topic_qos();
            let want = serde_json::json!({
                "node": node,
                "type": port.type_name,
                "reliable": q.reliable,
                "transient_local": q.transient_local,
            });
            let there = seen[topic.as_str()][side]
                .as_array()
                .is_some_and(|e| e.contains(&want));
            assert!(
                there,
                "{node}: {side} {topic} {want}\nseen: {}",
                seen[topic.as_str()]
            );
            checked += 1;
        }
        // Nothing of this node's outside its table.
        for (topic, sides) in seen.as_object().unwrap() {
            if topic == "/rosout" || topic == "/parameter_events" || topic.contains("/_action/") {
                continue;
            }
            for (side, direction) in [("pub", Direction::Out), ("sub", Direction::In)] {
                for e in sides[side].as_array().unwrap() {
                    if e["node"] == node.as_str() {
                        assert!(
                            table
                                .iter()
                                .any(|(t, p)| t == topic && p.direction == direction),
                            "{node} has a {side} on {topic} outside its table"
                        );
                    }
                }
            }
        }
    }
    // The sim's 27 ports, each base's 16 (with /joint_states and plan), the
    // master's 28 (with /ee_path and each base's plan) and the
    // calibration's 8.
    assert_eq!(checked, 27 + 4 * 16 + 28 + 8);
}

/// A managed node as a lifecycle manager drives it, from rclpy through
/// lifecycle_msgs: `taut sim` with `managed:=true` starts unconfigured and
/// publishes nothing until activated, each transition's state is what ROS 2
/// says, an invalid transition is refused as ROS 2 refuses it (success
/// false, the state kept), and every change is on ~/transition_event.
/// A lifecycle walk of the peer (`ros2_peer.py lifecycle`): per step, what
/// it asked, whether it succeeded, the state after it, the messages on the
/// topic it counted in the second after it and when it asked (unix time).
struct Walk {
    seen: Value,
    steps: Vec<(Value, bool, u64, u64, f64)>,
}

/// Start: unconfigured, silent. Activate from there: refused, nothing
/// changes. Configure: inactive, silent. Activate: active, streaming.
/// Deactivate, cleanup, shutdown: inactive, unconfigured, finalized.
fn walked(docs: &[Value], err: &str, streaming: u64) -> Walk {
    let seen = docs
        .iter()
        .find(|d| d.get("steps").is_some())
        .unwrap_or_else(|| panic!("{docs:?}\n{err}"))
        .clone();
    eprintln!("{seen}");
    let steps: Vec<(Value, bool, u64, u64, f64)> = seen["steps"]
        .as_array()
        .unwrap()
        .iter()
        .map(|s| {
            (
                s["ask"].clone(),
                s["success"].as_bool().unwrap(),
                s["state"].as_u64().unwrap(),
                s["messages"].as_u64().unwrap(),
                s["at"].as_f64().unwrap(),
            )
        })
        .collect();
    let want = [
        ("start".into(), true, 1),
        (3.into(), false, 1),
        (1.into(), true, 2),
        (3.into(), true, 3),
        (4.into(), true, 2),
        (2.into(), true, 1),
        (5.into(), true, 4),
    ];
    for (k, ((ask, ok, state, ..), (w_ask, w_ok, w_state))) in steps.iter().zip(&want).enumerate() {
        assert_eq!(
            (ask, *ok, *state),
            (w_ask, *w_ok, *w_state),
            "step {k}: {seen}"
        );
    }
    assert_eq!(steps.len(), want.len());
    let messages: Vec<u64> = steps.iter().map(|s| s.3).collect();
    assert_eq!(
        &messages[..3],
        [0, 0, 0],
        "nothing before activate: {messages:?}"
    );
    assert!(messages[3] > streaming, "active for 1 s: {messages:?}");
    assert!(
        messages[4..].iter().all(|&n| n < 20),
        "deactivated: {messages:?}"
    );
    Walk { seen, steps }
}

#[test]
fn rclpy_walks_a_managed_node_through_its_lifecycle() {
    let Some(py) = common::python("rclpy, lifecycle_msgs.srv, sensor_msgs.msg") else {
        return;
    };
    let script = r#"
export RMW_IMPLEMENTATION=rmw_fastrtps_cpp
tmp=$(mktemp -d)
$TAUT sim --ros-args -p scenario:=params/scenarios/mcdpr_exact_geometry.yaml -p managed:=true > $tmp/sim.out 2>&1 &
sim=$!
$PY tests/interop/ros2_peer.py lifecycle /sim /base_1/winch/joint_states
echo "{\"peer_exit\": $?}"
kill -INT $sim; wait $sim
"#;
    let Some((docs, err)) = run(&py, script, &["peer_exit"]) else {
        return;
    };
    let Walk { seen, .. } = walked(&docs, &err, 100);
    let available = &seen["available"];
    assert_eq!(available["1"], serde_json::json!([1, 5]), "{available}");
    assert_eq!(available["2"], serde_json::json!([2, 3, 6]), "{available}");
    assert_eq!(available["3"], serde_json::json!([4, 7]), "{available}");
    assert_eq!(available["4"], serde_json::json!([]), "{available}");
    assert_eq!(
        (seen["graph"].as_u64(), seen["states"].as_u64()),
        (Some(25), Some(11))
    );
    // Two changes per transition (into its transition state, out by its
    // outcome), none for the refused one.
    let events = seen["events"].as_array().unwrap();
    let first = serde_json::json!([[1, 1, 10], [10, 10, 2], [3, 2, 13], [30, 13, 3]]);
    assert_eq!(events.len(), 10, "{events:?}");
    assert_eq!(serde_json::json!(events[..4]), first, "{events:?}");
}

/// The base on emulated hardware, walked by rclpy: the servos' side logs
/// every register write, read against when each transition was asked.
#[test]
fn rclpy_walks_a_base_on_emulated_winches_and_nothing_moves_before_activate() {
    let Some(py) = common::python("rclpy, lifecycle_msgs.srv, sensor_msgs.msg") else {
        return;
    };
    let dir = common::scratch("managed-base-hw");
    let writes_log = dir.join("writes.csv");
    let script = format!(
        r#"
export RMW_IMPLEMENTATION=rmw_fastrtps_cpp
d={dir}
# Found as after a power-on: position mode (3), torque off.
$TAUT hw emulate dynamixel --link $d/ttyDXL --ids 11,12 --position 1000 --writes-log {log} > $d/dxl.out 2> $d/dxl.err &
dxl=$!
$TAUT hw emulate loadcell --link $d/ttyLC --raw 2500,2500 --noise 20 > $d/lc.out 2> $d/lc.err &
lc=$!
sleep 0.5
$TAUT base --ros-args -r __ns:=/base_1 -p robot:=params/robots/mcdpr_4base_8cable.yaml -p base_id:=1 \
  -p managed:=true -p hardware:=dynamixel -p dynamixel.port:=$d/ttyDXL -p dynamixel.ids:=[11,12] \
  -p dynamixel.torque_off_at_exit:=true -p loadcell.port:=$d/ttyLC -p loadcell.offset:=[0.0,0.0] \
  -p loadcell.gain:=[1000.0,1000.0] -p safety.tension_trips:=false > $d/base.out 2> $d/base.err &
base=$!
$PY tests/interop/ros2_peer.py lifecycle /base_1/base /base_1/winch/joint_states
echo "{{\"peer_exit\": $?}}"
kill -INT $base; wait $base
echo "{{\"base_exit\": $?}}"
kill -INT $dxl $lc; wait $dxl $lc
cat $d/base.err >&2
"#,
        dir = dir.display(),
        log = writes_log.display(),
    );
    let Some((docs, err)) = run(&py, &script, &["peer_exit", "base_exit"]) else {
        return;
    };
    // The base runs at 100 Hz while active.
    let Walk { steps, .. } = walked(&docs, &err, 50);
    let at = |k: usize| steps[k].4;
    let (activate, deactivate, cleanup) = (at(3), at(4), at(5));
    let writes: Vec<(f64, u8, String, i64)> = common::csv_rows(&writes_log)
        .into_iter()
        .map(|v| {
            let (t, id, value) = (v[0].parse(), v[1].parse(), v[3].parse());
            (t.unwrap(), id.unwrap(), v[2].clone(), value.unwrap())
        })
        .collect();
    // Nothing is written before activate: configure read and checked.
    let before: Vec<_> = writes.iter().filter(|w| w.0 < activate).collect();
    assert!(before.is_empty(), "written before activate: {before:?}");
    let of = |from: f64, to: f64, register: &str| -> Vec<(u8, i64)> {
        writes
            .iter()
            .filter(|w| w.0 >= from && w.0 < to && w.2 == register)
            .map(|w| (w.1, w.3))
            .collect()
    };
    // Activate, each servo: torque off for the EEPROM, extended position
    // mode (4), goal = present (1000), torque on.
    let armed = of(activate, deactivate, "torque_enable");
    assert_eq!(armed, [(11, 0), (11, 1), (12, 0), (12, 1)], "{writes:?}");
    let modes = of(activate, deactivate, "operating_mode");
    assert_eq!(modes, [(11, 4), (12, 4)], "{writes:?}");
    let goals = of(activate, deactivate, "goal_position");
    assert_eq!(goals[..2], [(11, 1000), (12, 1000)], "{writes:?}");
    // Active and holding, without a master: each period's goal is where
    // the servos are (within a count of the loop's rounding).
    assert!(goals.len() > 50, "{} goals while active", goals.len());
    assert!(goals.iter().all(|g| (g.1 - 1000).abs() <= 1), "{goals:?}");
    // Deactivated: the goals stop (the hook's goal = present, and none
    // after the last period); the torque stays on.
    let held = of(deactivate + 0.2, cleanup, "goal_position");
    assert!(held.is_empty(), "goals while inactive: {held:?}");
    assert!(of(deactivate, cleanup, "torque_enable").is_empty());
    // Cleanup closes the bus holding, torque off (torque_off_at_exit).
    let off = of(cleanup, f64::INFINITY, "torque_enable");
    assert_eq!(off, [(11, 0), (12, 0)], "{writes:?}");
    let after = of(cleanup + 0.2, f64::INFINITY, "goal_position");
    assert!(after.is_empty(), "goals after cleanup: {after:?}");
}
