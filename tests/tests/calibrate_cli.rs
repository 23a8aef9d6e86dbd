//! `taut calibrate initial-pose` on bags that cannot give an estimate: each
//! is refused with a message naming what is missing (exit 2), never a pose.

mod common;

use common::{repo, scratch};

/// A log in the IRMA 4U CSV layout with `rows` rows of constant values,
/// tensions from `tension(row)`.
fn csv(rows: usize, tension: impl Fn(usize) -> f64) -> String {
    let mut out = String::from("segment,sample,t");
    for i in 1..=4 {
        out.push_str(&format!(
            ",motor_pos_{i},l_{i},sigma_{i},tau_{i},tau_target_{i}"
        ));
    }
    out.push_str(",roll,pitch,yaw\n");
    for r in 0..rows {
        out.push_str(&format!("1,{r},{:.1}", r as f64 * 0.1));
        for _ in 1..=4 {
            out.push_str(&format!(",1000,2.0,0.5,{},100", tension(r)));
        }
        out.push_str(",0.01,0.02,0.0\n");
    }
    out
}

fn calibrate(name: &str, text: &str, extra: &[&str]) -> (Option<i32>, String) {
    let dir = scratch(name);
    let log = dir.join("log.csv");
    std::fs::write(&log, text).unwrap();
    let bag = dir.join("bag");
    let mapping = repo().join("params/import/irma4u_csv.yaml");
    let out = common::import_csv(&mapping, &log, &bag);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let robot = repo().join("params/robots/uacdpr_irma4u.yaml");
    let out = common::calibrate("initial-pose", &robot, &bag, extra);
    assert!(
        out.stdout.is_empty(),
        "no estimate is printed: {}",
        String::from_utf8_lossy(&out.stdout)
    );
    let _ = std::fs::remove_dir_all(&dir);
    (
        out.status.code(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

#[test]
fn a_log_without_equilibria_is_refused() {
    // Tensions ramp the whole time: never quiet.
    let (code, err) = calibrate("ramp", &csv(100, |r| 60.0 + r as f64), &[]);
    assert_eq!(code, Some(2), "{err}");
    assert!(
        err.contains("no static equilibrium") && err.contains("5 N"),
        "{err}"
    );
}

#[test]
fn one_equilibrium_is_too_few_poses() {
    // Quiet from the start: one equilibrium, the initial one, no measurement pose.
    let (code, err) = calibrate("one", &csv(60, |_| 80.0), &[]);
    assert_eq!(code, Some(2), "{err}");
    assert!(err.contains("`tlse` with 0 measurement poses"), "{err}");
}

#[test]
fn a_robot_that_never_moved_is_unobservable_for_lse() {
    let (code, err) = calibrate(
        "still",
        &csv(60, |_| 80.0),
        &["--sensors", "lse", "--samples", "20"],
    );
    assert_eq!(code, Some(2), "{err}");
    assert!(err.contains("unobservable"), "{err}");
}

#[test]
fn bad_options_are_named() {
    let (code, err) = calibrate("opts", &csv(60, |_| 80.0), &["--sensors", "tls"]);
    assert_eq!(code, Some(2));
    assert!(err.contains("--sensors `tls`"), "{err}");
    let (code, err) = calibrate("weights", &csv(60, |_| 80.0), &["--weights", "robust"]);
    assert_eq!(code, Some(2));
    assert!(
        err.contains("--weights `robust`: expected fixed or estimated"),
        "{err}"
    );
}

/// `unified` on a real log: the weights estimated by default, each sensor
/// group's sigma and residual RMS in the JSON result; `--weights fixed`
/// keeps Eq. 18's.
#[test]
fn the_unified_result_gives_its_sensor_groups() {
    let Some(csv) = common::irma4u_log("sc_8_medium_a.csv") else {
        return;
    };
    let dir = scratch("unified-groups");
    let bag = dir.join("bag");
    let mapping = repo().join("params/import/irma4u_csv.yaml");
    assert!(common::import_csv(&mapping, &csv, &bag).status.success());
    let robot = repo().join("params/robots/uacdpr_irma4u.yaml");
    let run = |extra: &[&str]| {
        let mut args = vec!["--sensors", "unified"];
        args.extend_from_slice(extra);
        let out = common::calibrate("initial-pose", &robot, &bag, &args);
        assert!(
            out.status.success(),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
        serde_json::from_slice::<serde_json::Value>(&out.stdout).unwrap()
    };
    let estimated = run(&[]);
    assert_eq!(estimated["weights"], "estimated");
    let groups = estimated["groups"].as_array().unwrap();
    let names: Vec<&str> = groups
        .iter()
        .map(|g| g["group"].as_str().unwrap())
        .collect();
    assert_eq!(
        names,
        [
            "tension",
            "length_static",
            "swivel_static",
            "ahrs_static",
            "length_kinematic",
            "swivel_kinematic",
            "ahrs_kinematic"
        ]
    );
    let tension = &groups[0];
    // The real tensions sit 11 N RMS from the model's: worse than Eq. 18's
    // 10 N, so that sigma rises; the others keep their a-priori errors.
    let rms = tension["rms"].as_f64().unwrap();
    let sigma = tension["sigma"].as_f64().unwrap();
    assert!((10.5..12.0).contains(&rms), "{tension}");
    assert!((13.0..15.0).contains(&sigma), "{tension}");
    for g in &groups[1..] {
        assert_eq!(g["sigma"], g["sigma_prior"], "{g}");
        assert!(
            g["rms"].as_f64().unwrap() < g["sigma"].as_f64().unwrap(),
            "{g}"
        );
    }
    assert!(estimated["reweightings"].as_u64().unwrap() >= 2);
    // The static and kinematic parts disagree on this log (issue 29): chi2
    // 20.8 on 4 well-determined directions against 13.3 at 99 %, 21 mm
    // apart; the one warning says so with its numbers.
    let agreement = &estimated["agreement"];
    assert_eq!(agreement["agree"], false, "{agreement}");
    assert_eq!(agreement["dof"], 4, "{agreement}");
    let chi2 = agreement["chi2"].as_f64().unwrap();
    assert!((18.0..24.0).contains(&chi2), "{agreement}");
    // Each of the 8 measurement equilibria held out; the score (mean
    // square prediction residual in Eq. 18's units) prefers tlse, which
    // fits the tensions (docs/CALIBRATION.md).
    let cv = &estimated["cross_validation"];
    for part in ["unified", "tlse", "lse"] {
        assert_eq!(cv[part]["folds"], 8, "{cv}");
    }
    let score = |part: &str| cv[part]["score"].as_f64().unwrap();
    assert!(
        score("tlse") < score("unified") && score("unified") < score("lse"),
        "{cv}"
    );
    assert!(
        (9.0..12.5).contains(&cv["unified"]["tension_rms_n"].as_f64().unwrap()),
        "{cv}"
    );
    let warnings = estimated["warnings"].as_array().unwrap();
    assert_eq!(warnings.len(), 1, "{warnings:?}");
    assert!(
        warnings[0]
            .as_str()
            .unwrap()
            .contains("parts disagree: chi2 20.8 on 4"),
        "{warnings:?}"
    );
    let fixed = run(&["--weights", "fixed"]);
    assert_eq!(fixed["weights"], "fixed");
    assert_eq!(fixed["reweightings"], 1);
    assert_eq!(fixed["groups"][0]["sigma"], 10.0);
    assert_ne!(fixed["zeta0"], estimated["zeta0"]);
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn routing_calibration_from_a_bag_reports_every_parameter() {
    let dir = scratch("routing");
    let bag = common::cdsm_bag(&dir, 90);
    let robot = repo().join("params/robots/cdsm_3dof_6cable.yaml");
    let out = common::calibrate("routing", &robot, &bag, &[]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(v["poses"], 90);
    let params = v["parameters"].as_array().unwrap();
    assert_eq!(params.len(), 138);
    assert!(params.iter().all(|p| p.get("nominal").is_some()
        && p.get("estimate").is_some()
        && p.get("identifiable").is_some()));
    // What the data cannot see alone has no standard deviation.
    assert!(
        params
            .iter()
            .filter(|p| p["identifiable"] == false)
            .all(|p| p["std_dev"].is_null())
    );
    assert!(v["rank"].as_u64().unwrap() < 138);
    assert!(
        !v["unidentifiable_directions"]
            .as_array()
            .unwrap()
            .is_empty()
    );
    let rms = &v["motor_rms_counts"];
    assert!(
        rms["calibrated"].as_f64().unwrap() < 0.01 * rms["nominal"].as_f64().unwrap(),
        "{rms}"
    );
    // Declared joint encoder noise changes the standard deviations only.
    let noisy = common::calibrate("routing", &robot, &bag, &["--joint-sd", "8.7e-5"]);
    assert!(noisy.status.success());
    let noisy: serde_json::Value = serde_json::from_slice(&noisy.stdout).unwrap();
    for (a, b) in params.iter().zip(noisy["parameters"].as_array().unwrap()) {
        assert_eq!(a["estimate"], b["estimate"]);
    }
    let bad = common::calibrate("routing", &robot, &bag, &["--joint-sd", "-1"]);
    assert_eq!(bad.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&bad.stderr).contains("--joint-sd"));
    // Too few poses for a fit.
    let few = common::cdsm_bag(&scratch("routing-few"), 3);
    let out = common::calibrate("routing", &robot, &few, &[]);
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("measure at least"));
    let _ = std::fs::remove_dir_all(&dir);
}
