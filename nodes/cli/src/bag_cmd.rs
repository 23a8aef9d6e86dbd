//! `taut bag ...`: record, play, info, reindex, import-csv (flags as
//! `ros2 bag` names them).

use std::io::{IsTerminal, Write};
use std::path::PathBuf;
use std::time::{Duration, Instant};

use clap::Subcommand;
use regex::Regex;
use std::sync::atomic::Ordering;

use taut_bag::play::{PlayControl, PlayOptions, PlayProgress};
use taut_bag::read::BagSummary;
use taut_bag::record::{RecordOptions, RecordStatus, TopicFilter};
use taut_bag::write::StoragePreset;
use taut_bag::{Bag, BagError, Compression, WriterOptions};
use taut_ros::player::{PLAYER_NODE, PlayerRequest, PlayerServices};
use taut_ros::raw::{RawParticipant, TopicQos};

use crate::Failure;

#[derive(Subcommand)]
pub enum BagCommand {
    /// Record topics from DDS into a rosbag2 (mcap) bag; Ctrl-C finishes it.
    Record {
        /// Topics to record.
        topics: Vec<String>,
        /// Record every topic.
        #[arg(short = 'a', long = "all")]
        all: bool,
        /// Record topics matching this regular expression.
        #[arg(short = 'e', long = "regex")]
        regex: Option<String>,
        /// Leave out topics matching this regular expression.
        #[arg(short = 'x', long = "exclude-regex")]
        exclude: Option<String>,
        /// Output directory (the bag), which must not exist.
        #[arg(short = 'o', long = "output")]
        output: PathBuf,
        #[arg(long, default_value = "zstd")]
        compression: Compression,
        /// Split into a new file past this many bytes.
        #[arg(long = "max-bag-size")]
        max_bag_size: Option<u64>,
        /// Split into a new file past this many seconds.
        #[arg(long = "max-bag-duration")]
        max_bag_duration: Option<f64>,
        /// Seconds between chunk flushes (what a kill -9 can lose at most).
        #[arg(long = "flush-interval", default_value_t = 1.0)]
        flush_interval: f64,
        /// Storage plugin: taut writes mcap.
        #[arg(short = 's', long = "storage", default_value = "mcap")]
        storage: String,
        /// zstd_fast (zstd level 1, 768 KiB chunks) or zstd_small (level
        /// 19, 4 MiB chunks); overrides --compression.
        #[arg(long = "storage-preset-profile")]
        storage_preset_profile: Option<StoragePreset>,
        /// A YAML file of QoS profiles per topic to subscribe with (as
        /// `ros2 bag record` reads it).
        #[arg(long = "qos-profile-overrides-path")]
        qos_profile_overrides_path: Option<PathBuf>,
    },
    /// Publish a bag's messages with the recorded QoS and timing.
    Play {
        bag: PathBuf,
        #[arg(short = 'r', long, default_value_t = 1.0)]
        rate: f64,
        /// Only these topics.
        #[arg(long, num_args = 1..)]
        topics: Vec<String>,
        /// FROM:=TO topic remaps.
        #[arg(short = 'm', long, num_args = 1..)]
        remap: Vec<String>,
        /// Start this many seconds into the bag.
        #[arg(long = "start-offset", default_value_t = 0.0)]
        start_offset: f64,
        /// Play again from the start at the end, until Ctrl-C.
        #[arg(short = 'l', long = "loop")]
        looping: bool,
        /// Publish /clock at HZ (40 if no value is given).
        #[arg(long, num_args = 0..=1, default_missing_value = "40")]
        clock: Option<f64>,
        /// Seconds to wait before playing (subscribers' discovery).
        #[arg(short = 'd', long, default_value_t = 0.0)]
        delay: f64,
        /// Play only this many seconds of the bag (from the start offset).
        #[arg(long = "playback-duration")]
        playback_duration: Option<f64>,
        /// Leave out these topics.
        #[arg(long = "exclude-topics", num_args = 1..)]
        exclude_topics: Vec<String>,
        /// Leave out topics matching this regular expression.
        #[arg(long = "exclude-regex")]
        exclude_regex: Option<String>,
        /// Start paused: space on the terminal, or the
        /// /rosbag2_player/{resume,toggle_paused} services, start it.
        #[arg(long = "start-paused")]
        start_paused: bool,
        /// A YAML file of QoS profiles per topic to offer instead of the
        /// recorded ones (as `ros2 bag play` reads it).
        #[arg(long = "qos-profile-overrides-path")]
        qos_profile_overrides_path: Option<PathBuf>,
    },
    /// Duration, start and end, and per topic its type, count and QoS.
    Info {
        bag: PathBuf,
        #[arg(long)]
        json: bool,
    },
    /// Rebuild a bag whose recording was killed: summary and metadata.yaml.
    Reindex { bag: PathBuf },
    /// Turn a CSV time-series log into a bag, as a mapping YAML says.
    ImportCsv {
        #[arg(long)]
        mapping: PathBuf,
        csv: PathBuf,
        output: PathBuf,
        #[arg(long, default_value = "zstd")]
        compression: Compression,
    },
}

