//! HTLCA against the length-only baseline on the stationary experiment
//! (bases parked with ~5 mm placement errors, EE on a 5 cm circle): the
//! in-process fleet of the nodes' cores, deterministic.

mod common;

use taut_core::metrics::Metrics;
use taut_core::node::fleet::{FleetOptions, fleet_params, run};
use taut_core::sim::{Scenario, parse_scenario};

/// The fleet on `sc` with the nodes' defaults, as `taut scenario run`.
fn run_closed_loop(sc: &Scenario, htlca: bool) -> Metrics {
    run_with(
        sc,
        FleetOptions {
            htlca,
            ..Default::default()
        },
    )
}

fn run_with(sc: &Scenario, opts: FleetOptions) -> Metrics {
    let robot = common::robot("mcdpr_4base_8cable");
    let opts = FleetOptions {
        paths: true,
        ..opts
    };
    let params = fleet_params("scenario.yaml", "robot.yaml", sc, &robot, &opts);
    run(sc, &robot, &params, 0).unwrap().metrics
}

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
    let with = run_closed_loop(&sc, true);
    let without = run_closed_loop(&sc, false);
    eprintln!("with HTLCA {with:?}\nwithout {without:?}");
    let mean_change = with.mean_abs_tension_error / without.mean_abs_tension_error - 1.0;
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
    assert!(with.ee_tracking_error.max < 0.02, "{with:?}");
}

fn scenario(name: &str) -> taut_core::sim::Scenario {
    let path = common::repo_root().join(format!("params/scenarios/{name}.yaml"));
    parse_scenario(
        &std::fs::read_to_string(&path).unwrap(),
        &path.display().to_string(),
    )
    .unwrap()
}

/// Both controllers on a scenario, as `taut scenario run [--no-htlca]`.
fn both(sc: &Scenario) -> (Metrics, Metrics) {
    (run_closed_loop(sc, true), run_closed_loop(sc, false))
}

fn change(with: f64, without: f64) -> f64 {
    100.0 * (with / without - 1.0)
}

