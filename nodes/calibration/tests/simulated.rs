//! The whole capability on the simulated IRMA 4U: the acquisition planner's
//! 3x3x3 grid driven in force control on the simulator (unmodelled effects
//! on: geometry +-1 mm, mass +-1 %, elastic cables, pulley friction; the
//! paper's sensor specifications), the automatic pipeline on the logged
//! incremental sensors, and the estimate against the simulator's truth.

use std::path::PathBuf;
use std::sync::OnceLock;

use nalgebra::Vector3;
use taut_calibration_node::Pipeline;
use taut_core::calibration::acquisition::{in_static_workspace, order, plan_grid};
use taut_core::calibration::simulated::{
    Disturbances, RunOptions, SimulatedRun, disturb, simulated_acquisition,
};
use taut_core::calibration::{SensorSet, Weighting, geodesic_angle};
use taut_core::model::{EulerConvention, Geometry, parse_robot};
use taut_core::sim::parse_scenario;

fn repo() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../..")
}

struct Setup {
    robot: taut_core::model::Robot,
    params: taut_core::sim::SimParams,
}

fn setup() -> Setup {
    let robot_text =
        std::fs::read_to_string(repo().join("params/robots/uacdpr_irma4u.yaml")).unwrap();
    let robot = parse_robot(&robot_text, "uacdpr_irma4u.yaml").unwrap();
    let scenario_path = repo().join("params/scenarios/irma4u_hold.yaml");
    let scenario = parse_scenario(
        &std::fs::read_to_string(&scenario_path).unwrap(),
        "irma4u_hold.yaml",
    )
    .unwrap();
    Setup {
        robot,
        params: scenario.params,
    }
}

/// The planner's grid driven on the simulator: the logged samples and truth.
fn acquire(s: &Setup, n: [usize; 3]) -> SimulatedRun {
    let conv = EulerConvention::Xyz;
    let g = Geometry::nominal(&s.robot);
    // Home (tau_0) near the centre; the grid inside the bounds of [UACDPR Eq. 19].
    let home = in_static_workspace(&s.robot, &g, conv, Vector3::new(0.0, 0.0, 0.9)).unwrap();
    let grid = plan_grid(
        &s.robot,
        &g,
        conv,
        Vector3::new(-0.4, -0.4, 0.6),
        Vector3::new(0.4, 0.4, 1.2),
        n,
    )
    .unwrap();
    let ordered: Vec<_> = order(&grid, &home.tensions)
        .iter()
        .map(|&i| grid[i].clone())
        .collect();
    let run = simulated_acquisition(
        &s.robot,
        s.params.clone(),
        [0.1, -0.15, 0.8, 0.0, 0.0, 0.0],
        conv,
        &home.tensions,
        &ordered,
        RunOptions::default(),
    )
    .unwrap();
    assert_eq!(run.reached, grid.len() + 1, "every set-point reached");
    assert_eq!(run.timeouts, 0);
    run
}

/// The 3x3x3 acquisition, run once for the tests that share it.
fn acquire_27(s: &Setup) -> &'static SimulatedRun {
    static RUN: OnceLock<SimulatedRun> = OnceLock::new();
    RUN.get_or_init(|| acquire(s, [3, 3, 3]))
}

/// (k, position error [m], rotation error [rad]) of the pipeline on a run.
fn estimate(
    s: &Setup,
    run: &SimulatedRun,
    set: SensorSet,
    samples: usize,
    estimate_yaw_drift: bool,
) -> (usize, f64, f64) {
    estimate_on(
        s,
        run,
        &run.samples,
        Pipeline {
            set,
            kinematic_samples: samples,
            estimate_yaw_drift,
            ..Pipeline::default()
        },
    )
    .0
}

/// As `estimate`, on the run's samples as `logged`, with the pipeline's
/// warnings.
fn estimate_on(
    s: &Setup,
    run: &SimulatedRun,
    logged: &[taut_core::calibration::Sample],
    pipeline: Pipeline,
) -> ((usize, f64, f64), Vec<String>) {
    let result = pipeline.run(&s.robot, logged).unwrap();
    let at = run.samples.iter().position(|x| x.t == result.t0).unwrap();
    let truth = run.truth[at];
    let est = result.estimate.zeta0;
    let p_err =
        (Vector3::new(truth[0], truth[1], truth[2]) - Vector3::new(est[0], est[1], est[2])).norm();
    let r_err = geodesic_angle(
        &Vector3::new(truth[3], truth[4], truth[5]),
        &Vector3::new(est[3], est[4], est[5]),
        EulerConvention::Xyz,
    );
    ((result.k(), p_err, r_err), result.estimate.warnings)
}

