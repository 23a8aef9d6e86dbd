//! Writes a bag N times over, each copy shifted by the bag's span: the long
//! recordings docs/PERFORMANCE.md measures memory and speed on (an hour of
//! fleet data from a 60 s recording).
//!
//! cargo run --release -p taut_bag --example tile_bag -- IN OUT N

use taut_bag::{Bag, BagWriter, TopicSpec, WriterOptions};

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let [input, output, n] = args.as_slice() else {
        eprintln!("usage: tile_bag IN OUT N");
        std::process::exit(2);
    };
    let n: i64 = n.parse().expect("N: a count");
    let bag = Bag::open(input).unwrap_or_else(|e| panic!("{e}"));
    let summary = bag.summary().unwrap_or_else(|e| panic!("{e}"));
    let mut w =
        BagWriter::create(output, WriterOptions::default()).unwrap_or_else(|e| panic!("{e}"));
    let mut ids = std::collections::BTreeMap::new();
    for t in &summary.topics {
        let id = w.add_topic(TopicSpec::of(t));
        ids.insert(t.name.clone(), id);
    }
    // One nanosecond past the span: copies never share a stamp.
    let shift = summary.duration_ns + 1;
    for k in 0..n {
        for m in bag.stream().unwrap_or_else(|e| panic!("{e}")) {
            let m = m.unwrap_or_else(|e| panic!("{e}"));
            let dt = k * shift;
            w.write(
                ids[&m.channel.topic],
                m.log_time_ns + dt,
                m.publish_time_ns + dt,
                &m.data,
            )
            .unwrap_or_else(|e| panic!("{e}"));
        }
        eprint!("\r{} of {n}", k + 1);
    }
    let meta = w.finish().unwrap_or_else(|e| panic!("{e}"));
    eprintln!("\n{}: {} messages", output, meta.message_count);
}
