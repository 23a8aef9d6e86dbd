//! Every figure of a fleet run, in one place: [HTLCA Table 1]
//! (max tension, mean |T_TDA - T|, the KDE peak of T_TDA - T) and the
//! fleet's own (time below T_min, tipping, EE tracking, localization).
//! Fed with timestamped samples, whoever has them: the in-process fleet
//! (`node::fleet`) from its cores' outputs, `taut fleet run` from the topics
//! it hears, the report from a bag. So `taut scenario run --json` and the
//! fleet summary's `metrics` are the same fields with the same meaning.
//!
//! Quantities (stated once, here):
//! - tension error and max tension: the tension the base measures for its
//!   loop [N] against the TDA tension of the command the base is
//!   executing, one sample per cable per base control tick: the load cell's
//!   reading, or with the friction-aware estimate on (`friction.estimate`)
//!   the estimate of the EE side's tension that HTLCA regulates (what each
//!   base reports on `cable_state` and `tension_estimate`);
//! - true tension error and max true tension: the simulator's tension at
//!   the EE against the same TDA tension, at the same ticks (in-process) or
//!   at every `/sim/tensions` sample (over DDS);
//! - slack: the simulator's true tension at the EE below the cable's T_min,
//!   timed between consecutive true-tension samples;
//! - tipping: a base's tipping margin going negative (one event per entry);
//! - tracking: the true EE position against the master's reference of the
//!   same instant.
//!
//! Samples before `start` (the master's hold of the start pose: the
//! pretensioning) are not counted.

use serde::Serialize;

/// The metrics of a run (the JSON of `taut scenario run --json` and of the
/// fleet summary's `metrics`).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Metrics {
    /// Largest load-cell reading [N].
    pub max_tension: f64,
    /// Mean |T_TDA - T| [N], T the tension the base measures for its loop
    /// (see the module's doc).
    pub mean_abs_tension_error: f64,
    /// The same against the true tension at the EE (the simulator's), and
    /// the largest true tension [N]: what the load cell or the estimate
    /// does not show.
    pub mean_abs_true_tension_error: f64,
    pub max_true_tension: f64,
    /// The smallest true tension of any cable [N].
    pub min_true_tension: f64,
    /// Peak of the Gaussian KDE of T_TDA - T_load_cell (Silverman's
    /// bandwidth h = 1.06 sigma n^-1/5) [1/N], where it is [N], and h [N].
    pub kde_peak: f64,
    pub kde_mode: f64,
    pub kde_bandwidth: f64,
    /// Time any cable's true tension spent below T_min [s] (summed over
    /// cables), and the longest single stretch of one cable [s].
    pub slack_time: f64,
    pub longest_slack: f64,
    pub tipping_events: usize,
    /// EE position error against the reference: mean and max [m].
    pub ee_tracking_error: Tracking,
    /// Tension-error samples counted.
    pub samples: usize,
    /// Largest distance between a base's true and estimated position [m].
    pub localization_error_max: f64,
    /// When the metrics started and ended (the run's clock) [s].
    pub start: f64,
    pub end: f64,
    /// Commands the bases never got (sequence gaps), and load-cell
    /// readings they refused (summed over the bases' summaries).
    pub commands_lost: u64,
    pub refused_readings: u64,
}

#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Tracking {
    pub mean: f64,
    pub max: f64,
}

/// Accumulates a run's samples into [`Metrics`].
#[derive(Debug, Clone)]
pub struct Recorder {
    start: f64,
    t_min: Vec<f64>,
    errors: Vec<f64>,
    abs_sum: f64,
    max_tension: f64,
    true_abs_sum: f64,
    true_samples: usize,
    max_true: f64,
    min_true: f64,
    slack_time: f64,
    /// Per cable: the time of the previous true-tension sample and the
    /// current stretch below T_min.
    last_truth: Option<f64>,
    slack_run: Vec<f64>,
    longest_slack: f64,
    tipped: Vec<bool>,
    tipping_events: usize,
    track_sum: f64,
    track_n: usize,
    track_max: f64,
    localization_max: f64,
    end: f64,
}

impl Recorder {
    /// `t_min` per cable [N]; samples stamped before `start` are ignored.
    pub fn new(t_min: Vec<f64>, bases: usize, start: f64) -> Self {
        let n = t_min.len();
        Self {
            start,
            t_min,
            errors: Vec::new(),
            abs_sum: 0.0,
            max_tension: 0.0,
            true_abs_sum: 0.0,
            true_samples: 0,
            max_true: 0.0,
            min_true: f64::INFINITY,
            slack_time: 0.0,
            last_truth: None,
            slack_run: vec![0.0; n],
            longest_slack: 0.0,
            tipped: vec![false; bases],
            tipping_events: 0,
            track_sum: 0.0,
            track_n: 0,
            track_max: 0.0,
            localization_max: 0.0,
            end: f64::NEG_INFINITY,
        }
    }