fn failure(e: BagError) -> Failure {
    match e {
        BagError::Mcap(_) | BagError::Ros(taut_ros::RosError::Dds(_)) => {
            Failure::Compute(e.to_string())
        }
        _ => Failure::Input(e.to_string()),
    }
}

fn participant() -> Result<RawParticipant, Failure> {
    let (_, config) =
        taut_ros::configure(&[], "taut_bag", "/").map_err(|e| Failure::Input(e.to_string()))?;
    RawParticipant::new(config.domain_id, config.networks)
        .map_err(|e| Failure::Compute(e.to_string()))
}

fn regex(flag: &str, r: Option<String>) -> Result<Option<Regex>, Failure> {
    r.map(|r| Regex::new(&r).map_err(|e| Failure::Input(format!("{flag} `{r}`: {e}"))))
        .transpose()
}

fn seconds(flag: &str, s: f64) -> Result<Duration, Failure> {
    Duration::try_from_secs_f64(s)
        .map_err(|_| Failure::Input(format!("{flag} {s}: expected seconds >= 0")))
}

/// Carries out a request to the player's services; whether it is paused
/// after.
fn answer(request: PlayerRequest, control: &PlayControl) -> bool {
    match request {
        PlayerRequest::Pause => control.paused.store(true, Ordering::Relaxed),
        PlayerRequest::Resume => control.paused.store(false, Ordering::Relaxed),
        PlayerRequest::TogglePaused => {
            control.toggle_pause();
        }
        PlayerRequest::IsPaused => {}
    }
    control.paused.load(Ordering::Relaxed)
}

/// A `--qos-profile-overrides-path` file (none: no overrides).
fn qos_overrides(
    path: Option<&std::path::Path>,
) -> Result<std::collections::BTreeMap<String, TopicQos>, Failure> {
    let Some(p) = path else {
        return Ok(Default::default());
    };
    let text =
        std::fs::read_to_string(p).map_err(|e| Failure::Input(format!("{}: {e}", p.display())))?;
    taut_bag::metadata::parse_qos_overrides(&text, &p.display().to_string()).map_err(failure)
}

pub fn mib(bytes: u64) -> String {
    format!("{:.1} MiB", bytes as f64 / (1024.0 * 1024.0))
}

