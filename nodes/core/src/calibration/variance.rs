//! Weights estimated from the data: the a-priori errors of [UACDPR Eq. 17]
//! become the start of a variance-component estimation per sensor group
//! (Foerstner's iteration: sigma_g^2 = Omega_g / r_g, the group's weighted
//! residual square sum over its redundancy, after each solve), with a Huber
//! loss on the standardised residuals for outlier rows (scale: the group's
//! estimated sigma), both re-estimated until they settle.
//!
//! Why: the kinematic samples carry errors that are not white noise (AHRS
//! misalignment, cable creep, swivel backlash). Fixed weights let them pull
//! the joint estimate away from what the static samples alone give; with
//! their variance estimated they weigh what their residuals show. Static
//! (equilibrium) and kinematic samples are separate groups, and a
//! kinematic group far noisier than its static one is reported.
//!
//! Eq. 18's errors stay the floor of each sigma: residuals show a group
//! worse than its a-priori error, never better (on the real IRMA 4U logs the
//! kinematic poses absorb the lengths' model errors, and without the floor
//! the lengths took over: docs/CALIBRATION.md).

use super::{Analysis, Problem, SolveOptions, Weights};
use crate::error::Error;

/// A set of rows sharing one variance component.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Group {
    Tension = 0,
    StaticLength = 1,
    StaticSwivel = 2,
    StaticAhrs = 3,
    KinematicLength = 4,
    KinematicSwivel = 5,
    KinematicAhrs = 6,
}

pub const GROUPS: [Group; 7] = [
    Group::Tension,
    Group::StaticLength,
    Group::StaticSwivel,
    Group::StaticAhrs,
    Group::KinematicLength,
    Group::KinematicSwivel,
    Group::KinematicAhrs,
];

impl Group {
    pub fn name(self) -> &'static str {
        match self {
            Self::Tension => "tension",
            Self::StaticLength => "length_static",
            Self::StaticSwivel => "swivel_static",
            Self::StaticAhrs => "ahrs_static",
            Self::KinematicLength => "length_kinematic",
            Self::KinematicSwivel => "swivel_kinematic",
            Self::KinematicAhrs => "ahrs_kinematic",
        }
    }

    /// The length, swivel and AHRS groups of a sample at an equilibrium
    /// (`at_rest`, where its tensions are rows too) or in motion.
    pub(crate) fn of_sample(at_rest: bool) -> [Group; 3] {
        if at_rest {
            [Self::StaticLength, Self::StaticSwivel, Self::StaticAhrs]
        } else {
            [
                Self::KinematicLength,
                Self::KinematicSwivel,
                Self::KinematicAhrs,
            ]
        }
    }

    /// The a-priori error [UACDPR Eq. 17] the group starts from.
    pub fn prior(self, w: &Weights) -> f64 {
        match self {
            Self::Tension => w.tension,
            Self::StaticLength | Self::KinematicLength => w.length,
            Self::StaticSwivel | Self::KinematicSwivel => w.swivel,
            Self::StaticAhrs | Self::KinematicAhrs => w.euler,
        }
    }

    /// The SI unit of the group's residuals.
    pub fn unit(self) -> &'static str {
        match self {
            Self::Tension => "N",
            Self::StaticLength | Self::KinematicLength => "m",
            _ => "rad",
        }
    }

    /// A value in the unit people read it in (N, mm, deg).
    fn show(self, v: f64) -> String {
        match self.unit() {
            "N" => format!("{v:.3} N"),
            "m" => format!("{:.2} mm", v * 1e3),
            _ => format!("{:.3} deg", v.to_degrees()),
        }
    }
}

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct VarianceOptions {
    /// Solves at most (each from the previous solution).
    pub max_solves: usize,
    /// Stop when no sigma changes by more than this fraction, and no Huber
    /// weight by more than this.
    pub tolerance: f64,
    /// Huber's threshold on residual / sigma (None: plain least squares).
    pub huber: Option<f64>,
    /// Warn when a kinematic group's sigma exceeds its static group's by
    /// more than this factor.
    pub inconsistency_ratio: f64,
}