    /// Moves the start (the master's first command is known only once it
    /// is heard); samples already taken stay.
    pub fn set_start(&mut self, start: f64) {
        self.start = start;
    }

    pub fn start(&self) -> f64 {
        self.start
    }

    fn counts(&mut self, t: f64) -> bool {
        if t < self.start || !t.is_finite() {
            return false;
        }
        self.end = self.end.max(t);
        true
    }

    /// One cable's load cell against the TDA tension it is controlled to.
    pub fn tension(&mut self, t: f64, target: f64, measured: f64) {
        if !(self.counts(t) && target.is_finite() && measured.is_finite()) {
            return;
        }
        let e = target - measured;
        self.errors.push(e);
        self.abs_sum += e.abs();
        self.max_tension = self.max_tension.max(measured);
    }

    /// One cable's true tension at the EE against its TDA tension.
    pub fn true_tension(&mut self, t: f64, target: f64, truth: f64) {
        if !(self.counts(t) && target.is_finite() && truth.is_finite()) {
            return;
        }
        self.true_abs_sum += (target - truth).abs();
        self.true_samples += 1;
        self.max_true = self.max_true.max(truth);
    }

    /// The true tensions of every cable at `t`.
    pub fn true_tensions(&mut self, t: f64, tensions: &[f64]) {
        let previous = self.last_truth.replace(t);
        if !self.counts(t) {
            return;
        }
        // The interval since the previous sample counts toward a stretch
        // below T_min when this sample is below it.
        let dt = previous.map_or(0.0, |p| (t - p).max(0.0));
        for (c, &tau) in tensions.iter().enumerate().take(self.t_min.len()) {
            self.min_true = self.min_true.min(tau);
            if tau < self.t_min[c] {
                self.slack_time += dt;
                self.slack_run[c] += dt;
                self.longest_slack = self.longest_slack.max(self.slack_run[c]);
            } else {
                self.slack_run[c] = 0.0;
            }
        }
    }

    /// Every base's tipping margin [m] (negative: tipping).
    pub fn tipping(&mut self, t: f64, margins: &[f64]) {
        if !self.counts(t) {
            return;
        }
        for (b, &m) in margins.iter().enumerate().take(self.tipped.len()) {
            let now = m < 0.0;
            if now && !self.tipped[b] {
                self.tipping_events += 1;
            }
            self.tipped[b] = now;
        }
    }

    /// The true EE position against the reference of the same instant.
    pub fn tracking(&mut self, t: f64, position: [f64; 3], reference: [f64; 3]) {
        if !self.counts(t) {
            return;
        }
        let e = ((position[0] - reference[0]).powi(2)
            + (position[1] - reference[1]).powi(2)
            + (position[2] - reference[2]).powi(2))
        .sqrt();
        if e.is_finite() {
            self.track_sum += e;
            self.track_n += 1;
            self.track_max = self.track_max.max(e);
        }
    }

    /// Distance of a base's estimate from its true position [m].
    pub fn localization(&mut self, error: f64) {
        if error.is_finite() {
            self.localization_max = self.localization_max.max(error);
        }
    }

    /// Every T_TDA - T_load_cell sample counted so far [N].
    pub fn errors(&self) -> &[f64] {
        &self.errors
    }

    pub fn finish(&self) -> Metrics {
        let (kde_peak, kde_mode, kde_bandwidth) = kde_peak(&self.errors);
        Metrics {
            max_tension: self.max_tension,
            mean_abs_tension_error: self.abs_sum / self.errors.len().max(1) as f64,
            mean_abs_true_tension_error: self.true_abs_sum / self.true_samples.max(1) as f64,
            max_true_tension: self.max_true,
            min_true_tension: if self.min_true.is_finite() {
                self.min_true
            } else {
                0.0
            },
            kde_peak,
            kde_mode,
            kde_bandwidth,
            slack_time: self.slack_time,
            longest_slack: self.longest_slack,
            tipping_events: self.tipping_events,
            ee_tracking_error: Tracking {
                mean: self.track_sum / self.track_n.max(1) as f64,
                max: self.track_max,
            },
            samples: self.errors.len(),
            localization_error_max: self.localization_max,
            start: self.start,
            // No sample counted: the metrics cover nothing.
            end: self.end.max(self.start),
            commands_lost: 0,
            refused_readings: 0,
        }
    }
}

/// Points of `x` the KDE sums over: the density is smooth on the scale of
/// the bandwidth, so 20 000 evenly strided samples give it.
fn kde_points(x: &[f64]) -> impl Iterator<Item = f64> + '_ {
    x.iter().step_by((x.len() / 20_000).max(1)).copied()
}

/// Silverman's rule-of-thumb bandwidth h = 1.06 sigma n^-1/5.
fn bandwidth(x: &[f64]) -> f64 {
    let n = x.len() as f64;
    let mean = x.iter().sum::<f64>() / n;
    let sd = (x.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / (n - 1.0).max(1.0)).sqrt();
    (1.06 * sd * n.powf(-0.2)).max(1e-9)
}