/// A table cell: position error [mm] / rotation error [deg].
fn cell(position: f64, rotation: f64) -> String {
    format!("{:.2} / {:.3}", position * 1e3, rotation.to_degrees())
}

#[test]
fn tlse_on_27_simulated_poses_finds_the_initial_pose_within_5_mm_and_1_deg() {
    let s = setup();
    let run = acquire_27(&s);
    // The simulated AHRS drifts in yaw (0.5 deg/min, as a magnetometer-less
    // unit does): its rate is estimated with the pose.
    let (k, p_err, r_err) = estimate(&s, run, SensorSet::Tlse, 0, true);
    // tau_0 and the nearest grid set-point (the route starts there) differ
    // by less than the ripple threshold: one quiet run, so 27 or 28 poses
    // as the paper counts them (the initial one included).
    assert!((27..=28).contains(&k), "k = {k}");
    eprintln!(
        "simulated tlse k = {k}: {:.2} mm, {:.3} deg",
        p_err * 1e3,
        r_err.to_degrees()
    );
    // Seed 7 (the scenario's): 2.13 mm, 0.483 deg; seeds 1-5: 0.80-3.51 mm,
    // 0.22-0.58 deg. Without the drift unknown the yaw is pulled by the drift
    // (0.55-1.31 deg): see docs/CALIBRATION.md.
    assert!(p_err < 0.005, "position error {:.2} mm", p_err * 1e3);
    assert!(
        r_err.to_degrees() < 1.0,
        "rotation error {:.3} deg",
        r_err.to_degrees()
    );
}

/// [UACDPR Table III] on the simulator: k = 8 and 27 equilibria for
/// tlse, 19 and 128 kinematic samples for lse, and the unified set.
#[test]
fn table_iii_on_the_simulator() {
    let s = setup();
    println!("| grid | sensors | k | position error [mm] | rotation error [deg] |");
    println!("|---|---|---|---|---|");
    for (n, lse_samples) in [([2, 2, 2], 19), ([3, 3, 3], 128)] {
        let owned;
        let run = if n == [3, 3, 3] {
            acquire_27(&s)
        } else {
            owned = acquire(&s, n);
            &owned
        };
        for (set, samples) in [
            (SensorSet::Tlse, 0),
            (SensorSet::Lse, lse_samples),
            (SensorSet::Unified, lse_samples),
        ] {
            let (k, p, r) = estimate(&s, run, set, samples, false);
            println!(
                "| {}x{}x{} | {} | {k} | {:.2} | {:.3} |",
                n[0],
                n[1],
                n[2],
                set.name(),
                p * 1e3,
                r.to_degrees()
            );
            // Bounds that fail on a broken pipeline (the paper's real-data
            // errors are 7-23 mm, 1.2-5.4 deg).
            assert!(p < 0.03, "{set:?} {n:?}: {:.1} mm", p * 1e3);
            assert!(
                r.to_degrees() < 6.0,
                "{set:?} {n:?}: {:.2} deg",
                r.to_degrees()
            );
        }
    }
}

