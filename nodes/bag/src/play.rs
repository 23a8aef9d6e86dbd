//! `taut bag play`: a bag's messages back onto DDS, with the recorded QoS
//! (or the overrides given) and the recorded timing (log times, scaled by
//! --rate), as `ros2 bag play`. The bag is streamed: memory stays bounded
//! whatever its size. Pausing stops the bag's clock; resuming goes on from
//! the same bag time.

use std::collections::BTreeMap;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use regex::Regex;
use taut_msgs::{Clock, RosMessage, Time};
use taut_ros::raw::{RawCdr, RawParticipant, RawWriter, TopicQos, check_cdr_le};

use crate::BagError;
use crate::read::{Bag, Selection};
use crate::record::subscription_qos;

/// History depth of the player's writers (at least; more if recorded).
pub const PLAY_HISTORY: u32 = 1000;

#[derive(Debug, Clone)]
pub struct PlayOptions {
    pub rate: f64,
    /// Only these topics (all when empty).
    pub topics: Vec<String>,
    /// Never these topics, nor those matching `exclude_regex`.
    pub exclude_topics: Vec<String>,
    pub exclude_regex: Option<Regex>,
    /// (from, to) topic remaps.
    pub remaps: Vec<(String, String)>,
    /// Start this far into the bag.
    pub start_offset: Duration,
    /// Play only this much of the bag's time (from the start offset).
    pub playback_duration: Option<Duration>,
    pub looping: bool,
    /// Publish /clock at this rate with the bag's time.
    pub clock_hz: Option<f64>,
    /// Wait before playing (discovery of the subscribers).
    pub delay: Duration,
    /// The QoS to offer per topic instead of the recorded one.
    pub qos_overrides: BTreeMap<String, TopicQos>,
}

impl Default for PlayOptions {
    fn default() -> Self {
        Self {
            rate: 1.0,
            topics: Vec::new(),
            exclude_topics: Vec::new(),
            exclude_regex: None,
            remaps: Vec::new(),
            start_offset: Duration::ZERO,
            playback_duration: None,
            looping: false,
            clock_hz: None,
            delay: Duration::ZERO,
            qos_overrides: BTreeMap::new(),
        }
    }
}

impl PlayOptions {
    /// Whether `topic` is played: chosen (or all), not excluded, and with
    /// --clock not the bag's own /clock.
    pub fn plays(&self, topic: &str) -> bool {
        (self.topics.is_empty() || self.topics.iter().any(|t| t == topic))
            && !self.exclude_topics.iter().any(|t| t == topic)
            && !self
                .exclude_regex
                .as_ref()
                .is_some_and(|r| r.is_match(topic))
            && (self.clock_hz.is_none() || topic != "/clock")
    }

    /// The bag-time window played, [from, until], for a bag that starts at
    /// `start` and ends at `end` [ns].
    pub fn window(&self, start: i64, end: i64) -> (i64, i64) {
        let from = start + self.start_offset.as_nanos() as i64;
        let until = self
            .playback_duration
            .map_or(end, |d| end.min(from + d.as_nanos() as i64));
        (from, until)
    }
}

/// What the player is told while it plays: stop (Ctrl-C), and pause or
/// resume (a key on a tty, a service).
#[derive(Debug, Default)]
pub struct PlayControl {
    pub stop: AtomicBool,
    pub paused: AtomicBool,
}

impl PlayControl {
    pub fn toggle_pause(&self) -> bool {
        !self.paused.fetch_xor(true, Ordering::Relaxed)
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
    pub paused: bool,
}

fn remapped(topic: &str, remaps: &[(String, String)]) -> String {
    remaps
        .iter()
        .find(|(from, _)| from == topic)
        .map_or_else(|| topic.to_string(), |(_, to)| to.clone())
}

/// The bag's clock: bag time advances with the wall clock times the rate,
/// and stands still while paused.
struct BagClock {
    rate: f64,
    /// Bag time at `wall`.
    bag: i64,
    wall: Instant,
    paused: bool,
}

impl BagClock {
    fn now(&self, wall: Instant) -> i64 {
        if self.paused {
            self.bag
        } else {
            self.bag + (wall.duration_since(self.wall).as_nanos() as f64 * self.rate) as i64
        }
    }

