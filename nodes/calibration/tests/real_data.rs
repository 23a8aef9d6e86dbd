//! The automatic pipeline on the real IRMA 4U logs (shared/data/uacdpr-irma4u,
//! imported with params/import/irma4u_csv.yaml), against the ground truth
//! that folder's README defines. Skipped with a message where the data is
//! absent.

use std::path::{Path, PathBuf};

use nalgebra::{DVector, Vector3};
use taut_calibration_node::Pipeline;
use taut_calibration_node::samples::{Topics, from_bag};
use taut_core::calibration::{SensorSet, geodesic_angle, rotation_angle};
use taut_core::model::{EulerConvention, Geometry, Pose, Robot, parse_robot};
use taut_core::solve::{LmOptions, levenberg_marquardt};

fn repo() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../..")
}

fn robot() -> Robot {
    let path = repo().join("params/robots/uacdpr_irma4u.yaml");
    parse_robot(
        &std::fs::read_to_string(&path).unwrap(),
        "uacdpr_irma4u.yaml",
    )
    .unwrap()
}

fn import(log: &str) -> Option<(PathBuf, String)> {
    static NEXT: std::sync::atomic::AtomicUsize = std::sync::atomic::AtomicUsize::new(0);
    let unique = NEXT.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
    let csv = repo().join(format!("../shared/data/uacdpr-irma4u/{log}.csv"));
    if !csv.exists() {
        let why = format!("{} is absent (the real IRMA 4U logs)", csv.display());
        assert!(
            std::env::var("TAUT_REQUIRE_ALL").as_deref() != Ok("1"),
            "cannot run its real part: {why} (TAUT_REQUIRE_ALL=1)"
        );
        eprintln!("SKIPPED: {why}");
        return None;
    }
    let text = std::fs::read_to_string(&csv).unwrap();
    let mapping_path = repo().join("params/import/irma4u_csv.yaml");
    let mapping = taut_bag::import::parse_mapping(
        &std::fs::read_to_string(&mapping_path).unwrap(),
        "irma4u_csv.yaml",
    )
    .unwrap();
    let dir =
        std::env::temp_dir().join(format!("taut-calib-{}-{log}-{unique}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    let bag = dir.join("bag");
    taut_bag::import::import_csv(
        &mapping,
        &text,
        log,
        &bag,
        taut_bag::WriterOptions::default(),
    )
    .unwrap();
    Some((bag, text))
}

/// Ground truth (README): WLS pose from the ABSOLUTE lengths and the AHRS at
/// the row of t0; weights 1 cm, 1 deg (roll, pitch), 3 deg (yaw); xyz.
fn ground_truth(robot: &Robot, csv: &str, t0: f64, guess: &[f64; 6]) -> [f64; 6] {
    let mut lines = csv.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    let col = |n: &str| header.iter().position(|h| *h == n).unwrap();
    let row: Vec<f64> = lines
        .map(|l| {
            l.split(',')
                .map(|v| v.parse::<f64>().unwrap())
                .collect::<Vec<f64>>()
        })
        .find(|r| r[col("segment")] == 1.0 && (r[col("t")] - t0).abs() < 1e-6)
        .expect("the row of t0");
    let l: Vec<f64> = (1..=4).map(|i| row[col(&format!("l_{i}"))]).collect();
    let (roll, pitch, yaw) = (row[col("roll")], row[col("pitch")], row[col("yaw")]);
    let g = Geometry::nominal(robot);
    let conv = EulerConvention::Xyz;
    let mut cables = Vec::new();
    let f = |z: &DVector<f64>| -> Option<DVector<f64>> {
        let zeta = [z[0], z[1], z[2], z[3], z[4], z[5]];
        g.inverse_kinematics_into(&Pose::from_zeta(&zeta, conv), &mut cables)
            .ok()?;
        let mut r = DVector::zeros(7);
        for c in 0..4 {
            r[c] = (cables[c].length - l[c]) / 0.01;
        }
        r[4] = (z[3] - roll) / 1f64.to_radians();
        r[5] = (z[4] - pitch) / 1f64.to_radians();
        r[6] = (z[5] - yaw) / 3f64.to_radians();
        Some(r)
    };
    let sol = levenberg_marquardt(
        "ground truth",
        f,
        DVector::from_column_slice(guess),
        LmOptions {
            residual_tol: 0.0,
            ..LmOptions::default()
        },
    )
    .unwrap();
    [sol.x[0], sol.x[1], sol.x[2], sol.x[3], sol.x[4], sol.x[5]]
}

struct Errors {
    position_mm: f64,
    rotation_deg: f64,
    geodesic_deg: f64,
    k: usize,
}

fn run(log: &str, set: SensorSet, samples: usize) -> Option<Errors> {
    run_with(log, set, samples, None)
}

fn run_with(
    log: &str,
    set: SensorSet,
    samples: usize,
    weighting: Option<taut_core::calibration::Weighting>,
) -> Option<Errors> {
    let pipeline = Pipeline {
        set,
        kinematic_samples: samples,
        weighting,
        ..Pipeline::default()
    };
    run_pipeline(log, pipeline).map(|(e, _)| e)
}

fn run_pipeline(
    log: &str,
    pipeline: Pipeline,
) -> Option<(Errors, taut_calibration_node::PipelineResult)> {
    let set = pipeline.set;
    let (bag, csv) = import(log)?;
    let robot = robot();
    let opened = taut_bag::Bag::open(&bag).unwrap();
    let (all, rejected) = from_bag(&opened, &Topics::default(), &robot).unwrap();
    assert!(rejected.is_empty(), "{rejected:?}");
    let result = pipeline.run(&robot, &all).unwrap();
    let est = result.estimate.zeta0;
    let truth = ground_truth(&robot, &csv, result.t0, &est);
    let conv = EulerConvention::Xyz;
    let (et, ee) = (
        Vector3::new(truth[3], truth[4], truth[5]),
        Vector3::new(est[3], est[4], est[5]),
    );
    let e = Errors {
        position_mm: (Vector3::new(truth[0], truth[1], truth[2])
            - Vector3::new(est[0], est[1], est[2]))
        .norm()
            * 1e3,
        rotation_deg: (rotation_angle(&et, conv) - rotation_angle(&ee, conv))
            .abs()
            .to_degrees(),
        geodesic_deg: geodesic_angle(&et, &ee, conv).to_degrees(),
        k: result.k(),
    };
    eprintln!(
        "{log} {}: k = {}, eps_p = {:.1} mm, eps_r = {:.2} deg, geodesic {:.2} deg, solve {:.1} ms; truth {truth:?} est {est:?}",
        set.name(),
        e.k,
        e.position_mm,
        e.rotation_deg,
        e.geodesic_deg,
        result.solve_time_s * 1e3
    );
    for g in &result.estimate.groups {
        eprintln!("  {g}");
    }
    for w in &result.estimate.warnings {
        eprintln!("  warning: {w}");
    }
    eprintln!("  {} solves", result.estimate.reweightings);
    if let Some(c) = &result.check {
        eprintln!("  agreement: {:?}", c.agreement);
        for (name, cv) in [
            ("unified", &c.unified),
            ("tlse", &c.static_part),
            ("lse", &c.kinematic_part),
        ] {
            eprintln!("  cv {name}: {cv:?}");
        }
    }
    let _ = std::fs::remove_dir_all(Path::new(&bag).parent().unwrap());
    Some((e, result))
}

#[test]
fn sc_8_tlse_meets_the_reference_accuracy() {
    let Some(e) = run("sc_8_medium_a", SensorSet::Tlse, 0) else {
        return;
    };
    assert!(e.position_mm <= 15.5, "eps_p {} mm", e.position_mm);
    assert!(e.rotation_deg <= 1.74, "eps_r {} deg", e.rotation_deg);
}

#[test]
fn sc_27_tlse_meets_the_reference_accuracy() {
    let Some(e) = run("sc_27_medium_a", SensorSet::Tlse, 0) else {
        return;
    };
    assert!(e.position_mm <= 24.5, "eps_p {} mm", e.position_mm);
    assert!(e.rotation_deg <= 0.77, "eps_r {} deg", e.rotation_deg);
}

#[test]
fn lse_and_unified_on_the_real_logs() {
    for (log, n) in [("sc_8_medium_a", 19), ("sc_27_medium_a", 128)] {
        for set in [SensorSet::Lse, SensorSet::Unified] {
            let Some(e) = run(log, set, n) else { return };
            // Without tensions the yaw about the vertical is weakly observable
            // ([UACDPR Table III]: 5.44 and 2.86 deg for lse). Bounds that fail
            // on a broken pipeline; the figures are in docs/CALIBRATION.md.
            assert!(
                e.position_mm < 30.0,
                "{log} {set:?}: eps_p {} mm",
                e.position_mm
            );
            assert!(
                e.rotation_deg < 8.0,
                "{log} {set:?}: eps_r {} deg",
                e.rotation_deg
            );
        }
    }
}

/// The unified estimator with its weights estimated from the data, against
/// its parts on the same log (lse with 128 kinematic samples, as unified):
/// within 10 % of the better part in position and in orientation (Eq. 20's
/// eps_r, as Table III), and better than both on at least one.
#[test]
fn unified_is_never_worse_than_its_best_part_on_the_real_logs() {
    let mut failures = Vec::new();
    for log in ["sc_8_medium_a", "sc_27_medium_a"] {
        if let Some(f) = run_with(
            log,
            SensorSet::Unified,
            128,
            Some(taut_core::calibration::Weighting::Fixed),
        ) {
            eprintln!(
                "{log}: unified with fixed weights {:.1} mm / {:.2} deg",
                f.position_mm, f.rotation_deg
            );
        }
        let Some(t) = run(log, SensorSet::Tlse, 0) else {
            return;
        };
        let Some(l) = run(log, SensorSet::Lse, 128) else {
            return;
        };
        let Some(u) = run(log, SensorSet::Unified, 128) else {
            return;
        };
        let (best_p, best_r) = (
            t.position_mm.min(l.position_mm),
            t.rotation_deg.min(l.rotation_deg),
        );
        let parts = format!(
            "{log}: tlse {:.1} mm / {:.2} deg, lse {:.1} / {:.2}, unified {:.1} / {:.2}",
            t.position_mm,
            t.rotation_deg,
            l.position_mm,
            l.rotation_deg,
            u.position_mm,
            u.rotation_deg
        );
        eprintln!("{parts}");
        if u.position_mm > 1.1 * best_p
            || u.rotation_deg > 1.1 * best_r
            || (u.position_mm >= best_p && u.rotation_deg >= best_r)
        {
            failures.push(parts);
        }
    }
    assert!(failures.is_empty(), "{failures:#?}");
}

/// The options for errors a lab suspects, on the real logs (figures in
/// docs/CALIBRATION.md): the drum scales come out alike on both logs of
/// the one robot, 0.5-1.2 % per drum, and take sc_8's unified estimate from
/// 10.8 to 4.4 mm (sc_27: 8.1 to 9.2 mm, its rotation 0.17 to 0.02 deg);
/// the latencies are small on sc_8 and move no estimate by more than a mm.
#[test]
fn the_latency_and_drum_scale_options_on_the_real_logs() {
    let mut scales = Vec::new();
    for (log, scaled_within) in [("sc_8_medium_a", 6.0), ("sc_27_medium_a", 10.0)] {
        let unified = |latency: bool, scale: bool| Pipeline {
            set: SensorSet::Unified,
            kinematic_samples: 128,
            estimate_latency: latency,
            estimate_drum_scale: scale,
            ..Pipeline::default()
        };
        let Some((plain, _)) = run_pipeline(log, unified(false, false)) else {
            return;
        };
        let (late, r) = run_pipeline(log, unified(true, false)).unwrap();
        let d = r.estimate.latency;
        eprintln!("{log}: latency {d:?} s, {:.1} mm", late.position_mm);
        assert!(d.iter().all(|d| d.abs() < 0.5), "{d:?}");
        assert!((late.position_mm - plain.position_mm).abs() < 1.0);
        let (scaled, r) = run_pipeline(log, unified(false, true)).unwrap();
        let s = r.estimate.drum_scale.clone();
        eprintln!("{log}: drum scale {s:?}, {:.1} mm", scaled.position_mm);
        assert!(s.iter().all(|s| (0.0..0.02).contains(s)), "{s:?}");
        assert!(
            scaled.position_mm < scaled_within,
            "{log}: {:.1} mm",
            scaled.position_mm
        );
        scales.push(s);
    }
    for (a, b) in scales[0].iter().zip(&scales[1]) {
        assert!((a - b).abs() < 0.004, "{scales:?}");
    }
}
