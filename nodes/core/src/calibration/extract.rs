//! Automatic data extraction [UACDPR Sect. 3.2.2]: static equilibria detected
//! from the tension ripple over a trailing window, and uniform time
//! sampling for the kinematic samples.

/// Equilibrium detection. The real IRMA 4U logs need about 5 N peak-to-peak
/// over 2 s (tension noise at rest is ~3 N; the load cell's 0.2 N spec
/// cannot be used as a threshold: see shared/data/uacdpr-irma4u/README.md).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EquilibriumOptions {
    /// Trailing window [s].
    pub window: f64,
    /// Largest peak-to-peak tension of every cable within the window [N].
    pub ripple: f64,
    /// Consecutive quiet samples that make an equilibrium.
    pub min_samples: usize,
    /// Quiet runs closer than this [s] are one equilibrium (a blip of
    /// chatter on a loaded cable does not end a dwell).
    pub merge_gap: f64,
    /// Which sample of a quiet run stands for the equilibrium.
    pub pick: Pick,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Pick {
    First,
    Middle,
    Last,
}

impl Default for EquilibriumOptions {
    fn default() -> Self {
        Self {
            window: 2.0,
            ripple: 5.0,
            min_samples: 5,
            merge_gap: 1.0,
            pick: Pick::Middle,
        }
    }
}

/// Indices of the detected equilibria: one sample per quiet run (by
/// default its middle: past the settling at its start, before most of the
/// cable creep under force control). `times` ascending; `tensions[s][c]`.
pub fn detect_equilibria(
    times: &[f64],
    tensions: &[Vec<f64>],
    opts: &EquilibriumOptions,
) -> Vec<usize> {
    let mut quiet = vec![false; times.len()];
    let mut start = 0;
    // A logger's stamps jitter around its period: a 2 s window holds the
    // samples of the last 2 s give or take half a period (at 10 Hz, 21).
    let mut gaps: Vec<f64> = times.windows(2).map(|w| w[1] - w[0]).collect();
    gaps.sort_by(f64::total_cmp);
    let slack = gaps.get(gaps.len() / 2).map_or(0.0, |g| 0.5 * g);
    for j in 0..times.len() {
        while times[j] - times[start] > opts.window + slack {
            start += 1;
        }
        // The window must be full: a run cannot start before `window` of data.
        if times[j] - times[0] < opts.window - slack {
            continue;
        }
        let cables = tensions[j].len();
        quiet[j] = (0..cables).all(|c| {
            let (lo, hi) = tensions[start..=j]
                .iter()
                .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), t| {
                    (lo.min(t[c]), hi.max(t[c]))
                });
            hi - lo <= opts.ripple
        });
    }
    // Quiet runs of at least `min_samples`, then runs split by short blips
    // merged.
    let mut runs: Vec<(usize, usize)> = Vec::new();
    let mut j = 0;
    while j < quiet.len() {
        if !quiet[j] {
            j += 1;
            continue;
        }
        let run_start = j;
        while j < quiet.len() && quiet[j] {
            j += 1;
        }
        if j - run_start < opts.min_samples {
            continue;
        }
        match runs.last_mut() {
            Some(last) if times[run_start] - times[last.1] < opts.merge_gap => last.1 = j - 1,
            _ => runs.push((run_start, j - 1)),
        }
    }
    runs.into_iter()
        .map(|(a, b)| match opts.pick {
            Pick::First => a,
            Pick::Middle => (a + b) / 2,
            Pick::Last => b,
        })
        .collect()
}

/// `count` sample indices spread uniformly in time over (after, last].
pub fn uniform_samples(times: &[f64], after: usize, count: usize) -> Vec<usize> {
    if times.len() <= after + 1 || count == 0 {
        return Vec::new();
    }
    let (t0, t1) = (times[after], times[times.len() - 1]);
    let mut out: Vec<usize> = Vec::with_capacity(count);
    for q in 1..=count {
        let target = t0 + (t1 - t0) * q as f64 / count as f64;
        let idx = times.partition_point(|&t| t < target).min(times.len() - 1);
        if idx > after && out.last() != Some(&idx) {
            out.push(idx);
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn quiet_runs_longer_than_the_window_are_equilibria() {
        // 10 Hz: 0-3 s ramp, 3-8 s dwell, 8-9 s ramp, 9-9.5 s short dwell.
        let times: Vec<f64> = (0..100).map(|i| i as f64 * 0.1).collect();
        let tension = |t: f64| -> f64 {
            if t < 3.0 {
                50.0 + 20.0 * t
            } else if t < 8.0 {
                110.0 + (t * 7.0).sin()
            } else if t < 9.0 {
                110.0 - 30.0 * (t - 8.0)
            } else {
                80.0
            }
        };
        let tensions: Vec<Vec<f64>> = times.iter().map(|&t| vec![tension(t), 60.0]).collect();
        let first = EquilibriumOptions {
            pick: Pick::First,
            ..EquilibriumOptions::default()
        };
        let eq = detect_equilibria(&times, &tensions, &first);
        // The dwell becomes quiet once its window holds no more than 5 N of
        // the ramp's end: t = 4.8 s.
        assert_eq!(eq.len(), 1, "{eq:?}");
        assert!((times[eq[0]] - 4.8).abs() < 0.05, "{}", times[eq[0]]);
        // The middle of the run 4.8-7.9 s.
        let mid = detect_equilibria(&times, &tensions, &EquilibriumOptions::default());
        assert!((times[mid[0]] - 6.3).abs() < 0.15, "{}", times[mid[0]]);
        // A blip shorter than merge_gap does not split a dwell.
        let mut blip = tensions.clone();
        blip[60][0] += 12.0;
        assert_eq!(detect_equilibria(&times, &blip, &first).len(), 1);
    }

    #[test]
    fn uniform_samples_spread_over_the_rest_of_the_log() {
        let times: Vec<f64> = (0..101).map(|i| i as f64).collect();
        assert_eq!(uniform_samples(&times, 20, 4), vec![40, 60, 80, 100]);
        assert!(uniform_samples(&times, 100, 3).is_empty());
    }
}
