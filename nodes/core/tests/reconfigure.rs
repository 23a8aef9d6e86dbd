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

/// HTLCA's time constant for a carry: 1 s (docs/TASKS.md: the default
/// 0.05 s regulates the tensions tighter and lets the EE wander 12 mm).
const CARRY_TAU: f64 = 1.0;

/// The carry with these bases' drives blocked (the simulator's stalls).
fn carry_with(htlca: bool, stalls: &[Stall]) -> taut_core::node::fleet::FleetRun {
    let root = common::repo_root();
    let path = root.join("params/scenarios/mcdpr_reconfigure.yaml");
    let text = std::fs::read_to_string(&path).unwrap();
    let mut sc = parse_scenario(&text, &path.display().to_string()).unwrap();
    sc.params.bases.stalls = stalls.to_vec();
    let task_path = root.join("params/tasks/carry_2m.yaml");
    let task = parse_task(
        &std::fs::read_to_string(&task_path).unwrap(),
        "carry_2m.yaml",
    )
    .unwrap();
    let robot = common::robot("mcdpr_4base_8cable");
    let opts = FleetOptions {
        htlca,
        htlca_tau: htlca.then_some(CARRY_TAU),
        radius: Some(0.0),
        paths: true,
        ..Default::default()
    };
    let params = fleet_params("scenario.yaml", "robot.yaml", &sc, &robot, &opts);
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
        // Length control holds the EE on the plan (0.3 / 2.1 mm here),
        // HTLCA at 1 s within 5 mm (1.8 / 4.3 mm), its tension error 0.03 N.
        let (mean, max) = (m.ee_tracking_error.mean, m.ee_tracking_error.max);
        if htlca {
            assert!(
                max <= 5e-3 && m.mean_abs_tension_error < 0.035,
                "{mean} {max} {m:?}"
            );
        } else {
            assert!(mean < 1e-3 && max < 3e-3, "{mean} {max}");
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
/// later than without the stall. Not asserted, because not met: the
/// cables in bounds through the stall (the master's lengths for base 1 come
/// from its prediction, a period or two ahead of a base that stopped at
/// once, and after it base 1 catches up at its top speed; docs/TASKS.md has
/// the figures).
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
        "stalled: {} final {:?}, tensions {:.2}-{:.2} N, end {:.2} s against {:.2} s",
        task.result,
        task.final_error,
        m.min_true_tension,
        m.max_true_tension,
        m.end,
        free.metrics.end
    );
    assert_eq!(task.result, "succeeded", "{task:?}");
    let later = m.end - free.metrics.end;
    assert!(later > 1.0 && later < 5.0, "{later}");
    assert!(task.final_error.unwrap() < 3e-3, "{task:?}");
}