/// The study of the unified estimator: the 3x3x3 acquisition with each
/// unmodelled sensor error growing (AHRS misalignment, cable creep, swivel
/// backlash); unified (weights estimated, the default) against its parts,
/// all with the yaw drift estimated (the simulated AHRS drifts) and, where
/// creep is put in, the creep too. The creep rows are also printed without
/// the creep model, the figures docs/CALIBRATION.md gives.
#[test]
fn unified_keeps_up_with_its_best_part_as_unmodelled_sensor_errors_grow() {
    let s = setup();
    let run = acquire_27(&s);
    let deg = 1f64.to_radians();
    let mut levels = vec![("none", 0.0, Disturbances::default(), false)];
    for a in [1.0, 2.0, 3.0] {
        let d = Disturbances {
            ahrs_misalignment: a * deg,
            ..Default::default()
        };
        levels.push(("AHRS misalignment [deg]", a, d, false));
    }
    // m per N s: the run's ~20 N per cable over 228 s make 1e-6 about 4.5 mm
    // of creep by the end.
    for model in [true, false] {
        for c in [2e-7, 5e-7, 1e-6] {
            let d = Disturbances {
                creep: c,
                ..Default::default()
            };
            levels.push((
                if model {
                    "creep [m/(N s)], estimated"
                } else {
                    "creep [m/(N s)], not modelled"
                },
                c,
                d,
                model,
            ));
        }
    }
    for b in [0.5, 1.0, 2.0] {
        let d = Disturbances {
            swivel_backlash: b * deg,
            ..Default::default()
        };
        levels.push(("swivel backlash [deg]", b, d, false));
    }
    println!("| error | level | tlse [mm / deg] | lse | unified | unified, fixed weights |");
    println!("|---|---|---|---|---|---|");
    let (mut failures, mut better) = (Vec::new(), 0);
    for (what, level, d, creep_model) in levels {
        let logged = disturb(run, &d, EulerConvention::Xyz);
        let at = |set, weighting| {
            estimate_on(
                &s,
                run,
                &logged,
                Pipeline {
                    set,
                    kinematic_samples: 128,
                    estimate_yaw_drift: true,
                    estimate_creep: creep_model,
                    weighting,
                    ..Pipeline::default()
                },
            )
        };
        let ((_, tp, tr), _) = at(SensorSet::Tlse, None);
        let ((_, lp, lr), _) = at(SensorSet::Lse, None);
        let ((_, up, ur), warnings) = at(SensorSet::Unified, None);
        let ((_, fp, fr), _) = at(SensorSet::Unified, Some(Weighting::Fixed));
        println!(
            "| {what} | {level} | {} | {} | {} | {} |",
            cell(tp, tr),
            cell(lp, lr),
            cell(up, ur),
            cell(fp, fr)
        );
        for w in &warnings {
            println!("  warning: {w}");
        }
        if what.ends_with("not modelled") {
            continue;
        }
        let (best_p, best_r) = (tp.min(lp), tr.min(lr));
        better += usize::from(up < best_p || ur < best_r);
        if up > 1.1 * best_p || ur > 1.1 * best_r {
            failures.push(format!(
                "{what} {level}: unified {:.2} mm / {:.3} deg, best part {:.2} mm / {:.3} deg",
                up * 1e3,
                ur.to_degrees(),
                best_p * 1e3,
                best_r.to_degrees()
            ));
        }
    }
    assert!(failures.is_empty(), "{failures:#?}");
    assert!(better > 0, "unified better than both parts nowhere");
}

/// What an estimated row of the sweep must show: the error's value found
/// and the estimates (`tp`, `lp`, `up`: tlse's, lse's and unified's
/// position errors [m]) freed of it.
fn assert_estimated(
    (what, level, model): (&str, f64, &str),
    r: &taut_calibration_node::PipelineResult,
    (tp, lp, up): (f64, f64, f64),
) {
    let deg = 1f64.to_radians();
    if model == "stretch" {
        // The simulator's own elastic cables add ~7e-6 m/N (EA 3e5 N on
        // ~2 m) to the disturbance's.
        println!("  compliance {:?}", r.estimate.stretch);
        for c in &r.estimate.stretch {
            assert!((c - level).abs() < 1e-5, "{what} {level}: {c}");
        }
        for e in [tp, lp, up] {
            assert!(e < 2e-3, "{what} {level}: {:.2} mm", e * 1e3);
        }
    }
    if model == "drum scale" {
        println!("  drum scale {:?}", r.estimate.drum_scale);
        for e in &r.estimate.drum_scale {
            assert!((e - level).abs() < 1e-3, "{what} {level}: {e}");
        }
        for e in [tp, lp, up] {
            assert!(e < 2e-3, "{what} {level}: {:.2} mm", e * 1e3);
        }
    }
    if model == "latency" {
        let d = r.estimate.latency;
        println!("  latency {d:?} s");
        let want = if what.starts_with("motor") {
            [level, 0.0]
        } else {
            [0.0, level]
        };
        // What the motion determines is the streams' skew, motor less
        // swivel (their common delay against the AHRS is weak).
        let skew = (d[0] - d[1]) - (want[0] - want[1]);
        assert!(skew.abs() < 0.03, "{what} {level}: {d:?}");
        for e in [lp, up] {
            assert!(e < 2e-3, "{what} {level}: {:.2} mm", e * 1e3);
        }
    }
    if model == "AHRS bias" {
        // Unified's, within 0.4 deg: it takes the tilt the simulated
        // robot's own model errors give the statics as well (-0.34 and
        // +0.36 deg at every level, on an AHRS with white noise only);
        // tlse, with the equilibria alone, keeps more of the bias.
        let b = r.estimate.ahrs_bias;
        println!("  AHRS bias {:?} deg", b.map(f64::to_degrees));
        assert!(
            (0.5 * (b[0] + b[1]) - level * deg).abs() < 0.1 * deg,
            "{what} {level}: {b:?}"
        );
        for b in b {
            assert!((b - level * deg).abs() < 0.5 * deg, "{what} {level}: {b}");
        }
        assert!(up < 2e-3, "{what} {level}: {:.2} mm", up * 1e3);
        assert!(tp < 4e-3, "{what} {level}: {:.2} mm", tp * 1e3);
    }
}

