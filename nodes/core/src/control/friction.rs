//! A friction-aware estimate of a cable's tension at the EE, from the load
//! cell behind the exit pulley (on the drum side), the winch's direction and
//! the pulley's wrap angle theta. The pulley's Coulomb friction (a capstan)
//! makes the drum side read e^(+mu theta) times the EE side while the winch
//! reels in and the cable slips, e^(-mu theta) while it pays out, and
//! anything in between while the pulley holds the cable after a reversal.
//! HTLCA [HTLCA Eq. 12] fed the raw reading regulates the drum side, off by
//! up to mu theta ~ 6 % of the tension each way, and each reversal flips it.
//!
//! In log space (x = ln reading, y = ln estimate, h = mu theta):
//! - slipping in direction s (+1 reeling in, -1 paying out): y = x - s h;
//! - after a reversal the pulley holds the cable while the reading crosses
//!   the band (2 h): y stays where it was until s (x - y) reaches h, and is
//!   pushed along by the band's far edge if the reading leaves it there.
//!
//! mu is identified online from the reversal jumps. After a reversal the
//! reading climbs steeply while the pulley holds (the winch stretches only
//! the short drum-side segment), then follows the slip at the EE side's
//! softer rate: against the winch's travel it is a hinge. A hinge fitted to
//! the reading over `reversal_travel` (the knee found by a search, the two
//! slopes by least squares) gives the jump across the band, 2 h, without
//! the tension's own change over the slip. Each complete reversal moves h
//! toward half its jump by `gain` (bounded to [mu_min, mu_max] theta), and
//! the travel the crossing takes toward the knee's; a bad reading drops the
//! reversal being measured. The hold after a reversal ends when the reading
//! has crossed the band or the winch has travelled 1.5 crossings: if the
//! EE side's tension falls meanwhile, the cable slips before the reading
//! gets there, and holding on would freeze the estimate.

/// Settings of the estimate.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FrictionParams {
    /// Capstan friction coefficient to start from.
    pub mu: f64,
    /// Bounds of the identified coefficient.
    pub mu_min: f64,
    pub mu_max: f64,
    /// Identify mu online (else it stays `mu`).
    pub identify: bool,
    /// Winch travel that makes a new direction [m]: the loop's own dither
    /// below it is no reversal.
    pub deadband: f64,
    /// Winch travel after a reversal over which its jump is measured [m]:
    /// longer than the band's crossing.
    pub reversal_travel: f64,
    /// Share of each measured jump taken into the estimate of h.
    pub gain: f64,
    /// Winch travel the band's crossing takes, to start from [m] (then the
    /// reversals' knees).
    pub crossing: f64,
}

impl Default for FrictionParams {
    fn default() -> Self {
        Self {
            mu: 0.02,
            mu_min: 0.0,
            mu_max: 0.2,
            identify: true,
            deadband: 3e-5,
            reversal_travel: 3e-3,
            gain: 0.5,
            crossing: 3e-4,
        }
    }
}

/// Readings below this are taken as this [N] (a slack cable reads ~0).
const FLOOR: f64 = 0.05;

/// No hold after a reversal below this h (0.5 % of the tension, under the
/// load cell's noise): a pulley with next to no friction never holds the
/// cable, and holding the estimate would freeze it while the EE moves.
const MIN_HOLD: f64 = 0.005;

/// A reversal being measured.
#[derive(Debug, Clone)]
struct Reversal {
    /// Winch position and (smoothed) log reading at the reversal.
    position: f64,
    x0: f64,
    /// Direction after it.
    direction: f64,
    /// (travel, log reading) since the reversal.
    samples: Vec<(f64, f64)>,
}

#[derive(Debug, Clone)]
pub struct CapstanEstimate {
    params: FrictionParams,
    wrap: f64,
    /// h = mu theta [rad], and the running mean of the jumps it comes from.
    h: f64,
    h_mean: f64,
    /// +1 reeling in, -1 paying out, 0 not known yet.
    direction: f64,
    /// The winch position furthest along the current direction, and the
    /// estimate and smoothed reading there.
    extreme: f64,
    y_extreme: f64,
    x_extreme: f64,
    /// While the pulley holds the cable after a reversal: the estimate.
    held: Option<f64>,
    /// Winch travel a crossing of the band takes [m], and where the winch
    /// last turned.
    crossing: f64,
    turn: f64,
    y: Option<f64>,
    x_smooth: Option<f64>,
    reversal: Option<Reversal>,
    /// Reversals measured and taken into h.
    pub reversals: u64,
}

