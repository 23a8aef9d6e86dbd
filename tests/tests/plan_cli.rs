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
    let (code, j, err) = check(&square, &["--start", "0,0,0.5,0,0,0"]);
    assert_eq!(code, 0, "{err}");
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
