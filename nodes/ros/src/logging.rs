//! One logging facade for every node: the `log` crate's macros, written as
//! ROS 2's console does to stderr (`[INFO] [stamp] [base_1.base]: text`)
//! and as rcl_interfaces/msg/Log to /rosout once the node is up. The level
//! comes from `--ros-args --log-level LEVEL` (or `NAME:=LEVEL` for this
//! node's logger), default info. Only taut's own records go out; those of
//! the DDS stack (RustDDS, ros2-client) reach stderr only at debug level
//! (their errors at shutdown, entities dropped after the participant, are
//! noise), and never /rosout (a record logged while publishing must not
//! publish).

use std::io::Write;
use std::sync::{Mutex, OnceLock};

use log::{Level, LevelFilter, Log, Metadata, Record};
use taut_msgs::Time;

use crate::Publisher;

/// The level of `--log-level TEXT` for logger `name`: `LEVEL` or
/// `NAME:=LEVEL`; None when the assignment is for another logger.
pub fn parse_level(text: &str, name: &str) -> Result<Option<LevelFilter>, String> {
    let (logger, level) = match text.split_once(":=") {
        Some((l, v)) => (Some(l), v),
        None => (None, text),
    };
    let filter = match level.to_ascii_lowercase().as_str() {
        "debug" => LevelFilter::Debug,
        "info" | "unset" => LevelFilter::Info,
        "warn" | "warning" => LevelFilter::Warn,
        "error" => LevelFilter::Error,
        // taut logs nothing fatal: a node that cannot go on returns an error.
        "fatal" => LevelFilter::Off,
        _ => {
            return Err(format!(
                "--log-level {text}: `{level}` is not a level (debug, info, warn, error, fatal)"
            ));
        }
    };
    Ok(match logger {
        Some(l) if l != name => None,
        _ => Some(filter),
    })
}

/// ROS 2's logger name of node `/ns/name`: "ns.name".
pub fn logger_name(fqn: &str) -> String {
    fqn.trim_start_matches('/').replace('/', ".")
}

/// rcl_interfaces/msg/Log's level of a record.
pub fn ros_level(l: Level) -> u8 {
    match l {
        Level::Error => taut_msgs::Log::ERROR,
        Level::Warn => taut_msgs::Log::WARN,
        Level::Info => taut_msgs::Log::INFO,
        Level::Debug | Level::Trace => taut_msgs::Log::DEBUG,
    }
}

fn label(l: Level) -> &'static str {
    match l {
        Level::Error => "ERROR",
        Level::Warn => "WARN",
        Level::Info => "INFO",
        Level::Debug | Level::Trace => "DEBUG",
    }
}

/// A node's clock for the stamps: wall or simulated time [s].
pub type Clock = Box<dyn Fn() -> f64 + Send + Sync>;

struct Sink {
    name: String,
    rosout: Option<Publisher<taut_msgs::Log>>,
    clock: Clock,
}

struct NodeLogger {
    sink: Mutex<Option<Sink>>,
}

static LOGGER: OnceLock<NodeLogger> = OnceLock::new();

fn ours(target: &str) -> bool {
    target.starts_with("taut")
}

impl Log for NodeLogger {
    /// taut's records at the node's level (`log::max_level`); the DDS
    /// stack's warnings and errors only at debug.
    fn enabled(&self, m: &Metadata) -> bool {
        let filter = log::max_level();
        if ours(m.target()) {
            m.level() <= filter
        } else {
            filter >= LevelFilter::Debug && m.level() <= Level::Warn
        }
    }

    fn log(&self, r: &Record) {
        if !self.enabled(r.metadata()) {
            return;
        }
        let Ok(sink) = self.sink.lock() else { return };
        let Some(sink) = sink.as_ref() else { return };
        let t = (sink.clock)();
        let text = r.args().to_string();
        let _ = writeln!(
            std::io::stderr().lock(),
            "[{}] [{t:.9}] [{}]: {text}",
            label(r.level()),
            sink.name
        );
        if let (true, Some(p)) = (ours(r.target()), &sink.rosout) {
            let _ = p.publish(taut_msgs::Log {
                stamp: Time::from_seconds(t),
                level: ros_level(r.level()),
                name: sink.name.clone(),
                msg: text,
                file: r.file().unwrap_or("").to_string(),
                function: r.module_path().unwrap_or("").to_string(),
                line: r.line().unwrap_or(0),
            });
        }
    }

    fn flush(&self) {
        let _ = std::io::stderr().flush();
    }
}

/// Logs node `fqn`'s records at `level` to stderr from now on (the last
/// node set up in a process owns the logger).
pub fn init(fqn: &str, level: LevelFilter, clock: Clock) {
    let logger = LOGGER.get_or_init(|| NodeLogger {
        sink: Mutex::new(None),
    });
    // Fails only if another logger is installed: then that one logs.
    let _ = log::set_logger(logger);
    log::set_max_level(level);
    if let Ok(mut s) = logger.sink.lock() {
        *s = Some(Sink {
            name: logger_name(fqn),
            rosout: None,
            clock,
        });
    }
}

/// Sends the records to /rosout too, through `rosout`; `clock` stamps them.
pub fn attach(rosout: Publisher<taut_msgs::Log>, clock: Clock) {
    if let Some(logger) = LOGGER.get()
        && let Ok(mut s) = logger.sink.lock()
        && let Some(sink) = s.as_mut()
    {
        sink.rosout = Some(rosout);
        sink.clock = clock;
    }
}

/// What goes on /diagnostics as log lines too (warnings and errors; OK
/// ones at debug): in /rosout and on the console. Events only: the
/// once-a-second status (`taut/<node>/<component>`, not `events` or
/// `transport`) says a state again and again, the aggregator's to show.
pub fn diagnostics(d: &taut_msgs::DiagnosticArray) {
    use taut_msgs::DiagnosticStatus as S;
    let event = |s: &S| s.name.ends_with("/events") || s.name.ends_with("/transport");
    for s in d.status.iter().filter(|s| event(s)) {
        let level = match s.level {
            S::OK => Level::Debug,
            S::WARN => Level::Warn,
            _ => Level::Error,
        };
        if s.values.is_empty() {
            log::log!(level, "{}", s.message);
        } else {
            let values: Vec<String> = s
                .values
                .iter()
                .map(|v| format!("{}={}", v.key, v.value))
                .collect();
            log::log!(level, "{} ({})", s.message, values.join(", "));
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn log_levels_as_ros_2_spells_them() {
        assert_eq!(
            parse_level("DEBUG", "base_1.base"),
            Ok(Some(LevelFilter::Debug))
        );
        assert_eq!(parse_level("warn", "x"), Ok(Some(LevelFilter::Warn)));
        assert_eq!(
            parse_level("base_1.base:=error", "base_1.base"),
            Ok(Some(LevelFilter::Error))
        );
        assert_eq!(parse_level("master:=debug", "base_1.base"), Ok(None));
        let e = parse_level("loud", "x").unwrap_err();
        assert!(e.contains("`loud`"), "{e}");
        assert_eq!(logger_name("/base_1/base"), "base_1.base");
        assert_eq!(logger_name("/master"), "master");
        assert_eq!(ros_level(Level::Warn), 30);
    }
}