impl CapstanEstimate {
    /// For a pulley wrapped by `wrap` [rad].
    pub fn new(wrap: f64, params: FrictionParams) -> Self {
        Self {
            params,
            wrap,
            h: params.mu * wrap,
            h_mean: params.mu * wrap,
            direction: 0.0,
            extreme: f64::NAN,
            y_extreme: f64::NAN,
            x_extreme: f64::NAN,
            held: None,
            crossing: params.crossing,
            turn: f64::NAN,
            y: None,
            x_smooth: None,
            reversal: None,
            reversals: 0,
        }
    }

    /// The friction coefficient in use.
    pub fn mu(&self) -> f64 {
        if self.wrap > 0.0 {
            self.h / self.wrap
        } else {
            self.params.mu
        }
    }

    /// A reading that cannot be used (refused, stale): the reversal being
    /// measured is dropped; the estimate keeps its state.
    pub fn bad_reading(&mut self) {
        self.reversal = None;
    }

    /// One sample: the load cell [N] and the winch's paid-out length [m];
    /// returns the EE side's tension [N].
    pub fn update(&mut self, reading: f64, position: f64) -> f64 {
        let x = reading.max(FLOOR).ln();
        // A short average of the reading for the reversal's jump (the load
        // cell's noise is ~1 % of the tension, the jump ~10 %).
        let xs = match self.x_smooth {
            Some(s) => s + 0.2 * (x - s),
            None => x,
        };
        self.x_smooth = Some(xs);
        let previous = self.y.unwrap_or(x);
        self.track_direction(position, previous, xs);
        let s = self.direction;
        let y = if s == 0.0 {
            x
        } else if let Some(held) = self.held.filter(|_| self.h > MIN_HOLD) {
            let travel = (position - self.turn).abs();
            if s * (x - held) >= self.h || travel >= 1.5 * self.crossing {
                self.held = None;
                x - s * self.h
            } else {
                // A reading out of the band on the far side: the EE side's
                // tension moved (the cable slips as before the reversal),
                // and the held estimate goes with the band's edge.
                let y = held.clamp(x - self.h, x + self.h);
                self.held = Some(y);
                y
            }
        } else {
            x - s * self.h
        };
        self.y = Some(y);
        self.measure_reversal(position, x);
        let t = y.exp();
        if reading < FLOOR { reading.max(0.0) } else { t }
    }

    /// Direction of the winch with a deadband; a reversal holds the
    /// estimate where it was at the turning point.
    fn track_direction(&mut self, position: f64, y: f64, xs: f64) {
        if self.extreme.is_nan() {
            (self.extreme, self.y_extreme, self.x_extreme) = (position, y, xs);
            return;
        }
        // Reeling in shortens the paid-out length.
        let along = if self.direction == 0.0 {
            0.0
        } else {
            -self.direction * (position - self.extreme)
        };
        if along >= 0.0 && self.direction != 0.0 {
            (self.extreme, self.y_extreme, self.x_extreme) = (position, y, xs);
            return;
        }
        let back = if self.direction == 0.0 {
            (position - self.extreme).abs()
        } else {
            -along
        };
        if back < self.params.deadband {
            return;
        }
        let new = if position < self.extreme { 1.0 } else { -1.0 };
        if self.direction != 0.0 {
            self.held = Some(self.y_extreme);
            self.turn = self.extreme;
            self.reversal = Some(Reversal {
                position: self.extreme,
                x0: self.x_extreme,
                direction: new,
                samples: Vec::new(),
            });
        }
        self.direction = new;
        (self.extreme, self.y_extreme, self.x_extreme) = (position, y, xs);
    }

