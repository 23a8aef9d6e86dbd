//! End to end: `taut sim run` on the shipped scenarios, and its bad input.

mod common;

use std::path::PathBuf;

use common::{repo, taut};

use serde_json::Value;

fn scenario(name: &str) -> String {
    repo()
        .join("params/scenarios")
        .join(name)
        .display()
        .to_string()
}

fn run_json(path: &str) -> Value {
    let out = taut(&["sim", "run", "--scenario", path, "--json"]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout).unwrap()
}

#[test]
fn every_shipped_scenario_runs_and_reports() {
    for entry in std::fs::read_dir(repo().join("params/scenarios")).unwrap() {
        let path = entry.unwrap().path();
        let v = run_json(&path.display().to_string());
        let cables = v["cables"].as_array().unwrap();
        assert!(cables.len() == 4 || cables.len() == 8, "{}", path.display());
        for c in cables {
            let (min, max, mean) = (
                c["min"].as_f64().unwrap(),
                c["max"].as_f64().unwrap(),
                c["mean"].as_f64().unwrap(),
            );
            // The mean of a constant tension may round a hair past it.
            let eps = 1e-9 * max.max(1.0);
            assert!(
                0.0 <= min && min <= mean + eps && mean <= max + eps && max.is_finite(),
                "{}: {c}",
                path.display()
            );
        }
        assert!(v["simulated_seconds"].as_f64().unwrap() > 1.0);
        assert!(v["real_time_factor"].as_f64().unwrap() > 1.0);
    }
}

#[test]
fn a_run_is_deterministic() {
    let path = scenario("mcdpr_parked_hold.yaml");
    let (mut a, mut b) = (run_json(&path), run_json(&path));
    for v in [&mut a, &mut b] {
        let obj = v.as_object_mut().unwrap();
        obj.remove("wall_seconds");
        obj.remove("real_time_factor");
    }
    assert_eq!(a, b);
}

#[test]
fn placement_errors_disturb_held_tensions_unless_the_fleet_starts_at_rest() {
    // Parked bases 5 mm off their nominal poses, cables held at the nominal
    // equilibrium's lengths (`start: nominal`): stretched on the true
    // geometry, the tensions leave the nominal TDA values (2.2-3.4 N).
    let shipped = scenario("mcdpr_parked_hold.yaml");
    let text = std::fs::read_to_string(&shipped).unwrap();
    let robot = repo().join("params/robots/mcdpr_4base_8cable.yaml");
    let nominal = text
        .replace("start: equilibrium", "start: nominal")
        .replace(
            "robot: ../robots/mcdpr_4base_8cable.yaml",
            &format!("robot: {}", robot.display()),
        );
    assert_ne!(nominal, text);
    let max_tension = |v: &serde_json::Value| {
        v["cables"]
            .as_array()
            .unwrap()
            .iter()
            .map(|c| c["max"].as_f64().unwrap())
            .fold(0.0, f64::max)
    };
    let v = run_json(
        &write_temp("parked_nominal.yaml", &nominal)
            .display()
            .to_string(),
    );
    assert!(max_tension(&v) > 4.0, "max tension {} N", max_tension(&v));
    for b in v["bases"].as_array().unwrap() {
        let e = b["localization_error"].as_f64().unwrap();
        assert!(e > 1e-4 && e < 0.03, "{b}");
    }
    // The shipped scenario starts as a fleet powers on: at rest on the true
    // geometry, nothing stretched, under T_max (5 N) from the first step.
    let v = run_json(&shipped);
    assert!(max_tension(&v) < 5.0, "max tension {} N", max_tension(&v));
}

fn write_temp(name: &str, text: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("taut-sim-test-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join(name);
    std::fs::write(&path, text).unwrap();
    path
}

#[test]
fn an_unstable_time_step_is_refused_with_the_limit() {
    let robot = repo().join("params/robots/mcdpr_4base_8cable.yaml");
    let text = format!(
        "name: stiff\nrobot: {}\nduration: 1.0\ntime_step: 0.002\nsubsteps: 1\ninitial:\n  pose: [0, 0, 0.5, 0, 0, 0]\ncable: {{ea: 3.0e5}}\n",
        robot.display()
    );
    let path = write_temp("stiff.yaml", &text);
    let out = taut(&["sim", "run", "--scenario", &path.display().to_string()]);
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("unstable") && err.contains("exceeds the limit") && err.contains("substeps"),
        "{err}"
    );
}

#[test]
fn a_bad_scenario_names_file_line_and_field() {
    let good = std::fs::read_to_string(scenario("irma4u_hold.yaml")).unwrap();
    let bad = good.replace("  mode: position", "  mode: velocity");
    let line = good
        .lines()
        .position(|l| l.contains("  mode: position"))
        .unwrap()
        + 1;
    let path = write_temp("bad.yaml", &bad);
    let out = taut(&["sim", "run", "--scenario", &path.display().to_string()]);
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains(&format!("{}:{line}:", path.display())) && err.contains("winch.mode"),
        "{err}"
    );
}

#[test]
fn scenario_report_writes_html_with_the_charts() {
    let out = std::env::temp_dir().join(format!("taut-report-{}/parked.html", std::process::id()));
    let path = scenario("mcdpr_parked_hold.yaml");
    let o = taut(&[
        "scenario",
        "report",
        &path,
        "--out",
        &out.display().to_string(),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let html = std::fs::read_to_string(&out).unwrap();
    // 8 cables + error over time + KDE.
    assert_eq!(html.matches("<svg").count(), 10);
    assert!(html.contains("mean |T_TDA - T| [N]") && html.contains("KDE peak"));
    let v: Value = serde_json::from_slice(&o.stdout).unwrap();
    assert!(
        v["htlca_mean_error"].as_f64().unwrap() < v["length_only_mean_error"].as_f64().unwrap()
    );
}
