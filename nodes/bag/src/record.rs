//! `taut bag record`: raw DDS readers into a bag. Topics are discovered from
//! the graph's writers; each is subscribed with the QoS its writers offer
//! (best effort if any writer is, so that every writer matches) and keep-all
//! history, and its bytes are written as received.

use std::collections::{BTreeMap, BTreeSet};
use std::path::Path;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use regex::Regex;
use taut_ros::raw::{DiscoveredWriter, RawParticipant, RawReader, TopicQos};
use taut_ros::type_description::{Question, TypeDescriptions};

use crate::write::{BagWriter, TopicId, TopicSpec, WriterOptions};
use crate::{BagError, BagMetadata, now_ns};

/// Which topics to record (`ros2 bag record` semantics).
#[derive(Debug, Clone, Default)]
pub struct TopicFilter {
    pub all: bool,
    pub topics: Vec<String>,
    pub include: Option<Regex>,
    pub exclude: Option<Regex>,
}

impl TopicFilter {
    pub fn matches(&self, topic: &str) -> bool {
        if self.exclude.as_ref().is_some_and(|x| x.is_match(topic)) {
            return false;
        }
        self.all
            || self.topics.iter().any(|t| t == topic)
            || self.include.as_ref().is_some_and(|r| r.is_match(topic))
    }

    pub fn is_empty(&self) -> bool {
        !self.all && self.topics.is_empty() && self.include.is_none()
    }
}

pub struct RecordOptions {
    pub filter: TopicFilter,
    pub writer: WriterOptions,
    /// How often the current chunk is closed and synced to disk.
    pub flush_every: Duration,
    /// Explicit topics (or a regex) that match no publisher after this long
    /// get a warning.
    pub warn_after: Duration,
    /// The QoS to subscribe with per topic instead of one matching every
    /// offered profile (`--qos-profile-overrides-path`).
    pub qos_overrides: BTreeMap<String, TopicQos>,
}

/// What the status line shows.
#[derive(Debug, Clone)]
pub struct RecordStatus {
    pub topics: usize,
    pub messages: u64,
    pub bytes: u64,
    pub elapsed: Duration,
    /// Messages lost since each writer was matched: gaps in its RTPS
    /// sequence numbers (what arrived before matching is not counted).
    pub lost: u64,
    pub writers: usize,
}

/// Per writer: first and last sequence number seen, samples received.
#[derive(Default)]
struct Sequences(
    BTreeMap<[u8; 16], (i64, i64, u64)>,
    BTreeMap<[u8; 16], String>,
);

impl Sequences {
    fn saw(&mut self, writer: [u8; 16], seq: i64, topic: &str) {
        self.1.entry(writer).or_insert_with(|| topic.to_string());
        let e = self.0.entry(writer).or_insert((seq, seq, 0));
        e.0 = e.0.min(seq);
        e.1 = e.1.max(seq);
        e.2 += 1;
    }

    fn lost(&self) -> u64 {
        self.0
            .values()
            .map(|(first, last, got)| ((last - first + 1) as u64).saturating_sub(*got))
            .sum()
    }

    /// Topics with losses, and how many.
    fn lost_by_topic(&self) -> BTreeMap<String, u64> {
        let mut out = BTreeMap::new();
        for (w, (first, last, got)) in &self.0 {
            let lost = ((last - first + 1) as u64).saturating_sub(*got);
            if lost > 0 {
                *out.entry(self.1[w].clone()).or_insert(0) += lost;
            }
        }
        out
    }
}

struct Subscribed {
    reader: RawReader,
    id: TopicId,
}

/// How long the recorder waits for a node to describe a type taut does
/// not know (once per type; the topic's reader holds what comes
/// meanwhile). Fast DDS sends its ros_discovery_info to a reader that
/// joins late at its next heartbeat, 3 s by default: 2 s missed it.
const DESCRIPTION_TIMEOUT: Duration = Duration::from_secs(5);

/// A reader's QoS for the writers it must match: reliable only if every
/// writer is, transient-local only if every writer is.
pub fn subscription_qos(offered: &[TopicQos]) -> TopicQos {
    TopicQos {
        reliable: offered.iter().all(|q| q.reliable),
        transient_local: offered.iter().all(|q| q.transient_local),
        depth: None,
        deadline_ns: None,
        lifespan_ns: None,
        liveliness_manual: false,
        lease_ns: None,
    }
}

