//! Communication between nodes as the simulator sees it: each message is
//! delivered after a fixed delay plus Gaussian jitter, or lost. Pure and
//! seeded: the same seed gives the same deliveries.

use rand::{RngExt, SeedableRng};
use rand_distr::StandardNormal;
use rand_pcg::Pcg64;

use super::params::LinkParams;
use crate::time::{Span, Stamp};

pub struct Link<T> {
    params: LinkParams,
    rng: Pcg64,
    /// (delivery time, sequence, message), kept sorted by time then sequence.
    queue: Vec<(Stamp, u64, T)>,
    sent: u64,
    lost: u64,
}

impl<T> Link<T> {
    pub fn new(params: LinkParams, seed: u64) -> Self {
        Self {
            params,
            rng: Pcg64::seed_from_u64(seed),
            queue: Vec::new(),
            sent: 0,
            lost: 0,
        }
    }

    /// Sends `msg` at time `now`.
    pub fn send(&mut self, now: Stamp, msg: T) {
        self.sent += 1;
        if self.params.loss > 0.0 && self.rng.random_bool(self.params.loss) {
            self.lost += 1;
            return;
        }
        let jitter: f64 = if self.params.jitter > 0.0 {
            self.rng.sample::<f64, _>(StandardNormal) * self.params.jitter
        } else {
            0.0
        };
        let at = now + Span::from_secs((self.params.delay + jitter).max(0.0));
        let pos = self
            .queue
            .partition_point(|(t, s, _)| (*t, *s) <= (at, self.sent));
        self.queue.insert(pos, (at, self.sent, msg));
    }

    /// Messages due by `now`, oldest first.
    pub fn receive(&mut self, now: Stamp, out: &mut Vec<T>) {
        let n = self.queue.partition_point(|(t, _, _)| *t <= now);
        out.extend(self.queue.drain(..n).map(|(_, _, m)| m));
    }

    pub fn sent(&self) -> u64 {
        self.sent
    }

    pub fn lost(&self) -> u64 {
        self.lost
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn delay_jitter_and_loss() {
        let mut link = Link::new(
            LinkParams {
                delay: 0.01,
                jitter: 0.002,
                loss: 0.1,
            },
            3,
        );
        let mut got = Vec::new();
        let mut delays = Vec::new();
        for k in 0..10_000 {
            let t = Stamp::ZERO + Span::from_millis(k);
            link.send(t, t);
            let before = got.len();
            link.receive(t, &mut got);
            for &sent_at in &got[before..] {
                delays.push((t - sent_at).secs());
            }
        }
        let loss = link.lost() as f64 / link.sent() as f64;
        assert!((loss - 0.1).abs() < 0.01, "loss {loss}");
        let mean = delays.iter().sum::<f64>() / delays.len() as f64;
        // Delivery is checked each millisecond, so the observed delay is the
        // true one rounded up to the next ms: mean ~ 10 ms + 0.5 ms.
        assert!((mean - 0.0105).abs() < 0.0005, "mean delay {mean}");
        assert!(delays.iter().all(|&d| d >= 0.0));
    }

    #[test]
    fn ideal_link_delivers_in_order_at_once() {
        let mut link = Link::new(LinkParams::ideal(), 1);
        let mut got = Vec::new();
        for k in 0..5 {
            link.send(Stamp::ZERO, k);
        }
        link.receive(Stamp::ZERO, &mut got);
        assert_eq!(got, vec![0, 1, 2, 3, 4]);
    }
}
