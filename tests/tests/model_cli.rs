//! End to end: the `taut model` commands as a user or a script runs them,
//! checked against the independent reference values in ../shared/data and
//! against each other.

mod common;

use std::path::{Path, PathBuf};

use common::{repo, taut};

use serde_json::Value;

fn json(args: &[&str]) -> Value {
    let out = taut(args);
    assert!(
        out.status.success(),
        "taut {args:?} failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_slice(&out.stdout).expect("JSON on stdout")
}

fn robot(name: &str) -> String {
    repo()
        .join("params/robots")
        .join(format!("{name}.yaml"))
        .display()
        .to_string()
}

fn floats(v: &Value) -> Vec<f64> {
    v.as_array()
        .unwrap()
        .iter()
        .map(|x| x.as_f64().unwrap())
        .collect()
}

fn pose_arg(p: &[f64]) -> String {
    p.iter()
        .map(|x| format!("{x:e}"))
        .collect::<Vec<_>>()
        .join(",")
}

fn fixture() -> Option<Value> {
    let dir = repo().join("../shared/data/uacdpr-irma4u");
    if !dir.is_dir() {
        common::cannot_run(&format!("{} is absent", dir.display()));
        return None;
    }
    Some(
        serde_json::from_str(&std::fs::read_to_string(dir.join("model_fixture.json")).unwrap())
            .unwrap(),
    )
}

#[test]
fn ik_and_statics_json_match_the_fixture() {
    let Some(fx) = fixture() else { return };
    let irma = robot("uacdpr_irma4u");
    let poses = fx["poses"].as_array().unwrap();
    for conv in ["xyz", "zyx"] {
        // Every 6th pose keeps the test quick; the library test covers all 54.
        for k in (0..poses.len()).step_by(6) {
            let pose = pose_arg(&floats(&poses[k]));
            let ik = json(&[
                "model", "ik", "--robot", &irma, "--pose", &pose, "--euler", conv, "--json",
            ]);
            let st = json(&[
                "model", "statics", "--robot", &irma, "--pose", &pose, "--euler", conv, "--json",
            ]);
            for (key, field, tol) in [
                ("lengths", "length", 1e-9),
                ("swivel", "sigma", 1e-9),
                ("tangency", "psi", 1e-9),
            ] {
                let (got, want) = (floats(&ik[key]), floats(&fx[conv][field][k]));
                for (g, w) in got.iter().zip(&want) {
                    assert!((g - w).abs() < tol, "{conv} pose {k} {key}: {g} vs {w}");
                }
            }
            for (g, w) in floats(&st["tensions"])
                .iter()
                .zip(&floats(&fx[conv]["tau_model"][k]))
            {
                assert!((g - w).abs() < 1e-6, "{conv} pose {k} tension: {g} vs {w}");
            }
            // Unit vectors are unit and the structure matrix is 6 x 4.
            for u in ik["unit_vectors"].as_array().unwrap() {
                let u = floats(u);
                assert!(((u[0] * u[0] + u[1] * u[1] + u[2] * u[2]).sqrt() - 1.0).abs() < 1e-12);
            }
            let w = ik["structure_matrix"].as_array().unwrap();
            assert_eq!((w.len(), w[0].as_array().unwrap().len()), (6, 4));
        }
    }
}

#[test]
fn tda_methods_agree_on_the_mobile_robot() {
    let mcdpr = robot("mcdpr_4base_8cable");
    // Nominal bases, and bases displaced by a few cm as after driving.
    let shifted = "0.82,-0.79,2.36;0.79,0.81,-2.35;-0.8,0.78,-0.78;-0.81,-0.8,0.79";
    for bases in [None, Some(shifted)] {
        for pose in [
            "0,0,0.5,0,0,0",
            "0.1,0.05,0.45,0.05,0,0.05",
            "-0.15,0.1,0.55,0,0.08,-0.05",
        ] {
            let mut results = Vec::new();
            for method in ["closed-form", "exact", "qp"] {
                let mut args = vec![
                    "model", "tda", "--robot", &mcdpr, "--pose", pose, "--method", method, "--json",
                ];
                if let Some(b) = bases {
                    args.extend(["--base-poses", b]);
                }
                let v = json(&args);
                assert_eq!(v["method"], method);
                results.push(v);
            }
            let (ex, qp) = (&results[1], &results[2]);
            assert_eq!(ex["feasible"], Value::Bool(true), "{pose}: {ex}");
            assert_eq!(qp["feasible"], Value::Bool(true), "{pose}: {qp}");
            for (a, b) in floats(&ex["tensions"]).iter().zip(floats(&qp["tensions"])) {
                assert!((a - b).abs() < 1e-4, "{pose}: exact {a} vs qp {b}");
                assert!(
                    (0.5 - 1e-6..=5.0 + 1e-6).contains(a),
                    "{pose}: {a} out of bounds"
                );
            }
            if results[0]["feasible"] == Value::Bool(true) {
                for (a, b) in floats(&results[0]["tensions"])
                    .iter()
                    .zip(floats(&ex["tensions"]))
                {
                    assert!((a - b).abs() < 1e-9, "{pose}: closed form {a} vs exact {b}");
                }
            }
        }
    }
}

#[test]
fn infeasible_tda_names_the_violated_bounds() {
    // A 20 N downward pull on a 0.3 kg EE whose cables carry at most 5 N.
    let v = json(&[
        "model",
        "tda",
        "--robot",
        &robot("mcdpr_4base_8cable"),
        "--pose",
        "0,0,0.5,0,0,0",
        "--wrench",
        "0,0,-20,0,0,0",
        "--json",
    ]);
    assert_eq!(v["feasible"], Value::Bool(false));
    let violated = v["violated"].as_array().unwrap();
    assert!(!violated.is_empty());
    for item in violated {
        let (t, limit) = (
            item["tension"].as_f64().unwrap(),
            item["limit"].as_f64().unwrap(),
        );
        match item["bound"].as_str().unwrap() {
            "max" => assert!(t > limit && limit == 5.0, "{item}"),
            "min" => assert!(t < limit && limit == 0.5, "{item}"),
            other => panic!("unknown bound {other}"),
        }
    }
    // The upper cables (odd ids) are the ones overloaded by the pull.
    assert!(
        violated
            .iter()
            .any(|i| i["bound"] == "max" && i["cable"].as_u64().unwrap() % 2 == 1),
        "{v}"
    );
}

#[test]
fn equilibrium_round_trip_through_the_cli() {
    let irma = robot("uacdpr_irma4u");
    let eq = json(&[
        "model",
        "equilibrium",
        "--robot",
        &irma,
        "--position",
        "0.3,-0.2,0.7",
        "--json",
    ]);
    let pose = floats(&eq["pose"]);
    let ik = json(&[
        "model",
        "ik",
        "--robot",
        &irma,
        "--pose",
        &pose_arg(&pose),
        "--json",
    ]);
    let lengths = floats(&ik["lengths"])
        .iter()
        .map(|l| format!("{l:e}"))
        .collect::<Vec<_>>()
        .join(",");
    let back = json(&[
        "model",
        "equilibrium",
        "--robot",
        &irma,
        "--lengths",
        &lengths,
        "--guess",
        "0.25,-0.15,0.75,0,0,0",
        "--json",
    ]);
    for (a, b) in floats(&back["pose"]).iter().zip(&pose) {
        assert!((a - b).abs() < 1e-7, "{a} vs {b}");
    }
    for (a, b) in floats(&back["tensions"])
        .iter()
        .zip(floats(&eq["tensions"]))
    {
        assert!((a - b).abs() < 1e-5, "{a} vs {b}");
    }
}

fn write_temp(name: &str, text: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("taut-test-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join(name);
    std::fs::write(&path, text).unwrap();
    path
}

fn expect_exit_2(path: &Path, line: usize, field: &str, message: &str) {
    let out = taut(&[
        "model",
        "ik",
        "--robot",
        &path.display().to_string(),
        "--pose",
        "0,0,1,0,0,0",
        "--json",
    ]);
    assert_eq!(out.status.code(), Some(2), "{}", path.display());
    assert!(out.stdout.is_empty(), "no JSON on a bad file");
    let err = String::from_utf8_lossy(&out.stderr);
    let located = format!("{}:{line}:", path.display());
    assert!(err.contains(&located), "expected {located} in: {err}");
    assert!(
        err.contains(field) && err.contains(message),
        "expected `{field}` and `{message}` in: {err}"
    );
}

#[test]
fn bad_robot_files_exit_2_naming_file_line_and_field() {
    let good = std::fs::read_to_string(robot("uacdpr_irma4u")).unwrap();
    let line_of = |needle: &str| good.lines().position(|l| l.contains(needle)).unwrap() + 1;

    let bad = good.replacen("radius: 0.03}", "radius: -0.03}", 1);
    let l = line_of("radius: 0.03}");
    expect_exit_2(
        &write_temp("neg_radius.yaml", &bad),
        l,
        "cables[0].pulley.radius",
        "must not be negative (got -0.03)",
    );

    let bad = good.replacen("k: [1.0, 0.0, 0.0]", "k: [0.93, 0.0, 0.0]", 1);
    expect_exit_2(
        &write_temp("frame.yaml", &bad),
        l,
        "cables[0].pulley.k",
        "not a unit vector (norm 0.930000)",
    );

    let bad = good.replace("  mass: 12.992", "  mass: 0.0");
    expect_exit_2(
        &write_temp("mass.yaml", &bad),
        line_of("mass: 12.992"),
        "platform.mass",
        "must be positive",
    );

    let bad = good.replace("  - id: 4", "  - id: 2");
    expect_exit_2(
        &write_temp("dup.yaml", &bad),
        line_of("- id: 4"),
        "cables[3]",
        "duplicate cable id 2",
    );

    let bad = good.replacen("    anchor: [0.075, 0.075, 0.266]\n", "", 1);
    expect_exit_2(
        &write_temp("anchor.yaml", &bad),
        line_of("- id: 2"),
        "cables[1].anchor",
        "missing field `anchor`",
    );

    let bad = good.replace("gravity: 9.81", "gravity: 9.81\ngravty: 9.8");
    expect_exit_2(
        &write_temp("unknown.yaml", &bad),
        line_of("gravity: 9.81") + 1,
        "gravty",
        "unknown key `gravty`",
    );
}

#[test]
fn statics_refuses_a_fully_constrained_robot() {
    let out = taut(&[
        "model",
        "statics",
        "--robot",
        &robot("cdpr_8cable_fixed"),
        "--pose",
        "0,0,1,0,0,0",
    ]);
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("use `taut model tda`"));
}
