//! `taut bag play`: a bag's messages back onto DDS, with the recorded QoS
//! and the recorded timing (log times, scaled by --rate), as `ros2 bag play`.

use std::collections::BTreeMap;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use taut_msgs::{Clock, RosMessage, Time};
use taut_ros::raw::{RawCdr, RawParticipant, RawWriter, TopicQos, check_cdr_le};

use crate::BagError;
use crate::read::BagMessage;
use crate::record::subscription_qos;

#[derive(Debug, Clone)]
pub struct PlayOptions {
    pub rate: f64,
    /// Only these topics (all when empty).
    pub topics: Vec<String>,
    /// (from, to) topic remaps.
    pub remaps: Vec<(String, String)>,
    /// Start this far into the bag.
    pub start_offset: Duration,
    pub looping: bool,
    /// Publish /clock at this rate with the bag's time.
    pub clock_hz: Option<f64>,
    /// Wait before playing (discovery of the subscribers).
    pub delay: Duration,
}

impl Default for PlayOptions {
    fn default() -> Self {
        Self {
            rate: 1.0,
            topics: Vec::new(),
            remaps: Vec::new(),
            start_offset: Duration::ZERO,
            looping: false,
            clock_hz: None,
            delay: Duration::ZERO,
        }
    }
}

#[derive(Debug, Clone, Copy)]
pub struct PlayProgress {
    /// Bag time of the last message sent, ns since the epoch.
    pub bag_time_ns: i64,
    /// Position in the bag, 0..1.
    pub fraction: f64,
    pub published: u64,
    pub loops: u64,
}

fn remapped(topic: &str, remaps: &[(String, String)]) -> String {
    remaps
        .iter()
        .find(|(from, _)| from == topic)
        .map_or_else(|| topic.to_string(), |(_, to)| to.clone())
}

/// The messages `opts` plays: from the start offset on, only the chosen
/// topics, and with --clock not the bag's own /clock.
pub fn select<'a>(messages: &'a [BagMessage], opts: &PlayOptions) -> Vec<&'a BagMessage> {
    let Some(first) = messages.first() else {
        return Vec::new();
    };
    let from = first.log_time_ns + opts.start_offset.as_nanos() as i64;
    messages
        .iter()
        .filter(|m| m.log_time_ns >= from)
        .filter(|m| opts.topics.is_empty() || opts.topics.contains(&m.channel.topic))
        .filter(|m| opts.clock_hz.is_none() || m.channel.topic != "/clock")
        .collect()
}

/// Plays `messages` (in log-time order) until the end, or forever with
/// `looping`, or until `stop`. Returns the number published.
pub fn play(
    participant: &RawParticipant,
    messages: &[BagMessage],
    opts: &PlayOptions,
    stop: &AtomicBool,
    mut progress: impl FnMut(&PlayProgress),
) -> Result<u64, BagError> {
    if !(opts.rate.is_finite() && opts.rate > 0.0) {
        return Err(BagError::Usage(format!(
            "--rate {}: must be a positive number",
            opts.rate
        )));
    }
    let Some(first) = messages.first() else {
        return Ok(0);
    };
    let bag_start = first.log_time_ns;
    let bag_end = messages.last().map_or(bag_start, |m| m.log_time_ns);
    let from = bag_start + opts.start_offset.as_nanos() as i64;
    let selected = select(messages, opts);
    for m in &selected {
        check_cdr_le(&m.data)
            .map_err(|e| BagError::Usage(format!("topic {}: {e}", m.channel.topic)))?;
    }
    // One writer per topic, offering what the recorded writers offered.
    let mut writers: BTreeMap<String, RawWriter> = BTreeMap::new();
    for m in &selected {
        let c = &m.channel;
        if writers.contains_key(&c.topic) {
            continue;
        }
        let offered = c.qos();
        let qos = match offered.as_slice() {
            [] => TopicQos::default(),
            [one] => *one,
            many => subscription_qos(many),
        };
        // Keep-all history: a burst from the bag (messages the recorder took
        // in one poll) must not evict samples before DDS has sent them;
        // history is not part of QoS matching, so readers still match.
        let qos = TopicQos { depth: None, ..qos };
        let name = remapped(&c.topic, &opts.remaps);
        writers.insert(
            c.topic.clone(),
            participant.writer(&name, &c.type_name, &qos)?,
        );
    }
    let clock = match opts.clock_hz {
        Some(hz) if hz.is_finite() && hz > 0.0 => Some((
            participant.writer(
                "/clock",
                &Clock::ros_name(),
                &TopicQos {
                    reliable: false,
                    depth: Some(1),
                    ..TopicQos::default()
                },
            )?,
            Duration::from_secs_f64(1.0 / hz),
        )),
        Some(hz) => {
            return Err(BagError::Usage(format!(
                "--clock {hz}: must be a positive rate"
            )));
        }
        None => None,
    };
    sleep_unless_stopped(opts.delay, stop);
    let mut published = 0u64;
    let mut loops = 0u64;
    let span = (bag_end - from).max(1) as f64;
    'outer: loop {
        let wall0 = Instant::now();
        let mut last_clock = Instant::now() - Duration::from_secs(1);
        let mut last_progress = Instant::now();
        for m in &selected {
            let due =
                wall0 + Duration::from_nanos(((m.log_time_ns - from) as f64 / opts.rate) as u64);
            // Sleep in small steps: /clock and Ctrl-C stay responsive.
            loop {
                if stop.load(Ordering::Relaxed) {
                    break 'outer;
                }
                let now = Instant::now();
                if let Some((writer, period)) = &clock
                    && now.duration_since(last_clock) >= *period
                {
                    last_clock = now;
                    let bag_now =
                        from + (now.duration_since(wall0).as_nanos() as f64 * opts.rate) as i64;
                    let stamp = Time {
                        sec: (bag_now / 1_000_000_000) as i32,
                        nanosec: (bag_now % 1_000_000_000) as u32,
                    };
                    writer.write(RawCdr(crate::cdr::encode(&Clock { clock: stamp })), None)?;
                }
                if now >= due {
                    break;
                }
                std::thread::sleep((due - now).min(Duration::from_millis(5)));
            }
            writers[&m.channel.topic].write(RawCdr(m.data.clone()), Some(m.publish_time_ns))?;
            published += 1;
            if last_progress.elapsed() >= Duration::from_millis(100) {
                last_progress = Instant::now();
                progress(&PlayProgress {
                    bag_time_ns: m.log_time_ns,
                    fraction: (m.log_time_ns - from) as f64 / span,
                    published,
                    loops,
                });
            }
        }
        progress(&PlayProgress {
            bag_time_ns: bag_end,
            fraction: 1.0,
            published,
            loops,
        });
        loops += 1;
        if !opts.looping || selected.is_empty() {
            break;
        }
    }
    // Reliable readers get the tail before the writers go away.
    sleep_unless_stopped(Duration::from_millis(300), stop);
    Ok(published)
}