pub fn run(cmd: BagCommand) -> Result<(), Failure> {
    match cmd {
        BagCommand::Record {
            topics,
            all,
            regex: include,
            exclude,
            output,
            compression,
            max_bag_size,
            max_bag_duration,
            flush_interval,
            storage,
            storage_preset_profile,
            qos_profile_overrides_path,
        } => {
            if storage != "mcap" {
                return Err(Failure::Input(format!(
                    "-s {storage}: taut records only mcap storage"
                )));
            }
            let qos_overrides = qos_overrides(qos_profile_overrides_path.as_deref())?;
            let writer = WriterOptions {
                compression,
                max_bag_size,
                max_bag_duration_ns: max_bag_duration
                    .map(|s| seconds("--max-bag-duration", s).map(|d| d.as_nanos() as i64))
                    .transpose()?,
                ..WriterOptions::default()
            };
            let opts = RecordOptions {
                filter: TopicFilter {
                    all,
                    topics,
                    include: regex("-e", include)?,
                    exclude: regex("-x", exclude)?,
                },
                writer: match storage_preset_profile {
                    Some(p) => writer.with_preset(p),
                    None => writer,
                },
                flush_every: seconds("--flush-interval", flush_interval)?,
                warn_after: Duration::from_secs(3),
                qos_overrides,
            };
            let stop = taut_ros::shutdown_flag().map_err(|e| Failure::Compute(e.to_string()))?;
            let dds = participant()?;
            let tty = std::io::stderr().is_terminal();
            let mut last_line = Instant::now();
            let (meta, done) = taut_bag::record::record(
                &dds,
                &output,
                &opts,
                &stop,
                |w| eprintln!("warning: {w}"),
                |s: &RecordStatus| {
                    let line = format!(
                        "recording {}: {} topics, {} messages, {}, {} lost, {:.1} s",
                        output.display(),
                        s.topics,
                        s.messages,
                        mib(s.bytes),
                        s.lost,
                        s.elapsed.as_secs_f64()
                    );
                    if tty {
                        eprint!("\r{line}   ");
                        let _ = std::io::stderr().flush();
                    } else if last_line.elapsed() >= Duration::from_secs(5) {
                        last_line = Instant::now();
                        eprintln!("{line}");
                    }
                },
            )
            .map_err(failure)?;
            if tty {
                eprintln!();
            }
            eprintln!(
                "recorded {} messages on {} topics into {} ({} lost)",
                meta.message_count,
                meta.topics.len(),
                output.display(),
                done.lost
            );
            // One JSON line on stdout for scripts (taut fleet run --record).
            println!(
                "{}",
                serde_json::json!({
                    "bag": output.display().to_string(),
                    "messages": meta.message_count,
                    "topics": meta.topics.len(),
                    "bytes": done.bytes,
                    "writers": done.writers,
                    "lost": done.lost,
                    "seconds": done.elapsed.as_secs_f64(),
                    "cpu_seconds": cpu_seconds(),
                })
            );
            Ok(())
        }
        BagCommand::Play {
            bag,
            rate,
            topics,
            remap,
            start_offset,
            looping,
            clock,
            delay,
            playback_duration,
            exclude_topics,
            exclude_regex,
            start_paused,
            qos_profile_overrides_path,
        } => {
            let remaps = remap
                .iter()
                .map(|r| {
                    r.split_once(":=")
                        .map(|(a, b)| (a.to_string(), b.to_string()))
                        .ok_or_else(|| Failure::Input(format!("--remap `{r}`: expected FROM:=TO")))
                })
                .collect::<Result<Vec<_>, _>>()?;
            let qos_overrides = qos_overrides(qos_profile_overrides_path.as_deref())?;
            let opts = PlayOptions {
                rate,
                topics,
                exclude_topics,
                exclude_regex: regex("--exclude-regex", exclude_regex)?,
                remaps,
                start_offset: seconds("--start-offset", start_offset)?,
                playback_duration: playback_duration
                    .map(|d| seconds("--playback-duration", d))
                    .transpose()?,
                looping,
                clock_hz: clock,
                delay: seconds("--delay", delay)?,
                qos_overrides,
            };
            let opened = Bag::open(&bag).map_err(failure)?;
            let summary = opened.summary().map_err(failure)?;
            for t in opts.topics.iter().chain(opts.qos_overrides.keys()) {
                if !summary.topics.iter().any(|k| k.name == *t) {
                    eprintln!("warning: {t}: the bag has no such topic");
                }
            }
            let stop = taut_ros::shutdown_flag().map_err(|e| Failure::Compute(e.to_string()))?;
            let control = std::sync::Arc::new(PlayControl::default());
            control.paused.store(start_paused, Ordering::Relaxed);
            {
                // Ctrl-C sets the process's flag; the player watches its own.
                let control = control.clone();
                std::thread::spawn(move || {
                    while !stop.load(Ordering::Relaxed) {
                        std::thread::sleep(Duration::from_millis(10));
                    }
                    control.stop.store(true, Ordering::Relaxed);
                });
            }
            let dds = participant()?;
            let tty = std::io::stderr().is_terminal();
            let _keys = crate::player_keys::space_toggles_pause(control.clone());
            let services =
                PlayerServices::new(&dds).map_err(|e| Failure::Compute(e.to_string()))?;
            if start_paused {
                eprintln!(
                    "paused: press space, or call {PLAYER_NODE}/resume (rosbag2_interfaces/srv/Resume)"
                );
            }
            let start = summary.start_ns + opts.start_offset.as_nanos() as i64;
            let n = taut_bag::play::play(&dds, &opened, &opts, &control, |p: &PlayProgress| {
                // Between messages, at least every 100 ms: what the
                // services were asked.
                services.serve(|r| answer(r, &control));
                if tty {
                    let filled = (p.fraction * 30.0).round().clamp(0.0, 30.0) as usize;
                    eprint!(
                        "\r [{}] bag time {:.3} s [{}{}] {:3.0}%  {} messages",
                        if p.paused { " PAUSED" } else { "RUNNING" },
                        (p.bag_time_ns - start) as f64 * 1e-9,
                        "#".repeat(filled),
                        "-".repeat(30 - filled),
                        p.fraction * 100.0,
                        p.published
                    );
                    let _ = std::io::stderr().flush();
                }
            })
            .map_err(failure)?;
            if tty {
                eprintln!();
            }
            eprintln!("played {n} messages from {}", bag.display());
            Ok(())
        }
        BagCommand::Info { bag, json } => {
            let opened = Bag::open(&bag).map_err(failure)?;
            let summary = opened.summary().map_err(failure)?;
            if json {
                println!("{}", info_json(&summary));
            } else {
                print!("{}", info_text(&summary));
            }
            Ok(())
        }
        BagCommand::Reindex { bag } => {
            let (meta, reports) =
                taut_bag::reindex::reindex(&bag, WriterOptions::default()).map_err(failure)?;
            for r in &reports {
                match &r.damage {
                    Some((offset, why)) => eprintln!(
                        "{}: {} messages kept; cut at offset {offset}: {why}",
                        r.path.display(),
                        r.messages
                    ),
                    None => eprintln!("{}: {} messages, intact", r.path.display(), r.messages),
                }
            }
            eprintln!(
                "reindexed {}: {} messages on {} topics",
                bag.display(),
                meta.message_count,
                meta.topics.len()
            );
            Ok(())
        }
        BagCommand::ImportCsv {
            mapping,
            csv,
            output,
            compression,
        } => {
            let read = |p: &PathBuf| {
                std::fs::read_to_string(p)
                    .map_err(|e| Failure::Input(format!("{}: {e}", p.display())))
            };
            let map =
                taut_bag::import::parse_mapping(&read(&mapping)?, &mapping.display().to_string())
                    .map_err(failure)?;
            let meta = taut_bag::import::import_csv(
                &map,
                &read(&csv)?,
                &csv.display().to_string(),
                &output,
                WriterOptions {
                    compression,
                    ..WriterOptions::default()
                },
            )
            .map_err(failure)?;
            eprintln!(
                "imported {} messages on {} topics into {}",
                meta.message_count,
                meta.topics.len(),
                output.display()
            );
            Ok(())
        }
    }
}