/// Records until `stop` is set (SIGINT/SIGTERM), then finishes the bag.
/// `warn` gets every warning, `status` the counters about twice a second.
pub fn record(
    participant: &RawParticipant,
    out: &Path,
    opts: &RecordOptions,
    stop: &AtomicBool,
    mut warn: impl FnMut(&str),
    mut status: impl FnMut(&RecordStatus),
) -> Result<(BagMetadata, RecordStatus), BagError> {
    if opts.filter.is_empty() {
        return Err(BagError::Usage(
            "nothing to record: give topics, -a or -e REGEX".into(),
        ));
    }
    let mut writer = BagWriter::create(out, opts.writer.clone())?;
    let mut subscribed: BTreeMap<String, Subscribed> = BTreeMap::new();
    let mut definitions = Definitions {
        asked: TypeDescriptions::new(participant).map_err(|e| e.to_string()),
        warned: BTreeSet::new(),
        pending: Vec::new(),
    };
    let start = Instant::now();
    let mut warned_missing = false;
    let mut last_discovery = Instant::now() - Duration::from_secs(1);
    let mut last_question = Instant::now();
    let mut last_flush = Instant::now();
    let mut last_status = Instant::now();
    let mut sequences = Sequences::default();
    loop {
        let stopping = stop.load(Ordering::Relaxed);
        if last_discovery.elapsed() >= Duration::from_millis(100) && !stopping {
            last_discovery = Instant::now();
            let writers = participant.discovered_writers();
            subscribe_new(
                participant,
                &writers,
                opts,
                &mut writer,
                &mut subscribed,
                &mut definitions,
                &mut warn,
            )?;
            if !warned_missing && start.elapsed() >= opts.warn_after {
                warned_missing = true;
                warn_unmatched(&opts.filter, &writers, &mut warn);
            }
        }
        if !definitions.pending.is_empty()
            && (stopping || last_question.elapsed() >= Duration::from_millis(20))
        {
            last_question = Instant::now();
            definitions.poll(
                participant,
                &mut writer,
                &mut subscribed,
                stopping,
                &mut warn,
            );
        }
        let mut got = 0usize;
        for (topic, sub) in subscribed.iter_mut() {
            // Bounded per pass so one busy topic cannot starve the others.
            for _ in 0..256 {
                match sub.reader.take()? {
                    Some(sample) => {
                        let log = now_ns();
                        writer.write(
                            sub.id,
                            log,
                            sample.source_ns.unwrap_or(log),
                            &sample.data.0,
                        )?;
                        sequences.saw(sample.writer, sample.sequence, topic);
                        got += 1;
                    }
                    None => break,
                }
            }
        }
        if stopping && got == 0 {
            break;
        }
        if last_flush.elapsed() >= opts.flush_every {
            last_flush = Instant::now();
            writer.flush()?;
        }
        if last_status.elapsed() >= Duration::from_millis(500) {
            last_status = Instant::now();
            status(&RecordStatus {
                topics: subscribed.len(),
                messages: writer.message_count(),
                bytes: writer.bytes(),
                elapsed: start.elapsed(),
                lost: sequences.lost(),
                writers: sequences.0.len(),
            });
        }
        if got == 0 {
            std::thread::sleep(Duration::from_millis(1));
        }
    }
    let metadata = writer.finish()?;
    for (topic, n) in sequences.lost_by_topic() {
        warn(&format!(
            "topic {topic}: {n} messages lost (gaps in the writers' sequence numbers)"
        ));
    }
    let summary = RecordStatus {
        topics: subscribed.len(),
        messages: metadata.message_count,
        bytes: dir_size(out),
        elapsed: start.elapsed(),
        lost: sequences.lost(),
        writers: sequences.0.len(),
    };
    Ok((metadata, summary))
}

fn dir_size(dir: &Path) -> u64 {
    std::fs::read_dir(dir)
        .map(|entries| {
            entries
                .filter_map(|e| e.ok()?.metadata().ok())
                .map(|m| m.len())
                .sum()
        })
        .unwrap_or(0)
}

/// A topic of a type taut does not know, subscribed (its reader holds
/// what comes) while the writer's node is asked for the definition; it is
/// added to the bag once answered (what it held is then logged at that
/// time: a few hundred ms late at most, the publish time kept).
struct Pending {
    topic: String,
    spec: TopicSpec,
    reader: RawReader,
    question: Question,
}

/// The definitions of the recorded types: taut's own, or (a type taut does
/// not know) the writer's node's through Jazzy's type description service,
/// as `ros2 bag record` stores them; else an empty schema and a warning
/// naming the topic, once per type.
struct Definitions {
    asked: Result<TypeDescriptions, String>,
    warned: BTreeSet<String>,
    pending: Vec<Pending>,
}

impl Definitions {
    fn is_pending(&self, topic: &str) -> bool {
        self.pending.iter().any(|p| p.topic == topic)
    }

    fn no_definition(
        &mut self,
        type_name: &str,
        topic: &str,
        why: &str,
        warn: &mut impl FnMut(&str),
    ) {
        if self.warned.insert(type_name.to_string()) {
            warn(&format!(
                "type {type_name} (topic {topic}): no message definition ({why}); recorded with an empty schema"
            ));
        }
    }

