//! The calibration node over DDS, in private network namespaces: a live
//! acquisition on the simulated IRMA 4U (the node drives it in force control
//! through its action), recorded; the recording played into a fresh node
//! gives the same estimate; the real IRMA 4U log played into the node gives
//! what the offline `taut calibrate initial-pose` gives.

mod common;

use common::{in_netns, json_lines, scratch};
use serde_json::Value;

fn zeta(v: &Value) -> Vec<f64> {
    v["zeta0"]
        .as_array()
        .unwrap()
        .iter()
        .map(|x| x.as_f64().unwrap())
        .collect()
}

const NODE: &str = "$TAUT calibration --ros-args -r __ns:=/winches -p robot:=params/robots/uacdpr_irma4u.yaml -p 'grid_n:=[2.0,1.0,1.0]' -p transition:=2.0 -p dwell:=2.0";

#[test]
fn a_live_acquisition_replayed_from_its_bag_gives_the_same_estimate() {
    if in_netns("true", &[]).is_none() {
        return;
    }
    let root = scratch("live");
    let bag = root.join("run");
    let live = format!(
        "$TAUT bag record /winches/cable_joints /winches/swivel_joints /winches/ahrs /winches/tension_command /sim/ee_pose -o {bag} > {root}/rec.json 2>/dev/null &\nrec=$!\n\
         $TAUT sim --ros-args -p scenario:=params/scenarios/irma4u_hold.yaml > {root}/sim.json 2>/dev/null &\nsim=$!\n\
         {NODE} > {root}/node.json 2> {root}/node.err &\ncal=$!\nsleep 2\n\
         $TAUT action calibrate --name /winches/calibrate --acquire --timeout 120\necho \"{{\\\"rc\\\": $?}}\"\n\
         $TAUT action calibrate --name /winches/calibrate --sensors bogus --timeout 10\necho \"{{\\\"rc\\\": $?}}\"\n\
         kill -INT $cal $sim; wait $cal $sim\nsleep 0.5\nkill -INT $rec; wait $rec",
        bag = bag.display(),
        root = root.display()
    );
    let out = in_netns(&live, &[]).expect("namespaces");
    let lines = json_lines(&out);
    let err = String::from_utf8_lossy(&out.stderr);
    let live_result = lines
        .iter()
        .find(|l| l["success"] == true)
        .unwrap_or_else(|| panic!("{lines:?}\n{err}"));
    let rcs: Vec<&Value> = lines.iter().filter(|l| l.get("rc").is_some()).collect();
    assert_eq!(rcs[0]["rc"], 0);
    assert_eq!(rcs[1]["rc"], 1, "an unknown sensor set is rejected");
    assert!(lines.iter().any(|l| l["accepted"] == false));
    assert_eq!(live_result["method"], "tlse");
    assert!(live_result["k"].as_u64().unwrap() >= 3, "{live_result}");
    // Live and replayed estimates can only agree if both saw every sample.
    let summary = |name: &str| -> Value {
        let text = std::fs::read_to_string(root.join(name)).unwrap();
        serde_json::from_str(text.trim()).unwrap_or_else(|e| panic!("{name}: {e}: {text}"))
    };
    assert_eq!(summary("sim.json")["publish_failures"], 0);
    assert_eq!(summary("rec.json")["lost"], 0);

    // The simulator's truth at t0, from the recorded /sim/ee_pose.
    let t0 = live_result["t0"].as_f64().unwrap();
    let messages = taut_bag::Bag::open(&bag).unwrap().messages().unwrap();
    let truth = messages
        .iter()
        .filter(|m| m.channel.topic == "/sim/ee_pose")
        .map(|m| {
            taut_bag::cdr::to_json("geometry_msgs/msg/PoseStamped", &m.data)
                .unwrap()
                .unwrap()
        })
        .min_by(|a, b| {
            let t = |v: &Value| {
                v["header"]["stamp"]["sec"].as_f64().unwrap()
                    + v["header"]["stamp"]["nanosec"].as_f64().unwrap() * 1e-9
            };
            (t(a) - t0).abs().total_cmp(&(t(b) - t0).abs())
        })
        .unwrap();
    let z = zeta(live_result);
    let p = &truth["pose"]["position"];
    let err_mm = ((z[0] - p["x"].as_f64().unwrap()).powi(2)
        + (z[1] - p["y"].as_f64().unwrap()).powi(2)
        + (z[2] - p["z"].as_f64().unwrap()).powi(2))
    .sqrt()
        * 1e3;
    // 3 set-points only (a fast CI run): the pipeline, not the accuracy, is
    // what this checks (the 27-pose accuracy is tests/simulated.rs's).
    assert!(
        err_mm < 15.0,
        "live estimate {err_mm:.1} mm from the simulator's pose"
    );

    let replay = format!(
        "{NODE} > /dev/null 2>&1 &\ncal=$!\nsleep 1\n\
         $TAUT bag play {bag} --topics /winches/cable_joints /winches/swivel_joints /winches/ahrs /winches/tension_command --rate 4 --delay 1.5 2>/dev/null\nsleep 0.5\n\
         $TAUT action calibrate --name /winches/calibrate --timeout 30\nkill -INT $cal; wait $cal",
        bag = bag.display()
    );
    let out = in_netns(&replay, &[]).expect("namespaces");
    let lines = json_lines(&out);
    let replayed = lines
        .iter()
        .find(|l| l.get("zeta0").is_some())
        .unwrap_or_else(|| panic!("{lines:?}"));
    assert_eq!(replayed["t0"], live_result["t0"]);
    assert_eq!(replayed["k"], live_result["k"]);
    for (a, b) in zeta(replayed).iter().zip(zeta(live_result)) {
        assert!(
            (a - b).abs() < 1e-9,
            "replayed {replayed}\nlive {live_result}"
        );
    }
    let _ = std::fs::remove_dir_all(&root);
}