impl Default for VarianceOptions {
    fn default() -> Self {
        Self {
            max_solves: 40,
            // 1 % of a sigma moves the estimate far less than its own
            // standard deviation.
            tolerance: 1e-2,
            // 1.5 sigma: 96 % of the efficiency of least squares on
            // Gaussian residuals, bounded influence beyond.
            huber: Some(1.5),
            // A variance ratio of 4: far beyond F's 99 % quantile at the
            // redundancies of an acquisition (F(20, 100) = 1.9).
            inconsistency_ratio: 2.0,
        }
    }
}

/// How the residuals are weighted.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Weighting {
    /// By the a-priori errors of [UACDPR Eq. 17], as they are.
    Fixed,
    /// By variance components and a Huber loss estimated from the data.
    Estimated(VarianceOptions),
}

impl Weighting {
    pub fn estimated() -> Self {
        Self::Estimated(VarianceOptions::default())
    }

    pub fn name(&self) -> &'static str {
        match self {
            Self::Fixed => "fixed",
            Self::Estimated(_) => "estimated",
        }
    }

    pub fn parse(s: &str) -> Option<Self> {
        match s {
            "fixed" => Some(Self::Fixed),
            "estimated" => Some(Self::estimated()),
            _ => None,
        }
    }
}

/// One group at the solution.
#[derive(Debug, Clone, PartialEq)]
pub struct GroupFit {
    pub group: Group,
    pub rows: usize,
    /// Its share of the redundancy: rows minus their leverages.
    pub redundancy: f64,
    /// The a-priori sigma, the one the residuals estimate (None without
    /// the redundancy for one) and the one the solution used: the larger of
    /// the first two [SI unit].
    pub prior: f64,
    pub estimated: Option<f64>,
    pub sigma: f64,
    /// RMS of its residuals [SI unit].
    pub rms: f64,
    /// Rows the Huber loss weighs less than 1.
    pub downweighted: usize,
}

impl std::fmt::Display for GroupFit {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let unit = self.group.unit();
        write!(
            f,
            "{}: {} rows, redundancy {:.1}, sigma {:.4e} {unit} (a priori {:.4e}), RMS {:.4e}, {} down-weighted",
            self.group.name(),
            self.rows,
            self.redundancy,
            self.sigma,
            self.prior,
            self.rms,
            self.downweighted
        )
    }
}

/// Below this redundancy, or this share of its rows, a group's variance is
/// not estimated: its rows mostly fix their own poses (an AHRS in motion
/// reads 3 of a pose's 6 coordinates), so their residuals say little of
/// their noise, and Foerstner's iteration would shrink it without end.
const MIN_REDUNDANCY: f64 = 3.0;
const MIN_SHARE: f64 = 0.2;

/// The weight of each row: 1 / sigma of its group, times the square root
/// of its Huber weight.
#[derive(Debug, Clone)]
pub(crate) struct RowWeights {
    pub(crate) sigma: [f64; 7],
    /// Per sample and row (empty: all 1).
    robust: Vec<Vec<f64>>,
}

impl RowWeights {
    pub(crate) fn prior(w: &Weights) -> Self {
        Self {
            sigma: GROUPS.map(|g| g.prior(w)),
            robust: Vec::new(),
        }
    }

    pub(crate) fn sigma(&self, g: Group) -> f64 {
        self.sigma[g as usize]
    }

    pub(crate) fn factor(&self, sample: usize, row: usize, g: Group) -> f64 {
        self.robust(sample, row).sqrt() / self.sigma[g as usize]
    }

    fn robust(&self, sample: usize, row: usize) -> f64 {
        self.robust.get(sample).map_or(1.0, |w| w[row])
    }
}