/// User + system CPU time of this process (Linux /proc; None elsewhere).
fn cpu_seconds() -> Option<f64> {
    let stat = std::fs::read_to_string("/proc/self/stat").ok()?;
    // Fields after the command name (which may hold spaces) in parentheses.
    let rest = &stat[stat.rfind(')')? + 2..];
    let fields: Vec<&str> = rest.split_whitespace().collect();
    let ticks: f64 = fields.get(11)?.parse::<f64>().ok()? + fields.get(12)?.parse::<f64>().ok()?;
    // USER_HZ is 100 on every Linux ABI taut runs on (x86-64, aarch64).
    Some(ticks / 100.0)
}

/// "2026-12-12 14:05:33.123456789 UTC" from ns since the epoch.
fn utc(ns: i64) -> String {
    let secs = ns.div_euclid(1_000_000_000);
    let nanos = ns.rem_euclid(1_000_000_000);
    let (days, rem) = (secs.div_euclid(86_400), secs.rem_euclid(86_400));
    // Civil date from days since 1970-01-01 (H. Hinnant's algorithm).
    let z = days + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z.rem_euclid(146_097);
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let day = doy - (153 * mp + 2) / 5 + 1;
    let month = if mp < 10 { mp + 3 } else { mp - 9 };
    let year = yoe + era * 400 + i64::from(month <= 2);
    format!(
        "{year:04}-{month:02}-{day:02} {:02}:{:02}:{:02}.{nanos:09} UTC",
        rem / 3600,
        rem % 3600 / 60,
        rem % 60
    )
}