#[test]
fn the_real_log_played_into_the_node_gives_the_offline_estimate() {
    let Some(csv) = common::irma4u_log("sc_8_medium_a.csv") else {
        return;
    };
    if in_netns("true", &[]).is_none() {
        return;
    }
    let root = scratch("real");
    let bag = root.join("sc8");
    let mapping = common::repo().join("params/import/irma4u_csv.yaml");
    let out = common::import_csv(&mapping, &csv, &bag);
    assert!(out.status.success());
    let robot = common::repo().join("params/robots/uacdpr_irma4u.yaml");
    let offline = common::calibrate("initial-pose", &robot, &bag, &[]);
    let offline = String::from_utf8_lossy(&offline.stdout).to_string();
    let offline: Value =
        serde_json::from_str(offline.trim()).unwrap_or_else(|e| panic!("{e}: {offline}"));
    let script = format!(
        "$TAUT calibration --ros-args -r __ns:=/irma4u -p robot:=params/robots/uacdpr_irma4u.yaml > /dev/null 2>&1 &\ncal=$!\nsleep 1\n\
         $TAUT bag play {bag} --rate 25 --delay 1.5 2>/dev/null\nsleep 0.5\n\
         $TAUT action calibrate --name /irma4u/calibrate --timeout 30\nkill -INT $cal; wait $cal",
        bag = bag.display()
    );
    let out = in_netns(&script, &[]).expect("namespaces");
    let lines = json_lines(&out);
    let node = lines
        .iter()
        .find(|l| l.get("zeta0").is_some())
        .unwrap_or_else(|| panic!("{lines:?}"));
    assert_eq!(node["k"], offline["k"]);
    assert_eq!(node["t0"], offline["t0"]);
    for (a, b) in zeta(node).iter().zip(zeta(&offline)) {
        assert!((a - b).abs() < 1e-12, "node {node}\noffline {offline}");
    }
    let _ = std::fs::remove_dir_all(&root);
}

