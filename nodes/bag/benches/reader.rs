//! Reading: every message of a bag streamed in log-time order (the indexed
//! reader, what play, calibrate and the fleet report use), against the
//! Python `mcap` reader on the same file in the same run
//! (tests/interop/bag_tool.py bench-reader; needs $TAUT_PYTHON or the .venv
//! of tests/run-all, else only ours is timed); and the summary of a bare
//! .mcap (`taut bag info FILE.mcap`).
//!
//! TAUT_BENCH_BAG names the bag (a fleet recording: `launch-scripts/sim-fleet
//! --duration 60 --record DIR`); TAUT_BENCH_INFO_BAG a large .mcap for the
//! summary (default: the same file).
//!
//!   TAUT_BENCH_BAG=DIR cargo bench -p taut_bag --bench reader

use std::path::PathBuf;
use std::process::Command;
use std::time::Duration;

use criterion::{Criterion, Throughput, criterion_group};
use taut_bag::Bag;

fn bag_path(var: &str) -> Option<PathBuf> {
    std::env::var_os(var).map(PathBuf::from)
}

/// The .mcap file of a bag (its first file for a directory).
fn mcap_file(bag: &Bag) -> PathBuf {
    bag.files[0].clone()
}

fn count(bag: &Bag) -> u64 {
    let mut n = 0;
    for m in bag.stream().unwrap() {
        m.unwrap();
        n += 1;
    }
    n
}

/// Python's times for each of `runs` passes over `file`.
fn python_seconds(file: &std::path::Path, runs: usize) -> Option<(Vec<f64>, u64)> {
    let here = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../..");
    let py = std::env::var_os("TAUT_PYTHON")
        .map(PathBuf::from)
        .unwrap_or_else(|| here.join(".venv/bin/python"));
    let out = Command::new(py)
        .arg(here.join("tests/interop/bag_tool.py"))
        .args(["bench-reader", file.to_str()?, &runs.to_string()])
        .output()
        .ok()?;
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).ok()?;
    let s = v["seconds"]
        .as_array()?
        .iter()
        .filter_map(|x| x.as_f64())
        .collect();
    Some((s, v["messages"].as_u64()?))
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

fn bench(c: &mut Criterion) {
    let Some(path) = bag_path("TAUT_BENCH_BAG") else {
        eprintln!("reader: set TAUT_BENCH_BAG to a recorded bag (see the file's header)");
        return;
    };
    let bag = Bag::open(&path).unwrap();
    let n = count(&bag);
    let mut g = c.benchmark_group("bag_reader");
    g.throughput(Throughput::Elements(n));
    g.sample_size(10);
    g.measurement_time(Duration::from_secs(20));
    g.bench_function("stream_all", |b| b.iter(|| count(&bag)));
    g.finish();

    let info = bag_path("TAUT_BENCH_INFO_BAG").unwrap_or_else(|| mcap_file(&bag));
    let bare = Bag::open(&info).unwrap();
    let mut g = c.benchmark_group("bag_info");
    g.sample_size(20);
    g.bench_function("summary_of_bare_mcap", |b| {
        b.iter(|| bare.summary().unwrap().message_count)
    });
    g.finish();
}

fn compare_with_python() {
    let Some(path) = bag_path("TAUT_BENCH_BAG") else {
        return;
    };
    let bag = Bag::open(&path).unwrap();
    let ours: Vec<f64> = (0..5)
        .map(|_| {
            let t = std::time::Instant::now();
            count(&bag);
            t.elapsed().as_secs_f64()
        })
        .collect();
    let ours = median(ours);
    match python_seconds(&mcap_file(&bag), 3) {
        Some((py, n)) => {
            let py = median(py);
            println!(
                "reader, {n} messages of {}: taut {ours:.3} s, Python mcap {py:.3} s: {:.1}x",
                path.display(),
                py / ours
            );
        }
        None => println!(
            "reader: taut {ours:.3} s; no Python mcap to compare (run tests/run-all or set TAUT_PYTHON)"
        ),
    }
}

criterion_group!(benches, bench);

fn main() {
    benches();
    compare_with_python();
    Criterion::default().configure_from_args().final_summary();
}
