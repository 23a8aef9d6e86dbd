//! Writer path: small messages (120 bytes) into a bag with zstd chunks, as
//! the recorder writes them, against the Python `mcap` writer on the same
//! data in the same run (tests/interop/bag_tool.py bench-writer; needs
//! $TAUT_PYTHON or the .venv of tests/run-all, else only ours is timed).
//!
//!   cargo bench -p taut_bag --bench writer

use std::path::PathBuf;
use std::process::Command;
use std::time::Duration;

use criterion::{BenchmarkId, Criterion, Throughput, criterion_group};
use taut_bag::{BagWriter, Compression, TopicSpec, WriterOptions};
use taut_core::qos::TopicQos;

const N: usize = 200_000;
const SIZE: usize = 120;

fn payload() -> Vec<u8> {
    // The same bytes as the Python side: (i * 7) % 251.
    (0..SIZE).map(|i| ((i * 7) % 251) as u8).collect()
}

fn write_bag(dir: &PathBuf, compression: Compression, data: &[u8]) {
    let _ = std::fs::remove_dir_all(dir);
    let mut w = BagWriter::create(
        dir,
        WriterOptions {
            compression,
            chunk_size: 1024 * 1024,
            ..WriterOptions::default()
        },
    )
    .unwrap();
    let id = w.add_topic(TopicSpec {
        name: "/bench".into(),
        type_name: "std_msgs/msg/ByteMultiArray".into(),
        qos: vec![TopicQos::default()],
        type_hash: String::new(),
        definition: Some("uint8[] data\n".into()),
    });
    for i in 0..N {
        w.write(id, i as i64, i as i64, data).unwrap();
    }
    w.finish().unwrap();
}

fn python_rate() -> Option<f64> {
    let here = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../..");
    let py = std::env::var_os("TAUT_PYTHON")
        .map(PathBuf::from)
        .unwrap_or_else(|| here.join(".venv/bin/python"));
    let out = Command::new(py)
        .arg(here.join("tests/interop/bag_tool.py"))
        .args(["bench-writer", &N.to_string(), &SIZE.to_string()])
        .output()
        .ok()?;
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).ok()?;
    v["messages_per_s"].as_f64()
}

fn bench(c: &mut Criterion) {
    let data = payload();
    let dir = std::env::temp_dir().join(format!("taut-bench-writer-{}", std::process::id()));
    let mut g = c.benchmark_group("bag_writer_120B");
    g.throughput(Throughput::Elements(N as u64));
    g.sample_size(20);
    g.measurement_time(Duration::from_secs(10));
    for (name, compression) in [("zstd", Compression::Zstd), ("none", Compression::None)] {
        g.bench_with_input(BenchmarkId::new(name, N), &compression, |b, &comp| {
            b.iter(|| write_bag(&dir, comp, &data))
        });
    }
    g.finish();
    let _ = std::fs::remove_dir_all(&dir);
}

fn compare_with_python() {
    // Our median again, outside criterion, to print the ratio in one line.
    let data = payload();
    let dir = std::env::temp_dir().join(format!("taut-bench-ratio-{}", std::process::id()));
    let mut rates: Vec<f64> = (0..5)
        .map(|_| {
            let t = std::time::Instant::now();
            write_bag(&dir, Compression::Zstd, &data);
            N as f64 / t.elapsed().as_secs_f64()
        })
        .collect();
    rates.sort_by(f64::total_cmp);
    let ours = rates[2];
    let _ = std::fs::remove_dir_all(&dir);
    match python_rate() {
        Some(py) => println!(
            "writer, {SIZE}-byte messages, zstd: taut {:.0} msg/s, Python mcap {:.0} msg/s: {:.1}x",
            ours,
            py,
            ours / py
        ),
        None => println!(
            "writer: taut {ours:.0} msg/s; no Python mcap to compare (run tests/run-all or set TAUT_PYTHON)"
        ),
    }
}

criterion_group!(benches, bench);

fn main() {
    benches();
    compare_with_python();
    Criterion::default().configure_from_args().final_summary();
}
