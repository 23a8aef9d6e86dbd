//! Initial-pose calibration solve time against the number of poses:
//! IRMA 4U, tlse and lse, k measurement poses spread over the paper's
//! bounds [UACDPR Eq. 19], measurements with sensor-like noise; the guess of
//! [UACDPR Sect. 3.3] and the Schur-complement LM, on one core.
//!
//!   cargo bench -p taut_core --bench calibration

use std::time::Duration;

use criterion::{BenchmarkId, Criterion, criterion_group, criterion_main};
use rand::{RngExt, SeedableRng};
use rand_distr::{Distribution, Normal};
use rand_pcg::Pcg64;
use taut_core::calibration::model::evaluate;
use taut_core::calibration::{
    Problem, Sample, SensorSet, SolveOptions, Weighting, Weights, calibrate, initial_guess,
};
use taut_core::model::{EulerConvention, Geometry, Robot, parse_robot};

fn robot() -> Robot {
    parse_robot(
        include_str!("../../../params/robots/uacdpr_irma4u.yaml"),
        "irma",
    )
    .unwrap()
}

fn samples(robot: &Robot, g: &Geometry, k: usize) -> Vec<Sample> {
    let mut rng = Pcg64::seed_from_u64(7 + k as u64);
    let noise = |sd: f64| Normal::new(0.0, sd).unwrap();
    let (nl, ns, nt, ne) = (
        noise(1e-3),
        noise(0.03f64.to_radians()),
        noise(2.0),
        noise(0.2f64.to_radians()),
    );
    let mut cables = Vec::new();
    let mut out = Vec::with_capacity(k + 1);
    let z0 = [0.02, -0.03, 0.95, 0.01, -0.02, 0.04];
    for i in 0..=k {
        let z = if i == 0 {
            z0
        } else {
            [
                rng.random_range(-0.4..0.4),
                rng.random_range(-0.4..0.4),
                rng.random_range(0.6..1.2),
                rng.random_range(-0.1..0.1),
                rng.random_range(-0.1..0.1),
                rng.random_range(-0.05..0.05),
            ]
        };
        let m = evaluate(robot, g, EulerConvention::Xyz, &z, true, &mut cables).unwrap();
        out.push(Sample {
            t: i as f64,
            lengths: m.lengths.iter().map(|l| l + nl.sample(&mut rng)).collect(),
            swivels: m.sigma.iter().map(|s| s + ns.sample(&mut rng)).collect(),
            roll: z[3] + ne.sample(&mut rng),
            pitch: z[4] + ne.sample(&mut rng),
            yaw: z[5] - z0[5] + ne.sample(&mut rng),
            tensions: m
                .tensions
                .unwrap()
                .0
                .iter()
                .map(|t| t + nt.sample(&mut rng))
                .collect(),
            equilibrium: true,
            length_rates: Vec::new(),
            swivel_rates: Vec::new(),
        });
    }
    out
}

fn bench(c: &mut Criterion) {
    let robot = robot();
    let g = Geometry::nominal(&robot);
    let mut group = c.benchmark_group("calibration");
    group.sample_size(10);
    group.measurement_time(Duration::from_secs(5));
    for set in [SensorSet::Tlse, SensorSet::Lse] {
        for k in [8usize, 27, 128, 500, 1000, 2000] {
            let data = samples(&robot, &g, k);
            let problem = Problem {
                robot: &robot,
                geometry: &g,
                conv: EulerConvention::Xyz,
                set,
                weights: Weights::default(),
                initial: &data[0],
                samples: &data[1..],
                initial_residuals: false,
                estimate_yaw_drift: false,
                estimate_creep: false,
                estimate_stretch: false,
                estimate_drum_scale: false,
                estimate_ahrs_bias: false,
                estimate_latency: false,
                weighting: Weighting::Fixed,
            };
            let est = calibrate(&problem, SolveOptions::default()).unwrap();
            let err = ((est.zeta0[0] - 0.02).powi(2)
                + (est.zeta0[1] + 0.03).powi(2)
                + (est.zeta0[2] - 0.95).powi(2))
            .sqrt();
            println!(
                "{} k={k}: {} iterations, |p0 error| {:.2} mm",
                set.name(),
                est.iterations,
                err * 1e3
            );
            group.bench_with_input(
                BenchmarkId::new(format!("{}_guess_and_solve", set.name()), k),
                &k,
                |b, _| b.iter(|| calibrate(&problem, SolveOptions::default()).unwrap()),
            );
            let guess = initial_guess(&problem).unwrap();
            group.bench_with_input(
                BenchmarkId::new(format!("{}_solve", set.name()), k),
                &k,
                |b, _| {
                    b.iter(|| {
                        problem
                            .solve(guess.clone(), SolveOptions::default())
                            .unwrap()
                    })
                },
            );
        }
    }
    group.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
