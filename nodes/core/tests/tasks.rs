//! A lab's tasks through the in-process fleet: the 20 cm square and the
//! 3-D spiral of params/tasks on the exact geometry, with the bases'
//! tension loop at `htlca_tau` 0.25 s, the setting docs/TASKS.md gives for
//! tasks (the default 0.05 s lets the EE creep 1.1 mm on the square).

mod common;

use taut_core::node::fleet::{FleetOptions, fleet_params, run_with};
use taut_core::sim::parse_scenario;
use taut_core::task::parse_task;

#[test]
fn the_fleet_tracks_the_square_and_the_spiral_within_a_millimetre() {
    let root = common::repo_root();
    let path = root.join("params/scenarios/mcdpr_exact_geometry.yaml");
    let text = std::fs::read_to_string(&path).unwrap();
    let sc = parse_scenario(&text, &path.display().to_string()).unwrap();
    let robot = common::robot("mcdpr_4base_8cable");
    for name in ["square", "spiral"] {
        let file = root.join(format!("params/tasks/{name}.yaml"));
        let task = parse_task(&std::fs::read_to_string(&file).unwrap(), name).unwrap();
        let opts = FleetOptions {
            htlca: true,
            htlca_tau: Some(0.25),
            radius: Some(0.0),
            paths: true,
            ..Default::default()
        };
        let params = fleet_params("scenario.yaml", "robot.yaml", &sc, &robot, &opts);
        let run = run_with(&sc, &robot, &params, 0, Some(&task)).unwrap();
        let m = &run.metrics;
        let e = &m.ee_tracking_error;
        eprintln!(
            "{name}: mean {:.5} max {:.5} m, tension error {:.4} N, true {:.2}-{:.2} N",
            e.mean, e.max, m.mean_abs_tension_error, m.min_true_tension, m.max_true_tension
        );
        assert_eq!(run.task.as_ref().unwrap().result, "succeeded");
        assert!(e.mean <= 1e-3 && e.max <= 3e-3, "{name}: {e:?}");
        assert!(m.mean_abs_tension_error <= 0.03, "{name}: {m:?}");
        assert!(
            m.min_true_tension >= 0.5 && m.max_true_tension <= 5.0,
            "{m:?}"
        );
        assert_eq!(m.slack_time, 0.0);
    }
}
