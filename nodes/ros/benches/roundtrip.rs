//! Master-to-base command round trip over DDS: a ping process publishes a
//! taut_msgs/CableCommand (2 cables, as the master sends each base), a pong
//! process (this binary again) echoes it back, at 100 Hz and 1 kHz; then the
//! same with Cyclone DDS's own `ddsperf ping/pong` (Debian cyclonedds-tools)
//! as the anchor, all inside one private network namespace (the benchmark
//! re-executes itself under `unshare --net` with a loopback-only network).
//!
//! `cargo bench -p taut_ros --bench roundtrip`
//!
//! Every round trip is timed on its own (p50 / p99 are what the targets
//! ask), so this harness is not criterion's: criterion's batched iterations
//! timed out on every echo here (100 ms each), while the same calls in a
//! plain loop do not; not understood yet.

use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use taut_msgs::{CableCommand, Header};
use taut_ros::{RosNode, configure, qos};

fn node(name: &str) -> RosNode {
    let (_, cfg) = configure(&[], name, "/").unwrap();
    RosNode::new(cfg).unwrap()
}

fn command(seq: u64) -> CableCommand {
    CableCommand {
        header: Header::new(taut_ros::now(), "world"),
        sequence: seq,
        names: vec!["cable_1".into(), "cable_2".into()],
        target_lengths: vec![1.17, 1.13],
        target_tensions: vec![3.38, 2.21],
        control_time: taut_msgs::Duration::from_seconds(0.02),
        drive_from: taut_msgs::Time::default(),
        base_pose: Vec::new(),
        length_gradient: Vec::new(),
    }
}

/// The QoS of both topics: the fleet's (qos::command, reliable) or, with
/// TAUT_BENCH_QOS=best_effort, best effort (measured for comparison).
fn bench_qos() -> ros2_client::QosProfile {
    if std::env::var("TAUT_BENCH_QOS").is_ok_and(|q| q == "best_effort") {
        qos::command().reliability_best_effort()
    } else {
        qos::command()
    }
}

/// How a process waits for the next sample: spinning on take() with
/// yield_now (the default), or, with TAUT_BENCH_WAIT=block, blocking in
/// mio's poll on the reader's readiness (as ddsperf waits on its waitset;
/// slower here: one more wake-up per hop).
fn blocking() -> bool {
    std::env::var("TAUT_BENCH_WAIT").is_ok_and(|w| w == "block")
}

struct Waiter {
    poll: mio::Poll,
    events: mio::Events,
}

impl Waiter {
    fn new(sub: &mut taut_ros::Subscription<CableCommand>) -> Self {
        let poll = mio::Poll::new().unwrap();
        poll.registry()
            .register(sub.inner_mut(), mio::Token(0), mio::Interest::READABLE)
            .unwrap();
        Self {
            poll,
            events: mio::Events::with_capacity(4),
        }
    }

    /// Blocks until the reader is readable or `timeout` passes.
    fn wait(&mut self, timeout: Duration) {
        let _ = self.poll.poll(&mut self.events, Some(timeout));
    }
}

fn pong() {
    let mut n = node("bench_pong");
    let mut sub = n
        .subscription::<CableCommand>("/bench/ping", bench_qos())
        .unwrap();
    let publisher = n
        .publisher::<CableCommand>("/bench/pong", bench_qos())
        .unwrap();
    let mut waiter = blocking().then(|| Waiter::new(&mut sub));
    let started = Instant::now();
    while started.elapsed() < Duration::from_secs(120) {
        match sub.take() {
            Some(msg) => {
                if msg.sequence == u64::MAX {
                    return;
                }
                let _ = publisher.publish(msg);
            }
            _ => match waiter.as_mut() {
                Some(w) => w.wait(Duration::from_millis(100)),
                None => std::thread::yield_now(),
            },
        }
    }
}

struct Ping {
    _node: RosNode,
    publisher: taut_ros::Publisher<CableCommand>,
    sub: taut_ros::Subscription<CableCommand>,
    waiter: Option<Waiter>,
    seq: u64,
}

impl Ping {
    /// One round trip, waiting for the reply as `blocking()` says.
    fn round_trip(&mut self) -> Option<Duration> {
        self.seq += 1;
        let t = Instant::now();
        self.publisher.publish(command(self.seq)).ok()?;
        let deadline = Duration::from_millis(100);
        while t.elapsed() < deadline {
            match self.sub.take() {
                Some(msg) if msg.sequence == self.seq => return Some(t.elapsed()),
                Some(_) => continue,
                None => {}
            }
            match self.waiter.as_mut() {
                Some(w) => w.wait(deadline.saturating_sub(t.elapsed())),
                None => std::thread::yield_now(),
            }
        }
        None
    }
}

fn percentiles(name: &str, mut us: Vec<f64>, lost: usize) {
    us.sort_by(f64::total_cmp);
    let q = |p: f64| us[((us.len() - 1) as f64 * p) as usize];
    println!(
        "roundtrip {name:<28} p50 {:>7.1} us  p99 {:>7.1} us  max {:>7.1} us  ({} samples, {lost} lost)",
        q(0.5),
        q(0.99),
        q(1.0),
        us.len()
    );
}