    /// Moves every question on; adds the answered topics to the bag (all
    /// of them, answered or not, with `finish`).
    fn poll(
        &mut self,
        participant: &RawParticipant,
        bag: &mut BagWriter,
        subscribed: &mut BTreeMap<String, Subscribed>,
        finish: bool,
        warn: &mut impl FnMut(&str),
    ) {
        let mut k = 0;
        while k < self.pending.len() {
            let p = &mut self.pending[k];
            let answer = match &mut self.asked {
                Ok(d) => d.poll(participant, &mut p.question),
                Err(e) => Some(Err(e.clone())),
            };
            let answer = match answer {
                None if finish => Some(Err("the recording ended first".to_string())),
                a => a,
            };
            let Some(answer) = answer else {
                k += 1;
                continue;
            };
            let mut p = self.pending.swap_remove(k);
            match answer {
                Ok(text) => p.spec.definition = Some(text),
                Err(why) => self.no_definition(&p.spec.type_name, &p.topic, &why, warn),
            }
            let id = bag.add_topic(p.spec);
            subscribed.insert(
                p.topic,
                Subscribed {
                    reader: p.reader,
                    id,
                },
            );
        }
    }
}

fn subscribe_new(
    participant: &RawParticipant,
    writers: &[DiscoveredWriter],
    opts: &RecordOptions,
    bag: &mut BagWriter,
    subscribed: &mut BTreeMap<String, Subscribed>,
    definitions: &mut Definitions,
    warn: &mut impl FnMut(&str),
) -> Result<(), BagError> {
    let mut by_topic: BTreeMap<&str, Vec<&DiscoveredWriter>> = BTreeMap::new();
    for w in writers {
        by_topic.entry(w.topic.as_str()).or_default().push(w);
    }
    for (topic, ws) in by_topic {
        if subscribed.contains_key(topic)
            || definitions.is_pending(topic)
            || !opts.filter.matches(topic)
        {
            continue;
        }
        let type_name = ws[0].type_name.clone();
        if let Some(other) = ws.iter().find(|w| w.type_name != type_name) {
            warn(&format!(
                "topic {topic}: writers disagree on the type ({type_name} and {}); recording {type_name}",
                other.type_name
            ));
        }
        let offered: Vec<TopicQos> = ws.iter().map(|w| w.qos).collect();
        // Subscribed first: what comes while the definition is asked for
        // waits in the reader.
        let qos = opts
            .qos_overrides
            .get(topic)
            .copied()
            .unwrap_or_else(|| subscription_qos(&offered));
        let reader = participant.reader(topic, &type_name, &qos)?;
        let spec = TopicSpec {
            name: topic.to_string(),
            definition: taut_msgs::definition_of(&type_name),
            type_name,
            qos: offered,
            type_hash: ws[0].type_hash.clone(),
        };
        if spec.definition.is_none() {
            let question = match &definitions.asked {
                Ok(d) => d.ask(
                    ws[0].guid,
                    &spec.type_name,
                    &spec.type_hash,
                    DESCRIPTION_TIMEOUT,
                ),
                Err(why) => {
                    let why = why.clone();
                    definitions.no_definition(&spec.type_name, topic, &why, warn);
                    let id = bag.add_topic(spec);
                    subscribed.insert(topic.to_string(), Subscribed { reader, id });
                    continue;
                }
            };
            definitions.pending.push(Pending {
                topic: topic.to_string(),
                spec,
                reader,
                question,
            });
            continue;
        }
        let id = bag.add_topic(spec);
        subscribed.insert(topic.to_string(), Subscribed { reader, id });
    }
    Ok(())
}

fn warn_unmatched(filter: &TopicFilter, writers: &[DiscoveredWriter], warn: &mut impl FnMut(&str)) {
    let seen: BTreeSet<&str> = writers.iter().map(|w| w.topic.as_str()).collect();
    for t in &filter.topics {
        if !seen.contains(t.as_str()) {
            warn(&format!(
                "topic {t}: no publisher found; it is recorded once one appears"
            ));
        }
    }
    if let Some(r) = &filter.include
        && !seen.iter().any(|t| r.is_match(t))
    {
        warn(&format!(
            "-e {}: matches no published topic yet",
            r.as_str()
        ));
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn filters_follow_ros2_bag_record() {
        let f = TopicFilter {
            all: false,
            topics: vec!["/a".into()],
            include: Some(Regex::new("^/base_[0-9]+/").unwrap()),
            exclude: Some(Regex::new("diagnostics").unwrap()),
        };
        assert!(f.matches("/a"));
        assert!(f.matches("/base_2/joint_states"));
        assert!(!f.matches("/base_2/diagnostics"));
        assert!(!f.matches("/b"));
        assert!(TopicFilter::default().is_empty());
    }

    #[test]
    fn sequence_gaps_count_as_lost() {
        let mut s = Sequences::default();
        for seq in [5, 6, 8, 9] {
            s.saw([1; 16], seq, "/a");
        }
        s.saw([2; 16], 1, "/b");
        assert_eq!(s.lost(), 1);
        assert_eq!(s.lost_by_topic(), BTreeMap::from([("/a".to_string(), 1)]));
    }

    #[test]
    fn the_reader_matches_every_writer() {
        let reliable = TopicQos::default();
        let best = TopicQos {
            reliable: false,
            ..TopicQos::default()
        };
        assert!(subscription_qos(&[reliable, reliable]).reliable);
        assert!(!subscription_qos(&[reliable, best]).reliable);
        assert_eq!(subscription_qos(&[reliable]).depth, None);
    }
}