/// Sums per group over the rows at a solution.
#[derive(Default, Clone, Copy)]
struct Sums {
    rows: usize,
    /// Huber-weighted square sum of the residuals [unit^2].
    omega: f64,
    /// Unweighted square sum [unit^2].
    square: f64,
    redundancy: f64,
    downweighted: usize,
}

impl Sums {
    /// The group's sigma as its residuals estimate it [UACDPR Eq. 17's
    /// unit], where it has the redundancy for one.
    fn sigma(&self, kappa: f64) -> Option<f64> {
        (self.rows > 0 && self.redundancy >= MIN_REDUNDANCY.max(MIN_SHARE * self.rows as f64))
            .then(|| (self.omega / (kappa * self.redundancy)).sqrt())
    }
}

fn sums(p: &Problem, at: &Analysis, rw: &RowWeights) -> [Sums; 7] {
    let mut out = [Sums::default(); 7];
    for (i, s) in p.samples.iter().enumerate() {
        for (row, g) in p.row_groups(s).enumerate() {
            let weighted = at.residuals[i][row];
            let sigma = rw.sigma(g);
            let robust = rw.robust(i, row);
            let acc = &mut out[g as usize];
            acc.rows += 1;
            acc.omega += (weighted * sigma).powi(2);
            acc.square += (weighted * sigma).powi(2) / robust;
            acc.redundancy += 1.0 - at.leverage[i][row];
            acc.downweighted += usize::from(robust < 1.0);
        }
    }
    out
}

pub(crate) fn group_fits(
    p: &Problem,
    at: &Analysis,
    rw: &RowWeights,
    huber: Option<f64>,
) -> Vec<GroupFit> {
    let sums = sums(p, at, rw);
    let kappa = huber.map_or(1.0, huber_consistency);
    GROUPS
        .iter()
        .filter(|g| sums[**g as usize].rows > 0)
        .map(|&g| {
            let s = sums[g as usize];
            GroupFit {
                group: g,
                rows: s.rows,
                redundancy: s.redundancy,
                prior: g.prior(&p.weights),
                estimated: s.sigma(kappa),
                sigma: rw.sigma(g),
                rms: (s.square / s.rows as f64).sqrt(),
                downweighted: s.downweighted,
            }
        })
        .collect()
}

/// E[w(e) e^2] for standard normal e under Huber's weights with threshold
/// c: P(|e| < c) = erf(c / sqrt 2). Dividing the weighted square sum by it
/// keeps the sigma unbiased on Gaussian residuals.
fn huber_consistency(c: f64) -> f64 {
    erf(c / std::f64::consts::SQRT_2)
}

/// [Abramowitz & Stegun 7.1.26], |error| < 1.5e-7.
fn erf(x: f64) -> f64 {
    let t = 1.0 / (1.0 + 0.327_591_1 * x.abs());
    let poly = t
        * (0.254_829_592
            + t * (-0.284_496_736
                + t * (1.421_413_741 + t * (-1.453_152_027 + t * 1.061_405_429))));
    (1.0 - poly * (-x * x).exp()).copysign(x)
}

/// The next weights from a solution, and how much they changed.
fn reweight(p: &Problem, at: &Analysis, rw: &RowWeights, v: &VarianceOptions) -> (RowWeights, f64) {
    let sums = sums(p, at, rw);
    let kappa = v.huber.map_or(1.0, huber_consistency);
    let mut next = rw.clone();
    let mut change = 0.0f64;
    for g in GROUPS {
        let Some(estimate) = sums[g as usize].sigma(kappa) else {
            continue;
        };
        // Eq. 18's errors are the floor: residuals show a group worse than
        // that, never better, since what they cannot see (model errors the
        // poses absorb) is what the a-priori errors bound.
        let sigma = estimate.max(g.prior(&p.weights));
        change = change.max((sigma / rw.sigma(g) - 1.0).abs());
        next.sigma[g as usize] = sigma;
    }
    if let Some(c) = v.huber {
        next.robust = p
            .samples
            .iter()
            .enumerate()
            .map(|(i, s)| {
                p.row_groups(s)
                    .enumerate()
                    .map(|(row, g)| {
                        let old = rw.robust(i, row);
                        let raw = at.residuals[i][row] * rw.sigma(g) / old.sqrt();
                        let e = (raw / next.sigma(g)).abs();
                        let w = if e <= c { 1.0 } else { c / e };
                        change = change.max((w - old).abs());
                        w
                    })
                    .collect()
            })
            .collect();
    }
    (next, change)
}

