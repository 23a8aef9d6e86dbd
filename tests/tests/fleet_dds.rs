//! The fleet over DDS between processes, each test in its own private
//! network namespace: sim + 4 base nodes + master.

mod common;

use std::sync::Mutex;

use common::{in_netns, json_lines};
use serde_json::Value;

/// One fleet at a time: each runs real-time nodes, and two cores are shared.
static FLEET: Mutex<()> = Mutex::new(());

fn serial() -> std::sync::MutexGuard<'static, ()> {
    FLEET.lock().unwrap_or_else(|e| e.into_inner())
}

fn f(v: &Value) -> f64 {
    v.as_f64().unwrap_or_else(|| panic!("not a number: {v}"))
}

#[test]
fn the_fleet_tracks_and_keeps_every_tension_in_bounds() {
    let _one = serial();
    let Some(out) = in_netns(
        "$TAUT fleet run --scenario params/scenarios/mcdpr_exact_geometry.yaml --duration 5 --radius 0.05 --period 10",
        &[],
    ) else {
        return;
    };
    assert!(
        out.status.success(),
        "fleet failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    let docs = json_lines(&out);
    let s = docs.last().expect("a summary");
    for c in s["cables"].as_array().unwrap() {
        let (lo, hi) = (f(&c["tension_min"]), f(&c["tension_max"]));
        assert!(lo >= 0.5 && hi <= 5.0, "{c}");
        assert!(f(&c["tension_error_mean"]) < 0.2, "{c}");
        assert_eq!(f(&c["slack_time"]), 0.0, "{c}");
    }
    let tracking = &s["ee_tracking_error"];
    assert!(tracking["samples"].as_u64().unwrap() > 200, "{tracking}");
    assert!(f(&tracking["max"]) < 0.005, "EE tracking error {tracking}");
    let sent = s["commands_sent"].as_u64().unwrap();
    assert!(sent > 4 * 300, "{sent} commands in 5 s");
    assert!(s["messages_lost"].as_u64().unwrap() * 100 <= sent, "{s}");
    assert_eq!(s["references_refused"], 0);
    for b in 1..=4 {
        let base = &s["nodes"][format!("base_{b}")];
        assert_eq!(base["commands_rejected"], 0, "{base}");
        assert!(base["commands_received"].as_u64().unwrap() > 300, "{base}");
    }
}

/// The same cores in one process and as DDS processes, the same scenario:
/// the fleet summary's `metrics` has the fields of `taut scenario run
/// --json`, and its figures lie in the in-process fleet's spread over
/// seeds 1-12, widened by 15 % or, for the mean error, near the load
/// cells' noise (sd 0.02 N), by 0.006 N if more; the max tension, a run's
/// extreme, by 8 %. Measured on 2 vCPU (docs/EXPERIMENTS.md): in-process
/// 0.0186-0.0242 N and 3.62-3.67 N; DDS 0.0241-0.0248 N and 3.63-3.64 N
/// (three runs; 0.0244-0.0277 N before the winch goals were best effort,
/// the highest where they reached the sim 28-43 ms late). One DDS run
/// against one seed's figure within 15 % failed in CI (0.0350 against
/// 0.0296 N, when the master's plan still carried the gyro's noise).
#[test]
fn the_fleet_over_dds_gives_the_in_process_figures() {
    let _one = serial();
    let scenario = "params/scenarios/mcdpr_parked_hold.yaml";
    let Some(out) = in_netns(
        &format!("$TAUT fleet run --scenario {scenario} --duration 10"),
        &[],
    ) else {
        return;
    };
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let docs = json_lines(&out);
    let fleet = &docs.last().expect("a summary")["metrics"];
    let file = common::repo().join(scenario);
    let in_process: Vec<Value> = (1..=12)
        .map(|seed| {
            let seed = seed.to_string();
            let args = [
                "scenario",
                "run",
                file.to_str().unwrap(),
                "--json",
                "--seed",
                &seed,
            ];
            let local = common::taut(&args);
            assert!(
                local.status.success(),
                "{}",
                String::from_utf8_lossy(&local.stderr)
            );
            serde_json::from_slice(&local.stdout).unwrap()
        })
        .collect();
    let keys = |v: &Value| {
        let mut k: Vec<String> = v.as_object().unwrap().keys().cloned().collect();
        k.retain(|k| !["scenario", "htlca", "safety", "site"].contains(&k.as_str()));
        k.sort();
        k
    };
    assert_eq!(keys(fleet), keys(&in_process[0]));
    for (name, share, floor) in [
        ("mean_abs_tension_error", 0.15, 0.006),
        ("max_tension", 0.08, 0.0),
    ] {
        let a = f(&fleet[name]);
        let seeds: Vec<f64> = in_process.iter().map(|m| f(&m[name])).collect();
        let lo = seeds.iter().copied().fold(f64::INFINITY, f64::min);
        let hi = seeds.iter().copied().fold(0.0, f64::max);
        eprintln!("{name}: over DDS {a:.4}, in-process {lo:.4}-{hi:.4} (seeds 1-12)");
        let widen = |v: f64| (share * v).max(floor);
        // Every node's summary with a failure: what went wrong is in them
        // (a base's stale or lost commands, the sim's real-time lag).
        assert!(
            a >= lo - widen(lo) && a <= hi + widen(hi),
            "{name}: {a} outside {lo}-{hi}; the nodes: {docs:?}"
        );
    }
    assert!(fleet["samples"].as_u64().unwrap() > 20_000, "{fleet}");
    assert_eq!(fleet["tipping_events"], 0, "{fleet}");
    assert_eq!(f(&fleet["longest_slack"]), 0.0, "{fleet}");
}

/// `taut fleet run --task`: the square over DDS through the master's
/// /follow_path, to its last corner, on the default scenario (its bases
/// misplaced, unknown to the master) with every node's defaults: within
/// the issue's 1 / 3 mm (docs/TASKS.md: in process 0.82 / 1.22 mm, DDS
/// 0.50 / 0.84 mm; 3.14 / 4.70 mm over DDS without the master's pose
/// feedback).
#[test]
fn the_fleet_over_dds_follows_a_task_to_its_last_pose() {
    let Some(run) = fleet_task(
        "$TAUT fleet run --scenario params/scenarios/mcdpr_parked_hold.yaml \
         --task params/tasks/square.yaml --duration 60",
    ) else {
        return;
    };
    let task = &run["task"];
    assert_eq!(task["result"], "succeeded", "{task}");
    assert!((f(&task["duration"]) - 20.1).abs() < 0.1, "{task}");
    assert!(f(&task["final_error"]) < 2e-3, "{task}");
    // The run ended 1 s after the result, not at --duration.
    let m = &run["metrics"];
    let span = f(&m["end"]) - f(&m["start"]);
    assert!(span > 20.0 && span < 30.0, "{m}");
    assert!(f(&m["ee_tracking_error"]["mean"]) <= 1e-3, "{m}");
    assert!(f(&m["ee_tracking_error"]["max"]) <= 3e-3, "{m}");
    assert!(f(&m["min_true_tension"]) >= 0.5, "{m}");
    assert!(f(&m["max_true_tension"]) <= 5.0, "{m}");
    assert!(f(&m["mean_abs_tension_error"]) < 0.03, "{m}");
}

/// The 3-D spiral over DDS with the tasks' tension-loop setting
/// (`--htlca-tau 0.25`, docs/TASKS.md): within a millimetre on average,
/// 3 mm at most, the loop at the load cells' noise floor.
#[test]
fn the_fleet_over_dds_tracks_the_spiral_within_a_millimetre() {
    let Some(run) = fleet_task(
        "$TAUT fleet run --scenario params/scenarios/mcdpr_exact_geometry.yaml \
         --task params/tasks/spiral.yaml --duration 80 --htlca-tau 0.25",
    ) else {
        return;
    };
    assert_eq!(run["task"]["result"], "succeeded", "{}", run["task"]);
    let m = &run["metrics"];
    assert!(f(&m["ee_tracking_error"]["mean"]) <= 1e-3, "{m}");
    assert!(f(&m["ee_tracking_error"]["max"]) <= 3e-3, "{m}");
    assert!(f(&m["mean_abs_tension_error"]) <= 0.03, "{m}");
    assert!(f(&m["min_true_tension"]) >= 0.5, "{m}");
    assert!(f(&m["max_true_tension"]) <= 5.0, "{m}");
}

/// A `reconfigure: true` task over DDS: the master plans the bases' paths,
/// sends them on /base_<i>/plan, and the fleet carries the EE 2 m along x,
/// beyond the parked workspace, HTLCA at 1 s, every cable in bounds. The
/// EE's error over DDS varies with how far the bases' estimates drift from
/// the truth there, and it drifted with a friction estimate identified on
/// frictionless pulleys (docs/TASKS.md, "Reconfiguration": 2.6 and 3.3 mm
/// at most now; 5.9-13.3 mm with the estimate on); asserted within the
/// issue's 5 mm.
#[test]
fn the_fleet_over_dds_carries_the_ee_2_m_with_its_bases() {
    let Some(run) = carried("carry_2m.yaml", 90) else {
        return;
    };
    let task = &run["task"];
    assert!((f(&task["duration"]) - 48.5).abs() < 0.1, "{task}");
    assert!((f(&task["final_pose"][0]) - 2.0).abs() < 0.05, "{task}");
    assert_carried_safely(&run["metrics"], 0.005, 0.0045);
}

/// The EE's yaw turned 90 degrees in place over DDS (turn_90.yaml): the
/// bases zigzag the formation round, HTLCA at 1 s, every cable in bounds,
/// none slack, no base tipping, the EE within the issue's 5 mm of its plan
/// and of its last pose (docs/TASKS.md, "Reconfiguration": 1.1 mm at most
/// in session 25; 8-13 mm before the bases fused their late twists
/// against the commands they had not seen and ran without a friction
/// estimate on frictionless pulleys).
#[test]
fn the_fleet_over_dds_turns_the_ee_90_degrees_in_place() {
    let Some(run) = carried("turn_90.yaml", 100) else {
        return;
    };
    let task = &run["task"];
    assert!(
        (f(&task["final_pose"][5]) - std::f64::consts::FRAC_PI_2).abs() < 0.02,
        "{task}"
    );
    assert!(f(&task["final_error"]) <= 0.005, "{task}");
    // The turn's estimates: 3.2 mm in session 25, up to 6.2 mm in the
    // runs of session 26 (5.0-6.5 mm before the drive's pose was fused).
    assert_carried_safely(&run["metrics"], 0.005, 0.008);
}

/// params/tasks/`file` over DDS on the reconfiguration scenario, HTLCA at
/// 1 s, for `duration` s: its summary, the task having succeeded, no base
/// having lost the master (the task is planned off its control loop).
fn carried(file: &str, duration: u32) -> Option<Value> {
    let run = fleet_task(&format!(
        "$TAUT fleet run --scenario params/scenarios/mcdpr_reconfigure.yaml \
         --task params/tasks/{file} --duration {duration} --htlca-tau 1.0"
    ))?;
    assert_eq!(run["task"]["result"], "succeeded", "{}", run["task"]);
    for b in 1..=4 {
        let base = &run["nodes"][format!("base_{b}")];
        assert_eq!(
            base["master_lost_intervals"],
            serde_json::json!([]),
            "{base}"
        );
    }
    Some(run)
}

/// A carried task's run metrics: the EE within `max_error` [m] of its plan,
/// the bases' estimates within `max_localization` [m] of the truth at
/// their stamps (they fuse the drive's integrated pose; before, 5.0-6.5 mm
/// on the turn and 6-15 mm on the L by their twists alone: docs/TASKS.md),
/// every true tension in [0.5, 5] N, none slack, no base tipping.
fn assert_carried_safely(m: &Value, max_error: f64, max_localization: f64) {
    assert!(f(&m["ee_tracking_error"]["max"]) <= max_error, "{m}");
    assert!(f(&m["localization_error_max"]) <= max_localization, "{m}");
    assert!(f(&m["min_true_tension"]) >= 0.5, "{m}");
    assert!(f(&m["max_true_tension"]) <= 5.0, "{m}");
    assert_eq!(f(&m["slack_time"]), 0.0, "{m}");
    assert_eq!(m["tipping_events"], 0, "{m}");
}

/// `taut fleet run --task ...`'s summary, the run having succeeded.
fn fleet_task(command: &str) -> Option<Value> {
    let _one = serial();
    let out = in_netns(command, &[])?;
    let docs = json_lines(&out);
    assert!(
        out.status.success(),
        "{docs:?}\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    Some(docs.last().expect("a summary").clone())
}

/// Every true tension of the simulator's summary stayed in the robot's
/// bounds [0.5, 5] N.
/// The four bases' summaries.
fn base_summaries(docs: &[Value]) -> Vec<&Value> {
    let bases: Vec<&Value> = docs
        .iter()
        .filter(|d| d["node"].as_str().is_some_and(|n| n.ends_with("/base")))
        .collect();
    assert_eq!(bases.len(), 4, "{docs:?}");
    bases
}

fn assert_true_tensions_in_bounds(docs: &[Value]) {
    let sim = docs
        .iter()
        .find(|d| d["node"] == "sim")
        .expect("sim summary");
    for (lo, hi) in sim["tension_min"]
        .as_array()
        .unwrap()
        .iter()
        .zip(sim["tension_max"].as_array().unwrap())
    {
        assert!(f(lo) >= 0.5 && f(hi) <= 5.0, "{sim}");
    }
}

/// Starts sim and bases in the background, then runs `middle`, then stops
/// everything with SIGINT and prints every node's summary.
fn fleet_script(middle: &str) -> String {
    format!(
        r#"
robot=params/robots/mcdpr_4base_8cable.yaml
$TAUT sim --ros-args -p scenario:=params/scenarios/mcdpr_exact_geometry.yaml > sim.out &
sim=$!
bases=()
for b in 1 2 3 4; do
  $TAUT base --ros-args -r __ns:=/base_$b -p robot:=$robot -p base_id:=$b -p cable_ea:=1000.0 -p home_pose:=[0.0,0.0,0.5,0.0,0.0,0.0] > base_$b.out &
  bases+=($!)
done
sleep 0.5
{middle}
kill -INT ${{bases[@]}} $sim
wait
cat sim.out base_*.out
"#
    )
}

fn run_in_tmp(script: &str) -> Option<Vec<Value>> {
    static RUN: std::sync::atomic::AtomicUsize = std::sync::atomic::AtomicUsize::new(0);
    let n = RUN.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
    let dir = std::env::temp_dir().join(format!("taut-fleet-{}-{n}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let repo = common::repo();
    let script = format!(
        "cd {}\nln -sfn {}/params params\n{script}",
        dir.display(),
        repo.display()
    );
    let out = in_netns(&script, &[])?;
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    Some(json_lines(&out))
}

#[test]
fn bases_hold_their_cables_and_report_when_the_master_goes_silent() {
    let _one = serial();
    let script = fleet_script(
        r#"
$TAUT master --ros-args -p robot:=$robot -p circle.centre:=[0.0,0.0,0.5] -p circle.radius:=0.03 > master.out &
master=$!
sleep 2.5
kill -INT $master
wait $master
sleep 1.5
"#,
    );
    let Some(docs) = run_in_tmp(&script) else {
        return;
    };
    let bases = base_summaries(&docs);
    for b in bases {
        assert!(b["commands_received"].as_u64().unwrap() > 100, "{b}");
        assert_eq!(b["master_lost_at_end"], true, "{b}");
    }
    // Held, not dropped.
    assert_true_tensions_in_bounds(&docs);
}

#[test]
fn nan_and_out_of_workspace_targets_are_refused_and_the_cables_hold() {
    let _one = serial();
    let script = fleet_script(
        r#"
$TAUT master --ros-args -p robot:=$robot -p circle.centre:=[0.0,0.0,0.5] -p circle.radius:=0.0 > master.out &
master=$!
sleep 1.0
$TAUT topic pub-pose --topic /ee_target --pose nan,0,0.5,0,0,0 --count 3 --wait 0.5
$TAUT topic pub-pose --topic /ee_target --pose 0,0,3.0,0,0,0 --count 3 --wait 0.5
sleep 0.5
kill -INT $master
wait $master
cat master.out
"#,
    );
    let Some(docs) = run_in_tmp(&script) else {
        return;
    };
    let master = docs
        .iter()
        .find(|d| d["node"] == "master")
        .expect("master summary");
    // Both targets refused at the door; the path itself never was.
    assert!(master["targets_refused"].as_u64().unwrap() >= 2, "{master}");
    assert_eq!(master["references_refused"], 0, "{master}");
    // The reference never moved from the home pose.
    let r: Vec<f64> = master["final_reference"]
        .as_array()
        .unwrap()
        .iter()
        .map(f)
        .collect();
    assert!((r[2] - 0.5).abs() < 1e-9 && r[0].abs() < 1e-9, "{r:?}");
    assert_true_tensions_in_bounds(&docs);
}

#[test]
fn bad_parameters_stop_a_node_with_file_line_and_field() {
    let dir = std::env::temp_dir().join(format!("taut-params-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let file = dir.join("base.yaml");
    std::fs::write(
        &file,
        "/**:\n  ros__parameters:\n    base_id: 2\n    rate: fast\n",
    )
    .unwrap();
    let script = format!(
        "$TAUT base --ros-args --params-file {}; echo \"exit=$?\"",
        file.display()
    );
    let Some(out) = in_netns(&script, &[]) else {
        return;
    };
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        String::from_utf8_lossy(&out.stdout).contains("exit=2"),
        "{err}"
    );
    assert!(
        err.contains(&format!("{}:4:", file.display())) && err.contains("rate"),
        "{err}"
    );
    // An unknown parameter and a bad domain id are named too.
    let Some(out) = in_netns("$TAUT master --ros-args -p rat:=100; echo \"exit=$?\"", &[]) else {
        return;
    };
    assert!(String::from_utf8_lossy(&out.stdout).contains("exit=2"));
    assert!(
        String::from_utf8_lossy(&out.stderr).contains("rat: unknown parameter"),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let Some(out) = in_netns(
        "$TAUT master; echo \"exit=$?\"",
        &[("ROS_DOMAIN_ID", "300")],
    ) else {
        return;
    };
    assert!(
        String::from_utf8_lossy(&out.stderr).contains("ROS_DOMAIN_ID=300"),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
}

/// A node stopped and resumed (SIGSTOP, SIGCONT: a debugger attaching)
/// loses rustdds's threads (their poll fails with EINTR) and with them
/// DDS for good: it exits within 2 s naming them, to be restarted, instead
/// of running on deaf and mute (docs/TASKS.md).
#[test]
fn a_node_whose_dds_threads_ended_exits_to_be_restarted() {
    let _one = serial();
    let script = "$TAUT sim --ros-args -p scenario:=params/scenarios/mcdpr_parked_hold.yaml > /dev/null &\n\
                  pid=$!; sleep 3; kill -STOP $pid; sleep 0.1; kill -CONT $pid\n\
                  for i in $(seq 20); do kill -0 $pid 2> /dev/null || break; sleep 0.1; done\n\
                  kill -INT $pid 2> /dev/null; wait $pid; echo \"exit=$?\"";
    let Some(out) = in_netns(script, &[]) else {
        return;
    };
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        String::from_utf8_lossy(&out.stdout).contains("exit=1"),
        "{}\n{err}",
        String::from_utf8_lossy(&out.stdout)
    );
    assert!(err.contains("RustDDS") && err.contains("ended"), "{err}");
}

/// The master's circle is checked as a path before it is drawn: one
/// leaving the workspace stops the node naming its parameter, and a live
/// set to one is refused with the reason while a good one is taken.
#[test]
fn a_circle_out_of_the_workspace_is_refused_at_start_and_live() {
    let _one = serial();
    let script = r#"
robot=params/robots/mcdpr_4base_8cable.yaml
$TAUT master --ros-args -p robot:=$robot -p circle.radius:=0.6 -p circle.period:=60.0 -p circle.ramp:=20.0
echo "{\"start_exit\": $?}"
$TAUT master --ros-args -p robot:=$robot > /dev/null 2>&1 &
sleep 1
$TAUT param set /master circle.radius 0.6
echo "{\"wide_exit\": $?}"
$TAUT param set /master circle.radius 0.03
echo "{\"narrow_exit\": $?}"
$TAUT param dump /master --json
kill -INT %1; wait
"#;
    let Some(out) = in_netns(script, &[]) else {
        return;
    };
    let docs = json_lines(&out);
    let err = String::from_utf8_lossy(&out.stderr);
    let exit = |k: &str| docs.iter().find_map(|d| d[k].as_i64());
    assert_eq!(exit("start_exit"), Some(2), "{docs:?}\n{err}");
    assert!(
        err.contains("--ros-args -p") && err.contains("circle.radius") && err.contains("tension"),
        "{err}"
    );
    assert_eq!(exit("wide_exit"), Some(1), "{docs:?}\n{err}");
    assert!(
        err.contains("the circle leaves the robot's limits"),
        "{err}"
    );
    assert_eq!(exit("narrow_exit"), Some(0), "{docs:?}\n{err}");
    let dump = docs
        .iter()
        .find(|d| d.get("circle.radius").is_some())
        .expect("a dump");
    assert_eq!(dump["circle.radius"], 0.03, "{dump}");
}

#[test]
fn synchronous_moves_through_the_move_to_action() {
    let _one = serial();
    let script = fleet_script(
        r#"
$TAUT master --ros-args -p robot:=$robot -p circle.centre:=[0.0,0.0,0.5] -p circle.radius:=0.0 > master.out &
master=$!
sleep 0.5
$TAUT action move-to --pose 0.05,0.03,0.52,0,0,0 --duration 1.5
echo "{\"first_exit\": $?}"
$TAUT action move-to --pose 0,0,3.0,0,0,0 --duration 1.0
echo "{\"second_exit\": $?}"
kill -INT $master
wait $master
cat master.out
"#,
    );
    let Some(docs) = run_in_tmp(&script) else {
        return;
    };
    let done = docs
        .iter()
        .find(|d| d["status"].is_string())
        .expect("a result of the first goal");
    assert_eq!(done["success"], true, "{done}");
    assert_eq!(done["status"], "Succeeded");
    assert_eq!(done["last_feedback"], 1.0);
    // Synchronous: the answer comes after the 1.5 s move, not before.
    assert!(f(&done["seconds"]) >= 1.5, "{done}");
    assert!(docs.iter().any(|d| d["first_exit"] == 0), "{docs:?}");
    assert!(docs.iter().any(|d| d["accepted"] == false), "{docs:?}");
    assert!(docs.iter().any(|d| d["second_exit"] == 1), "{docs:?}");
    let master = docs
        .iter()
        .find(|d| d["node"] == "master")
        .expect("master summary");
    assert_eq!(master["moves_succeeded"], 1, "{master}");
    assert_eq!(master["moves_refused"], 1, "{master}");
    let r: Vec<f64> = master["final_reference"]
        .as_array()
        .unwrap()
        .iter()
        .map(f)
        .collect();
    assert!(
        (r[0] - 0.05).abs() < 1e-9 && (r[2] - 0.52).abs() < 1e-9,
        "{r:?}"
    );
}

#[test]
fn parameters_are_served_over_the_ros_parameter_services() {
    let _one = serial();
    let script = r#"
$TAUT base --ros-args -r __ns:=/base_2 -p robot:=params/robots/mcdpr_4base_8cable.yaml -p base_id:=2 -p rate:=250 > /dev/null &
sleep 0.5
$TAUT param dump /base_2/base --json
kill -INT %1; wait
"#;
    let Some(out) = in_netns(script, &[]) else {
        return;
    };
    let docs = json_lines(&out);
    let p = docs
        .first()
        .unwrap_or_else(|| panic!("no dump: {}", String::from_utf8_lossy(&out.stderr)));
    // Given values and the defaults the node read are all there.
    assert_eq!(p["rate"], 250, "{p}");
    assert_eq!(p["base_id"], 2, "{p}");
    assert_eq!(p["command_timeout"], 0.25, "{p}");
    assert_eq!(p["home_pose"].as_array().map(Vec::len), Some(6), "{p}");
}

#[test]
fn htlca_over_dds_cuts_the_tension_error_of_parked_bases_and_reports_it() {
    let _one = serial();
    let dir = common::scratch("fleet-report");
    let report = dir.join("report.html");
    let Some(out) = in_netns(
        &format!(
            "$TAUT fleet run --scenario params/scenarios/mcdpr_parked_hold.yaml --duration 5 --report {}",
            report.display()
        ),
        &[],
    ) else {
        return;
    };
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let s = json_lines(&out).pop().expect("summary");
    // The bases' own account of each run.
    let mean_error = |run: &Value| -> f64 {
        let e: Vec<f64> = run["cables"]
            .as_array()
            .unwrap()
            .iter()
            .map(|c| f(&c["tension_error_mean"]))
            .collect();
        e.iter().sum::<f64>() / e.len() as f64
    };
    let (with, without) = (mean_error(&s["htlca"]), mean_error(&s["length_only"]));
    assert!(
        with < 0.3 * without,
        "mean tension error with HTLCA {with} N, without {without} N"
    );
    assert_eq!(s["htlca"]["nodes"]["base_1"]["htlca"], true);
    assert_eq!(s["length_only"]["nodes"]["base_1"]["htlca"], false);
    // The report's, from the bags (after a 2 s warm-up): the same picture.
    let (bh, bl) = (f(&s["htlca_mean_error"]), f(&s["length_only_mean_error"]));
    assert!(bh < 0.3 * bl, "from the bags: {bh} N vs {bl} N");
    assert!((bl - without).abs() < 0.25 * without, "{bl} vs {without}");
    let html = std::fs::read_to_string(&report).unwrap();
    for c in 1..=8 {
        assert!(
            html.contains(&format!(">cable {c}<")),
            "no chart for cable {c}"
        );
    }
    // The scene, once a second of the 5 s run: a top and a side view, each
    // with the 8 cables; the 10 charts besides.
    let frames = html.matches("class=\"scene-frame\"").count();
    assert!((4..=7).contains(&frames), "{frames} scene frames");
    assert_eq!(html.matches("class=\"cable\"").count(), frames * 2 * 8);
    assert!(html.contains("KDE of the tension error"));
    assert_eq!(html.matches("<svg").count(), 10 + 2 * frames);
    let _ = std::fs::remove_dir_all(&dir);
}

/// `taut estop` over DDS: every simulated base holds its winches and stops
/// its drive until `taut estop --release`, the master freezes its
/// trajectory, and the held cables stay within their bounds.
#[test]
fn the_simulated_fleet_holds_on_the_emergency_stop_until_released() {
    let _one = serial();
    let script = fleet_script(
        r#"
$TAUT master --ros-args -p robot:=$robot -p circle.centre:=[0.0,0.0,0.5] -p circle.radius:=0.03 > master.out &
master=$!
sleep 3
$TAUT estop --linger 0.5
sleep 1.5
$TAUT estop --release --linger 0.5
sleep 1.5
kill -INT $master
wait $master
cat master.out
"#,
    );
    let Some(docs) = run_in_tmp(&script) else {
        return;
    };
    let bases = base_summaries(&docs);
    for b in &bases {
        let stops = b["stops"].as_array().unwrap();
        assert_eq!(stops.len(), 1, "{b}");
        assert_eq!(stops[0]["cause"], "EmergencyStop", "{b}");
        let held = f(&stops[0]["released"]) - f(&stops[0]["at"]);
        assert!((1.0..3.0).contains(&held), "held {held} s: {b}");
        assert_eq!(b["stopped_at_end"], false, "{b}");
        assert!(b["commands_ignored"].as_u64().unwrap() > 50, "{b}");
        assert_eq!(b["commands_lost"], 0, "{b}");
    }
    let master = docs
        .iter()
        .find(|d| d["node"] == "master")
        .unwrap_or_else(|| panic!("no master summary: {docs:?}"));
    assert_eq!(
        master["emergency_stops"].as_array().unwrap().len(),
        1,
        "{master}"
    );
    assert_true_tensions_in_bounds(&docs);
}

/// A base's own trip over DDS, as in process
/// (nodes/core/tests/safety.rs): cable 3's load cell reads 6 N high for
/// 0.5 s, its base trips and raises `/emergency_stop`, every base and the
/// master stop; after `taut estop --release` every base resumes.
#[test]
fn a_base_s_own_trip_stops_the_fleet_over_dds_until_released() {
    let _one = serial();
    let scenario = std::fs::read_to_string(
        common::repo().join("params/scenarios/mcdpr_exact_geometry.yaml"),
    )
    .unwrap()
    .replace(
        "sensors: {load_cell_full_scale: 49.0, load_cell_noise: 0.02, load_cell_bias: 0.0}",
        "sensors:\n  {load_cell_full_scale: 49.0, load_cell_noise: 0.02, load_cell_bias: 0.0,\n   load_cell_faults: [{cable: 3, from: 4.0, until: 4.5, add: 6.0}]}",
    )
    .replace("../robots/", "params/robots/");
    assert!(scenario.contains("load_cell_faults"));
    let script = fleet_script(
        r#"
$TAUT master --ros-args -p robot:=$robot -p circle.centre:=[0.0,0.0,0.5] -p circle.radius:=0.03 > master.out &
master=$!
sleep 6
$TAUT estop --release --linger 0.5
sleep 2
kill -INT $master
wait $master
cat master.out
"#,
    )
    .replace(
        "params/scenarios/mcdpr_exact_geometry.yaml",
        "faulty.yaml",
    );
    let script = format!("cat > faulty.yaml <<'YAML'\n{scenario}YAML\n{script}");
    let Some(docs) = run_in_tmp(&script) else {
        return;
    };
    let bases = base_summaries(&docs);
    let own: Vec<&&Value> = bases
        .iter()
        .filter(|b| {
            b["stops"]
                .as_array()
                .unwrap()
                .iter()
                .any(|s| s["cause"]["TensionHigh"]["cable"] == 3)
        })
        .collect();
    assert_eq!(own.len(), 1, "{bases:?}");
    let tripped = f(&own[0]["stops"][0]["at"]);
    for b in &bases {
        let stops = b["stops"].as_array().unwrap();
        assert!(!stops.is_empty(), "{b}");
        // Every base stopped with the raise (its DDS delay, or a stall of a
        // loaded machine) and was released by the one `estop --release`,
        // 2 s later.
        let at = f(&stops[0]["at"]);
        assert!(
            (tripped - 0.01..tripped + 1.0).contains(&at),
            "{at} {tripped}: {b}"
        );
        let released: Vec<f64> = stops.iter().map(|s| f(&s["released"])).collect();
        assert!(released.iter().all(|r| *r > tripped + 1.0), "{b}");
        assert_eq!(b["stopped_at_end"], false, "{b}");
    }
    let master = docs
        .iter()
        .find(|d| d["node"] == "master")
        .unwrap_or_else(|| panic!("no master summary: {docs:?}"));
    let stops = master["emergency_stops"].as_array().unwrap();
    assert_eq!(stops.len(), 1, "{master}");
    assert!(stops[0][1].is_number(), "released: {master}");
    assert_true_tensions_in_bounds(&docs);
}

/// The analyzers of params/diagnostics/analyzers.yaml: (startswith, contains)
/// patterns of each.
fn analyzers() -> Vec<(Vec<String>, Vec<String>)> {
    let path = common::repo().join("params/diagnostics/analyzers.yaml");
    let doc = taut_core::yaml::Document::parse(
        &std::fs::read_to_string(&path).unwrap(),
        "analyzers.yaml",
    )
    .unwrap();
    let params = doc.root().map().unwrap().req("analyzers").unwrap();
    let params = params.map().unwrap().req("ros__parameters").unwrap();
    let list = |n: &taut_core::yaml::Node, key: &str| -> Vec<String> {
        n.map().unwrap().opt(key).map_or(Vec::new(), |s| {
            s.seq()
                .unwrap()
                .iter()
                .map(|v| v.str().unwrap().to_string())
                .collect()
        })
    };
    params
        .map()
        .unwrap()
        .items()
        .unwrap()
        .into_iter()
        .filter(|(_, n)| n.is_map())
        .map(|(_, n)| (list(&n, "startswith"), list(&n, "contains")))
        .collect()
}

/// /diagnostics over DDS, as diagnostic_aggregator would take it: every
/// node of the fleet reports its status once a second (+- 10 %) under
/// stable hierarchical names, and each name is one the analyzers file
/// groups.
#[test]
fn every_node_reports_its_status_once_a_second_under_the_analyzers_names() {
    let _one = serial();
    let dir = common::scratch("diagnostics");
    let script = format!(
        "$TAUT bag record /diagnostics -o {d}/diag > {d}/rec.out 2>&1 &\nrec=$!\nsleep 1\n\
         $TAUT fleet run --scenario params/scenarios/mcdpr_parked_hold.yaml --duration 7 > {d}/fleet.out\n\
         echo \"{{\\\"fleet_exit\\\": $?}}\"\nsleep 0.5\nkill -INT $rec; wait $rec",
        d = dir.display()
    );
    let Some(out) = in_netns(&script, &[]) else {
        return;
    };
    let exit = json_lines(&out)
        .into_iter()
        .find(|d| d.get("fleet_exit").is_some());
    assert_eq!(
        exit.map(|d| d["fleet_exit"].clone()),
        Some(0.into()),
        "{out:?}"
    );
    let bag = taut_bag::Bag::open(dir.join("diag")).unwrap();
    let mut beats: std::collections::BTreeMap<String, Vec<f64>> = Default::default();
    for m in bag.messages().unwrap() {
        let a = taut_bag::cdr::to_json("diagnostic_msgs/msg/DiagnosticArray", &m.data)
            .unwrap()
            .unwrap();
        let s = &a["header"]["stamp"];
        let t = f(&s["sec"]) + f(&s["nanosec"]) * 1e-9;
        for status in a["status"].as_array().unwrap() {
            let name = status["name"].as_str().unwrap().to_string();
            beats.entry(name).or_default().push(t);
        }
    }
    let groups = analyzers();
    for name in beats.keys() {
        assert!(
            groups.iter().any(|(starts, contains)| {
                starts.iter().any(|p| name.starts_with(p.as_str()))
                    || contains.iter().any(|p| name.contains(p.as_str()))
            }),
            "{name} is in no analyzer of params/diagnostics/analyzers.yaml"
        );
    }
    let mut heartbeats = vec![
        "taut/master/bases".to_string(),
        "taut/sim/physics".to_string(),
    ];
    heartbeats.extend((1..=4).map(|b| format!("taut/base_{b}/supervisor")));
    for b in 1..=4 {
        for c in [2 * b - 1, 2 * b] {
            heartbeats.push(format!("taut/base_{b}/winches/cable_{c}"));
        }
    }
    for name in &heartbeats {
        let t = beats
            .get(name)
            .unwrap_or_else(|| panic!("no {name} in {:?}", beats.keys()));
        assert!(t.len() >= 5, "{name}: {} beats in 7 s", t.len());
        for w in t.windows(2) {
            let gap = w[1] - w[0];
            assert!(
                (0.9..=1.1).contains(&gap),
                "{name}: {gap:.3} s between beats {t:?}"
            );
        }
    }
    let _ = std::fs::remove_dir_all(&dir);
}

/// `taut lifecycle get|set` against a managed node over DDS, as `ros2
/// lifecycle` prints: its state, a transition taken, one refused (exit 1),
/// a bad name (exit 2).
#[test]
fn taut_lifecycle_gets_and_sets_a_managed_nodes_state() {
    let _one = serial();
    let script = "$TAUT sim --ros-args -p scenario:=params/scenarios/mcdpr_exact_geometry.yaml -p managed:=true > /dev/null 2>&1 &\nsim=$!\n\
        $TAUT lifecycle get /sim\n\
        $TAUT lifecycle set /sim activate; echo \"rc $?\"\n\
        $TAUT lifecycle set /sim configure; echo \"rc $?\"\n\
        $TAUT lifecycle get /sim\n\
        $TAUT lifecycle set /sim 3; echo \"rc $?\"\n\
        $TAUT lifecycle get /sim\n\
        $TAUT lifecycle set /sim fly 2>&1; echo \"rc $?\"\n\
        kill -INT $sim; wait $sim";
    let Some(out) = in_netns(script, &[]) else {
        return;
    };
    let text = String::from_utf8_lossy(&out.stdout);
    let lines: Vec<&str> = text.lines().collect();
    assert_eq!(
        lines,
        [
            "unconfigured [1]",
            "rc 1",
            "Transitioning successful",
            "rc 0",
            "inactive [2]",
            "Transitioning successful",
            "rc 0",
            "active [3]",
            "error: transition `fly`: expected one of configure, cleanup, activate, deactivate, shutdown or an id",
            "rc 2",
        ],
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
}

/// `taut fleet run --managed`: bases and master as lifecycle nodes, brought
/// up in order (bases configured, the master, all activated) within 5 s of
/// the launch, then the fleet runs as an unmanaged one does.
#[test]
fn a_managed_fleet_is_active_within_5_s_and_runs() {
    let _one = serial();
    let Some(out) = in_netns(
        "$TAUT fleet run --scenario params/scenarios/mcdpr_parked_hold.yaml --duration 5 --managed",
        &[],
    ) else {
        return;
    };
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let docs = json_lines(&out);
    let s = docs.last().expect("a summary");
    let m = &s["managed"];
    let steps: Vec<(String, String)> = m["steps"]
        .as_array()
        .unwrap()
        .iter()
        .map(|x| {
            (
                x["node"].as_str().unwrap().into(),
                x["transition"].as_str().unwrap().into(),
            )
        })
        .collect();
    let mut want = Vec::new();
    for t in ["configure", "activate"] {
        for b in 1..=4 {
            want.push((format!("/base_{b}/base"), t.to_string()));
        }
        want.push(("/master".to_string(), t.to_string()));
    }
    assert_eq!(steps, want);
    let after = f(&m["active_after_launch_s"]);
    assert!(after <= 5.0, "active {after:.2} s after the launch");
    for c in s["cables"].as_array().unwrap() {
        assert!(
            f(&c["tension_min"]) >= 0.5 && f(&c["tension_max"]) <= 5.0,
            "{c}"
        );
    }
    assert!(s["commands_sent"].as_u64().unwrap() > 4 * 300, "{s}");
}