fn sleep_unless_stopped(d: Duration, stop: &AtomicBool) {
    let end = Instant::now() + d;
    while Instant::now() < end && !stop.load(Ordering::Relaxed) {
        std::thread::sleep(Duration::from_millis(10).min(end - Instant::now()));
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn message(topic: &str, t: i64) -> BagMessage {
        BagMessage {
            channel: std::sync::Arc::new(crate::Channel {
                id: 1,
                topic: topic.into(),
                type_name: "std_msgs/msg/Empty".into(),
                message_encoding: "cdr".into(),
                schema_encoding: "ros2msg".into(),
                definition: String::new(),
                metadata: Default::default(),
            }),
            sequence: 0,
            log_time_ns: t,
            publish_time_ns: t,
            data: vec![0, 1, 0, 0],
        }
    }

    #[test]
    fn start_offset_topics_and_clock_select_the_messages() {
        let ms: Vec<BagMessage> = (0..10)
            .map(|i| {
                message(
                    ["/a", "/b", "/clock"][i % 3],
                    1_000 + i as i64 * 500_000_000,
                )
            })
            .collect();
        let times = |o: &PlayOptions| -> Vec<i64> {
            select(&ms, o).iter().map(|m| m.log_time_ns).collect()
        };
        assert_eq!(times(&PlayOptions::default()).len(), 10);
        let late = PlayOptions {
            start_offset: Duration::from_secs(3),
            ..PlayOptions::default()
        };
        assert_eq!(
            times(&late),
            vec![
                1_000 + 3_000_000_000,
                1_000 + 3_500_000_000,
                1_000 + 4_000_000_000,
                1_000 + 4_500_000_000
            ]
        );
        let only_b = PlayOptions {
            topics: vec!["/b".into()],
            ..PlayOptions::default()
        };
        assert!(select(&ms, &only_b).iter().all(|m| m.channel.topic == "/b"));
        assert_eq!(select(&ms, &only_b).len(), 3);
        let clock = PlayOptions {
            clock_hz: Some(40.0),
            ..PlayOptions::default()
        };
        assert!(
            select(&ms, &clock)
                .iter()
                .all(|m| m.channel.topic != "/clock")
        );
        assert_eq!(select(&ms, &clock).len(), 7);
    }

    #[test]
    fn remaps_apply_to_exact_topic_names() {
        let r = vec![("/a".to_string(), "/b".to_string())];
        assert_eq!(remapped("/a", &r), "/b");
        assert_eq!(remapped("/ab", &r), "/ab");
    }
}