#[test]
fn the_routing_calibration_through_the_node_gives_the_offline_result() {
    if in_netns("true", &[]).is_none() {
        return;
    }
    let root = scratch("routing-node");
    let bag = common::cdsm_bag(&root, 90);
    let robot = common::repo().join("params/robots/cdsm_3dof_6cable.yaml");
    let offline = common::calibrate("routing", &robot, &bag, &["--joint-sd", "8.7e-5"]);
    assert!(offline.status.success());
    let offline: Value = serde_json::from_slice(&offline.stdout).unwrap();
    let script = format!(
        "$TAUT calibration --ros-args -r __ns:=/cdsm -p mode:=routing -p robot:=params/robots/cdsm_3dof_6cable.yaml -p joint_sd:=8.7e-5 > {root}/node.json 2> {root}/node.err &\ncal=$!\nsleep 1\n\
         $TAUT bag play {bag} --rate 10 --delay 1.5 2>/dev/null\nsleep 0.5\n\
         $TAUT action calibrate-routing --name /cdsm/calibrate_routing --timeout 30\nkill -INT $cal; wait $cal\ncat {root}/node.json",
        root = root.display(),
        bag = bag.display()
    );
    let out = in_netns(&script, &[]).expect("namespaces");
    let lines = json_lines(&out);
    let result = lines
        .iter()
        .find(|l| l.get("rank").is_some() && l.get("names").is_some())
        .unwrap_or_else(|| panic!("{lines:?}\n{}", String::from_utf8_lossy(&out.stderr)));
    assert_eq!(result["success"], true);
    assert_eq!(result["poses"], 90);
    assert_eq!(result["rank"], offline["rank"]);
    let params = offline["parameters"].as_array().unwrap();
    let estimate = result["estimate"].as_array().unwrap();
    assert_eq!(estimate.len(), params.len());
    for (e, p) in estimate.iter().zip(params) {
        assert!(
            (e.as_f64().unwrap() - p["estimate"].as_f64().unwrap()).abs()
                <= 1e-9 * (1.0 + p["estimate"].as_f64().unwrap().abs())
        );
    }
    let _ = std::fs::remove_dir_all(&root);
}

#[test]
fn messages_with_nan_or_wrong_names_are_dropped_with_a_diagnostic() {
    if in_netns("true", &[]).is_none() {
        return;
    }
    let root = scratch("bad-messages");
    let bag = root.join("bad");
    let mut w = taut_bag::BagWriter::create(&bag, taut_bag::WriterOptions::default()).unwrap();
    let spec = common::joint_state_topic;
    let cables = w.add_topic(spec("/irma4u/cable_joints"));
    let names = |n: &[&str]| n.iter().map(|s| s.to_string()).collect::<Vec<_>>();
    let good = ["cable_1", "cable_2", "cable_3", "cable_4"];
    let msgs = [
        (names(&good), vec![0.0, f64::NAN, 0.0, 0.0]),
        (
            names(&["cable_1", "cable_2", "cable_3", "cable_9"]),
            vec![0.0; 4],
        ),
        (names(&good), vec![0.0; 4]),
    ];
    for (i, (name, position)) in msgs.into_iter().enumerate() {
        let m = taut_msgs::JointState {
            header: taut_msgs::Header::new(1.0 + i as f64, "world"),
            name,
            position,
            velocity: vec![],
            effort: vec![50.0; 4],
        };
        let t = 1_000_000_000 * (i as i64 + 1);
        w.write(cables, t, t, &taut_bag::cdr::encode(&m)).unwrap();
    }
    w.finish().unwrap();
    let script = format!(
        "$TAUT bag record /diagnostics -o {root}/diag > /dev/null 2>&1 &\nrec=$!\n\
         $TAUT calibration --ros-args -r __ns:=/irma4u -p robot:=params/robots/uacdpr_irma4u.yaml > {root}/node.json 2> /dev/null &\ncal=$!\nsleep 1\n\
         $TAUT bag play {bag} --rate 10 --delay 1.5 2>/dev/null\nsleep 1\nkill -INT $cal; wait $cal\nsleep 0.5\nkill -INT $rec; wait $rec\ncat {root}/node.json",
        root = root.display(),
        bag = bag.display()
    );
    let out = in_netns(&script, &[]).expect("namespaces");
    let summary = json_lines(&out)
        .into_iter()
        .find(|l| l["node"] == "calibration")
        .expect("node summary");
    assert_eq!(summary["rejected_messages"], 2, "{summary}");
    let diags = taut_bag::Bag::open(root.join("diag"))
        .unwrap()
        .messages()
        .unwrap();
    let texts: Vec<String> = diags
        .iter()
        .map(|m| {
            taut_bag::cdr::to_json("diagnostic_msgs/msg/DiagnosticArray", &m.data)
                .unwrap()
                .unwrap()
                .to_string()
        })
        .collect();
    assert!(
        texts.iter().any(|t| t.contains("position is NaN")),
        "{texts:?}"
    );
    assert!(
        texts.iter().any(|t| t.contains("`cable_4` missing")),
        "{texts:?}"
    );
    let _ = std::fs::remove_dir_all(&root);
}
