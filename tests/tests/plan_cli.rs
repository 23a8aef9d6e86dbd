//! `taut plan check` as a user runs it: a task file in, JSON out, exit 0
//! feasible, 1 refused (with where, what and by how much), 2 bad input.

mod common;

use common::{repo, scratch, taut};
use serde_json::Value;

fn check(task: &str, extra: &[&str]) -> (i32, Value, String) {
    let robot = robot_path();
    let mut args = vec!["plan", "check", "--robot", &robot, task, "--json"];
    args.extend_from_slice(extra);
    let out = taut(&args);
    let stderr = String::from_utf8_lossy(&out.stderr).to_string();
    let json = serde_json::from_slice(&out.stdout).unwrap_or(Value::Null);
    (out.status.code().unwrap_or(-1), json, stderr)
}

fn robot_path() -> String {
    repo()
        .join("params/robots/mcdpr_4base_8cable.yaml")
        .display()
        .to_string()
}

fn file(name: &str, text: &str) -> String {
    let path = scratch(&format!("plan_cli_{name}")).join(name);
    std::fs::write(&path, text).unwrap();
    path.display().to_string()
}

#[test]
fn the_example_tasks_are_feasible_and_timed() {
    let square = repo()
        .join("params/tasks/square.yaml")
        .display()
        .to_string();
    let page = scratch("plan_cli_page").join("square.html");
    let page_arg = page.display().to_string();
    let (code, j, err) = check(&square, &["--start", "0,0,0.5,0,0,0", "--out", &page_arg]);
    assert_eq!(code, 0, "{err}");
    // The page: tensions, margin and winch speeds along the path, a curve
    // per cable in the first and the last, at 50 Hz over 20 s.
    let html = std::fs::read_to_string(&page).unwrap();
    assert_eq!(html.matches("<svg").count(), 3, "{html}");
    for title in ["Planned tensions", "Least tension margin", "Winch speeds"] {
        assert!(html.contains(title), "{title}");
    }
    assert_eq!(html.matches("<polyline").count(), 10 + 2 + 10);
    let first = html.split("<polyline").nth(1).unwrap();
    let points = first
        .split("points=\"")
        .nth(1)
        .unwrap()
        .split('"')
        .next()
        .unwrap();
    assert!(points.split_whitespace().count() > 900, "{points}");
    assert_eq!(j["feasible"], true);
    // The approach (0.14 m: 3.08 s) and four 0.2 m sides at 0.05 m/s and
    // 0.2 m/s^2 from rest to rest (4.25 s each).
    let d = j["duration"].as_f64().unwrap();
    assert!((d - 20.08).abs() < 0.05, "{d}");
    assert!(j["min_margin"].as_f64().unwrap() > 0.2);
    assert!(j["max_winch_speed"].as_f64().unwrap() < 0.05);
    assert!(j["samples"].as_u64().unwrap() > 2000);
    assert!(j["check_time_s"].as_f64().unwrap() > 0.0);
    let spiral = repo()
        .join("params/tasks/spiral.yaml")
        .display()
        .to_string();
    let (code, j, err) = check(&spiral, &[]);
    assert_eq!(code, 0, "{err}");
    assert!((j["duration"].as_f64().unwrap() - 40.0).abs() < 1e-9, "{j}");
}

#[test]
fn a_task_out_of_the_workspace_is_refused_with_where_and_by_how_much() {
    let far = file(
        "far.yaml",
        "poses:\n  - [0, 0, 0.5, 0, 0, 0]\n  - [0.7, 0, 0.5, 0, 0, 0]\n",
    );
    let (code, j, err) = check(&far, &[]);
    assert_eq!(code, 1, "{err}");
    assert_eq!(j["feasible"], false);
    let r = &j["refusal"];
    assert_eq!(r["quantity"], "tension");
    let x = r["pose"][0].as_f64().unwrap();
    assert!((0.5..0.6).contains(&x), "{r}");
    assert!(
        r["value"].as_f64().unwrap() < r["limit"].as_f64().unwrap(),
        "{r}"
    );
    assert_eq!(r["cables"].as_array().unwrap().len(), 1, "{r}");
    assert!(err.contains("refused: at t = "), "{err}");
}

#[test]
fn bad_task_files_exit_2_naming_file_line_and_field() {
    let bad = file(
        "bad.yaml",
        "frame: map\nposes:\n  - [0, 0, 0.5, 0, 0, 0]\n  - [0.1, 0, 0.5, 0, 0, 0]\n",
    );
    let (code, _, err) = check(&bad, &[]);
    assert_eq!(code, 2);
    assert!(
        err.contains("bad.yaml:1:") && err.contains("frame") && err.contains("`map`"),
        "{err}"
    );
    let one = file("one.csv", "t,x,y,z,roll,pitch,yaw\n0,0,0,0.5,0,0,0\n");
    let (code, _, err) = check(&one, &[]);
    assert_eq!(code, 2);
    assert!(err.contains("at least 2 poses"), "{err}");
    let (code, _, err) = check(
        &repo()
            .join("params/tasks/square.yaml")
            .display()
            .to_string(),
        &["--start", "0,nan,0.5,0,0,0"],
    );
    assert_eq!(code, 2);
    assert!(err.contains("--start"), "{err}");
}

