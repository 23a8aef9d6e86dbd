//! The CDSM paper's simulation study: nominal = the nominal values of
//! [CDSM Tables 2-5], truth = their calibrated columns (plus joint encoder
//! offsets); measurements along a trajectory with encoder quantization, joint
//! encoder noise and motor backlash; calibration from 30 to 100 poses
//! ([CDSM Fig. 7]), then the tracking check of [CDSM Sect. 4.3].

use nalgebra::DVector;
use rand::{RngExt, SeedableRng};
use rand_distr::{Distribution, Normal};
use rand_pcg::Pcg64;
use taut_core::cdsm::{
    Cdsm, Measurement, Params, RoutingOptions, calibrate_routing, motor_positions, parse_cdsm,
};
use taut_core::solve::{LmOptions, levenberg_marquardt};

fn robot() -> Cdsm {
    parse_cdsm(
        include_str!("../../../params/robots/cdsm_3dof_6cable.yaml"),
        "cdsm_3dof_6cable.yaml",
    )
    .unwrap()
}

fn truth(r: &Cdsm) -> Params {
    let mut t = r
        .reference
        .clone()
        .expect("the file has the calibrated columns");
    t.joint_offsets = vec![
        0.3f64.to_radians(),
        -0.2f64.to_radians(),
        0.15f64.to_radians(),
    ];
    t
}

/// The joint encoders' noise [rad].
const JOINT_SD: f64 = 0.005 * std::f64::consts::PI / 180.0;

/// Backlash [m of cable]: the motor reads this much behind on reversal.
const BACKLASH: f64 = 10e-6;

/// `n` poses of a random walk through the joint ranges, measured.
fn measure(r: &Cdsm, truth: &Params, n: usize, seed: u64) -> (Vec<Vec<f64>>, Vec<Measurement>) {
    measure_with(r, truth, n, seed, true)
}

/// The same poses; `real` = with encoder quantization, joint noise and
/// backlash, otherwise exact.
fn measure_with(
    r: &Cdsm,
    truth: &Params,
    n: usize,
    seed: u64,
    real: bool,
) -> (Vec<Vec<f64>>, Vec<Measurement>) {
    let mut rng = Pcg64::seed_from_u64(seed);
    let joint_noise = Normal::new(0.0, JOINT_SD).unwrap();
    let lo = [-10f64.to_radians(), 0.0, -15f64.to_radians()];
    let hi = [30f64.to_radians(), 45f64.to_radians(), 15f64.to_radians()];
    let mut q: Vec<f64> = (0..3).map(|k| 0.5 * (lo[k] + hi[k])).collect();
    let mut last_motor: Option<DVector<f64>> = None;
    let mut direction = [1.0f64; 6];
    let (mut truths, mut data) = (Vec::new(), Vec::new());
    for _ in 0..n {
        for k in 0..3 {
            q[k] = (q[k] + rng.random_range(-0.25..0.25)).clamp(lo[k], hi[k]);
        }
        // The robot is at q; its joint encoders read q - offset.
        let enc: Vec<f64> = (0..3).map(|k| q[k] - truth.joint_offsets[k]).collect();
        let (exact, _) = motor_positions(r, truth, &enc, false);
        if let Some(prev) = &last_motor {
            for c in 0..6 {
                let d = exact[c] - prev[c];
                if d.abs() > 1.0 {
                    direction[c] = d.signum();
                }
            }
        }
        let motors: Vec<f64> = (0..6)
            .map(|c| {
                if real {
                    (exact[c] - direction[c] * 0.5 * BACKLASH * truth.h[c]).round()
                } else {
                    exact[c]
                }
            })
            .collect();
        last_motor = Some(exact);
        // Drawn either way, so that both variants visit the same poses.
        let joints: Vec<f64> = enc
            .iter()
            .map(|e| e + joint_noise.sample(&mut rng) * if real { 1.0 } else { 0.0 })
            .collect();
        truths.push(q.clone());
        data.push(Measurement {
            joints,
            motors,
            tensions: None,
        });
    }
    (truths, data)
}

