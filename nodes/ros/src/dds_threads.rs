//! A watch on rustdds's own threads. rustdds 0.15.1 ends its discovery
//! loop (and breaks its participant loop) on any error of its poll, and
//! Linux fails `epoll_wait` with EINTR after a process was stopped and
//! resumed (SIGSTOP/SIGCONT: job control, a debugger or `strace`
//! attaching; signal(7)), without a handler: the node is then deaf and
//! mute for good, its peers see it silent (docs/TASKS.md). A thread gone
//! is an error, so the node exits and its supervisor (systemd's
//! Restart=on-failure, `taut fleet run --restart`) starts it again.

use std::time::{Duration, Instant};

use crate::runtime::RosError;

/// How often the threads are counted.
const EVERY: Duration = Duration::from_secs(1);

/// rustdds names its threads "RustDDS Participant ...", "RustDDS
/// discovery ...".
const RUSTDDS: &str = "RustDDS";

/// The names (`comm`, 15 bytes) of this process's threads whose names
/// start with `prefix`, from /proc/self/task (empty where there is none).
fn threads(prefix: &str) -> Vec<String> {
    let Ok(tasks) = std::fs::read_dir("/proc/self/task") else {
        return Vec::new();
    };
    let mut names: Vec<String> = tasks
        .filter_map(|t| std::fs::read_to_string(t.ok()?.path().join("comm")).ok())
        .map(|n| n.trim_end().to_string())
        .filter(|n| n.starts_with(prefix))
        .collect();
    names.sort();
    names
}

pub struct DdsThreads {
    prefix: &'static str,
    /// Those running when the watch started.
    expected: Vec<String>,
    next: Instant,
}

impl DdsThreads {
    /// Takes the threads running now as the ones to keep.
    pub fn new() -> Self {
        Self::of(RUSTDDS)
    }

    fn of(prefix: &'static str) -> Self {
        Self {
            prefix,
            expected: threads(prefix),
            next: Instant::now() + EVERY,
        }
    }

    /// Once a second at most: an error naming the threads gone.
    pub fn check(&mut self) -> Result<(), RosError> {
        let now = Instant::now();
        if now < self.next || self.expected.is_empty() {
            return Ok(());
        }
        self.next = now + EVERY;
        let mut running = threads(self.prefix);
        let gone: Vec<&String> = (self.expected.iter())
            .filter(|name| match running.iter().position(|r| r == *name) {
                Some(i) => {
                    running.swap_remove(i);
                    false
                }
                None => true,
            })
            .collect();
        if gone.is_empty() {
            return Ok(());
        }
        Err(RosError::Dds(format!(
            "rustdds's thread {gone:?} ended (it ends on a poll error, EINTR after the process was \
             stopped and resumed): this node can no longer hear or be heard; exiting to be restarted"
        )))
    }
}

impl Default for DdsThreads {
    fn default() -> Self {
        Self::new()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A thread of the watched names that ends is found out at the next
    /// check; the threads that stay are not. (Names of this test's own:
    /// other tests' DDS threads come and go in this process.)
    #[test]
    fn a_watched_thread_that_ends_is_an_error() {
        // Each thread names itself as it starts: it says when it runs.
        let start = |name: &str| {
            let (ready, started) = std::sync::mpsc::channel::<()>();
            let (stop, stopped) = std::sync::mpsc::channel::<()>();
            let handle = std::thread::Builder::new()
                .name(name.into())
                .spawn(move || {
                    ready.send(()).unwrap();
                    stopped.recv().ok()
                })
                .unwrap();
            started.recv().unwrap();
            (stop, handle)
        };
        let (stop_keep, keep) = start("TautWatch keep");
        let (stop_end, end) = start("TautWatch end");
        // A thread's name shows in /proc a moment after it is set (seen
        // missing once in a suite run): wait for both, a second at most.
        for _ in 0..100 {
            if threads("TautWatch").len() == 2 {
                break;
            }
            std::thread::sleep(Duration::from_millis(10));
        }
        let mut watch = DdsThreads::of("TautWatch");
        assert_eq!(watch.expected, ["TautWatch end", "TautWatch keep"]);
        watch.next = Instant::now();
        watch.check().unwrap();
        stop_end.send(()).unwrap();
        end.join().unwrap();
        watch.next = Instant::now();
        let e = watch.check().unwrap_err().to_string();
        assert!(
            e.contains("\"TautWatch end\"") && !e.contains("keep"),
            "{e}"
        );
        stop_keep.send(()).unwrap();
        keep.join().unwrap();
    }
}