fn qos_text(q: &TopicQos) -> String {
    format!(
        "{}, {}, {}",
        if q.reliable {
            "reliable"
        } else {
            "best_effort"
        },
        if q.transient_local {
            "transient_local"
        } else {
            "volatile"
        },
        q.depth
            .map_or("keep_all".to_string(), |d| format!("keep_last {d}"))
    )
}

fn info_text(s: &BagSummary) -> String {
    let mut out = String::new();
    let width = s.topics.iter().map(|t| t.name.len()).max().unwrap_or(0);
    out.push_str(&format!("Files:             {}\n", s.files.join(", ")));
    out.push_str(&format!("Bag size:          {}\n", mib(s.size_bytes)));
    out.push_str("Storage id:        mcap\n");
    out.push_str(&format!(
        "Duration:          {:.9}s\n",
        s.duration_ns as f64 * 1e-9
    ));
    out.push_str(&format!(
        "Start:             {} ({})\n",
        utc(s.start_ns),
        s.start_ns
    ));
    out.push_str(&format!(
        "End:               {} ({})\n",
        utc(s.start_ns + s.duration_ns),
        s.start_ns + s.duration_ns
    ));
    out.push_str(&format!("Messages:          {}\n", s.message_count));
    out.push_str(&format!(
        "Topic information: {}\n",
        if s.topics.is_empty() { "none" } else { "" }
    ));
    for t in &s.topics {
        let qos: Vec<String> = t.qos.iter().map(qos_text).collect();
        out.push_str(&format!(
            "  Topic: {:width$} | Type: {} | Count: {} | Serialization Format: {} | QoS: {}\n",
            t.name,
            t.type_name,
            t.message_count,
            t.serialization_format,
            if qos.is_empty() {
                "-".to_string()
            } else {
                qos.join("; ")
            }
        ));
    }
    out
}

fn info_json(s: &BagSummary) -> String {
    let topics: Vec<serde_json::Value> = s
        .topics
        .iter()
        .map(|t| {
            serde_json::json!({
                "name": t.name,
                "type": t.type_name,
                "count": t.message_count,
                "serialization_format": t.serialization_format,
                "type_hash": t.type_hash,
                "qos": t.qos.iter().map(|q| serde_json::json!({
                    "reliability": if q.reliable { "reliable" } else { "best_effort" },
                    "durability": if q.transient_local { "transient_local" } else { "volatile" },
                    "history": if q.depth.is_some() { "keep_last" } else { "keep_all" },
                    "depth": q.depth.unwrap_or(0),
                })).collect::<Vec<_>>(),
            })
        })
        .collect();
    serde_json::json!({
        "files": s.files,
        "size_bytes": s.size_bytes,
        "storage_identifier": "mcap",
        "duration_s": s.duration_ns as f64 * 1e-9,
        "start_ns": s.start_ns,
        "end_ns": s.start_ns + s.duration_ns,
        "start": utc(s.start_ns),
        "end": utc(s.start_ns + s.duration_ns),
        "message_count": s.message_count,
        "topics": topics,
    })
    .to_string()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn utc_dates_match_the_calendar() {
        assert_eq!(utc(0), "1970-01-01 00:00:00.000000000 UTC");
        // date -u -d @1796997933 -> Fri Dec 11 14:05:33 UTC 2026
        assert_eq!(
            utc(1_796_997_933_000_000_001),
            "2026-12-11 14:05:33.000000001 UTC"
        );
        assert_eq!(
            utc(951_782_400_000_000_000),
            "2000-02-29 00:00:00.000000000 UTC"
        );
    }
}