fn rms_prediction(r: &Cdsm, params: &Params, data: &[Measurement]) -> f64 {
    let mut s = 0.0;
    for d in data {
        let (p, _) = motor_positions(r, params, &d.joints, false);
        for c in 0..6 {
            s += (d.motors[c] - p[c]).powi(2);
        }
    }
    (s / (6 * data.len()) as f64).sqrt()
}

#[test]
fn ninety_poses_recover_the_identifiable_parameters_and_cut_the_prediction_error() {
    let r = robot();
    let truth = truth(&r);
    let (_, data) = measure(&r, &truth, 90, 1);
    // The simulated transmissions have backlash: it is estimated with the
    // 138 parameters (6 more unknowns, one per cable).
    let opts = RoutingOptions {
        estimate_backlash: true,
        joint_sd: JOINT_SD,
        ..RoutingOptions::default()
    };
    let result = calibrate_routing(&r, &data, opts).unwrap();
    let backlash = result.backlash.clone().expect("estimated");
    eprintln!("backlash estimates {backlash:?} (truth {BACKLASH})");
    assert!(
        backlash
            .iter()
            .all(|b| (b - BACKLASH).abs() < 0.5 * BACKLASH),
        "{backlash:?}"
    );
    let (mut nominal, mut est, mut tru) =
        (r.nominal.to_vec(), result.estimate.to_vec(), truth.to_vec());
    nominal.extend([0.0; 6]);
    est.extend(&backlash);
    tru.extend([BACKLASH; 6]);
    let identifiable = result.identifiable.iter().filter(|&&b| b).count();
    eprintln!(
        "rank {} of {}, {identifiable} parameters identifiable one by one, condition {:.3e}, {} iterations; motor RMS {:.1} -> {:.1} counts",
        result.rank,
        result.names.len(),
        result.condition,
        result.iterations,
        result.rms_before,
        result.rms_after
    );
    let mut obs: Vec<(f64, &String)> = result
        .observability
        .iter()
        .copied()
        .zip(&result.names)
        .collect();
    obs.sort_by(|a, b| b.0.total_cmp(&a.0));
    eprintln!("most observable: {:?}", &obs[..12]);
    for d in result.unidentifiable_directions.iter().take(5) {
        eprintln!("  unseen: {d}");
    }
    assert!(
        result.rank < result.names.len(),
        "the planar robot cannot see every parameter"
    );
    assert!(
        result
            .unidentifiable_directions
            .iter()
            .any(|d| d.contains(".y")),
        "out-of-plane coordinates are named"
    );
    // Every identifiable direction, over six noise draws (seed 1 is the
    // run above): see `directions_within`.
    let (mut linear, mut recovered, mut total) = (0, 0, 0);
    let (mut z2, mut z2_classical, mut decided) = (0.0, 0.0, 0);
    for seed in 1..=6 {
        let d = directions_within(&r, &truth, seed);
        eprintln!(
            "seed {seed}: rank {}; within 5 % or 3 sd: {} vs the projection of the truth (worst error/bound {:.2}), {} vs its identifiable part (worst {:.2})",
            d.rank, d.linear, d.worst_linear, d.recovered, d.worst_recovered
        );
        (linear, recovered, total) = (linear + d.linear, recovered + d.recovered, total + d.rank);
        (z2, z2_classical, decided) = (
            z2 + d.z2,
            z2_classical + d.z2_classical,
            decided + d.decided,
        );
    }
    eprintln!(
        "all seeds: {linear} of {total} directions within the bound vs the projection, {recovered} of {total} vs the identifiable part"
    );
    // Measured: 212 of 230 and 230 of 230 (docs/CALIBRATION.md; with the
    // classical sd, blind to the joint noise shared by a pose's
    // residuals: 210 and 227).
    assert_eq!(recovered, total, "directions recovered");
    assert!(100 * linear >= 85 * total, "{linear} of {total}");
    // The standard deviations are honest where they decide the bound:
    // errors / sd have an RMS near 1.
    let z_rms = (z2 / decided as f64).sqrt();
    eprintln!(
        "{decided} directions where 3 sd decide the bound: RMS of error / sd {z_rms:.2} (classical sd {:.2})",
        (z2_classical / decided as f64).sqrt()
    );
    assert!((0.7..1.3).contains(&z_rms), "{z_rms}");
    assert!((0.6..1.3).contains(&z_rms), "{z_rms}");

    for j in 0..est.len() {
        if !result.identifiable[j] {
            assert!(
                result.std_dev[j].is_nan(),
                "{}: no std dev for what is not seen alone",
                result.names[j]
            );
        }
    }
    // Prediction on poses not used for the calibration.
    let (_, validation) = measure(&r, &truth, 60, 2);
    let before = rms_prediction(&r, &r.nominal, &validation);
    let after = rms_prediction(&r, &result.estimate, &validation);
    eprintln!("validation motor RMS: nominal {before:.1}, calibrated {after:.1} counts");
    assert!(after <= 0.1 * before, "{before} -> {after}");
}