/// The targets of [HTLCA Tables 1-2] on the full scenarios (docs/EXPERIMENTS.md
/// has the figures): mean error -83 % parked and -32 % moving, no cable
/// below T_min for more than 10 ms and no tipping with HTLCA, parked and
/// moving, also over a 50 ms link with 10 ms jitter and 5 % loss; with the
/// stick-slip pulleys and the friction-aware estimate, parked within 2.5x
/// the load cells' 0.02 N noise.
#[test]
fn the_papers_experiments_meet_their_targets() {
    let parked = scenario("mcdpr_parked_hold");
    let (w, wo) = both(&parked);
    eprintln!("parked: {w:?}\n{wo:?}");
    // The target is 0.05 N; measured 0.0242 N, 1.2x the load cells' noise,
    // since a parked base stands still in its EKF (the master's plan
    // carried the gyro's noise: 0.0296 N before).
    assert!(w.mean_abs_tension_error <= 0.03, "{w:?}");
    assert!(w.mean_abs_true_tension_error <= 0.03, "{w:?}");
    assert!(change(w.mean_abs_tension_error, wo.mean_abs_tension_error) <= -92.0);
    // Measured -38.3 % (target -55 %, not met: the length-only peak is
    // 5.94 N, and the TDA's own peak along the circle is 3.56 N, so a
    // perfect loop would reach -40 %: docs/EXPERIMENTS.md).
    assert!(change(w.max_tension, wo.max_tension) <= -35.0);
    assert!(w.longest_slack <= 0.01 && w.tipping_events == 0, "{w:?}");
    assert!(
        w.max_true_tension <= 5.0 && w.min_true_tension >= 0.5,
        "{w:?}"
    );

    let moving = scenario("mcdpr_moving");
    let (w, wo) = both(&moving);
    eprintln!("moving: {w:?}\n{wo:?}");
    // The paper's ~50 mm of localization error, from slip the wheels miss.
    assert!(w.localization_error_max > 0.04, "{w:?}");
    assert!(change(w.mean_abs_tension_error, wo.mean_abs_tension_error) <= -90.0);
    assert!(w.longest_slack <= 0.01 && w.tipping_events == 0, "{w:?}");
    // Length-only lets cables go slack for seconds.
    assert!(wo.longest_slack > 1.0, "{wo:?}");
    // The target, 0.06 N (measured 0.040 N; docs/EXPERIMENTS.md): the
    // drive feed-forward follows the localization error that slip grows
    // with the distance driven, which left the paper's PID at 0.16 N; the
    // bases play the master's stream back by due time, and the master
    // predicts them by their own follower; the set-points lead by the
    // winch servo's lag.
    assert!(w.mean_abs_tension_error <= 0.06, "{w:?}");
    let pid = run_with(
        &moving,
        FleetOptions {
            htlca: true,
            htlca_drive_memory: Some(0.0),
            ..Default::default()
        },
    );
    eprintln!("moving, no drive feed-forward: {pid:?}");
    assert!(
        pid.mean_abs_tension_error >= 1.5 * w.mean_abs_tension_error,
        "{} vs {}",
        pid.mean_abs_tension_error,
        w.mean_abs_tension_error
    );

    // Parked with 20 mm of placement error, and with cables 4x as stiff
    // too: before the integral's reel-in bound a limit cycle tipped bases
    // (31 events); before pretensioning ramped only the tensions (the
    // lengths at once, taken into HTLCA's correction) the supervisor
    // stopped the fleet on a slack cable at start-up (docs/EXPERIMENTS.md).
    let mut far = parked.clone();
    far.params.bases.placement_error = 0.02;
    let mut stiff = far.clone();
    stiff.params.cable.ea *= 4.0;
    for (name, sc) in [("20 mm", far), ("20 mm, EA x4", stiff)] {
        let w = run_closed_loop(&sc, true);
        eprintln!("parked, {name}: {w:?}");
        assert!(w.longest_slack <= 0.01 && w.tipping_events == 0, "{w:?}");
        assert!(
            w.max_true_tension <= 5.0 && w.min_true_tension >= 0.5,
            "{name}: {w:?}"
        );
        // Measured 0.040 and 0.082 N.
        assert!(w.mean_abs_tension_error <= 0.1, "{name}: {w:?}");
    }

    // Cables 4x as stiff on driving bases over a 30 ms link with 5 % loss
    // (seed 2): when the bases drove from power-on, through the
    // pretensioning, cable_2 read 0.25 N at 0.9 s and the supervisor
    // stopped the fleet for the whole run. They drive from the master's
    // `drive_from` (0.5 s after pretensioning): measured 1.15-4.58 N,
    // 0.098 N mean error (docs/EXPERIMENTS.md).
    let mut stiff_late = moving.clone();
    stiff_late.params.cable.ea *= 4.0;
    stiff_late.params.link.delay = 0.03;
    stiff_late.params.link.jitter = 0.006;
    stiff_late.params.link.loss = 0.05;
    stiff_late.params.seed = 2;
    let w = run_closed_loop(&stiff_late, true);
    eprintln!("moving, EA x4, 30 ms link: {w:?}");
    assert!(w.samples > 0 && w.mean_abs_tension_error <= 0.2, "{w:?}");
    assert!(w.longest_slack <= 0.01 && w.tipping_events == 0, "{w:?}");
    assert!(
        w.max_true_tension <= 5.0 && w.min_true_tension >= 0.5,
        "{w:?}"
    );

    // Stiff cables over smooth pulleys while the four bases reverse
    // together, 20 mm placement error: session 13's worst of the sweep
    // (5.52 N over a 50 ms link, seed 3, the estimate's mu 0.01 at start)
    // and a run without the estimate (5.12 N, 2 ms link, seed 2). The
    // drive's speed now ramps through a reversal (`drive.max_accel`) on
    // ticks the master's plan shares, and the bases' EKF takes their own
    // twist command: measured 4.23 and 4.31 N at most, 1.44 and 0.94 N at
    // least.
    for (delay, jitter, loss, seed, estimate) in
        [(0.05, 0.01, 0.05, 3, true), (0.002, 0.0004, 0.0, 2, false)]
    {
        let mut sc = moving.clone();
        sc.params.cable.ea *= 4.0;
        sc.params.cable.pulley_model = taut_core::sim::PulleyModel::Smooth;
        sc.params.bases.placement_error = 0.02;
        sc.params.link.delay = delay;
        sc.params.link.jitter = jitter;
        sc.params.link.loss = loss;
        sc.params.seed = seed;
        let w = run_with(
            &sc,
            FleetOptions {
                htlca: true,
                friction_estimate: Some(estimate),
                friction_mu: estimate.then_some(0.01),
                ..Default::default()
            },
        );
        eprintln!("moving, smooth, EA x4, {delay} s link, seed {seed}: {w:?}");
        assert!(w.longest_slack <= 0.01 && w.tipping_events == 0, "{w:?}");
        assert!(
            w.max_true_tension <= 5.0 && w.min_true_tension >= 0.5,
            "{w:?}"
        );
    }

    // Over a 50 ms link with 10 ms jitter and 5 % loss, parked and while
    // the bases drive (their reversals foreseen by the master from their
    // paths).
    for (name, sc) in [("parked", parked), ("moving", moving)] {
        let mut late = sc.clone();
        late.params.link.delay = 0.05;
        late.params.link.jitter = 0.01;
        late.params.link.loss = 0.05;
        let (w, _) = both(&late);
        eprintln!("{name}, 50 ms link: {w:?}");
        assert!(w.commands_lost > 0);
        assert!(w.longest_slack <= 0.01 && w.tipping_events == 0, "{w:?}");
    }
}

