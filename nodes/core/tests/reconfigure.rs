//! The bases carry the workspace: a `reconfigure: true` task through the
//! in-process fleet of the nodes' cores. The master plans the bases' paths
//! (taut_core::task::reconfigure), sends them on `/base_<i>/plan`, predicts
//! the bases along them and runs the task; the simulator drives the bases
//! by their own followers' twists.

mod common;

use taut_core::node::fleet::{FleetOptions, fleet_params, run_with};
use taut_core::sim::{Stall, parse_scenario};
use taut_core::task::parse_task;

fn carry(htlca: bool) -> taut_core::node::fleet::FleetRun {
    carry_with(htlca, &[])
}

fn carry_with(htlca: bool, stalls: &[Stall]) -> taut_core::node::fleet::FleetRun {
    run_task("carry_2m.yaml", htlca, stalls)
}

/// HTLCA's time constant for a carry: 1 s (docs/TASKS.md: the default
/// 0.05 s regulates the tensions tighter and lets the EE wander 12 mm).
const CARRY_TAU: f64 = 1.0;

/// params/tasks/`file` carried with these bases' drives blocked (the
/// simulator's stalls).
fn run_task(file: &str, htlca: bool, stalls: &[Stall]) -> taut_core::node::fleet::FleetRun {
    let text =
        std::fs::read_to_string(common::repo_root().join("params/tasks").join(file)).unwrap();
    run_text(&text, file, htlca, stalls)
}

fn run_text(
    text: &str,
    file: &str,
    htlca: bool,
    stalls: &[Stall],
) -> taut_core::node::fleet::FleetRun {
    run_settled(
        text,
        file,
        htlca,
        stalls,
        taut_core::node::fleet::TASK_SETTLE,
    )
}

/// [`run_text`], the run going on `settle` [s] after the task's result.
fn run_settled(
    text: &str,
    file: &str,
    htlca: bool,
    stalls: &[Stall],
    settle: f64,
) -> taut_core::node::fleet::FleetRun {
    let root = common::repo_root();
    let path = root.join("params/scenarios/mcdpr_reconfigure.yaml");
    let scenario = std::fs::read_to_string(&path).unwrap();
    let mut sc = parse_scenario(&scenario, &path.display().to_string()).unwrap();
    sc.params.bases.stalls = stalls.to_vec();
    let task = parse_task(text, file).unwrap();
    let robot = common::robot("mcdpr_4base_8cable");
    let opts = FleetOptions {
        htlca,
        htlca_tau: htlca.then_some(CARRY_TAU),
        radius: Some(0.0),
        paths: true,
        ..Default::default()
    };
    let mut params = fleet_params("scenario.yaml", "robot.yaml", &sc, &robot, &opts);
    params.task_settle = settle;
    run_with(&sc, &robot, &params, 0, Some(&task)).unwrap()
}

/// 2 m along x, beyond the parked workspace (0.5 m): the task succeeds with
/// every cable in bounds, none slack, no base tipping, and the EE ends
/// where the task does; each base took its plan and drove 2 m.
#[test]
fn the_fleet_carries_the_ee_2_m_with_its_bases() {
    for htlca in [false, true] {
        let run = carry(htlca);
        let task = run.task.as_ref().unwrap();
        let m = &run.metrics;
        eprintln!(
            "htlca {htlca}: {} final {:?} m, EE error mean {:.4} max {:.4} m, true tensions {:.2}-{:.2} N, mean error {:.3} N",
            task.result,
            task.final_error,
            m.ee_tracking_error.mean,
            m.ee_tracking_error.max,
            m.min_true_tension,
            m.max_true_tension,
            m.mean_abs_tension_error
        );
        assert_eq!(task.result, "succeeded", "{task:?}");
        assert!(
            m.min_true_tension > 0.5 && m.max_true_tension < 5.0,
            "{m:?}"
        );
        assert_eq!((m.slack_time, m.tipping_events), (0.0, 0), "{m:?}");
        let end = task.final_pose.unwrap();
        assert!((end[0] - 2.0).abs() < 0.02, "{end:?}");
        // Length control holds the EE on the plan (0.3 / 1.0 mm here),
        // HTLCA at 1 s within 4 mm (1.3 / 2.9 mm), its tension error
        // 0.017 N.
        let (mean, max) = (m.ee_tracking_error.mean, m.ee_tracking_error.max);
        if htlca {
            assert!(
                max <= 4e-3 && m.mean_abs_tension_error < 0.025,
                "{mean} {max} {m:?}"
            );
        } else {
            assert!(mean < 1e-3 && max < 2e-3, "{mean} {max}");
        }
        for b in &run.bases {
            assert!(b.commands_rejected == 0, "{b:?}");
        }
    }
}

