//! Unified initial-pose calibration on the real IRMA 4U logs
//! (../shared/data/uacdpr-irma4u, imported with params/import/irma4u_csv.yaml),
//! k = 128 kinematic samples: fixed weights (the anchor) against weights
//! estimated from the data, and with the agreement test of its parts,
//! then with the encoders' latency or the drum scales estimated too (the
//! options of issue 29), guess and solve, on one core.
//!
//!   cargo bench -p taut_calibration_node --bench real_logs

use std::path::PathBuf;
use std::time::Duration;

use criterion::{BenchmarkId, Criterion, criterion_group, criterion_main};
use taut_calibration_node::Pipeline;
use taut_calibration_node::samples::{Topics, from_bag};
use taut_core::calibration::{SensorSet, Weighting};
use taut_core::model::parse_robot;

fn repo() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../..")
}

fn bench(c: &mut Criterion) {
    let robot = parse_robot(
        &std::fs::read_to_string(repo().join("params/robots/uacdpr_irma4u.yaml")).unwrap(),
        "uacdpr_irma4u.yaml",
    )
    .unwrap();
    let mapping = taut_bag::import::parse_mapping(
        &std::fs::read_to_string(repo().join("params/import/irma4u_csv.yaml")).unwrap(),
        "irma4u_csv.yaml",
    )
    .unwrap();
    let mut group = c.benchmark_group("calibration_real");
    group.sample_size(20);
    group.measurement_time(Duration::from_secs(8));
    for log in ["sc_8_medium_a", "sc_27_medium_a"] {
        let csv = repo().join(format!("../shared/data/uacdpr-irma4u/{log}.csv"));
        let text = std::fs::read_to_string(&csv)
            .unwrap_or_else(|e| panic!("{}: {e} (the real IRMA 4U logs)", csv.display()));
        let dir = std::env::temp_dir().join(format!("taut-bench-{}-{log}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        let bag = dir.join("bag");
        taut_bag::import::import_csv(&mapping, &text, log, &bag, Default::default()).unwrap();
        let (all, _) = from_bag(
            &taut_bag::Bag::open(&bag).unwrap(),
            &Topics::default(),
            &robot,
        )
        .unwrap();
        let _ = std::fs::remove_dir_all(&dir);
        // The agreement test (issue 29) against the same solve without it;
        // the options beside it.
        for (weighting, agreement, option) in [
            (Weighting::Fixed, false, ""),
            (Weighting::estimated(), false, ""),
            (Weighting::estimated(), true, ""),
            (Weighting::estimated(), true, "_latency"),
            (Weighting::estimated(), true, "_drum_scale"),
        ] {
            let pipeline = Pipeline {
                set: SensorSet::Unified,
                kinematic_samples: 128,
                weighting: Some(weighting),
                agreement,
                estimate_latency: option == "_latency",
                estimate_drum_scale: option == "_drum_scale",
                ..Pipeline::default()
            };
            let r = pipeline.run(&robot, &all).unwrap();
            println!(
                "{log} unified {}: k = {}, {} solves, {} iterations in the last",
                weighting.name(),
                r.k(),
                r.estimate.reweightings,
                r.estimate.iterations
            );
            group.bench_with_input(
                BenchmarkId::new(
                    format!(
                        "unified_{}{}{option}",
                        weighting.name(),
                        if agreement { "_agreement" } else { "" }
                    ),
                    log,
                ),
                &log,
                |b, _| b.iter(|| pipeline.run(&robot, &all).unwrap()),
            );
        }
    }
    group.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