#[test]
fn the_workspace_slice_ends_where_the_tensions_do() {
    let robot = robot_path();
    let args = [
        "plan",
        "workspace",
        "--robot",
        &robot,
        "--z",
        "0.5",
        "--step",
        "0.1",
        "--json",
    ];
    let out = taut(&args);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let j: Value = serde_json::from_slice(&out.stdout).unwrap();
    let points = j["points"].as_array().unwrap();
    assert_eq!(points.len(), 17 * 17);
    // The page: a cell per point, the 4 bases, the 8 pulleys.
    let page = scratch("plan_cli_ws").join("ws.html");
    let mut with_page = args.to_vec();
    let page_arg = page.display().to_string();
    with_page.extend(["--out", &page_arg]);
    assert!(taut(&with_page).status.success());
    let html = std::fs::read_to_string(&page).unwrap();
    assert_eq!(html.matches("<rect x=").count(), 17 * 17, "{html}");
    assert_eq!(html.matches("<polygon").count(), 4);
    assert_eq!(html.matches("<circle").count(), 8);
    assert!(html.contains("z = 0.500 m"));
    let at = |x: f64| {
        points
            .iter()
            .find(|p| {
                (p["x"].as_f64().unwrap() - x).abs() < 1e-9 && p["y"].as_f64().unwrap().abs() < 1e-9
            })
            .unwrap()
    };
    assert_eq!(at(0.5)["feasible"], true);
    assert_eq!(at(0.6)["feasible"], false);
    assert!(at(0.0)["margin"].as_f64().unwrap() > 1.6);
    let feasible = j["feasible"].as_u64().unwrap() as f64;
    assert!((j["area"].as_f64().unwrap() - feasible * 0.01).abs() < 1e-9);
    // Neither a height nor a box: bad input.
    let out = taut(&["plan", "workspace", "--robot", &robot]);
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("--z"));
}

/// `taut scenario run SCENARIO --task TASK --json`: exit code and JSON.
fn run_task(scenario: &str, task: &str) -> (i32, Value, String) {
    let scenario = repo().join("params/scenarios").join(scenario);
    let out = taut(&[
        "scenario",
        "run",
        &scenario.display().to_string(),
        "--task",
        task,
        "--json",
    ]);
    let stderr = String::from_utf8_lossy(&out.stderr).to_string();
    let json = serde_json::from_slice(&out.stdout).unwrap_or(Value::Null);
    (out.status.code().unwrap_or(-1), json, stderr)
}

fn distance(a: &Value, b: [f64; 3]) -> f64 {
    (0..3)
        .map(|k| (a[k].as_f64().unwrap() - b[k]).powi(2))
        .sum::<f64>()
        .sqrt()
}

#[test]
fn the_fleet_in_process_follows_the_square_to_its_last_pose() {
    let square = repo().join("params/tasks/square.yaml");
    let (code, j, err) = run_task("mcdpr_exact_geometry.yaml", &square.display().to_string());
    assert_eq!(code, 0, "{err}");
    let t = &j["task"];
    assert_eq!(t["result"], "succeeded", "{t}");
    assert!(t["refusal"].is_null(), "{t}");
    // The plan's time (docs/TASKS.md): the approach from home and the sides.
    assert!((t["duration"].as_f64().unwrap() - 20.1).abs() < 0.1, "{t}");
    // The simulator's true pose 1 s after the result, at the last corner.
    let e = t["final_error"].as_f64().unwrap();
    assert!(e < 2e-3, "{t}");
    assert!((distance(&t["final_pose"], [-0.1, -0.1, 0.5]) - e).abs() < 1e-9);
    // Measured over the task: tracking, tensions inside [0.5, 5] N, HTLCA.
    let track = &j["ee_tracking_error"];
    assert!(track["mean"].as_f64().unwrap() < 1.5e-3, "{track}");
    assert!(track["max"].as_f64().unwrap() < 3e-3, "{track}");
    assert!(j["min_true_tension"].as_f64().unwrap() >= 0.5, "{j}");
    assert!(j["max_true_tension"].as_f64().unwrap() <= 5.0, "{j}");
    assert!(j["mean_abs_tension_error"].as_f64().unwrap() < 0.03, "{j}");
}

/// `--starve-base` names a base of the robot, else bad input (exit 2).
#[test]
fn starving_a_base_the_robot_has_not_is_bad_input() {
    let scenario = repo().join("params/scenarios/mcdpr_parked_hold.yaml");
    let scenario = scenario.display().to_string();
    let out = taut(&["scenario", "run", &scenario, "--starve-base", "9", "--json"]);
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("--starve-base: the robot has no base 9"),
        "{err}"
    );
}

#[test]
fn a_task_the_master_refuses_exits_1_and_the_ee_stays_home() {
    let far = file(
        "far_run.yaml",
        "poses:\n  - [0, 0, 0.5, 0, 0, 0]\n  - [0.7, 0, 0.5, 0, 0, 0]\n",
    );
    let (code, j, err) = run_task("mcdpr_exact_geometry.yaml", &far);
    assert_eq!(code, 1, "{err}");
    let t = &j["task"];
    assert_eq!(t["result"], "refused", "{t}");
    assert_eq!(t["refusal"]["quantity"], "tension", "{t}");
    let x = t["refusal"]["pose"][0].as_f64().unwrap();
    assert!((0.5..0.6).contains(&x), "{t}");
    // Nothing moved: the EE holds home (its pose 1 s after the refusal).
    assert!(distance(&t["final_pose"], [0.0, 0.0, 0.5]) < 1e-3, "{t}");
    // A bad file stops the run before it starts: exit 2, located.
    let bad = file(
        "bad_run.yaml",
        "poses:\n  - [0, 0, 0.5, 0, 0, 0]\n  - [0.1, .nan, 0.5, 0, 0, 0]\n",
    );
    let (code, _, err) = run_task("mcdpr_exact_geometry.yaml", &bad);
    assert_eq!(code, 2, "{err}");
    assert!(err.contains("bad_run.yaml:3:"), "{err}");
}
