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

/// The names (`comm`, 15 bytes) of this process's threads that rustdds
/// started, from /proc/self/task (empty where there is no /proc).
fn dds_threads() -> Vec<String> {
    let Ok(tasks) = std::fs::read_dir("/proc/self/task") else {
        return Vec::new();
    };
    let mut names: Vec<String> = tasks
        .filter_map(|t| std::fs::read_to_string(t.ok()?.path().join("comm")).ok())
        .map(|n| n.trim_end().to_string())
        .filter(|n| n.starts_with("RustDDS"))
        .collect();
    names.sort();
    names
}

pub struct DdsThreads {
    /// Those running when the watch started.
    expected: Vec<String>,
    next: Instant,
}

impl DdsThreads {
    /// Takes the threads running now as the ones to keep.
    pub fn new() -> Self {
        Self {
            expected: dds_threads(),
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
        let mut running = dds_threads();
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

    /// A thread named as rustdds's that ends is found out at the next
    /// check; the threads that stay are not.
    #[test]
    fn a_dds_thread_that_ends_is_an_error() {
        let (stop, stopped) = std::sync::mpsc::channel::<()>();
        let keep = std::thread::Builder::new()
            .name("RustDDS keep".into())
            .spawn(move || stopped.recv().ok())
            .unwrap();
        let (go, gone) = std::sync::mpsc::channel::<()>();
        let end = std::thread::Builder::new()
            .name("RustDDS end".into())
            .spawn(move || gone.recv().ok())
            .unwrap();
        let mut watch = DdsThreads::new();
        assert!(
            watch.expected.iter().any(|n| n == "RustDDS end"),
            "{:?}",
            watch.expected
        );
        watch.next = Instant::now();
        watch.check().unwrap();
        go.send(()).unwrap();
        end.join().unwrap();
        watch.next = Instant::now();
        let e = watch.check().unwrap_err().to_string();
        assert!(e.contains("\"RustDDS end\"") && !e.contains("keep"), "{e}");
        stop.send(()).unwrap();
        keep.join().unwrap();
    }
}
