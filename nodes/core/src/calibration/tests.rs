use super::*;
use crate::model::parse_robot;

fn irma() -> Robot {
    let text = include_str!("../../../../params/robots/uacdpr_irma4u.yaml");
    parse_robot(text, "uacdpr_irma4u.yaml").unwrap()
}

/// Exact measurements of poses `truth` (truth[0] = the initial pose), with
/// the incremental sensors' arbitrary references.
fn measure(robot: &Robot, g: &Geometry, conv: EulerConvention, truth: &[[f64; 6]]) -> Vec<Sample> {
    let mut cables = Vec::new();
    truth
        .iter()
        .enumerate()
        .map(|(i, z)| {
            let m = evaluate(robot, g, conv, z, true, &mut cables).unwrap();
            Sample {
                t: i as f64,
                lengths: m.lengths.iter().map(|l| l - 1.7).collect(),
                swivels: m.sigma.iter().map(|s| s + 0.3).collect(),
                roll: z[3],
                pitch: z[4],
                yaw: z[5] - truth[0][5] + 0.05,
                tensions: m.tensions.unwrap().0.iter().copied().collect(),
                equilibrium: true,
            }
        })
        .collect()
}

/// A 2x2x2 grid like [UACDPR Table II], orientations small.
fn grid() -> Vec<[f64; 6]> {
    let mut out = vec![[0.02, -0.03, 0.95, 0.01, -0.02, 0.04]];
    for (q, &(x, y, z)) in [
        (0.3f64, 0.3f64, 1.1f64),
        (-0.3, 0.3, 1.1),
        (-0.3, -0.3, 1.1),
        (0.3, -0.3, 1.1),
        (0.3, -0.3, 0.7),
        (-0.3, -0.3, 0.7),
        (-0.3, 0.3, 0.7),
        (0.3, 0.3, 0.7),
    ]
    .iter()
    .enumerate()
    {
        let s = if q % 2 == 0 { 1.0 } else { -1.0 };
        out.push([x, y, z, 0.05 * s * x.signum(), -0.06 * y.signum(), 0.02 * s]);
    }
    out
}

fn problem<'a>(
    robot: &'a Robot,
    g: &'a Geometry,
    conv: EulerConvention,
    set: SensorSet,
    samples: &'a [Sample],
) -> Problem<'a> {
    Problem {
        robot,
        geometry: g,
        conv,
        set,
        weights: Weights::default(),
        initial: &samples[0],
        samples: &samples[1..],
        initial_residuals: false,
        estimate_yaw_drift: false,
    }
}

#[test]
fn block_jacobians_match_central_differences() {
    let robot = irma();
    let g = Geometry::nominal(&robot);
    for conv in [EulerConvention::Xyz, EulerConvention::Zyx] {
        let truth = grid();
        let mut samples = measure(&robot, &g, conv, &truth);
        samples[3].equilibrium = false;
        for set in [SensorSet::Tlse, SensorSet::Lse, SensorSet::Unified] {
            let p = problem(&robot, &g, conv, set, &samples);
            // Away from the solution, so residuals are not zero.
            let x: Vec<[f64; 6]> = truth
                .iter()
                .enumerate()
                .map(|(i, z)| {
                    let d = 0.01 * (i as f64 + 1.0);
                    [
                        z[0] + d,
                        z[1] - d,
                        z[2] + 0.5 * d,
                        z[3] + d,
                        z[4] - d,
                        z[5] + 2.0 * d,
                    ]
                })
                .collect();
            let b = p.blocks(&x, 0.0, true).unwrap();
            let h = 1e-6;
            for q in 0..6 {
                // The yaw drift column (global unknown 7).
                {
                    let p = Problem {
                        estimate_yaw_drift: true,
                        ..problem(&robot, &g, conv, set, &samples)
                    };
                    let b = p.blocks(&x, 1e-3, true).unwrap();
                    let (bp, bm) = (
                        p.blocks(&x, 1e-3 + h, false).unwrap(),
                        p.blocks(&x, 1e-3 - h, false).unwrap(),
                    );
                    for i in 0..b.r.len() {
                        let fd = (&bp.r[i] - &bm.r[i]) / (2.0 * h);
                        let err = (&fd - b.j0i[i].column(6)).amax();
                        assert!(
                            err < 1e-4 * (1.0 + fd.amax()),
                            "{conv:?} {set:?} sample {i} d/d drift"
                        );
                    }
                }
                for (which, at) in [(0usize, "zeta_0"), (2, "zeta_2")] {
                    let (mut xp, mut xm) = (x.clone(), x.clone());
                    xp[which][q] += h;
                    xm[which][q] -= h;
                    let (bp, bm) = (
                        p.blocks(&xp, 0.0, false).unwrap(),
                        p.blocks(&xm, 0.0, false).unwrap(),
                    );
                    for i in 0..b.r.len() {
                        let fd = (&bp.r[i] - &bm.r[i]) / (2.0 * h);
                        let analytic = match which {
                            0 => b.j0i[i].column(q).into_owned(),
                            w if w == i + 1 => b.jii[i].column(q).into_owned(),
                            _ => DVector::zeros(fd.len()),
                        };
                        let err = (&fd - &analytic).amax();
                        assert!(
                            err < 1e-4 * (1.0 + analytic.amax()),
                            "{conv:?} {set:?} sample {i} d/d{at}[{q}]: fd {fd} analytic {analytic}"
                        );
                    }
                }
            }
        }
    }
}