/// Where a kinematic group is much noisier than its static one.
fn consistency(fits: &[GroupFit], v: &VarianceOptions) -> Vec<String> {
    let find = |g: Group| fits.iter().find(|f| f.group == g).and_then(|f| f.estimated);
    let mut out = Vec::new();
    for [stat, kin] in [
        [Group::StaticLength, Group::KinematicLength],
        [Group::StaticSwivel, Group::KinematicSwivel],
        [Group::StaticAhrs, Group::KinematicAhrs],
    ] {
        let (Some(s), Some(k)) = (find(stat), find(kin)) else {
            continue;
        };
        let ratio = k / s;
        if ratio > v.inconsistency_ratio {
            out.push(format!(
                "the kinematic samples' {}s are inconsistent with the static ones: sigma {} against {} (ratio {ratio:.1} > {}); their weight follows",
                &kin.name()[..kin.name().find('_').unwrap_or(0)],
                kin.show(k),
                stat.show(s),
                v.inconsistency_ratio,
            ));
        }
    }
    out
}

/// Solve, re-estimate the weights, solve again from there, until the
/// weights settle.
pub(crate) fn solve(
    p: &Problem,
    guess: Vec<[f64; 6]>,
    opts: SolveOptions,
    v: &VarianceOptions,
) -> Result<super::Solved, Error> {
    let mut rw = RowWeights::prior(&p.weights);
    let mut fit = p.fit(guess, p.no_rates(), opts, &rw)?;
    let mut at = p.analyse(&fit, &rw)?;
    let mut solves = 1;
    let mut settled = false;
    // Foerstner's iteration converges slowly for a group whose rows mostly
    // fix their own poses (leverages near 1): its log sigma then moves
    // geometrically, and Aitken's extrapolation from the last two steps
    // jumps to the limit (every third solve, the ratio at most 0.9).
    let mut used = vec![rw.sigma];
    let mut since_jump = 0;
    while solves < v.max_solves {
        let (mut next, change) = reweight(p, &at, &rw, v);
        if change < v.tolerance {
            settled = true;
            break;
        }
        since_jump += 1;
        if since_jump >= 3 {
            since_jump = 0;
            let [before, last] = [used[used.len() - 2], used[used.len() - 1]];
            for g in GROUPS {
                let i = g as usize;
                let (y0, y1, y2) = (before[i].ln(), last[i].ln(), next.sigma[i].ln());
                let ratio = (y2 - y1) / (y1 - y0);
                if ratio.is_finite() && ratio > 0.0 {
                    let ratio = ratio.min(0.9);
                    let jump = (y2 + (y2 - y1) * ratio / (1.0 - ratio)).exp();
                    next.sigma[i] = jump.max(g.prior(&p.weights));
                }
            }
        }
        used.push(next.sigma);
        rw = next;
        fit = p.fit(
            std::mem::take(&mut fit.x),
            std::mem::take(&mut fit.rates),
            opts,
            &rw,
        )?;
        at = p.analyse(&fit, &rw)?;
        solves += 1;
    }
    let mut warnings = consistency(&group_fits(p, &at, &rw, v.huber), v);
    if !settled {
        warnings.push(format!(
            "the weights did not settle in {solves} solves (tolerance {})",
            v.tolerance
        ));
    }
    let estimate = p.estimate(&fit, &at, &rw, solves, warnings)?;
    Ok(super::Solved { estimate, fit, rw })
}