/// Base 1's drive blocked for 1 s in the middle of the carry (length-only
/// loops): it falls behind its plan, the master holds the fleet (the
/// trajectory's clock slows to a stop and every base's path waits with
/// it), and once base 1 is back on its plan the task resumes and succeeds,
/// later than without the stall; the master predicts base 1 where it
/// stands once it stands off its plan, and every cable stays in its bounds
/// [0.5, 5] N through the stall, none slack: base 1 moves its lengths by
/// where it stands against where the commands had it (1.43-4.29 N; the
/// commands' lengths alone, until the master saw it stand: 0.25-5.67 N and
/// 0.12 s slack; docs/TASKS.md).
#[test]
fn a_base_that_stalls_holds_the_fleet_and_the_task_resumes() {
    let free = carry_with(false, &[]);
    let stall = Stall {
        base_id: 1,
        at: 25.0,
        duration: 1.0,
    };
    let held = carry_with(false, &[stall]);
    let (task, m) = (held.task.as_ref().unwrap(), &held.metrics);
    eprintln!(
        "stalled: {} final {:?}, tensions {:.2}-{:.2} N, slack {:.2} s, tipping {}, end {:.2} s against {:.2} s",
        task.result,
        task.final_error,
        m.min_true_tension,
        m.max_true_tension,
        m.slack_time,
        m.tipping_events,
        m.end,
        free.metrics.end
    );
    assert_eq!(task.result, "succeeded", "{task:?}");
    let later = m.end - free.metrics.end;
    // Later by more than the clock's soft stop, by less than the stall
    // (0.76 s: the base falls behind only 20 mm in and catches up at its
    // top speed while the fleet holds).
    assert!(later > 0.5 && later < 5.0, "{later}");
    assert!(m.slack_time == 0.0 && m.tipping_events == 0, "{m:?}");
    assert!(
        m.min_true_tension >= 0.5 && m.max_true_tension <= 5.0,
        "{m:?}"
    );
    assert!(task.final_error.unwrap() < 3e-3, "{task:?}");
}

/// The carry asking to abort after a 1 s hold (`hold_timeout`), base 1's
/// drive blocked for 3 s: the fleet holds, the task aborts naming base 1,
/// and every base stands where it is; released, base 1 does not drive on
/// after its old plan (it stays behind the others by what it lost), no
/// cable slackens for longer than the stall's 0.1 s, no base tips.
#[test]
fn a_task_held_past_its_hold_timeout_aborts_and_the_fleet_stands() {
    let text = std::fs::read_to_string(common::repo_root().join("params/tasks/carry_2m.yaml"))
        .unwrap()
        + "hold_timeout: 1.0\n";
    let stall = Stall {
        base_id: 1,
        at: 25.0,
        duration: 3.0,
    };
    let run = run_settled(&text, "carry_2m.yaml", false, &[stall], 4.0);
    let (task, m) = (run.task.as_ref().unwrap(), &run.metrics);
    let robot = common::robot("mcdpr_4base_8cable");
    let start = robot.nominal_base_poses();
    let moved: Vec<f64> = (run.task.as_ref().unwrap().final_bases.iter())
        .zip(&start)
        .map(|(end, start)| end.x - start.x)
        .collect();
    eprintln!(
        "held: {} {:?} at {:.2} s; bases moved {moved:?} m; tensions {:.2}-{:.2} N, slack {:.2} s, final EE {:?}",
        task.result,
        task.aborted,
        m.end,
        m.min_true_tension,
        m.max_true_tension,
        m.slack_time,
        task.final_pose
    );
    assert_eq!(task.result, "aborted", "{task:?}");
    assert!(
        task.aborted.as_ref().unwrap().contains("bases [1]"),
        "{task:?}"
    );
    assert_eq!(run.master.tasks_aborted, 1);
    // The run went on 4 s past the abort, 1 s past the stall's end: base 1
    // stands 2 cm or more behind the others, who stand together.
    let others = &moved[1..];
    let (lo, hi) = others
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), &x| {
            (a.min(x), b.max(x))
        });
    assert!(hi - lo < 3e-3, "{moved:?}");
    assert!(moved[0] < lo - 0.015 && moved[0] > 0.5, "{moved:?}");
    assert!(m.slack_time < 0.1 && m.tipping_events == 0, "{m:?}");
    // The EE stands where the hold left it, on the way (the task's end is
    // at x = 2 m).
    let end = task.final_pose.unwrap();
    assert!(end[0] > 0.5 && end[0] < 1.9, "{end:?}");
}