/// The friction-aware estimate where the pulleys do not behave as it
/// assumes: no friction (nothing lost), the smooth model, and a friction
/// coefficient wrong by 2x at start: the loop stays safe, inside [T_min,
/// T_max] with no slack and no tipping.
#[test]
fn the_friction_estimate_is_safe_where_its_model_is_wrong() {
    let parked = scenario("mcdpr_parked_hold");
    let mut frictionless = parked.clone();
    frictionless.params.cable.pulley_friction = 0.0;
    // The estimate on where a lab would leave it off (the fleet's default
    // for pulleys without friction).
    let with = run_with(
        &frictionless,
        FleetOptions {
            htlca: true,
            friction_estimate: Some(true),
            ..Default::default()
        },
    );
    let without = run_with(
        &frictionless,
        FleetOptions {
            htlca: true,
            friction_estimate: Some(false),
            ..Default::default()
        },
    );
    eprintln!("frictionless: {with:?}\n{without:?}");
    // Nothing lost (the 0.025 N): measured 0.0235 N with the
    // estimate and without.
    assert!(with.mean_abs_tension_error <= 0.025, "{with:?}");
    assert!(
        with.mean_abs_tension_error <= 1.05 * without.mean_abs_tension_error,
        "{} vs {}",
        with.mean_abs_tension_error,
        without.mean_abs_tension_error
    );
    let mut smooth = parked.clone();
    smooth.params.cable.pulley_model = taut_core::sim::PulleyModel::Smooth;
    let cases = [
        ("smooth pulleys", smooth, None),
        ("mu 2x at start", parked.clone(), Some(0.04)),
        ("mu 0.5x at start", parked, Some(0.01)),
    ];
    for (name, sc, mu) in cases {
        let m = run_with(
            &sc,
            FleetOptions {
                htlca: true,
                friction_mu: mu,
                ..Default::default()
            },
        );
        eprintln!("{name}: {m:?}");
        assert!(
            m.longest_slack <= 0.01 && m.tipping_events == 0,
            "{name}: {m:?}"
        );
        assert!(
            m.max_true_tension <= 5.0 && m.min_true_tension >= 0.5,
            "{name}: {m:?}"
        );
    }
}

/// The in-process fleet with its bases and master as managed nodes,
/// brought up at t = 0 through the executor's lifecycle state machine (as
/// `taut fleet run --managed` over DDS): the same run, figure for figure,
/// as unmanaged nodes that run from the start.
#[test]
fn a_managed_fleet_in_process_runs_as_the_unmanaged_one() {
    let robot = common::robot("mcdpr_4base_8cable");
    let path = common::repo_root().join("params/scenarios/mcdpr_parked_hold.yaml");
    let mut sc = parse_scenario(&std::fs::read_to_string(&path).unwrap(), "parked").unwrap();
    sc.duration = 4.0;
    let opts = FleetOptions {
        htlca: true,
        ..Default::default()
    };
    let mut params = fleet_params("scenario.yaml", "robot.yaml", &sc, &robot, &opts);
    let plain = run(&sc, &robot, &params, 0).unwrap().metrics;
    params.managed = true;
    let managed = run(&sc, &robot, &params, 0).unwrap().metrics;
    assert_eq!(managed, plain);
    assert!(plain.mean_abs_tension_error > 0.0, "{plain:?}");
}