    fn set_paused(&mut self, paused: bool, wall: Instant) {
        if paused != self.paused {
            self.bag = self.now(wall);
            self.wall = wall;
            self.paused = paused;
        }
    }
}

/// Plays `bag` (streamed, in log-time order) until the end, or forever
/// with `looping`, or until `control.stop`. Returns the number published.
pub fn play(
    participant: &RawParticipant,
    bag: &Bag,
    opts: &PlayOptions,
    control: &PlayControl,
    mut progress: impl FnMut(&PlayProgress),
) -> Result<u64, BagError> {
    if !(opts.rate.is_finite() && opts.rate > 0.0) {
        return Err(BagError::Usage(format!(
            "--rate {}: must be a positive number",
            opts.rate
        )));
    }
    let summary = bag.summary()?;
    if summary.message_count == 0 {
        return Ok(0);
    }
    let bag_start = summary.start_ns;
    let (from, until) = opts.window(bag_start, bag_start + summary.duration_ns);
    // One writer per topic, offering what the recorded writers offered
    // (or the override).
    let mut writers: BTreeMap<String, RawWriter> = BTreeMap::new();
    for t in &summary.topics {
        if t.message_count == 0 || !opts.plays(&t.name) {
            continue;
        }
        let qos = match opts.qos_overrides.get(&t.name) {
            Some(q) => *q,
            None => {
                let qos = match t.qos.as_slice() {
                    [] => TopicQos::default(),
                    [one] => *one,
                    many => subscription_qos(many),
                };
                // A deep history: a burst from the bag (messages the
                // recorder took in one poll) must not evict samples before
                // DDS has sent them. Not keep-all: the writer would keep
                // every sample it ever sent (163 MB for a minute of fleet
                // at --rate 10). History is not part of QoS matching, so
                // readers still match.
                TopicQos {
                    depth: Some(qos.depth.unwrap_or(0).max(PLAY_HISTORY)),
                    ..qos
                }
            }
        };
        let name = remapped(&t.name, &opts.remaps);
        writers.insert(
            t.name.clone(),
            participant.writer(&name, &t.type_name, &qos)?,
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
    let stop = &control.stop;
    sleep_unless_stopped(opts.delay, stop);
    let topics: Vec<&str> = writers.keys().map(String::as_str).collect();
    let mut published = 0u64;
    let mut position = from;
    let mut loops = 0u64;
    let span = (until - from).max(1) as f64;
    // When /clock went last: its writer keeps one sample (best effort), so
    // two writes closer than its period can replace one before DDS sends
    // it (a gap in its sequence numbers), at a loop's start or the tail.
    let mut last_clock = Instant::now() - Duration::from_secs(1);
    'outer: loop {
        let mut bag_clock = BagClock {
            rate: opts.rate,
            bag: from,
            wall: Instant::now(),
            paused: control.paused.load(Ordering::Relaxed),
        };
        let mut last_progress = Instant::now();
        let mut sent_this_loop = 0u64;
        let window = Selection {
            topics: Some(topics.iter().map(|t| t.to_string()).collect()),
            from_ns: Some(from),
            until_ns: Some(until),
        };
        for m in bag.stream_selected(&window)? {
            let m = m?;
            check_cdr_le(&m.data)
                .map_err(|e| BagError::Usage(format!("topic {}: {e}", m.channel.topic)))?;
            // Sleep in small steps: /clock, pause and Ctrl-C stay responsive.
            loop {
                if stop.load(Ordering::Relaxed) {
                    break 'outer;
                }
                let now = Instant::now();
                bag_clock.set_paused(control.paused.load(Ordering::Relaxed), now);
                let bag_now = bag_clock.now(now);
                if let Some((writer, period)) = &clock
                    && now.duration_since(last_clock) >= *period
                {
                    last_clock = now;
                    // Never past the message still to come (the sleep's
                    // step is up to 5 ms of wall time, x the rate of bag
                    // time): the last /clock is then the bag's end at most.
                    write_clock(writer, bag_now.min(m.log_time_ns))?;
                }
                // Paused or between distant messages: the caller still
                // hears every 100 ms (its status line, the pause services).
                if last_progress.elapsed() >= Duration::from_millis(100) {
                    last_progress = now;
                    progress(&PlayProgress {
                        bag_time_ns: bag_now,
                        fraction: (bag_now - from) as f64 / span,
                        published,
                        loops,
                        paused: bag_clock.paused,
                    });
                }
                // Paused: nothing goes, not even the message due at the
                // very start (a late-joining reader of a transient-local
                // topic would get it).
                if !bag_clock.paused && bag_now >= m.log_time_ns {
                    break;
                }
                let wait = if bag_clock.paused {
                    Duration::from_millis(5)
                } else {
                    Duration::from_nanos(((m.log_time_ns - bag_now) as f64 / opts.rate) as u64)
                };
                std::thread::sleep(wait.min(Duration::from_millis(5)));
            }
            writers[&m.channel.topic].write(RawCdr(m.data), Some(m.publish_time_ns))?;
            position = m.log_time_ns;
            published += 1;
            sent_this_loop += 1;
            if last_progress.elapsed() >= Duration::from_millis(100) {
                last_progress = Instant::now();
                progress(&PlayProgress {
                    bag_time_ns: m.log_time_ns,
                    fraction: (m.log_time_ns - from) as f64 / span,
                    published,
                    loops,
                    paused: false,
                });
            }
        }
        progress(&PlayProgress {
            bag_time_ns: until,
            fraction: 1.0,
            published,
            loops,
            paused: false,
        });
        loops += 1;
        if !opts.looping || sent_this_loop == 0 {
            break;
        }
    }
    tail(clock.as_ref(), position, last_clock, stop)?;
    Ok(published)
}

/// Reliable readers get the tail before the writers go away, and the
/// clock stands at the last message (`position`) meanwhile: /clock is best
/// effort, so a lone last tick lost on a busy machine would leave its
/// readers up to a few ticks behind the bag's end.
fn tail(
    clock: Option<&(RawWriter, Duration)>,
    position: i64,
    mut last_clock: Instant,
    stop: &AtomicBool,
) -> Result<(), BagError> {
    let end = Instant::now() + Duration::from_millis(300);
    while Instant::now() < end && !stop.load(Ordering::Relaxed) {
        if let Some((writer, period)) = clock
            && last_clock.elapsed() >= *period
        {
            last_clock = Instant::now();
            write_clock(writer, position)?;
        }
        let left = end.saturating_duration_since(Instant::now());
        std::thread::sleep(Duration::from_millis(5).min(left));
    }
    Ok(())
}

fn write_clock(writer: &RawWriter, at_ns: i64) -> Result<(), BagError> {
    let clock = Time {
        sec: (at_ns / 1_000_000_000) as i32,
        nanosec: (at_ns % 1_000_000_000) as u32,
    };
    writer.write(RawCdr(crate::cdr::encode(&Clock { clock })), None)?;
    Ok(())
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

    #[test]
    fn topics_exclusions_and_clock_choose_what_plays() {
        let all = PlayOptions::default();
        assert!(all.plays("/a") && all.plays("/clock"));
        let only_b = PlayOptions {
            topics: vec!["/b".into()],
            ..PlayOptions::default()
        };
        assert!(only_b.plays("/b") && !only_b.plays("/a"));
        let excluded = PlayOptions {
            exclude_topics: vec!["/a".into()],
            exclude_regex: Some(Regex::new("^/base_[0-9]+/imu$").unwrap()),
            ..PlayOptions::default()
        };
        assert!(!excluded.plays("/a") && !excluded.plays("/base_3/imu"));
        assert!(excluded.plays("/base_3/odom") && excluded.plays("/ab"));
        let clock = PlayOptions {
            clock_hz: Some(40.0),
            ..PlayOptions::default()
        };
        assert!(!clock.plays("/clock") && clock.plays("/a"));
    }

    #[test]
    fn the_window_is_the_start_offset_and_the_playback_duration() {
        let s = 1_000_000_000_000;
        let o = PlayOptions {
            start_offset: Duration::from_secs(3),
            playback_duration: Some(Duration::from_millis(1500)),
            ..PlayOptions::default()
        };
        assert_eq!(
            o.window(s, s + 10_000_000_000),
            (s + 3_000_000_000, s + 4_500_000_000)
        );
        // Past the end: the end.
        assert_eq!(o.window(s, s + 4_000_000_000).1, s + 4_000_000_000);
        assert_eq!(PlayOptions::default().window(s, s + 7), (s, s + 7));
    }

    #[test]
    fn a_paused_clock_stands_still_and_resumes_where_it_stopped() {
        let t0 = Instant::now();
        let mut c = BagClock {
            rate: 2.0,
            bag: 100,
            wall: t0,
            paused: false,
        };
        let at = |ms: u64| t0 + Duration::from_millis(ms);
        assert_eq!(c.now(at(10)), 100 + 20_000_000);
        c.set_paused(true, at(10));
        assert_eq!(c.now(at(500)), 100 + 20_000_000);
        c.set_paused(false, at(500));
        assert_eq!(c.now(at(510)), 100 + 40_000_000);
        let control = PlayControl::default();
        assert!(control.toggle_pause());
        assert!(control.paused.load(Ordering::Relaxed));
        assert!(!control.toggle_pause());
    }

    #[test]
    fn remaps_apply_to_exact_topic_names() {
        let r = vec![("/a".to_string(), "/b".to_string())];
        assert_eq!(remapped("/a", &r), "/b");
        assert_eq!(remapped("/ab", &r), "/ab");
    }
}
