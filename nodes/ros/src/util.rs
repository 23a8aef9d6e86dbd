//! Small helpers shared by the node crates.

use taut_msgs::{DiagnosticArray, DiagnosticStatus, Header, KeyValue};

/// Sleeps until `deadline` (coarse sleep, then a short spin for the last
/// 200 us: thread::sleep alone overshoots by ~60-100 us on Linux).
pub fn sleep_until(deadline: std::time::Instant) {
    loop {
        let now = std::time::Instant::now();
        if now >= deadline {
            return;
        }
        let left = deadline - now;
        if left > std::time::Duration::from_micros(200) {
            std::thread::sleep(left - std::time::Duration::from_micros(200));
        } else {
            std::hint::spin_loop();
        }
    }
}

/// A node loop's pacing: `sleep()` waits for the next multiple of the
/// period; a loop that fell behind starts again from now instead of
/// catching up in a burst.
pub struct Rate {
    period: std::time::Duration,
    next: std::time::Instant,
}

impl Rate {
    pub fn new(period: std::time::Duration) -> Self {
        Self {
            period,
            next: std::time::Instant::now(),
        }
    }

    pub fn sleep(&mut self) {
        let now = std::time::Instant::now();
        self.next += self.period;
        if self.next < now {
            self.next = now;
        }
        sleep_until(self.next);
    }
}

/// A simulator's pacing: the loop's count of periods stays locked to the
/// wall clock. A loop that fell behind (starved of CPU) does its missed
/// periods back to back instead of dropping them, as hardware never runs
/// slow; only a lag beyond `max_lag` is given up (counted in `resyncs`).
pub struct RealTime {
    period: std::time::Duration,
    max_lag: std::time::Duration,
    next: std::time::Instant,
    /// The longest the loop ran behind the wall clock.
    pub lag_max: std::time::Duration,
    /// How often the lag passed `max_lag` and time was given up.
    pub resyncs: u64,
}

impl RealTime {
    pub fn new(period: std::time::Duration, max_lag: std::time::Duration) -> Self {
        Self {
            period,
            max_lag,
            next: std::time::Instant::now(),
            lag_max: std::time::Duration::ZERO,
            resyncs: 0,
        }
    }

    /// Waits for the next period, or returns at once while behind.
    pub fn sleep(&mut self) {
        self.next += self.period;
        let now = std::time::Instant::now();
        if self.next >= now {
            sleep_until(self.next);
            return;
        }
        let lag = now - self.next;
        self.lag_max = self.lag_max.max(lag);
        if lag > self.max_lag {
            self.next = now;
            self.resyncs += 1;
        }
    }
}

/// A one-status diagnostic array.
pub fn diagnostic(
    node: &str,
    level: u8,
    message: &str,
    values: &[(&str, String)],
) -> DiagnosticArray {
    DiagnosticArray {
        header: Header::new(crate::now(), ""),
        status: vec![DiagnosticStatus {
            level,
            name: node.to_string(),
            message: message.to_string(),
            hardware_id: node.to_string(),
            values: values
                .iter()
                .map(|(k, v)| KeyValue {
                    key: k.to_string(),
                    value: v.clone(),
                })
                .collect(),
        }],
    }
}

/// Running statistics of one signal.
#[derive(Debug, Clone, Copy, Default)]
pub struct Stats {
    pub count: u64,
    pub sum: f64,
    pub max: f64,
}

impl Stats {
    pub fn add(&mut self, v: f64) {
        self.count += 1;
        self.sum += v;
        self.max = self.max.max(v);
    }

    pub fn mean(&self) -> f64 {
        if self.count == 0 {
            0.0
        } else {
            self.sum / self.count as f64
        }
    }
}

/// A writer's word on a latched flag topic (`/emergency_stop`): the level
/// goes out when it changes, and again at the next call after a publish
/// that failed, so that the topic never says other than the core means. A
/// writer that never raised the flag says nothing.
#[derive(Debug, Default)]
pub struct LatchedFlag {
    /// The level last published successfully.
    sent: bool,
}

impl LatchedFlag {
    /// Publishes `level` through `publish` unless it is already what this
    /// writer last said; the publish's error, if it failed.
    pub fn update<E>(
        &mut self,
        level: bool,
        publish: impl FnOnce(bool) -> Result<(), E>,
    ) -> Result<(), E> {
        if level != self.sent {
            publish(level)?;
            self.sent = level;
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_latched_flag_publishes_changes_and_retries_a_failed_one() {
        let mut flag = LatchedFlag::default();
        let sent = std::cell::RefCell::new(Vec::new());
        let ok = |v: bool| -> Result<(), &str> {
            sent.borrow_mut().push(v);
            Ok(())
        };
        // Lowered from the start: nothing to say.
        assert_eq!(flag.update(false, ok), Ok(()));
        assert!(sent.borrow().is_empty());
        // The raise fails once: it goes out at the next call, once.
        assert_eq!(flag.update(true, |_| Err("no writer")), Err("no writer"));
        assert_eq!(flag.update(true, ok), Ok(()));
        assert_eq!(flag.update(true, ok), Ok(()));
        assert_eq!(flag.update(false, ok), Ok(()));
        assert_eq!(*sent.borrow(), [true, false]);
    }
}