    /// Collects the slip after a reversal; once the winch has travelled
    /// `reversal_travel`, takes the jump into h.
    fn measure_reversal(&mut self, position: f64, x: f64) {
        let p = self.params;
        let Some(r) = self.reversal.as_mut() else {
            return;
        };
        let travel = (position - r.position).abs();
        r.samples.push((travel, r.direction * (x - r.x0)));
        if travel < p.reversal_travel {
            return;
        }
        let r = self.reversal.take().expect("a reversal");
        if !p.identify || r.samples.len() < 10 {
            return;
        }
        let Some((jump, knee)) = hinge_jump(&r.samples, p.reversal_travel) else {
            return;
        };
        let (lo, hi) = (p.mu_min * self.wrap, p.mu_max * self.wrap);
        if jump.is_finite() && jump > -0.5 * hi && 0.5 * jump <= 1.5 * hi {
            self.reversals += 1;
            // The running mean is kept unbounded (a frictionless pulley's
            // jumps scatter around 0: bounding each step would bias it up);
            // the estimate uses it bounded.
            self.h_mean += p.gain * (0.5 * jump - self.h_mean);
            self.h = self.h_mean.clamp(lo, hi);
            // The winch travel the crossing took (the hinge's knee).
            if knee.is_finite() && jump > 0.0 {
                self.crossing += p.gain * (knee - self.crossing);
            }
        }
    }
}