struct Directions {
    rank: usize,
    linear: usize,
    worst_linear: f64,
    recovered: usize,
    worst_recovered: f64,
    /// Sums of (error / sd)^2 against the identifiable part over the
    /// `decided` directions where the sd decides the bound: with the joint
    /// noise accounted for, and classical (residuals independent).
    z2: f64,
    z2_classical: f64,
    decided: usize,
}

/// Calibrates (with backlash) from 90 poses of `seed` and counts the
/// identifiable directions whose error (in units of each parameter's
/// typical deviation) is within 5 % of the truth's deviation from nominal
/// along them, or within 3 standard deviations. Two references for the
/// truth along a direction: the linear projection of truth - nominal (the
/// issue's wording), and the identifiable part of the truth, what the same
/// poses measured exactly (no quantization, noise or backlash) calibrate
/// to: the model is nonlinear, so with the unseen parameters left nominal
/// the seen combinations that reproduce the robot are not the projection.
fn directions_within(r: &Cdsm, truth: &Params, seed: u64) -> Directions {
    let (_, data) = measure(r, truth, 90, seed);
    let opts = RoutingOptions {
        estimate_backlash: true,
        joint_sd: JOINT_SD,
        ..RoutingOptions::default()
    };
    let result = calibrate_routing(r, &data, opts).unwrap();
    let (mut nominal, mut est, mut tru) =
        (r.nominal.to_vec(), result.estimate.to_vec(), truth.to_vec());
    nominal.extend([0.0; 6]);
    est.extend(result.backlash.as_ref().unwrap());
    tru.extend([BACKLASH; 6]);
    let (_, exact) = measure_with(r, truth, 90, seed, false);
    let ideal = calibrate_routing(r, &exact, RoutingOptions::default()).unwrap();
    // Not to zero: with the unseen parameters nominal the model cannot
    // reproduce the robot exactly, but what is left is far below the noise.
    assert!(
        ideal.rms_after < 0.1 * result.rms_after,
        "exact data: {} counts",
        ideal.rms_after
    );
    let mut seen = ideal.estimate.to_vec();
    seen.extend([BACKLASH; 6]);
    // v - w along identifiable direction a, in typical deviations.
    let along = |a: usize, v: &[f64], w: &[f64]| -> f64 {
        let row = result.basis.row(a);
        (0..v.len())
            .map(|q| row[q] * (v[q] - w[q]) / result.typical[q])
            .sum()
    };
    let count = |reference: &[f64]| -> (usize, f64) {
        let mut worst = 0.0f64;
        let mut n = 0;
        for a in 0..result.rank {
            let err = along(a, &est, reference).abs();
            let deviation = along(a, reference, &nominal).abs();
            let sd = result.direction_sd[a];
            let ratio = err / (0.05 * deviation).max(3.0 * sd);
            worst = worst.max(ratio);
            n += usize::from(ratio <= 1.0);
        }
        (n, worst)
    };
    let (linear, worst_linear) = count(&tru);
    let (recovered, worst_recovered) = count(&seen);
    // Where the sd decides the bound (3 sd above 5 % of the deviation):
    // the normalized errors, to check that the sd are honest.
    let (mut z2, mut z2_classical, mut decided) = (0.0, 0.0, 0);
    for a in 0..result.rank {
        let (err, deviation) = (along(a, &est, &seen), along(a, &seen, &nominal));
        if 3.0 * result.direction_sd[a] > 0.05 * deviation.abs() {
            decided += 1;
            z2 += (err / result.direction_sd[a]).powi(2);
            z2_classical += (err * result.singular_values[a] / result.noise).powi(2);
        }
    }
    Directions {
        z2,
        z2_classical,
        decided,
        rank: result.rank,
        linear,
        worst_linear,
        recovered,
        worst_recovered,
    }
}

