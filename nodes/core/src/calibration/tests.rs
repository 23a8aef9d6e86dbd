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
                length_rates: Vec::new(),
                swivel_rates: Vec::new(),
            }
        })
        .collect()
}

/// The samples with made-up reading rates (as if each moved through its
/// pose), for the latency's columns.
fn with_rates(samples: &[Sample]) -> Vec<Sample> {
    (samples.iter().enumerate())
        .map(|(i, s)| Sample {
            length_rates: (0..s.lengths.len())
                .map(|c| 0.02 * ((i + 2 * c) as f64).sin())
                .collect(),
            swivel_rates: (0..s.swivels.len())
                .map(|c| 0.1 * ((3 * i + c) as f64).cos())
                .collect(),
            ..s.clone()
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
        estimate_creep: false,
        estimate_stretch: false,
        estimate_drum_scale: false,
        estimate_ahrs_bias: false,
        estimate_latency: false,
        weighting: Weighting::Fixed,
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
            let b = p
                .blocks(&x, &[0.0], true, &RowWeights::prior(&p.weights))
                .unwrap();
            let h = 1e-6;
            for q in 0..6 {
                // The drift rates' columns: yaw (global unknown 7), then
                // each cable's creep, compliance and drum scale, then the
                // AHRS bias (on the initial sample's own rows too), then
                // the encoders' latencies (the samples given rates).
                {
                    let moving = with_rates(&samples);
                    let p = Problem {
                        estimate_yaw_drift: true,
                        estimate_creep: true,
                        estimate_stretch: true,
                        estimate_drum_scale: true,
                        estimate_ahrs_bias: true,
                        estimate_latency: true,
                        initial_residuals: true,
                        weighting: Weighting::Fixed,
                        ..problem(&robot, &g, conv, set, &moving)
                    };
                    let rw = RowWeights::prior(&p.weights);
                    // Yaw drift, 4 creeps, 4 compliances, 4 scales, 2
                    // biases, 2 latencies.
                    let rates = [
                        1e-3, 2e-4, -1e-4, 3e-4, 5e-5, 1e-4, -2e-4, 5e-5, 3e-4, 0.01, -0.02, 0.005,
                        0.0, 0.003, -0.004, 0.1, -0.05,
                    ];
                    let b = p.blocks(&x, &rates, true, &rw).unwrap();
                    for q in 0..rates.len() {
                        let (mut up, mut down) = (rates, rates);
                        up[q] += h;
                        down[q] -= h;
                        let (bp, bm) = (
                            p.blocks(&x, &up, false, &rw).unwrap(),
                            p.blocks(&x, &down, false, &rw).unwrap(),
                        );
                        let fd = (&bp.r0 - &bm.r0) / (2.0 * h);
                        let err = (&fd - b.j00.column(6 + q)).amax();
                        assert!(
                            err < 1e-4 * (1.0 + fd.amax()),
                            "{conv:?} {set:?} r0 d/d rate {q}"
                        );
                        for i in 0..b.r.len() {
                            let fd = (&bp.r[i] - &bm.r[i]) / (2.0 * h);
                            let err = (&fd - b.j0i[i].column(6 + q)).amax();
                            assert!(
                                err < 1e-4 * (1.0 + fd.amax()),
                                "{conv:?} {set:?} sample {i} d/d rate {q}"
                            );
                        }
                    }
                }
                for (which, at) in [(0usize, "zeta_0"), (2, "zeta_2")] {
                    let (mut xp, mut xm) = (x.clone(), x.clone());
                    xp[which][q] += h;
                    xm[which][q] -= h;
                    let (bp, bm) = (
                        p.blocks(&xp, &[0.0], false, &RowWeights::prior(&p.weights))
                            .unwrap(),
                        p.blocks(&xm, &[0.0], false, &RowWeights::prior(&p.weights))
                            .unwrap(),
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
            estimate_creep: false,
            estimate_stretch: false,
            weighting: Weighting::Fixed,
            ..problem(&robot, &g, conv, SensorSet::Tlse, &samples)
        };
        let est = calibrate(&p, SolveOptions::default()).unwrap();
        assert!(
            (est.yaw_drift - drift).abs() < 1e-7,
            "drift {}",
            est.yaw_drift
        );
        assert!((est.zeta0[5] - truth[0][5]).abs() < 1e-7);
        // Creeping cables: each encoder misses c times the integral of its
        // tension; estimated, the c are recovered with the pose, for both
        // sensor sets.
        let creep = [2e-6, -1e-6, 5e-7, 3e-6];
        let mut creeping = measure(&robot, &g, conv, &truth);
        let mut impulse = [0.0; 4];
        for i in 1..creeping.len() {
            let dt = creeping[i].t - creeping[i - 1].t;
            for c in 0..4 {
                impulse[c] += 0.5 * (creeping[i].tensions[c] + creeping[i - 1].tensions[c]) * dt;
                creeping[i].lengths[c] -= creep[c] * impulse[c];
            }
        }
        for set in [SensorSet::Tlse, SensorSet::Lse] {
            let p = Problem {
                estimate_creep: true,
                estimate_stretch: false,
                ..problem(&robot, &g, conv, set, &creeping)
            };
            let est = calibrate(&p, SolveOptions::default()).unwrap();
            for (got, want) in est.creep.iter().zip(creep) {
                assert!((got - want).abs() < 1e-10, "{set:?}: {:?}", est.creep);
            }
            for (got, want) in est.zeta0.iter().zip(truth[0]) {
                assert!((got - want).abs() < 1e-6, "{set:?}: {:?}", est.zeta0);
            }
        }
        // Stretching cables: each encoder misses c times its tension's
        // change from t0; estimated, the c are recovered with the pose,
        // alone and beside the creep.
        let compliance = [1e-4, 3e-4, -5e-5, 2e-4];
        let mut stretching = measure(&robot, &g, conv, &truth);
        let t_0 = stretching[0].tensions.clone();
        for s in stretching.iter_mut() {
            for c in 0..4 {
                s.lengths[c] -= compliance[c] * (s.tensions[c] - t_0[c]);
            }
        }
        for (set, creep) in [
            (SensorSet::Tlse, false),
            (SensorSet::Lse, false),
            (SensorSet::Tlse, true),
        ] {
            let p = Problem {
                estimate_creep: creep,
                estimate_stretch: true,
                ..problem(&robot, &g, conv, set, &stretching)
            };
            let est = calibrate(&p, SolveOptions::default()).unwrap();
            for (got, want) in est.stretch.iter().zip(compliance) {
                assert!((got - want).abs() < 1e-10, "{set:?}: {:?}", est.stretch);
            }
            for got in &est.creep {
                assert!(got.abs() < 1e-12, "{set:?}: creep {:?}", est.creep);
            }
            for (got, want) in est.zeta0.iter().zip(truth[0]) {
                assert!((got - want).abs() < 1e-6, "{set:?}: {:?}", est.zeta0);
            }
        }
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
fn exact_data_recovers_the_drum_scales_and_the_ahrs_bias() {
    let robot = irma();
    let g = Geometry::nominal(&robot);
    for conv in [EulerConvention::Xyz, EulerConvention::Zyx] {
        let truth = grid();
        // Drums off scale and a tilted AHRS: each encoder reads its paid-out
        // length times 1 + s, the AHRS roll and pitch plus a bias;
        // estimated, both are recovered with the pose (the bias against the
        // tension rows: lse refuses it).
        let (scale, bias) = (
            [0.01, -0.005, 0.02, 0.0],
            [0.5f64.to_radians(), -0.3f64.to_radians()],
        );
        let mut scaled = measure(&robot, &g, conv, &truth);
        let l_0 = scaled[0].lengths.clone();
        for s in scaled.iter_mut() {
            for c in 0..4 {
                s.lengths[c] = l_0[c] + (1.0 + scale[c]) * (s.lengths[c] - l_0[c]);
            }
            s.roll += bias[0];
            s.pitch += bias[1];
        }
        for (set, initial_residuals) in [
            (SensorSet::Tlse, false),
            (SensorSet::Tlse, true),
            (SensorSet::Unified, false),
        ] {
            let p = Problem {
                estimate_drum_scale: true,
                estimate_ahrs_bias: true,
                initial_residuals,
                ..problem(&robot, &g, conv, set, &scaled)
            };
            let est = calibrate(&p, SolveOptions::default()).unwrap();
            for (got, want) in est.drum_scale.iter().zip(scale) {
                assert!((got - want).abs() < 1e-9, "{set:?}: {:?}", est.drum_scale);
            }
            for (got, want) in est.ahrs_bias.iter().zip(bias) {
                assert!((got - want).abs() < 1e-9, "{set:?}: {:?}", est.ahrs_bias);
            }
            for (got, want) in est.zeta0.iter().zip(truth[0]) {
                assert!((got - want).abs() < 1e-6, "{set:?}: {:?}", est.zeta0);
            }
        }
        let lse = Problem {
            estimate_ahrs_bias: true,
            ..problem(&robot, &g, conv, SensorSet::Lse, &scaled)
        };
        let refused = calibrate(&lse, SolveOptions::default())
            .unwrap_err()
            .to_string();
        assert!(refused.contains("AHRS bias"), "{refused}");
    }
}

#[test]
fn exact_data_recovers_the_encoders_latencies() {
    let robot = irma();
    let g = Geometry::nominal(&robot);
    for conv in [EulerConvention::Xyz, EulerConvention::Zyx] {
        let truth = grid();
        // Encoders read late: each reads at t what it measured at t - d,
        // off by d times its rate; estimated, both delays are recovered
        // (from motion: tlse, equilibria only, refuses).
        let delay = [0.12, 0.05];
        let mut late = with_rates(&measure(&robot, &g, conv, &truth));
        let (l_0, s_0) = (late[0].length_rates.clone(), late[0].swivel_rates.clone());
        for s in late.iter_mut() {
            for c in 0..4 {
                s.lengths[c] -= delay[0] * (s.length_rates[c] - l_0[c]);
                s.swivels[c] -= delay[1] * (s.swivel_rates[c] - s_0[c]);
            }
        }
        for set in [SensorSet::Lse, SensorSet::Unified] {
            let p = Problem {
                estimate_latency: true,
                ..problem(&robot, &g, conv, set, &late)
            };
            let est = calibrate(&p, SolveOptions::default()).unwrap();
            for (got, want) in est.latency.iter().zip(delay) {
                assert!((got - want).abs() < 1e-8, "{set:?}: {:?}", est.latency);
            }
            for (got, want) in est.zeta0.iter().zip(truth[0]) {
                assert!((got - want).abs() < 1e-6, "{set:?}: {:?}", est.zeta0);
            }
        }
        let tlse = Problem {
            estimate_latency: true,
            ..problem(&robot, &g, conv, SensorSet::Tlse, &late)
        };
        let refused = calibrate(&tlse, SolveOptions::default())
            .unwrap_err()
            .to_string();
        assert!(refused.contains("latency"), "{refused}");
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

/// Random poses over the bounds of [UACDPR Eq. 19], every `static_every`-th
/// an equilibrium, the others moving; Gaussian noise with the given sigmas
/// (kinematic lengths with their own).
struct Noisy {
    tension: f64,
    length_static: f64,
    length_kinematic: f64,
    swivel: f64,
    ahrs: f64,
}

impl Noisy {
    /// Sensor-like noise, the same in motion as at rest.
    fn typical() -> Self {
        Self {
            tension: 1.0,
            length_static: 5e-4,
            length_kinematic: 5e-4,
            swivel: 0.05f64.to_radians(),
            ahrs: 0.1f64.to_radians(),
        }
    }
}

fn noisy_samples(
    robot: &Robot,
    g: &Geometry,
    k: usize,
    static_every: usize,
    sd: &Noisy,
    seed: u64,
) -> (Vec<Sample>, [f64; 6]) {
    use rand::{RngExt, SeedableRng};
    use rand_distr::{Distribution, Normal};
    let mut rng = rand_pcg::Pcg64::seed_from_u64(seed);
    let gauss = |sd: f64| Normal::new(0.0, sd).unwrap();
    let conv = EulerConvention::Xyz;
    let z0 = [0.02, -0.03, 0.95, 0.01, -0.02, 0.04];
    let mut truth = vec![z0];
    for _ in 0..k {
        truth.push([
            rng.random_range(-0.4..0.4),
            rng.random_range(-0.4..0.4),
            rng.random_range(0.6..1.2),
            rng.random_range(-0.1..0.1),
            rng.random_range(-0.1..0.1),
            rng.random_range(-0.05..0.05),
        ]);
    }
    let mut samples = measure(robot, g, conv, &truth);
    for (i, s) in samples.iter_mut().enumerate() {
        s.equilibrium = i % static_every == 0;
        // The reference reading exact: its noise would be common to every
        // increment of a cable and add to each group's sigma.
        if i == 0 {
            continue;
        }
        let length_sd = if s.equilibrium {
            sd.length_static
        } else {
            sd.length_kinematic
        };
        for v in &mut s.tensions {
            *v += gauss(sd.tension).sample(&mut rng);
        }
        for v in &mut s.lengths {
            *v += gauss(length_sd).sample(&mut rng);
        }
        for v in &mut s.swivels {
            *v += gauss(sd.swivel).sample(&mut rng);
        }
        for v in [&mut s.roll, &mut s.pitch, &mut s.yaw] {
            *v += gauss(sd.ahrs).sample(&mut rng);
        }
    }
    (samples, z0)
}

/// A-priori errors below the noise put in: the data shows every group
/// worse than that, and the estimated sigmas rise to the noise.
fn optimistic() -> Weights {
    Weights {
        tension: 0.2,
        length: 1e-4,
        swivel: 0.01f64.to_radians(),
        euler: 0.02f64.to_radians(),
    }
}

/// The unified problem on `samples` with the weights given.
fn unified<'a>(
    robot: &'a Robot,
    g: &'a Geometry,
    samples: &'a [Sample],
    weighting: Weighting,
    weights: Weights,
) -> Problem<'a> {
    Problem {
        weighting,
        weights,
        ..problem(robot, g, EulerConvention::Xyz, SensorSet::Unified, samples)
    }
}

fn position_error(est: &Estimate, truth: &[f64; 6]) -> f64 {
    (0..3)
        .map(|q| (est.zeta0[q] - truth[q]).powi(2))
        .sum::<f64>()
        .sqrt()
}

#[test]
fn the_leverages_sum_to_the_unknowns() {
    let robot = irma();
    let g = Geometry::nominal(&robot);
    let sd = Noisy::typical();
    let (samples, _) = noisy_samples(&robot, &g, 30, 3, &sd, 3);
    for set in [SensorSet::Tlse, SensorSet::Lse, SensorSet::Unified] {
        let p = problem(&robot, &g, EulerConvention::Xyz, set, &samples);
        let rw = RowWeights::prior(&p.weights);
        let fit = p
            .fit(
                initial_guess(&p).unwrap(),
                vec![0.0],
                SolveOptions::default(),
                &rw,
            )
            .unwrap();
        let at = p.analyse(&fit, &rw).unwrap();
        let total: f64 = at.leverage.iter().flatten().sum();
        assert!(
            (total - 6.0 * 31.0).abs() < 1e-6,
            "{set:?}: sum of leverages {total}"
        );
        assert!(
            at.leverage
                .iter()
                .flatten()
                .all(|h| (-1e-9..=1.0 + 1e-9).contains(h))
        );
    }
}

#[test]
fn estimated_weights_find_each_groups_noise_and_flag_noisy_kinematics() {
    let robot = irma();
    let g = Geometry::nominal(&robot);
    let sd = Noisy {
        length_kinematic: 4e-3,
        ..Noisy::typical()
    };
    let (mut fixed_err, mut estimated_err) = (0.0, 0.0);
    for seed in 1..=4 {
        let (samples, z0) = noisy_samples(&robot, &g, 60, 3, &sd, seed);
        let base = Problem {
            weights: optimistic(),
            ..problem(
                &robot,
                &g,
                EulerConvention::Xyz,
                SensorSet::Unified,
                &samples,
            )
        };
        let fixed = calibrate(&base, SolveOptions::default()).unwrap();
        let p = Problem {
            weighting: Weighting::estimated(),
            ..base
        };
        let est = calibrate(&p, SolveOptions::default()).unwrap();
        fixed_err += position_error(&fixed, &z0);
        estimated_err += position_error(&est, &z0);
        assert!(
            est.reweightings > 1 && est.reweightings < 40,
            "{}",
            est.reweightings
        );
        // Each estimated group's sigma within 25 % of the noise put in
        // (roll, pitch and yaw share one).
        for f in est.groups.iter().filter(|f| f.estimated.is_some()) {
            let truth = match f.group {
                Group::Tension => sd.tension,
                Group::StaticLength => sd.length_static,
                Group::KinematicLength => sd.length_kinematic,
                Group::StaticSwivel | Group::KinematicSwivel => sd.swivel,
                Group::StaticAhrs | Group::KinematicAhrs => sd.ahrs,
            };
            assert!(
                (f.sigma / truth - 1.0).abs() < 0.25,
                "seed {seed} {}: sigma {} against {truth}: {:#?}",
                f.group.name(),
                f.sigma,
                est.groups
            );
        }
        // Those that can be estimated are.
        for g in [
            Group::Tension,
            Group::StaticLength,
            Group::KinematicLength,
            Group::KinematicSwivel,
        ] {
            assert!(
                est.groups
                    .iter()
                    .any(|f| f.group == g && f.estimated.is_some()),
                "{g:?}: {:#?}",
                est.groups
            );
        }
        assert_eq!(est.warnings.len(), 1, "{:?}", est.warnings);
        assert!(
            est.warnings[0].contains("lengths") || est.warnings[0].contains("length"),
            "{:?}",
            est.warnings
        );
        // Consistent data: no warning.
        let calm = Noisy {
            length_kinematic: sd.length_static,
            ..sd
        };
        let (samples, _) = noisy_samples(&robot, &g, 60, 3, &calm, seed);
        let p = unified(&robot, &g, &samples, Weighting::estimated(), optimistic());
        let est = calibrate(&p, SolveOptions::default()).unwrap();
        assert!(est.warnings.is_empty(), "{:?}", est.warnings);
        // Realistic a-priori errors (Eq. 18's, above the noise) stay.
        let p = unified(
            &robot,
            &g,
            &samples,
            Weighting::estimated(),
            Weights::default(),
        );
        let est = calibrate(&p, SolveOptions::default()).unwrap();
        assert!(
            est.groups.iter().all(|f| f.sigma == f.prior),
            "{:?}",
            est.groups
        );
    }
    assert!(
        estimated_err < 0.8 * fixed_err,
        "position error, estimated weights {:.3} mm, fixed {:.3} mm",
        estimated_err / 4.0 * 1e3,
        fixed_err / 4.0 * 1e3
    );
}

#[test]
fn the_huber_loss_bounds_a_blunder() {
    let robot = irma();
    let g = Geometry::nominal(&robot);
    let sd = Noisy::typical();
    let (mut samples, z0) = noisy_samples(&robot, &g, 60, 3, &sd, 11);
    // Three equilibria where the first load cell read 30 N high (a knock).
    for i in [6, 21, 39] {
        samples[i].tensions[0] += 30.0;
    }
    let solve = |huber| {
        let p = unified(
            &robot,
            &g,
            &samples,
            Weighting::Estimated(VarianceOptions {
                huber,
                ..VarianceOptions::default()
            }),
            optimistic(),
        );
        let est = calibrate(&p, SolveOptions::default()).unwrap();
        let tension = est
            .groups
            .iter()
            .find(|f| f.group == Group::Tension)
            .unwrap()
            .clone();
        (position_error(&est, &z0), tension)
    };
    let (robust, with) = solve(Some(1.5));
    let (plain, without) = solve(None);
    // The blunders' rows weigh less, and inflate the tension sigma half as
    // much as without the loss (Huber's influence is bounded, not zero).
    assert!(with.downweighted >= 3, "{with:?}");
    assert!(
        with.sigma < 0.6 * without.sigma,
        "{with:?} against {without:?}"
    );
    assert!(
        robust < 1e-3 && plain < 1e-3,
        "position error with Huber {:.3} mm, without {:.3} mm",
        robust * 1e3,
        plain * 1e3
    );
}

/// The cross-validation's held-out zeta_0, one Gauss-Newton step on the
/// normal equations, against solving again without the equilibrium; and
/// exact data predicts every held-out equilibrium exactly.
#[test]
fn leaving_an_equilibrium_out_matches_solving_without_it() {
    use super::crossval::{cross_validate, folds, held_out_zeta0};
    let robot = irma();
    let g = Geometry::nominal(&robot);
    let conv = EulerConvention::Xyz;
    let truth = grid();
    let exact = measure(&robot, &g, conv, &truth);
    let p = problem(&robot, &g, conv, SensorSet::Tlse, &exact);
    let solved = p
        .solve_full(initial_guess(&p).unwrap(), SolveOptions::default())
        .unwrap();
    let cv = cross_validate(&p, &solved.fit, &solved.rw, 5.0).unwrap();
    assert_eq!(cv.folds, 8);
    assert!(cv.score < 1e-16 && cv.tension < 1e-6, "{cv:?}");
    // Noisy data: lengths +-2 mm, tensions +-3 N (deterministic).
    let mut noisy = exact.clone();
    for (i, s) in noisy.iter_mut().enumerate().skip(1) {
        for c in 0..4 {
            let u = ((i * 7 + c * 3) as f64).sin();
            s.lengths[c] += 2e-3 * u;
            s.tensions[c] += 3.0 * ((i * 5 + c) as f64).cos();
        }
    }
    let p = problem(&robot, &g, conv, SensorSet::Tlse, &noisy);
    let solved = p
        .solve_full(initial_guess(&p).unwrap(), SolveOptions::default())
        .unwrap();
    let sets = folds(&p, 5.0);
    assert!(sets.iter().all(|f| f.len() == 1), "tlse: no dwell samples");
    let step = held_out_zeta0(&p, &solved.fit, &solved.rw, &sets).unwrap();
    for (fold, z) in sets.iter().zip(&step) {
        let j = fold[0];
        let rest: Vec<Sample> = std::iter::once(noisy[0].clone())
            .chain(
                noisy[1..]
                    .iter()
                    .enumerate()
                    .filter(|(i, _)| *i != j)
                    .map(|(_, s)| s.clone()),
            )
            .collect();
        let q = problem(&robot, &g, conv, SensorSet::Tlse, &rest);
        let again = calibrate(&q, SolveOptions::default()).unwrap().zeta0;
        let moved = (0..3)
            .map(|a| (again[a] - solved.estimate.zeta0[a]).abs())
            .fold(0.0, f64::max);
        for a in 0..6 {
            // The step reaches the re-solve to within 2 % of how far
            // leaving the equilibrium out moves zeta_0 (and 1 um).
            assert!(
                (z[a] - again[a]).abs() < 0.02 * moved.max(1e-4) + 1e-6,
                "fold {j} coordinate {a}: step {} re-solve {} (moved {moved})",
                z[a],
                again[a]
            );
        }
    }
    let cv = cross_validate(&p, &solved.fit, &solved.rw, 5.0).unwrap();
    // The held-out tensions are predicted within their noise and more.
    assert!((1.0..6.0).contains(&cv.tension), "{cv:?}");
}