/// The Gaussian KDE of `x` with bandwidth `h` at `g`.
fn density(x: &[f64], h: f64, g: f64) -> f64 {
    let m = kde_points(x).count().max(1) as f64;
    let norm = 1.0 / (m * h * (2.0 * std::f64::consts::PI).sqrt());
    kde_points(x)
        .map(|v| (-0.5 * ((g - v) / h).powi(2)).exp())
        .sum::<f64>()
        * norm
}

/// Gaussian KDE of `x` on a grid: (peak density, its location, bandwidth).
pub fn kde_peak(x: &[f64]) -> (f64, f64, f64) {
    if x.is_empty() {
        return (0.0, 0.0, 0.0);
    }
    let h = bandwidth(x);
    let (lo, hi) = x
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), &v| {
            (a.min(v), b.max(v))
        });
    let (mut best, mut at) = (0.0, lo);
    for k in 0..=400 {
        let g = lo - 3.0 * h + (hi - lo + 6.0 * h) * k as f64 / 400.0;
        let d = density(x, h, g);
        if d > best {
            (best, at) = (d, g);
        }
    }
    (best, at, h)
}

/// The Gaussian KDE of `x` (Silverman bandwidth) evaluated on `grid`.
pub fn kde_curve(x: &[f64], grid: &[f64]) -> Vec<f64> {
    if x.is_empty() {
        return vec![0.0; grid.len()];
    }
    let h = bandwidth(x);
    grid.iter().map(|&g| density(x, h, g)).collect()
}

/// Time series of a run for the report's charts, decimated.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Trace {
    /// Seconds since the metrics' start.
    pub time: Vec<f64>,
    /// Per cable: TDA target, load cell and the tension the loop regulates
    /// (the friction-aware estimate, or the load cell) [N].
    pub target: Vec<Vec<f64>>,
    pub measured: Vec<Vec<f64>>,
    pub estimated: Vec<Vec<f64>>,
}

impl Trace {
    pub fn new(cables: usize) -> Self {
        Self {
            time: Vec::new(),
            target: vec![Vec::new(); cables],
            measured: vec![Vec::new(); cables],
            estimated: vec![Vec::new(); cables],
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn kde_of_a_normal_sample_peaks_near_its_mean() {
        // Deterministic standard normal sample by Box-Muller on a grid.
        let x: Vec<f64> = (1..2000)
            .map(|i| {
                let u = i as f64 / 2000.0;
                let v = ((i * 7919) % 2000) as f64 / 2000.0 + 1e-4;
                (-2.0 * u.ln()).sqrt() * (std::f64::consts::TAU * v).cos()
            })
            .collect();
        let (peak, mode, h) = kde_peak(&x);
        // N(0, 1) density at 0 = 0.399; the KDE smooths it a little.
        assert!((peak - 0.399).abs() < 0.05, "{peak}");
        assert!(mode.abs() < 0.3, "{mode}");
        assert!(h > 0.1 && h < 0.5, "{h}");
        let curve = kde_curve(&x, &[mode]);
        assert!((curve[0] - peak).abs() < 1e-12);
    }

    #[test]
    fn slack_is_timed_between_samples_and_nothing_counts_before_the_start() {
        let mut r = Recorder::new(vec![0.5, 0.5], 1, 1.0);
        // Before the start: a long slack and a tipping, not counted.
        r.true_tensions(0.0, &[0.0, 1.0]);
        r.tipping(0.5, &[-1.0]);
        r.tension(0.5, 3.0, 9.0);
        for k in 0..=10 {
            let t = 1.0 + 0.001 * k as f64;
            // Cable 0 below T_min for the samples at 1.003..=1.007 (5 ms).
            let slack = (3..=7).contains(&k);
            r.true_tensions(t, &[if slack { 0.1 } else { 1.0 }, 1.0]);
        }
        r.tipping(1.0, &[0.1]);
        r.tipping(1.001, &[-0.1]);
        r.tipping(1.002, &[-0.2]);
        r.tipping(1.003, &[0.1]);
        r.tipping(1.004, &[-0.1]);
        r.tension(1.0, 3.0, 2.0);
        r.tension(1.0, 3.0, 4.5);
        r.tracking(1.0, [0.0, 0.0, 1.0], [0.0, 0.0, 0.0]);
        r.tracking(1.0, [0.0, 0.0, 0.0], [0.0, 0.0, 0.0]);
        let m = r.finish();
        assert!(
            (m.longest_slack - 0.005).abs() < 1e-12,
            "{}",
            m.longest_slack
        );
        assert!((m.slack_time - 0.005).abs() < 1e-12);
        assert_eq!(m.tipping_events, 2);
        assert_eq!(m.samples, 2);
        assert_eq!(m.max_tension, 4.5);
        assert!((m.mean_abs_tension_error - 1.25).abs() < 1e-12);
        assert_eq!(
            m.ee_tracking_error,
            Tracking {
                mean: 0.5,
                max: 1.0
            }
        );
    }
}