#[test]
fn more_poses_converge_better_as_in_fig_7() {
    let r = robot();
    let truth = truth(&r);
    let (_, validation) = measure(&r, &truth, 60, 3);
    let mut rms = Vec::new();
    for n in [30, 50, 70, 90, 100] {
        let (_, data) = measure(&r, &truth, n, 4);
        let result = calibrate_routing(&r, &data[..n], RoutingOptions::default()).unwrap();
        let v = rms_prediction(&r, &result.estimate, &validation);
        eprintln!(
            "{n} poses: rank {}, fit RMS {:.1}, validation RMS {v:.1} counts",
            result.rank, result.rms_after
        );
        rms.push(v);
    }
    assert!(rms[4] <= rms[0], "{rms:?}");
}

/// The check of [CDSM Sect. 4.3]: the same controller (motor set-points
/// from the model for the desired joints) with nominal and with calibrated
/// parameters; the true robot goes where its cables put it.
#[test]
fn tracking_with_calibrated_parameters_beats_nominal() {
    let r = robot();
    let truth = truth(&r);
    let (_, data) = measure(&r, &truth, 90, 5);
    let calibrated = calibrate_routing(&r, &data, RoutingOptions::default())
        .unwrap()
        .estimate;
    let a = [15f64, 35.0, 10.0].map(f64::to_radians);
    let b = [10f64, 10.0, 0.0].map(f64::to_radians);
    let track = |model: &Params| -> f64 {
        let mut worst: f64 = 0.0;
        for s in 0..=20 {
            let u = 0.5 - 0.5 * (std::f64::consts::PI * s as f64 / 20.0).cos();
            let desired: Vec<f64> = (0..3).map(|k| a[k] + (b[k] - a[k]) * u).collect();
            // The controller believes encoders read desired - its offsets.
            let enc: Vec<f64> = (0..3)
                .map(|k| desired[k] - model.joint_offsets[k])
                .collect();
            let (command, _) = motor_positions(&r, model, &enc, false);
            // Where the true robot settles for those motor positions.
            let f = |x: &DVector<f64>| {
                let e: Vec<f64> = (0..3).map(|k| x[k] - truth.joint_offsets[k]).collect();
                let (m, _) = motor_positions(&r, &truth, &e, false);
                Some((m - &command) / truth.h[0])
            };
            let sol = levenberg_marquardt(
                "true pose",
                f,
                DVector::from_column_slice(&desired),
                LmOptions {
                    residual_tol: 0.0,
                    ..LmOptions::default()
                },
            )
            .unwrap();
            for (k, d) in desired.iter().enumerate() {
                worst = worst.max((sol.x[k] - d).abs());
            }
        }
        worst.to_degrees()
    };
    let (nominal_err, calibrated_err) = (track(&r.nominal), track(&calibrated));
    eprintln!(
        "tracking: max joint error nominal {nominal_err:.3} deg, calibrated {calibrated_err:.3} deg"
    );
    assert!(
        calibrated_err < 0.2 * nominal_err,
        "{nominal_err} -> {calibrated_err}"
    );
}