/// The EE's yaw turned 90 degrees in place (turn_90.yaml), then the L with
/// its corner turn (l_path.yaml): the bases zigzag the formation round,
/// every cable in bounds with room, none slack, no base tipping, and the
/// EE ends on the task's last pose; length-only and with HTLCA at 1 s.
#[test]
fn the_fleet_turns_the_ee_in_place_and_round_the_corner_of_an_l() {
    for (file, htlca) in [
        ("turn_90.yaml", false),
        ("turn_90.yaml", true),
        ("l_path.yaml", false),
    ] {
        let run = run_task(file, htlca, &[]);
        let task = run.task.as_ref().unwrap();
        let m = &run.metrics;
        eprintln!(
            "{file} htlca {htlca}: {} in {:.1} s, final {:?} m, EE error mean {:.4} max {:.4} m, true tensions {:.2}-{:.2} N",
            task.result,
            task.duration,
            task.final_error,
            m.ee_tracking_error.mean,
            m.ee_tracking_error.max,
            m.min_true_tension,
            m.max_true_tension,
        );
        assert_eq!(task.result, "succeeded", "{file}: {task:?}");
        assert!(
            m.min_true_tension > 0.8 && m.max_true_tension < 4.5,
            "{file}: {m:?}"
        );
        assert_eq!((m.slack_time, m.tipping_events), (0.0, 0), "{m:?}");
        let end = task.final_pose.unwrap();
        let yaw = end[5] - std::f64::consts::FRAC_PI_2;
        assert!(yaw.abs() < 5e-3, "{file}: {end:?}");
        assert!(task.final_error.unwrap() < 2e-3, "{file}: {task:?}");
        assert!(m.ee_tracking_error.max < 3e-3, "{file}: {m:?}");
    }
}

/// The simulator knows the scenario's site (mcdpr_reconfigure.yaml: the
/// box at (1.5, 0)); a task that does not declare it is planned through
/// it: cable_2 runs through the box (reported at 26.8 s) and base 4, sent
/// onto it, stops at it (49.9 s) while the fleet holds, its plan behind.
/// Declared, the same task is refused naming cable_2.
#[test]
fn a_task_blind_to_the_scenario_s_box_is_stopped_by_it() {
    let blind = "margin: 0.2\nreconfigure: true\nfloor: {min: [-1.5, -1.5], max: [3.5, 3.0]}\nposes:\n  - [0, 0, 0.5, 0, 0, 0]\n  - [2.3, 0.8, 0.5, 0, 0, 0]\n";
    let run = run_text(blind, "blind.yaml", true, &[]);
    let (task, sim) = (run.task.as_ref().unwrap(), &run.sim);
    eprintln!(
        "blind: {} {:?} {:?}",
        task.result, sim.bases_blocked, sim.cables_through_obstacles
    );
    assert_eq!(task.result, "running", "{task:?}");
    let who = |e: &[taut_core::node::sim::SiteEvent]| -> Vec<(String, String)> {
        e.iter().map(|e| (e.who.clone(), e.what.clone())).collect()
    };
    let box0 = "obstacle 0".to_string();
    assert_eq!(
        who(&sim.bases_blocked),
        [("base_4".to_string(), box0.clone())]
    );
    assert_eq!(
        who(&sim.cables_through_obstacles)[0],
        ("cable_2".to_string(), box0)
    );
    assert_eq!(
        (run.metrics.slack_time, run.metrics.tipping_events),
        (0.0, 0)
    );
    let seen = blind.replace(
        "poses:",
        "obstacles:\n  - {polygon: [[1.35, -0.15], [1.65, -0.15], [1.65, 0.15], [1.35, 0.15]], height: 0.3}\nposes:",
    );
    let refused = run_text(&seen, "seen.yaml", true, &[]);
    let task = refused.task.unwrap();
    assert_eq!(task.result, "refused", "{task:?}");
    let why = format!("{:?}", task.refusal);
    assert!(
        why.contains("cable_2") || why.contains("cables: [2]"),
        "{why}"
    );
}