/// A row of the sweep: what, its level, the disturbance, and what is
/// estimated ("", "stretch", "latency", "drum scale" or "AHRS bias").
type Level = (&'static str, f64, Disturbances, &'static str);

/// The disturbances of `which_unmodelled_error_makes_unified_follow_lse`,
/// each at growing levels, unestimated and estimated.
fn sweep() -> Vec<Level> {
    use taut_core::calibration::simulated::StreamDelays;
    let deg = 1f64.to_radians();
    let none = Disturbances::default();
    let mut levels: Vec<Level> = vec![("none", 0.0, none, "")];
    for d in [0.1, 0.2, 0.5] {
        for (name, delay) in [
            (
                "motor encoders late [s]",
                StreamDelays {
                    motor: d,
                    ..Default::default()
                },
            ),
            (
                "swivel encoders late [s]",
                StreamDelays {
                    swivel: d,
                    ..Default::default()
                },
            ),
            (
                "AHRS late [s]",
                StreamDelays {
                    ahrs: d,
                    ..Default::default()
                },
            ),
        ] {
            levels.push((name, d, Disturbances { delay, ..none }, ""));
        }
    }
    for d in [0.1, 0.2, 0.5] {
        for (name, delay) in [
            (
                "motor encoders late [s], estimated",
                StreamDelays {
                    motor: d,
                    ..Default::default()
                },
            ),
            (
                "swivel encoders late [s], estimated",
                StreamDelays {
                    swivel: d,
                    ..Default::default()
                },
            ),
        ] {
            levels.push((name, d, Disturbances { delay, ..none }, "latency"));
        }
    }
    let drum = |e| Disturbances {
        drum_scale: e,
        ..none
    };
    let tilt = |b: f64| Disturbances {
        ahrs_bias: b * deg,
        ..none
    };
    for e in [0.005, 0.01, 0.02, -0.01] {
        levels.push(("drum scale", e, drum(e), ""));
    }
    for e in [0.01, 0.02, -0.01] {
        levels.push(("drum scale, estimated", e, drum(e), "drum scale"));
    }
    for b in [0.5, 1.0, 2.0] {
        levels.push(("AHRS bias [deg]", b, tilt(b), ""));
    }
    for b in [1.0, 2.0] {
        levels.push(("AHRS bias [deg], estimated", b, tilt(b), "AHRS bias"));
    }
    for model in ["", "stretch"] {
        for c in [1e-4, 1.5e-4, 3e-4] {
            let what = if model.is_empty() {
                "stretch [m/N]"
            } else {
                "stretch [m/N], estimated"
            };
            levels.push((what, c, Disturbances { stretch: c, ..none }, model));
        }
    }
    levels
}

