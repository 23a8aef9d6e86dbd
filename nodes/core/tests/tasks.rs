//! A lab's tasks through the in-process fleet: the 20 cm square and the
//! 3-D spiral of params/tasks on the exact geometry, with the bases'
//! tension loop at `htlca_tau` 0.25 s, the setting docs/TASKS.md gives for
//! the last tenth of a millimetre; and on the default scenario (bases
//! misplaced by ~5 mm, unknown to the master) with every node's defaults,
//! where the master's EE pose feedback holds the EE at its path.

mod common;

use taut_core::node::fleet::{FleetOptions, FleetRun, Starvation, fleet_params, run_with};
use taut_core::sim::parse_scenario;
use taut_core::task::parse_task;

#[test]
fn the_fleet_tracks_the_square_and_the_spiral_within_a_millimetre() {
    for (name, run) in runs("mcdpr_exact_geometry", Some(0.25), None, None) {
        meets_the_targets(name, &run);
    }
}

/// The default scenario, its bases misplaced: without the master's pose
/// feedback the EE creeps where the TDA's tensions balance it on the true
/// geometry (square 3.3 / 6.0 mm, spiral 4.5 / 7.3 mm, measured session
/// 28); with it (the default) within the targets.
#[test]
fn the_fleet_tracks_the_tasks_on_misplaced_bases_with_its_defaults() {
    for (name, run) in runs("mcdpr_parked_hold", None, None, None) {
        meets_the_targets(name, &run);
        // Nor tilted where the TDA's torques balance it on the true
        // geometry (0.04-0.05 rad in roll and pitch without the feedback).
        let end = run.task.as_ref().unwrap().final_pose.unwrap();
        assert!(
            end[3].abs() < 0.01 && end[4].abs() < 0.01,
            "{name}: {end:?}"
        );
    }
    for (name, run) in runs("mcdpr_parked_hold", None, Some(0.0), None) {
        let e = &run.metrics.ee_tracking_error;
        assert!(
            e.mean > 2e-3 && e.max > 4e-3,
            "{name} without the feedback: {e:?}"
        );
        let end = run.task.as_ref().unwrap().final_pose.unwrap();
        assert!(
            end[3].abs() > 0.03 && end[4].abs() > 0.03,
            "{name}: {end:?}"
        );
    }
}

/// A base starved of CPU (docs/TASKS.md, "A fleet on a busy host"):
/// base_1 misses its steps for 5-40 ms every 50-350 ms while the
/// simulator goes on, and steps then with what came meanwhile. The fleet
/// still meets the targets; before session 29's fixes the simulator
/// played the stalled base's noisy set-point rate on, and the base's loop
/// lost the stalls' time.
#[test]
fn a_starved_base_still_tracks_the_tasks() {
    let starved = Starvation {
        base: 0,
        every: (0.05, 0.35),
        stall: (0.005, 0.04),
        seed: 1,
    };
    for (name, run) in runs("mcdpr_parked_hold", None, None, Some(starved)) {
        meets_the_targets(name, &run);
    }
}

fn meets_the_targets(name: &str, run: &FleetRun) {
    let m = &run.metrics;
    let e = &m.ee_tracking_error;
    assert_eq!(run.task.as_ref().unwrap().result, "succeeded");
    assert!(e.mean <= 1e-3 && e.max <= 3e-3, "{name}: {e:?}");
    assert!(m.mean_abs_tension_error <= 0.03, "{name}: {m:?}");
    assert!(
        m.min_true_tension >= 0.5 && m.max_true_tension <= 5.0,
        "{m:?}"
    );
    assert_eq!(m.slack_time, 0.0);
}

/// The square and the spiral on `scenario` (None: the nodes' defaults).
fn runs(
    scenario: &str,
    htlca_tau: Option<f64>,
    ee_feedback_tau: Option<f64>,
    starved: Option<Starvation>,
) -> Vec<(&'static str, FleetRun)> {
    let root = common::repo_root();
    let path = root.join(format!("params/scenarios/{scenario}.yaml"));
    let text = std::fs::read_to_string(&path).unwrap();
    let sc = parse_scenario(&text, &path.display().to_string()).unwrap();
    let robot = common::robot("mcdpr_4base_8cable");
    ["square", "spiral"]
        .into_iter()
        .map(|name| {
            let file = root.join(format!("params/tasks/{name}.yaml"));
            let task = parse_task(&std::fs::read_to_string(&file).unwrap(), name).unwrap();
            let opts = FleetOptions {
                htlca: true,
                htlca_tau,
                ee_feedback_tau,
                radius: Some(0.0),
                paths: true,
                starved: starved.clone(),
                ..Default::default()
            };
            let params = fleet_params("scenario.yaml", "robot.yaml", &sc, &robot, &opts);
            let run = run_with(&sc, &robot, &params, 0, Some(&task)).unwrap();
            let m = &run.metrics;
            let e = &m.ee_tracking_error;
            eprintln!(
                "{scenario} {name}: mean {:.5} max {:.5} m, tension error {:.4} N, true {:.2}-{:.2} N",
                e.mean, e.max, m.mean_abs_tension_error, m.min_true_tension, m.max_true_tension
            );
            (name, run)
        })
        .collect()
}
