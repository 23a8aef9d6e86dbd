//! HTLCA against the length-only baseline on the stationary experiment
//! (bases parked with ~5 mm placement errors, EE on a 5 cm circle): the
//! in-process fleet, deterministic.

mod common;

use taut_core::scenario::{ClosedLoopOptions, run_closed_loop};
use taut_core::sim::parse_scenario;

#[test]
fn htlca_cuts_the_tension_error_of_parked_bases() {
    let dir = common::repo_root().join("params/scenarios");
    let path = dir.join("mcdpr_parked_hold.yaml");
    let mut sc = parse_scenario(
        &std::fs::read_to_string(&path).unwrap(),
        &path.display().to_string(),
    )
    .unwrap();
    sc.duration = 6.0;
    let robot = common::robot("mcdpr_4base_8cable");
    let with =
        run_closed_loop(&robot, &sc, &ClosedLoopOptions::new(true, &sc.initial.pose)).unwrap();
    let without = run_closed_loop(
        &robot,
        &sc,
        &ClosedLoopOptions::new(false, &sc.initial.pose),
    )
    .unwrap();
    eprintln!("with HTLCA {with:?}\nwithout {without:?}");
    let mean_change = with.mean_abs_error / without.mean_abs_error - 1.0;
    assert!(
        mean_change < -0.8,
        "mean |T_TDA - T| changed by {:.1} %",
        100.0 * mean_change
    );
    assert!(
        with.max_tension < without.max_tension,
        "{} vs {}",
        with.max_tension,
        without.max_tension
    );
    assert!(with.kde_peak > 2.0 * without.kde_peak);
    assert!(
        with.longest_slack <= 0.01 && with.tipping_events == 0,
        "{with:?}"
    );
    assert!(with.tracking_max < 0.02, "{with:?}");
}