/// The hypotheses for the pattern of the held-out real trials (issue 29:
/// unified follows lse, ends at about 2x tlse's error, small residuals):
/// each disturbance of the 3x3x3 acquisition at growing levels. Only cable
/// stretch unseen by the encoders reproduces it, and the agreement test of
/// the two parts sees it; estimated (`estimate_stretch`), it is gone. The
/// drum scale and the AHRS bias, estimated (`estimate_drum_scale`,
/// `estimate_ahrs_bias`), are recovered and leave no bias either.
#[test]
fn which_unmodelled_error_makes_unified_follow_lse() {
    let s = setup();
    let run = acquire_27(&s);
    let deg = 1f64.to_radians();
    let levels = sweep();
    println!(
        "| error | level | tlse | lse | unified | unified RMS: lengths static / moving [mm], swivels [deg] | agreement chi2 (dof) |"
    );
    println!("|---|---|---|---|---|---|---|");
    for (what, level, d, model) in levels {
        let logged = disturb(run, &d, EulerConvention::Xyz);
        let at = |set: SensorSet| {
            let pipeline = Pipeline {
                set,
                kinematic_samples: 128,
                estimate_yaw_drift: true,
                estimate_stretch: model == "stretch",
                estimate_drum_scale: model == "drum scale",
                // lse cannot see it (it refuses).
                estimate_ahrs_bias: model == "AHRS bias" && set != SensorSet::Lse,
                // tlse cannot (it refuses).
                estimate_latency: model == "latency" && set != SensorSet::Tlse,
                ..Pipeline::default()
            };
            let r = pipeline.clone().run(&s.robot, &logged).unwrap();
            (estimate_on(&s, run, &logged, pipeline).0, r)
        };
        let ((_, tp, tr), _) = at(SensorSet::Tlse);
        let ((_, lp, lr), _) = at(SensorSet::Lse);
        let ((_, up, ur), r) = at(SensorSet::Unified);
        let rms = |name: &str| {
            r.estimate
                .groups
                .iter()
                .find(|g| g.group.name() == name)
                .map_or(f64::NAN, |g| g.rms)
        };
        let c = r.check.as_ref().unwrap();
        let a = &c.agreement;
        println!(
            "  cv score unified {:.4} tlse {:.4} lse {:.4}; tension {:.2} {:.2} {:.2} N, length {:.2} {:.2} {:.2} mm",
            c.unified.score,
            c.static_part.score,
            c.kinematic_part.score,
            c.unified.tension,
            c.static_part.tension,
            c.kinematic_part.tension,
            c.unified.length * 1e3,
            c.static_part.length * 1e3,
            c.kinematic_part.length * 1e3
        );
        println!(
            "| {what} | {level} | {} | {} | {} | {:.2} / {:.2}, {:.3} / {:.3} | {:.1} ({}){} |",
            cell(tp, tr),
            cell(lp, lr),
            cell(up, ur),
            rms("length_static") * 1e3,
            rms("length_kinematic") * 1e3,
            rms("swivel_static").to_degrees(),
            rms("swivel_kinematic").to_degrees(),
            a.chi2,
            a.dof,
            if a.agree() { "" } else { " disagree" }
        );
        let stretch = what.starts_with("stretch");
        assert_estimated((what, level, model), &r, (tp, lp, up));
        // Every measurement equilibrium held out once, by all three.
        let folds = [c.unified.folds, c.static_part.folds, c.kinematic_part.folds];
        assert!(
            folds[0] >= 26 && folds.iter().all(|&f| f == folds[0]),
            "{folds:?}"
        );
        // The policy that holds on these faults: where the parts disagree,
        // the static part's estimate (`on_disagreement: static`), which is
        // tlse's, the better part at every level flagged here.
        if !a.agree() {
            let pipeline = Pipeline {
                set: SensorSet::Unified,
                kinematic_samples: 128,
                estimate_yaw_drift: true,
                on_disagreement: taut_calibration_node::OnDisagreement::Static,
                ..Pipeline::default()
            };
            let ((_, sp, sr), warnings) = estimate_on(&s, run, &logged, pipeline);
            println!("  on_disagreement static: {}", cell(sp, sr));
            assert!(
                (sp - tp).abs() < 1e-9 && (sr - tr).abs() < 1e-9,
                "{warnings:?}"
            );
            assert!(sp <= 1.1 * tp.min(lp) && sr <= 1.1 * tr.min(lr));
        }
        // No false alarm: only the unseen stretch makes the parts disagree.
        assert_eq!(
            a.agree(),
            !stretch || !model.is_empty(),
            "{what} {level}: {a:?}"
        );
        if stretch && model.is_empty() && level == 1.5e-4 {
            // The held-out trials' pattern: unified with lse, at 1.3x and
            // more of tlse's error, and residuals as small as theirs.
            assert!((up - lp).abs() < 0.1 * lp, "unified {up} lse {lp}");
            assert!(up > 1.3 * tp, "unified {up} tlse {tp}");
            assert!(rms("length_static") < 2e-3 && rms("length_kinematic") < 2e-3);
            assert!(rms("swivel_static") < 0.3 * deg && rms("swivel_kinematic") < 0.3 * deg);
        }
    }
}
