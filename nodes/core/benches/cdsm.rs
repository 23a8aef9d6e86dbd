//! Routing calibration solve time: the paper's 3-DOF 6-cable CDSM, 138
//! parameters, 100 measured poses (exact motor positions of the paper's
//! calibrated values plus joint offsets, from the nominal values).
//!
//!   cargo bench -p taut_core --bench cdsm

use criterion::{Criterion, criterion_group, criterion_main};
use taut_core::cdsm::{
    Measurement, RoutingOptions, calibrate_routing, motor_positions, parse_cdsm,
};

fn bench(c: &mut Criterion) {
    let r = parse_cdsm(
        include_str!("../../../params/robots/cdsm_3dof_6cable.yaml"),
        "cdsm",
    )
    .unwrap();
    let mut truth = r.reference.clone().unwrap();
    truth.joint_offsets = vec![0.005, -0.003, 0.002];
    let data: Vec<Measurement> = (0..100)
        .map(|i| {
            let x = i as f64;
            let q = [
                0.2 + 0.3 * (x * 0.37).sin(),
                0.4 + 0.35 * (x * 0.23).cos(),
                0.2 * (x * 0.51).sin(),
            ];
            let (m, _) = motor_positions(&r, &truth, &q, false);
            Measurement {
                joints: q.to_vec(),
                motors: m.iter().map(|v| v.round()).collect(),
                tensions: None,
            }
        })
        .collect();
    let res = calibrate_routing(&r, &data, RoutingOptions::default()).unwrap();
    println!(
        "100 poses: rank {}, {} iterations, RMS {:.1} -> {:.2} counts",
        res.rank, res.iterations, res.rms_before, res.rms_after
    );
    let mut g = c.benchmark_group("cdsm");
    g.sample_size(10);
    g.bench_function("calibrate_100_poses_138_parameters", |b| {
        b.iter(|| calibrate_routing(&r, &data, RoutingOptions::default()).unwrap())
    });
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
