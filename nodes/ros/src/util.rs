//! Small helpers shared by the node crates.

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
    /// The current period's start (None: the loop has not slept yet, its
    /// first period starts when it runs).
    next: Option<std::time::Instant>,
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
            next: None,
            lag_max: std::time::Duration::ZERO,
            resyncs: 0,
        }
    }

    /// How far the current period's start is behind the wall clock: the
    /// time a period done late stands for is its schedule's, and a
    /// simulator stamps what it simulates then (a burst of steps stamped
    /// at once made a driving base's truth and sensors millimetres late,
    /// and its winch goals a step ahead of it).
    pub fn behind(&self) -> std::time::Duration {
        self.next.map_or(std::time::Duration::ZERO, |next| {
            std::time::Instant::now().saturating_duration_since(next)
        })
    }

    /// Waits for the next period, or returns at once while behind.
    pub fn sleep(&mut self) {
        let now = std::time::Instant::now();
        let next = self.next.unwrap_or(now) + self.period;
        self.next = Some(next);
        if next >= now {
            sleep_until(next);
            return;
        }
        let lag = now - next;
        self.lag_max = self.lag_max.max(lag);
        if lag > self.max_lag {
            self.next = Some(now);
            self.resyncs += 1;
        }
    }
}
