//! Argument handling of the `taut` binary (this test also makes cargo build
//! the binary that the end-to-end tests in tests/ drive).

use std::process::Command;

fn taut(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_taut"))
        .args(args)
        .output()
        .expect("taut runs")
}

const IRMA: &str = concat!(
    env!("CARGO_MANIFEST_DIR"),
    "/../../params/robots/uacdpr_irma4u.yaml"
);

#[test]
fn version_and_help() {
    let out = taut(&["--version"]);
    assert!(out.status.success());
    assert!(String::from_utf8_lossy(&out.stdout).starts_with("taut 0."));
    let out = taut(&["model", "--help"]);
    assert!(String::from_utf8_lossy(&out.stdout).contains("tda"));
}

#[test]
fn non_finite_or_short_poses_exit_2() {
    for (pose, msg) in [
        ("0,0,nan,0,0,0", "`nan` is not finite"),
        ("0,0,1", "expected 6 comma-separated numbers, got 3"),
        ("0,0,x,0,0,0", "`x` is not a number"),
    ] {
        let out = taut(&["model", "ik", "--robot", IRMA, "--pose", pose]);
        assert_eq!(out.status.code(), Some(2), "{pose}");
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(err.contains(msg), "{pose}: {err}");
    }
}

#[test]
fn a_missing_robot_file_exits_2_with_its_path() {
    let out = taut(&[
        "model",
        "ik",
        "--robot",
        "/nonexistent/robot.yaml",
        "--pose",
        "0,0,1,0,0,0",
    ]);
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("/nonexistent/robot.yaml"));
}

#[test]
fn anchor_inside_a_pulley_is_reported() {
    // EE placed on pulley 1's entry point: the anchor is inside the pulley.
    let out = taut(&[
        "model",
        "ik",
        "--robot",
        IRMA,
        "--pose",
        "0.99,-1.08,1.573,0,0,0",
    ]);
    assert_eq!(out.status.code(), Some(2));
    assert!(
        String::from_utf8_lossy(&out.stderr).contains("inside the pulley"),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
}