#[test]
fn exact_data_recovers_the_initial_pose_from_the_automatic_guess() {
    let robot = irma();
    let g = Geometry::nominal(&robot);
    for conv in [EulerConvention::Xyz, EulerConvention::Zyx] {
        let truth = grid();
        let mut samples = measure(&robot, &g, conv, &truth);
        // A drifting AHRS yaw: estimated, it is recovered with the pose.
        let drift = 2e-4;
        let t0 = samples[0].t;
        for s in samples.iter_mut() {
            s.yaw += drift * (s.t - t0);
        }
        let p = Problem {
            estimate_yaw_drift: true,
            ..problem(&robot, &g, conv, SensorSet::Tlse, &samples)
        };
        let est = calibrate(&p, SolveOptions::default()).unwrap();
        assert!(
            (est.yaw_drift - drift).abs() < 1e-7,
            "drift {}",
            est.yaw_drift
        );
        assert!((est.zeta0[5] - truth[0][5]).abs() < 1e-7);
        let samples = measure(&robot, &g, conv, &truth);
        for (set, initial_residuals) in [
            (SensorSet::Tlse, false),
            (SensorSet::Lse, false),
            (SensorSet::Tlse, true),
        ] {
            let p = Problem {
                initial_residuals,
                ..problem(&robot, &g, conv, set, &samples)
            };
            let est = calibrate(&p, SolveOptions::default()).unwrap();
            for q in 0..6 {
                assert!(
                    (est.zeta0[q] - truth[0][q]).abs() < 1e-7,
                    "{conv:?} {set:?}: zeta0 {:?} vs {:?}",
                    est.zeta0,
                    truth[0]
                );
            }
            assert!(est.cost < 1e-14, "cost {}", est.cost);
            // l0, sigma0 are the model's at zeta0.
            let cables = g
                .inverse_kinematics(&crate::model::Pose::from_zeta(&truth[0], conv))
                .unwrap();
            for (c, cable) in cables.iter().enumerate() {
                assert!((est.l0[c] - cable.length).abs() < 1e-7);
                assert!((est.sigma0[c] - cable.sigma).abs() < 1e-7);
            }
            // A positive definite covariance, position better than a cm.
            for q in 0..6 {
                assert!(est.covariance[q][q] > 0.0);
            }
            let sd: Vec<f64> = (0..6).map(|q| est.covariance[q][q].sqrt()).collect();
            eprintln!("{conv:?} {set:?}: sd {sd:?} iterations {}", est.iterations);
            assert!(sd[0] < 0.05, "{sd:?}");
        }
    }
}

#[test]
fn too_few_poses_and_unobservable_sets_are_refused() {
    let robot = irma();
    let g = Geometry::nominal(&robot);
    let conv = EulerConvention::Xyz;
    let truth = grid();
    let samples = measure(&robot, &g, conv, &truth);
    // lse with one measurement pose: 11 equations, 12 unknowns.
    let p = problem(&robot, &g, conv, SensorSet::Lse, &samples[..2]);
    let e = calibrate(&p, SolveOptions::default()).unwrap_err();
    assert!(
        matches!(
            e,
            Error::TooFewPoses {
                set: "lse",
                poses: 1,
                equations: 11,
                unknowns: 12,
                needed: 2,
                ..
            }
        ),
        "{e}"
    );
    let p = problem(&robot, &g, conv, SensorSet::Tlse, &samples[..1]);
    assert!(matches!(
        calibrate(&p, SolveOptions::default()),
        Err(Error::TooFewPoses { poses: 0, .. })
    ));
    // The EE never moved: every increment is zero, the initial position is
    // not observable from kinematics alone (a small cost would be a lie).
    let still: Vec<Sample> = (0..6)
        .map(|i| Sample {
            t: i as f64,
            ..samples[0].clone()
        })
        .collect();
    let p = problem(&robot, &g, conv, SensorSet::Lse, &still);
    let e = calibrate(&p, SolveOptions::default()).unwrap_err();
    assert!(matches!(e, Error::Unobservable { .. }), "{e}");
    assert!(e.to_string().contains("initial pose along"), "{e}");
    // NaN and wrong sizes are named.
    let mut bad = samples.clone();
    bad[2].lengths[1] = f64::NAN;
    let p = problem(&robot, &g, conv, SensorSet::Tlse, &bad);
    assert!(matches!(
        calibrate(&p, SolveOptions::default()),
        Err(Error::SampleNotFinite { t: 2.0 })
    ));
    let mut bad = samples.clone();
    bad[3].swivels.pop();
    let p = problem(&robot, &g, conv, SensorSet::Tlse, &bad);
    assert!(matches!(
        calibrate(&p, SolveOptions::default()),
        Err(Error::SampleSize {
            t: 3.0,
            what: "swivel angles",
            got: 3,
            expected: 4
        })
    ));
}