/// The jump of a hinge through the origin fitted to `samples` (travel,
/// reading rise): r = a min(t, k) + b max(0, t - k), the knee k searched
/// over (0, travel / 2], a and b by least squares; returns (a k, k), the
/// jump 0 where the hinge fits no better than twice a single line.
fn hinge_jump(samples: &[(f64, f64)], travel: f64) -> Option<(f64, f64)> {
    let mut best = (f64::INFINITY, f64::NAN, f64::NAN);
    for i in 1..=60 {
        // Knees spaced geometrically from travel / 2000 to travel / 2.
        let k = 0.5 * travel * 1000f64.powf(-(60 - i) as f64 / 59.0);
        let (mut s11, mut s12, mut s22, mut s1r, mut s2r) = (0.0, 0.0, 0.0, 0.0, 0.0);
        for &(t, r) in samples {
            let (u1, u2) = (t.min(k), (t - k).max(0.0));
            s11 += u1 * u1;
            s12 += u1 * u2;
            s22 += u2 * u2;
            s1r += u1 * r;
            s2r += u2 * r;
        }
        let det = s11 * s22 - s12 * s12;
        if det.abs() < 1e-30 {
            continue;
        }
        let a = (s1r * s22 - s2r * s12) / det;
        let b = (s11 * s2r - s12 * s1r) / det;
        let sse: f64 = samples
            .iter()
            .map(|&(t, r)| (r - a * t.min(k) - b * (t - k).max(0.0)).powi(2))
            .sum();
        if sse < best.0 {
            best = (sse, a * k, k);
        }
    }
    let (sse, jump, knee) = best;
    if !jump.is_finite() {
        return None;
    }
    // Without a knee the hinge is one line: a jump the fit cannot tell from
    // the line's is no jump (a frictionless pulley's reversals, or noise).
    let (stt, str_) = samples
        .iter()
        .fold((0.0, 0.0), |(a, b), &(t, r)| (a + t * t, b + t * r));
    let slope = if stt > 0.0 { str_ / stt } else { 0.0 };
    let line: f64 = samples.iter().map(|&(t, r)| (r - slope * t).powi(2)).sum();
    Some((if line > 2.0 * sse { jump } else { 0.0 }, knee))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sim::pulley::Capstan;

    /// A winch driving a cable over a stick-slip pulley against an EE
    /// spring that holds ~3 N: the true EE tension, the reading, and the
    /// estimate, as the winch moves along `path` (positions [m]).
    fn run(path: &[f64], mu_true: f64, start: FrictionParams) -> (f64, f64, CapstanEstimate) {
        let wrap = 2.0;
        let mut est = CapstanEstimate::new(wrap, start);
        let l0 = 1000.0 / 1003.0;
        let mut ll = l0;
        let (mut raw_err, mut est_err, mut n) = (0.0, 0.0, 0.0);
        for &q in path {
            // The EE side: a 1 m cable on a soft EE (its length follows the
            // cable a little).
            let l = 1.0 + 0.3 * (ll - l0);
            let c = Capstan {
                ea: 1000.0,
                k_drum: 2000.0,
                t_drum0: 3.0,
                q,
                l,
                band: mu_true * wrap,
            };
            ll = c.slip(ll).0;
            let (reading, truth) = (c.drum(ll), c.ee(ll));
            let e = est.update(reading, q);
            raw_err += (reading - truth).abs();
            est_err += (e - truth).abs();
            n += 1.0;
        }
        (raw_err / n, est_err / n, est)
    }

    /// Back and forth by `amplitude` [m] in 1 um steps, `cycles` times.
    fn triangle(amplitude: f64, cycles: usize) -> Vec<f64> {
        let l0 = 1000.0 / 1003.0;
        let steps = (amplitude / 1e-6) as usize;
        let mut path = Vec::new();
        for _ in 0..cycles {
            path.extend((0..steps).map(|k| l0 - 1e-6 * k as f64));
            path.extend((0..steps).map(|k| l0 - amplitude + 1e-6 * k as f64));
        }
        path
    }

    #[test]
    fn the_estimate_takes_the_friction_out_of_the_reading() {
        let (raw, est, e) = run(
            &triangle(0.005, 4),
            0.03,
            FrictionParams {
                mu: 0.03,
                identify: false,
                ..Default::default()
            },
        );
        // Raw: off by ~6 % of 3 N; the estimate within a few hundredths.
        assert!(raw > 0.1, "{raw}");
        assert!(est < 0.1 * raw, "{est} vs {raw}");
        assert_eq!(e.mu(), 0.03);
    }

    #[test]
    fn mu_wrong_by_two_is_identified_from_the_reversals() {
        for start in [0.015, 0.06] {
            let (_, est, e) = run(
                &triangle(0.005, 12),
                0.03,
                FrictionParams {
                    mu: start,
                    ..Default::default()
                },
            );
            assert!(e.reversals >= 15, "{}", e.reversals);
            assert!((e.mu() - 0.03).abs() < 0.003, "from {start}: {}", e.mu());
            assert!(est < 0.06, "{est}");
        }
        // Dither below the deadband is no reversal.
        let l0 = 1000.0 / 1003.0;
        let dither: Vec<f64> = (0..2000).map(|k| l0 + 1e-5 * ((k % 2) as f64)).collect();
        let (_, _, e) = run(&dither, 0.03, FrictionParams::default());
        assert_eq!(e.reversals, 0);
    }

    #[test]
    fn a_reading_that_leaves_the_band_on_the_far_side_takes_the_held_estimate_along() {
        let params = FrictionParams {
            mu: 0.04,
            identify: false,
            ..Default::default()
        };
        let (wrap, h) = (2.0, 0.08_f64);
        let mut est = CapstanEstimate::new(wrap, params);
        // Reeling in at 3 N on the EE side: the drum side reads e^h more.
        let mut q = 1.0;
        for _ in 0..100 {
            q -= 1e-6;
            est.update(3.0 * h.exp(), q);
        }
        // It turns to pay out and the EE side's tension rises meanwhile
        // (the EE pulled): the reading climbs past the band's top, e^h
        // above the held 3 N, within the crossing's travel (0.45 mm).
        let mut last = 0.0;
        for k in 0..200 {
            q += 1e-6;
            let reading = 3.0 * h.exp() * (1.0 + 0.002 * k as f64);
            last = est.update(reading, q);
            // Never below what the band allows the reading to mean.
            assert!(
                last >= reading * (-h).exp() - 1e-9,
                "{k}: {last} under {reading}"
            );
        }
        // Held, it would still say 3 N; the band's edge says 4.2 N.
        let reading = 3.0 * h.exp() * (1.0 + 0.002 * 199.0);
        assert!((last - reading * (-h).exp()).abs() < 1e-9, "{last}");
    }
}