fn paced(ping: &mut Ping, rate: f64, count: usize) {
    let period = Duration::from_secs_f64(1.0 / rate);
    let mut next = Instant::now();
    let (mut us, mut lost) = (Vec::with_capacity(count), 0);
    for _ in 0..count {
        match ping.round_trip() {
            Some(d) => us.push(d.as_secs_f64() * 1e6),
            None => lost += 1,
        }
        next += period;
        taut_ros::util::sleep_until(next);
    }
    percentiles(&format!("taut {rate:.0} Hz"), us, lost);
}

fn ddsperf(rate: &str) {
    if Command::new("ddsperf").arg("help").output().is_err() {
        println!("ddsperf: not installed (apt-get install cyclonedds-tools); no anchor");
        return;
    }
    let mut pong = Command::new("ddsperf")
        .args(["-D", "7", "pong"])
        .stdout(Stdio::null())
        .spawn()
        .unwrap();
    std::thread::sleep(Duration::from_millis(500));
    let out = Command::new("ddsperf")
        .args(["-D", "6", "ping", rate])
        .output()
        .unwrap();
    let _ = pong.wait();
    // Lines: "... size 12 mean 31.6us min 16.5us 50% 29.8us 90% 45.4us 99% 58.4us max 96.8us cnt 997"
    let text = String::from_utf8_lossy(&out.stdout);
    let field = |line: &str, key: &str| {
        line.split_whitespace()
            .skip_while(|w| *w != key)
            .nth(1)
            .and_then(|v| v.trim_end_matches("us").parse::<f64>().ok())
    };
    let (mut p50, mut p99) = (Vec::new(), Vec::new());
    for line in text.lines().filter(|l| l.contains(" 50% ")).skip(1) {
        p50.extend(field(line, "50%"));
        p99.extend(field(line, "99%"));
    }
    p50.sort_by(f64::total_cmp);
    p99.sort_by(f64::total_cmp);
    if p50.is_empty() {
        println!("ddsperf {rate}: no samples\n{text}");
        return;
    }
    println!(
        "roundtrip {:<28} p50 {:>7.1} us  p99 {:>7.1} us  (median over {} one-second reports)",
        format!("ddsperf {rate}"),
        p50[p50.len() / 2],
        p99[p99.len() / 2],
        p50.len()
    );
}

fn in_namespace() -> bool {
    std::env::var_os("TAUT_BENCH_NETNS").is_some()
}

fn main() {
    if std::env::var_os("TAUT_BENCH_ROLE").is_some_and(|r| r == "pong") {
        return pong();
    }
    if !in_namespace() {
        // Never touch a real network: re-run inside a loopback-only namespace.
        let exe = std::env::current_exe().unwrap();
        let mut flags = vec!["--net"];
        if !Command::new("id")
            .arg("-u")
            .output()
            .is_ok_and(|o| String::from_utf8_lossy(&o.stdout).trim() == "0")
        {
            flags.push("--map-root-user");
        }
        let status = Command::new("unshare")
            .args(&flags)
            .args(["--", "bash", "-c", "set -e; ip link set lo up; ip link set lo multicast on; ip route add 224.0.0.0/4 dev lo; exec \"$@\"", "bench"])
            .arg(exe)
            .args(std::env::args().skip(1))
            .env("TAUT_BENCH_NETNS", "1")
            .status()
            .expect("unshare");
        std::process::exit(status.code().unwrap_or(1));
    }
    let exe = std::env::current_exe().unwrap();
    let mut pong_proc = Command::new(exe)
        .env("TAUT_BENCH_ROLE", "pong")
        .spawn()
        .unwrap();
    let mut n = node("bench_ping");
    let publisher = n
        .publisher::<CableCommand>("/bench/ping", bench_qos())
        .unwrap();
    let mut sub = n
        .subscription::<CableCommand>("/bench/pong", bench_qos())
        .unwrap();
    let waiter = blocking().then(|| Waiter::new(&mut sub));
    println!(
        "waiting by {}",
        if blocking() {
            "blocking in mio poll"
        } else {
            "spinning"
        }
    );
    let mut ping = Ping {
        _node: n,
        publisher,
        sub,
        waiter,
        seq: 0,
    };
    // Discovery: until the first echo comes back.
    let t0 = Instant::now();
    while ping.round_trip().is_none() {
        assert!(
            t0.elapsed() < Duration::from_secs(20),
            "no pong within 20 s"
        );
    }
    let warm: usize = (0..200).filter(|_| ping.round_trip().is_some()).count();
    println!("warm-up: {warm} / 200 echoes");
    paced(&mut ping, 100.0, 1000);
    paced(&mut ping, 1000.0, 5000);
    let b2b: Vec<f64> = (0..3000)
        .filter_map(|_| ping.round_trip())
        .map(|d| d.as_secs_f64() * 1e6)
        .collect();
    let n_b2b = b2b.len();
    percentiles("taut back-to-back", b2b, 3000 - n_b2b);
    let _ = ping.publisher.publish(CableCommand {
        sequence: u64::MAX,
        ..command(0)
    });
    let _ = pong_proc.wait();
    ddsperf("100Hz");
    ddsperf("1000Hz");
}
