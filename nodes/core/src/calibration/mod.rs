//! Initial-pose self-calibration of cable robots with swivel pulleys
//! ([UACDPR Sect. 3]): the nonlinear weighted least squares of
//! [UACDPR Eqs. 13-17] over X = [zeta_0, zeta_1, ..., zeta_k].
//!
//! Each measurement pose couples only with the initial pose, so the normal
//! equations are block-arrowhead; Levenberg-Marquardt steps are solved
//! through the Schur complement on zeta_0 (6 x 6), and cost grows linearly
//! with k. The covariance of zeta_0 is the inverse of that Schur complement
//! at the solution (the residuals are already weighted, [UACDPR Eq. 17]).
//!
//! Sensor sets: `Tlse` (tensions, lengths, swivels, AHRS: every measurement
//! pose an equilibrium), `Lse` (no tensions), `Unified` (the paper's future
//! work: tension residuals at the detected equilibria, kinematic residuals
//! at every sample).

pub mod acquisition;
pub mod agreement;
pub mod crossval;
pub mod extract;
pub mod model;
pub mod simulated;
pub mod variance;

use nalgebra::{DMatrix, DVector, Matrix6, SymmetricEigen, Vector3, Vector6};

/// The global unknowns (G of them): zeta_0, the AHRS yaw drift rate [rad/s]
/// and each cable's creep [m/(N s)], the last two held at 0 by a stiff prior
/// where not estimated.
type MatG = DMatrix<f64>;
type VecG = DVector<f64>;

use crate::error::Error;
use crate::model::statics::direct_static;
use crate::model::{CableState, EulerConvention, Geometry, Robot, wrap_angle as wrap};
use crate::solve::{LmOptions, levenberg_marquardt};
use model::{PoseModel, evaluate};
use variance::RowWeights;
pub use variance::{Group, GroupFit, VarianceOptions, Weighting};

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SensorSet {
    Tlse,
    Lse,
    Unified,
}

impl SensorSet {
    pub fn parse(s: &str) -> Option<Self> {
        match s {
            "tlse" => Some(Self::Tlse),
            "lse" => Some(Self::Lse),
            "unified" => Some(Self::Unified),
            _ => None,
        }
    }

    pub fn name(self) -> &'static str {
        match self {
            Self::Tlse => "tlse",
            Self::Lse => "lse",
            Self::Unified => "unified",
        }
    }
}

/// Maximum expected errors (standard deviations) of [UACDPR Eq. 17].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Weights {
    /// [N]
    pub tension: f64,
    /// [m]
    pub length: f64,
    /// [rad]
    pub swivel: f64,
    /// [rad]
    pub euler: f64,
}

impl Default for Weights {
    /// The values of [UACDPR Eq. 18]: 10 N, 0.01 m, 1 deg, 2 deg.
    fn default() -> Self {
        Self {
            tension: 10.0,
            length: 0.01,
            swivel: 1f64.to_radians(),
            euler: 2f64.to_radians(),
        }
    }
}

/// One reading of the incremental sensors. Lengths and swivels are
/// increments from any fixed reference (the calibration re-references them
/// to the initial sample); roll and pitch are absolute (gravity), yaw an
/// increment; tensions in N.
#[derive(Debug, Clone, PartialEq)]
pub struct Sample {
    pub t: f64,
    pub lengths: Vec<f64>,
    pub swivels: Vec<f64>,
    pub roll: f64,
    pub pitch: f64,
    pub yaw: f64,
    pub tensions: Vec<f64>,
    /// A static equilibrium: the model tensions [UACDPR Eq. 10] hold here.
    pub equilibrium: bool,
    /// Per cable, the rate of its length and swivel readings at t [m/s,
    /// rad/s] (differences over the log's neighbouring samples; empty where
    /// not known): what a stream read late is off by, per second of delay.
    pub length_rates: Vec<f64>,
    pub swivel_rates: Vec<f64>,
}

#[derive(Debug, Clone, Copy)]
pub struct SolveOptions {
    pub max_iterations: usize,
    /// Stop when the relative cost decrease is below this.
    pub cost_tol: f64,
    /// Stop when every step component is below this.
    pub step_tol: f64,
}

impl Default for SolveOptions {
    fn default() -> Self {
        Self {
            max_iterations: 200,
            cost_tol: 1e-12,
            step_tol: 1e-10,
        }
    }
}

/// Per-block RMS of the residuals at the solution, in physical units.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct ResidualRms {
    pub tension: Option<f64>,
    pub length: f64,
    pub swivel: f64,
    pub euler: f64,
}

#[derive(Debug, Clone)]
pub struct Estimate {
    pub zeta0: [f64; 6],
    pub poses: Vec<[f64; 6]>,
    /// l_0, sigma_0, chi_0 derived from zeta_0 by inverse kinematics.
    pub l0: Vec<f64>,
    pub sigma0: Vec<f64>,
    pub chi0: f64,
    /// Covariance of zeta_0 (6 x 6, row-major).
    pub covariance: [[f64; 6]; 6],
    /// h(X) = 1/2 F^T W F [UACDPR Eq. 14].
    pub cost: f64,
    pub iterations: usize,
    pub rms: ResidualRms,
    /// The AHRS yaw drift rate [rad/s] (0 unless estimated).
    pub yaw_drift: f64,
    /// Each cable's creep [m per N s]: it grows by this times the integral
    /// of its tension, unseen by its encoder (0 unless estimated).
    pub creep: Vec<f64>,
    /// Each cable's compliance [m per N]: it stretches by this times its
    /// tension's change from t0, unseen by its encoder (0 unless estimated).
    pub stretch: Vec<f64>,
    /// Each encoder's scale error: it reads its cable's paid-out length
    /// times 1 + this (a drum radius off by this fraction; 0 unless
    /// estimated).
    pub drum_scale: Vec<f64>,
    /// The AHRS's roll and pitch bias [rad]: it reads the true angle plus
    /// this (0 unless estimated).
    pub ahrs_bias: [f64; 2],
    /// The motor and the swivel encoders' latency against the load cells
    /// and the AHRS [s]: each reads at t what it measured at t minus this
    /// (0 unless estimated).
    pub latency: [f64; 2],
    /// How the residuals were weighted.
    pub weighting: Weighting,
    /// Per sensor group: rows, redundancy, a-priori and used sigma, RMS.
    pub groups: Vec<GroupFit>,
    /// Solves with re-estimated weights (1 with fixed weights).
    pub reweightings: usize,
    /// What the consistency check between the groups found.
    pub warnings: Vec<String>,
}

/// The calibration problem: robot, convention, what is measured.
pub struct Problem<'a> {
    pub robot: &'a Robot,
    pub geometry: &'a Geometry,
    pub conv: EulerConvention,
    pub set: SensorSet,
    pub weights: Weights,
    /// The sample of the initial pose (t0).
    pub initial: &'a Sample,
    /// The measurement samples (poses 1..k).
    pub samples: &'a [Sample],
    /// Also the initial sample's own tension and roll/pitch residuals.
    pub initial_residuals: bool,
    /// Estimate the AHRS yaw drift rate (otherwise it is held at 0).
    pub estimate_yaw_drift: bool,
    /// Estimate each cable's compliance c [m/N]: its encoder misses
    /// c * (tension - tension at t0), the stretch the rigid model lacks
    /// (otherwise c is held at 0). Needs the tensions of every sample.
    pub estimate_stretch: bool,
    /// Estimate each cable's creep: linear creep, the elongation rate
    /// proportional to the tension, so the encoder reads the length minus
    /// c * integral of tau dt from t0 (otherwise c is held at 0). Needs the
    /// tensions of every sample.
    pub estimate_creep: bool,
    /// Estimate each encoder's scale error s: it reads the paid-out length
    /// times 1 + s (a drum radius error; otherwise s is held at 0).
    pub estimate_drum_scale: bool,
    /// Estimate the AHRS's roll and pitch bias (a gravity reference off
    /// level; otherwise held at 0). Needs the tension rows (tlse or
    /// unified; lse refuses it).
    pub estimate_ahrs_bias: bool,
    /// Estimate the motor and the swivel encoders' latency (each stream
    /// read late by a constant delay; otherwise held at 0). Needs moving
    /// samples with their rates (`Sample::length_rates`, `swivel_rates`).
    pub estimate_latency: bool,
    /// `weights` as they are, or as the start of their estimation.
    pub weighting: Weighting,
}

/// Names the components of a weak direction (`index`: the unknown of each).
fn direction(v: &DVector<f64>, index: &[usize], name: impl Fn(usize) -> String) -> String {
    let parts: Vec<String> = (0..v.len())
        .filter(|&i| v[i].abs() > 0.3)
        .map(|i| format!("{} {:+.2}", name(index[i]), v[i]))
        .collect();
    parts.join(", ")
}

/// Smallest/largest eigenvalue ratio and the weakest direction of a
/// symmetric matrix; rows and columns from `scaled` on (the drift rates and
/// creeps, whose units are far from m and rad) scaled to the mean diagonal
/// of the others first, so their units do not count as weakness.
fn conditioning(mut m: DMatrix<f64>, scaled: usize) -> (f64, DVector<f64>) {
    let n = m.nrows();
    if scaled < n && scaled > 0 {
        let reference = (0..scaled).map(|i| m[(i, i)]).sum::<f64>() / scaled as f64;
        let factor: Vec<f64> = (0..n)
            .map(|i| {
                if i < scaled || m[(i, i)] <= 0.0 {
                    1.0
                } else {
                    (reference / m[(i, i)]).sqrt()
                }
            })
            .collect();
        for i in 0..n {
            for j in 0..n {
                m[(i, j)] *= factor[i] * factor[j];
            }
        }
    }
    let eig = SymmetricEigen::new(m);
    let (mut lo, mut hi, mut at) = (f64::INFINITY, 0.0f64, 0);
    for (i, &v) in eig.eigenvalues.iter().enumerate() {
        if v < lo {
            lo = v;
            at = i;
        }
        hi = hi.max(v.abs());
    }
    let rcond = if hi > 0.0 { lo.max(0.0) / hi } else { 0.0 };
    (rcond, eig.eigenvectors.column(at).into_owned())
}

/// Below this, a direction of the normal matrix counts as unobservable.
const RCOND_MIN: f64 = 1e-10;

struct Blocks {
    /// Rows of the global unknowns only: the initial sample's own (its
    /// tensions and roll/pitch) and the priors on the drift rates.
    r0: DVector<f64>,
    j00: DMatrix<f64>,
    /// Per sample: residual, d r / d zeta_i, d r / d [zeta_0, rates].
    r: Vec<DVector<f64>>,
    jii: Vec<DMatrix<f64>>,
    j0i: Vec<DMatrix<f64>>,
}

/// A converged Levenberg-Marquardt run.
pub(crate) struct Fit {
    pub(crate) x: Vec<[f64; 6]>,
    /// The yaw drift rate, then each cable's creep.
    pub(crate) rates: Vec<f64>,
    cost: f64,
    iterations: usize,
}

/// A solve's estimate, with the solution and the row weights it ended with.
pub(crate) struct Solved {
    pub(crate) estimate: Estimate,
    pub(crate) fit: Fit,
    pub(crate) rw: RowWeights,
}

/// The normal equations at a solution.
pub(crate) struct Analysis {
    covariance: [[f64; 6]; 6],
    /// Weighted residuals and leverages, per sample and row.
    pub(crate) residuals: Vec<DVector<f64>>,
    pub(crate) leverage: Vec<Vec<f64>>,
    /// Per sample, d zeta_0 / d (weighted row) (6 x rows): S^-1 u.
    pub(crate) influence: Vec<DMatrix<f64>>,
}

impl<'a> Problem<'a> {
    fn n(&self) -> usize {
        self.geometry.len()
    }

    /// The blocks of unknowns beside zeta_0 and the yaw drift, in the
    /// order of the rates after the drift: (estimated, size, name).
    fn rate_blocks(&self) -> [(bool, usize, &'static str); 5] {
        let n = self.n();
        [
            (self.estimate_creep, n, "creep"),
            (self.estimate_stretch, n, "compliance"),
            (self.estimate_drum_scale, n, "drum scale"),
            (self.estimate_ahrs_bias, 2, "AHRS bias"),
            (self.estimate_latency, 2, "latency"),
        ]
    }

    /// Global unknowns: zeta_0, the yaw drift, then the creeps, the
    /// compliances, the drum scales, the AHRS bias and the encoders'
    /// latencies, each block only when estimated (held ones would cost a
    /// column each).
    fn globals(&self) -> usize {
        let blocks = self.rate_blocks();
        7 + blocks.iter().filter(|b| b.0).map(|b| b.1).sum::<usize>()
    }

    /// Index among the rates (yaw drift first) of the first unknown of
    /// block `which` of `rate_blocks`, where estimated.
    fn block_at(&self, which: usize) -> Option<usize> {
        let blocks = self.rate_blocks();
        let before: usize = blocks[..which].iter().filter(|b| b.0).map(|b| b.1).sum();
        blocks[which].0.then_some(1 + before)
    }

    fn creep_at(&self) -> Option<usize> {
        self.block_at(0)
    }

    fn stretch_at(&self) -> Option<usize> {
        self.block_at(1)
    }

    fn scale_at(&self) -> Option<usize> {
        self.block_at(2)
    }

    fn bias_at(&self) -> Option<usize> {
        self.block_at(3)
    }

    fn latency_at(&self) -> Option<usize> {
        self.block_at(4)
    }

    /// The name of global unknown `i`.
    fn global_name(&self, i: usize) -> String {
        const NAMES: [&str; 7] = ["x", "y", "z", "roll", "pitch", "yaw", "yaw drift"];
        if let Some(name) = NAMES.get(i) {
            return name.to_string();
        }
        let rate = i - 6;
        for (which, (_, _, name)) in self.rate_blocks().iter().enumerate().rev() {
            match self.block_at(which) {
                Some(at) if rate >= at && which == 3 => {
                    return format!("AHRS {} bias", ["roll", "pitch"][rate - at]);
                }
                Some(at) if rate >= at && which == 4 => {
                    return format!("{} encoders' latency", ["motor", "swivel"][rate - at]);
                }
                Some(at) if rate >= at => return format!("cable {} {name}", rate - at + 1),
                _ => {}
            }
        }
        format!("rate {rate}")
    }

    /// The values of rate block `at` (zeros where not estimated).
    fn block_values(rates: &[f64], at: Option<usize>, len: usize) -> Vec<f64> {
        at.map_or_else(|| vec![0.0; len], |at| rates[at..at + len].to_vec())
    }

    /// The drift rates at 0: the yaw's, then the creeps if estimated.
    fn no_rates(&self) -> Vec<f64> {
        vec![0.0; self.globals() - 6]
    }

    /// Per sample and cable, the integral of the tension from t0 [N s]
    /// (trapezoids over the samples in time order; none unless the creep is
    /// estimated).
    fn tension_impulses(&self) -> Vec<Vec<f64>> {
        let n = self.n();
        if !self.estimate_creep {
            return Vec::new();
        }
        let mut out = vec![vec![0.0; n]; self.samples.len()];
        let mut order: Vec<usize> = (0..self.samples.len()).collect();
        order.sort_by(|&a, &b| self.samples[a].t.total_cmp(&self.samples[b].t));
        let (mut last, mut acc) = (self.initial, vec![0.0; n]);
        for i in order {
            let s = &self.samples[i];
            for (c, a) in acc.iter_mut().enumerate() {
                *a += 0.5 * (s.tensions[c] + last.tensions[c]) * (s.t - last.t);
            }
            out[i].clone_from(&acc);
            last = s;
        }
        out
    }

    /// The global unknowns estimated (the others are held by their prior).
    fn free_globals(&self) -> Vec<usize> {
        let mut free: Vec<usize> = (0..6).collect();
        if self.estimate_yaw_drift {
            free.push(6);
        }
        free.extend(7..self.globals());
        free
    }

    fn has_tension_rows(&self, s: &Sample) -> bool {
        match self.set {
            SensorSet::Tlse => true,
            SensorSet::Lse => false,
            SensorSet::Unified => s.equilibrium,
        }
    }

    /// Rows per sample and unknowns: refuses data that cannot determine X.
    pub fn check(&self) -> Result<(), Error> {
        let n = self.n();
        if self.estimate_latency && self.set == SensorSet::Tlse {
            return Err(Error::NotEnoughData(
                "the encoders' latency is estimated from moving samples (lse or unified): \
                 tlse has only equilibria"
                    .into(),
            ));
        }
        if self.estimate_ahrs_bias && self.set == SensorSet::Lse {
            return Err(Error::NotEnoughData(
                "the AHRS bias is estimated against the tension rows (tlse or unified): in lse \
                 the tilt of every pose rests on the AHRS itself"
                    .into(),
            ));
        }
        for s in std::iter::once(self.initial).chain(self.samples) {
            let bad = |what: &'static str, got: usize| Error::SampleSize {
                t: s.t,
                what,
                got,
                expected: n,
            };
            if s.lengths.len() != n {
                return Err(bad("cable lengths", s.lengths.len()));
            }
            if s.swivels.len() != n {
                return Err(bad("swivel angles", s.swivels.len()));
            }
            if self.estimate_latency && s.length_rates.len() != n {
                return Err(bad("cable length rates", s.length_rates.len()));
            }
            if self.estimate_latency && s.swivel_rates.len() != n {
                return Err(bad("swivel rates", s.swivel_rates.len()));
            }
            let tensions = self.estimate_creep || self.estimate_stretch;
            if (self.has_tension_rows(s) || tensions) && s.tensions.len() != n {
                return Err(bad("tensions", s.tensions.len()));
            }
            let values = s.lengths.iter().chain(&s.swivels).chain(&s.tensions);
            if !values
                .chain([&s.roll, &s.pitch, &s.yaw, &s.t])
                .all(|v| v.is_finite())
            {
                return Err(Error::SampleNotFinite { t: s.t });
            }
        }
        let equations: usize = self
            .samples
            .iter()
            .map(|s| 2 * n + 3 + if self.has_tension_rows(s) { n } else { 0 })
            .sum();
        let unknowns = 6 * (self.samples.len() + 1);
        if self.samples.is_empty() || equations < unknowns {
            let per = 2 * n + 3 + if self.set == SensorSet::Tlse { n } else { 0 };
            let needed = (6usize).div_ceil(per.saturating_sub(6).max(1)).max(1);
            return Err(Error::TooFewPoses {
                set: self.set.name(),
                poses: self.samples.len(),
                equations,
                unknowns,
                per,
                needed,
            });
        }
        Ok(())
    }

    fn model(
        &self,
        zeta: &[f64; 6],
        tensions: bool,
        cables: &mut Vec<CableState>,
    ) -> Result<PoseModel, Error> {
        evaluate(self.robot, self.geometry, self.conv, zeta, tensions, cables)
    }

    /// The sensor group of each of a sample's rows, in the order of
    /// `blocks`: tensions (equilibria only), lengths, swivels, AHRS.
    pub(crate) fn row_groups(&self, s: &Sample) -> impl Iterator<Item = Group> + use<> {
        let n = self.n();
        let at_rest = self.has_tension_rows(s);
        let tensions = if at_rest { n } else { 0 };
        let kinds = Group::of_sample(at_rest);
        std::iter::repeat_n(Group::Tension, tensions)
            .chain(std::iter::repeat_n(kinds[0], n))
            .chain(std::iter::repeat_n(kinds[1], n))
            .chain(std::iter::repeat_n(kinds[2], 3))
    }

    /// Two rates from `at` on (an AHRS bias, the latencies), 0 if held.
    fn pair(rates: &[f64], at: Option<usize>) -> [f64; 2] {
        at.map_or([0.0; 2], |at| [rates[at], rates[at + 1]])
    }

    /// The global unknowns' own rows: the initial sample's (its tensions
    /// and roll/pitch, with `initial_residuals`) and the rates' priors.
    fn global_rows(
        &self,
        zeta0: &[f64; 6],
        m0: &PoseModel,
        rates: &[f64],
        jacobians: bool,
        rw: &RowWeights,
    ) -> (DVector<f64>, DMatrix<f64>) {
        let (n, ini) = (self.n(), self.initial);
        let t0_rows = self.initial_residuals && self.set != SensorSet::Lse;
        let bias = Self::pair(rates, self.bias_at());
        let own = if self.initial_residuals {
            2 + if t0_rows { n } else { 0 }
        } else {
            0
        };
        let globals = self.globals();
        let rows0 = own + globals - 6;
        let mut r0 = DVector::zeros(rows0);
        let mut j00 = DMatrix::zeros(if jacobians { rows0 } else { 0 }, globals);
        // The rates are held at 0 unless estimated (a stiff prior keeps one
        // code path); estimated, a prior of 1 rad/s or 1 m/s (no
        // information) keeps N definite; the drum scales, the AHRS bias and
        // the latencies, whose columns are of the order of the rows' own
        // errors, 1e3 (1 would pull them).
        let weak = [self.scale_at(), self.bias_at(), self.latency_at()];
        let weak_from = weak.into_iter().flatten().min();
        for (q, rate) in rates.iter().enumerate() {
            let estimated = q > 0 || self.estimate_yaw_drift;
            let sd = match weak_from {
                Some(at) if q >= at => 1e3,
                _ if estimated => 1.0,
                _ => 1e-12,
            };
            r0[own + q] = rate / sd;
            if jacobians {
                j00[(own + q, 6 + q)] = 1.0 / sd;
            }
        }
        if self.initial_residuals {
            let mut row = 0;
            if let Some((tau, dtau)) = &m0.tensions {
                let f = 1.0 / rw.sigma(Group::Tension);
                for c in 0..n {
                    r0[row] = (tau[c] - ini.tensions[c]) * f;
                    if jacobians {
                        for q in 0..6 {
                            j00[(row, q)] = dtau[(c, q)] * f;
                        }
                    }
                    row += 1;
                }
            }
            let f = 1.0 / rw.sigma(Group::StaticAhrs);
            r0[row] = wrap(zeta0[3] - ini.roll + bias[0]) * f;
            r0[row + 1] = wrap(zeta0[4] - ini.pitch + bias[1]) * f;
            if jacobians {
                j00[(row, 3)] = f;
                j00[(row + 1, 4)] = f;
                if let Some(at) = self.bias_at() {
                    j00[(row, 6 + at)] = f;
                    j00[(row + 1, 6 + at + 1)] = f;
                }
            }
        }
        (r0, j00)
    }

    /// Weighted residuals ([UACDPR Eq. 13], divided by the errors of
    /// [UACDPR Eq. 17], row by row as `rw` says) and their Jacobians,
    /// sample by sample.
    fn blocks(
        &self,
        x: &[[f64; 6]],
        rates: &[f64],
        jacobians: bool,
        rw: &RowWeights,
    ) -> Result<Blocks, Error> {
        let n = self.n();
        let mut cables = Vec::with_capacity(n);
        let ini = self.initial;
        let t0_rows = self.initial_residuals && self.set != SensorSet::Lse;
        let m0 = self.model(&x[0], t0_rows, &mut cables)?;
        let (r0, j00) = self.global_rows(&x[0], &m0, rates, jacobians, rw);
        // Where each block of rates sits, once (not per row).
        let (stretch_at, scale_at, bias_at, latency_at) = (
            self.stretch_at(),
            self.scale_at(),
            self.bias_at(),
            self.latency_at(),
        );
        let drift = rates[0];
        // The AHRS reads the true roll and pitch plus its bias.
        let bias = Self::pair(rates, bias_at);
        // The encoders read late: true reading at t = read + latency * rate.
        let latency = Self::pair(rates, latency_at);
        let late = |s: &Sample, c: usize, swivel: bool| -> f64 {
            let (now, then) = if swivel {
                (&s.swivel_rates, &ini.swivel_rates)
            } else {
                (&s.length_rates, &ini.length_rates)
            };
            now.get(c).unwrap_or(&0.0) - then.get(c).unwrap_or(&0.0)
        };
        let impulses = self.tension_impulses();
        let mut out = Blocks {
            r0,
            j00,
            r: Vec::with_capacity(self.samples.len()),
            jii: Vec::new(),
            j0i: Vec::new(),
        };
        for (i, s) in self.samples.iter().enumerate() {
            let z = &x[i + 1];
            let with_t = self.has_tension_rows(s);
            let [g_length, g_swivel, g_ahrs] = Group::of_sample(with_t);
            let mi = self.model(z, with_t, &mut cables)?;
            let rows = 2 * n + 3 + if with_t { n } else { 0 };
            let mut r = DVector::zeros(rows);
            let mut jii = DMatrix::zeros(if jacobians { rows } else { 0 }, 6);
            let mut j0i = DMatrix::zeros(if jacobians { rows } else { 0 }, self.globals());
            let dt = s.t - ini.t;
            let impulse = impulses.get(i);
            let mut row = 0;
            if let Some((tau, dtau)) = &mi.tensions {
                for c in 0..n {
                    let f = rw.factor(i, row, Group::Tension);
                    r[row] = (tau[c] - s.tensions[c]) * f;
                    if jacobians {
                        for q in 0..6 {
                            jii[(row, q)] = dtau[(c, q)] * f;
                        }
                    }
                    row += 1;
                }
            }
            for c in 0..n {
                let f = rw.factor(i, row, g_length);
                // The encoder misses the creep: true increment = read + creep.
                let creep = impulse.map_or(0.0, |e| rates[1 + c] * e[c]);
                // And the stretch: + compliance * (tension - tension at t0).
                let pull = s.tensions.get(c).map_or(0.0, |t| t - ini.tensions[c]);
                let stretch = stretch_at.map_or(0.0, |at| rates[at + c] * pull);
                // The drum pays out the read increment over 1 + its scale error.
                let read = s.lengths[c] - ini.lengths[c] + latency[0] * late(s, c, false);
                let scale = 1.0 + scale_at.map_or(0.0, |at| rates[at + c]);
                let dl = read / scale + creep + stretch;
                r[row] = (mi.lengths[c] - m0.lengths[c] - dl) * f;
                if jacobians {
                    for q in 0..6 {
                        jii[(row, q)] = mi.dl[(c, q)] * f;
                        j0i[(row, q)] = -m0.dl[(c, q)] * f;
                    }
                    if let Some(e) = impulse {
                        j0i[(row, 7 + c)] = -e[c] * f;
                    }
                    if let Some(at) = stretch_at {
                        j0i[(row, 6 + at + c)] = -pull * f;
                    }
                    if let Some(at) = scale_at {
                        j0i[(row, 6 + at + c)] = read / (scale * scale) * f;
                    }
                    if let Some(at) = latency_at {
                        j0i[(row, 6 + at)] = -late(s, c, false) / scale * f;
                    }
                }
                row += 1;
            }
            for c in 0..n {
                let f = rw.factor(i, row, g_swivel);
                let ds = s.swivels[c] - ini.swivels[c] + latency[1] * late(s, c, true);
                r[row] = wrap(mi.sigma[c] - m0.sigma[c] - ds) * f;
                if jacobians {
                    for q in 0..6 {
                        jii[(row, q)] = mi.dsigma[(c, q)] * f;
                        j0i[(row, q)] = -m0.dsigma[(c, q)] * f;
                    }
                    if let Some(at) = latency_at {
                        j0i[(row, 6 + at + 1)] = -late(s, c, true) * f;
                    }
                }
                row += 1;
            }
            let f: [f64; 3] = std::array::from_fn(|a| rw.factor(i, row + a, g_ahrs));
            r[row] = wrap(z[3] - s.roll + bias[0]) * f[0];
            r[row + 1] = wrap(z[4] - s.pitch + bias[1]) * f[1];
            // The AHRS yaw increment drifts: true increment = measured - drift dt.
            r[row + 2] = wrap(z[5] - x[0][5] - (s.yaw - ini.yaw) + drift * dt) * f[2];
            if jacobians {
                jii[(row, 3)] = f[0];
                jii[(row + 1, 4)] = f[1];
                jii[(row + 2, 5)] = f[2];
                j0i[(row + 2, 5)] = -f[2];
                j0i[(row + 2, 6)] = dt * f[2];
                if let Some(at) = bias_at {
                    j0i[(row, 6 + at)] = f[0];
                    j0i[(row + 1, 6 + at + 1)] = f[1];
                }
            }
            out.r.push(r);
            if jacobians {
                out.jii.push(jii);
                out.j0i.push(j0i);
            }
        }
        Ok(out)
    }

    fn cost(&self, x: &[[f64; 6]], rates: &[f64], rw: &RowWeights) -> Option<f64> {
        self.blocks(x, rates, false, rw).ok().map(|b| {
            0.5 * (b.r0.norm_squared() + b.r.iter().map(|r| r.norm_squared()).sum::<f64>())
        })
    }

    /// Levenberg-Marquardt from `guess` = [zeta_0, zeta_1..zeta_k], the
    /// residuals weighted as `self.weighting` says.
    pub fn solve(&self, guess: Vec<[f64; 6]>, opts: SolveOptions) -> Result<Estimate, Error> {
        self.check()?;
        if guess.len() != self.samples.len() + 1 {
            return Err(Error::WrongSize {
                what: "guessed poses (initial + measurement)",
                expected: self.samples.len() + 1,
                got: guess.len(),
            });
        }
        self.solve_full(guess, opts).map(|s| s.estimate)
    }

    /// As `solve`, with the solution and the row weights it ended with.
    pub(crate) fn solve_full(
        &self,
        guess: Vec<[f64; 6]>,
        opts: SolveOptions,
    ) -> Result<Solved, Error> {
        match self.weighting {
            Weighting::Fixed => {
                let rw = RowWeights::prior(&self.weights);
                let fit = self.fit(guess, self.no_rates(), opts, &rw)?;
                let at = self.analyse(&fit, &rw)?;
                let estimate = self.estimate(&fit, &at, &rw, 1, Vec::new())?;
                Ok(Solved { estimate, fit, rw })
            }
            Weighting::Estimated(v) => variance::solve(self, guess, opts, &v),
        }
    }

    /// The Levenberg-Marquardt iteration with the row weights `rw`.
    fn fit(
        &self,
        guess: Vec<[f64; 6]>,
        rates: Vec<f64>,
        opts: SolveOptions,
        rw: &RowWeights,
    ) -> Result<Fit, Error> {
        let k = self.samples.len();
        let (mut x, mut rates) = (guess, rates);
        let mut cost = self.cost(&x, &rates, rw).ok_or(Error::NoConvergence {
            problem: "initial-pose calibration (the initial guess is outside the model's domain)",
            iterations: 0,
            residual: f64::INFINITY,
        })?;
        let mut lambda = 1e-3;
        let mut nu = 2.0;
        let mut iterations = 0;
        let mut converged = false;
        while iterations < opts.max_iterations {
            iterations += 1;
            let b = self.blocks(&x, &rates, true, rw)?;
            // Block-arrowhead normal equations.
            let mut n00: MatG = b.j00.tr_mul(&b.j00);
            let mut g0: VecG = b.j00.tr_mul(&b.r0);
            let mut nii = Vec::with_capacity(k);
            let mut n0i = Vec::with_capacity(k);
            let mut gi = Vec::with_capacity(k);
            for i in 0..k {
                let (jii, j0i, r) = (&b.jii[i], &b.j0i[i], &b.r[i]);
                n00 += j0i.tr_mul(j0i);
                g0 += j0i.tr_mul(r);
                nii.push(Matrix6::from_iterator(jii.tr_mul(jii).iter().copied()));
                n0i.push(j0i.tr_mul(jii));
                gi.push(Vector6::from_iterator(jii.tr_mul(r).iter().copied()));
            }
            let gmax = gi.iter().map(|g| g.amax()).fold(g0.amax(), f64::max);
            if gmax < 1e-12 {
                converged = true;
                break;
            }
            // Try steps with growing damping until one lowers the cost.
            let mut accepted = false;
            loop {
                let Some((d0, di)) = schur_step(&n00, &g0, &nii, &n0i, &gi, lambda) else {
                    lambda *= nu;
                    nu *= 2.0;
                    if lambda > 1e16 {
                        break;
                    }
                    continue;
                };
                let small =
                    d0.amax() < opts.step_tol && di.iter().all(|d| d.amax() < opts.step_tol);
                let mut trial = x.clone();
                for q in 0..6 {
                    trial[0][q] += d0[q];
                }
                let trial_rates: Vec<f64> = rates
                    .iter()
                    .enumerate()
                    .map(|(q, r)| r + d0[6 + q])
                    .collect();
                for (i, d) in di.iter().enumerate() {
                    for q in 0..6 {
                        trial[i + 1][q] += d[q];
                    }
                }
                match self.cost(&trial, &trial_rates, rw) {
                    Some(c) if c <= cost => {
                        // Gain ratio: predicted = -(d.g) - 1/2 d^T N d.
                        let mut dg = d0.dot(&g0);
                        let mut dnd = d0.dot(&(&n00 * &d0));
                        for i in 0..k {
                            dg += di[i].dot(&gi[i]);
                            dnd += di[i].dot(&(nii[i] * di[i]))
                                + 2.0
                                    * d0.dot(
                                        &(&n0i[i] * DVector::from_column_slice(di[i].as_slice())),
                                    );
                        }
                        let predicted = -dg - 0.5 * dnd;
                        let rho = if predicted > 0.0 {
                            (cost - c) / predicted
                        } else {
                            0.0
                        };
                        lambda *= (1.0f64 / 3.0).max(1.0 - (2.0 * rho - 1.0).powi(3));
                        nu = 2.0;
                        let relative = (cost - c) / cost.max(f64::MIN_POSITIVE);
                        x = trial;
                        rates = trial_rates;
                        cost = c;
                        accepted = true;
                        if small || relative < opts.cost_tol {
                            converged = true;
                        }
                        break;
                    }
                    _ if small => {
                        converged = true;
                        break;
                    }
                    _ => {
                        lambda *= nu;
                        nu *= 2.0;
                        if lambda > 1e16 {
                            break;
                        }
                    }
                }
            }
            if converged || !accepted {
                converged = converged || lambda > 1e16;
                break;
            }
        }
        if !converged {
            return Err(Error::NoConvergence {
                problem: "initial-pose calibration",
                iterations,
                residual: (2.0 * cost).sqrt(),
            });
        }
        Ok(Fit {
            x,
            rates,
            cost,
            iterations,
        })
    }

    /// The undamped normal equations at a solution: observability, the
    /// covariance of zeta_0, each row's weighted residual and leverage.
    fn analyse(&self, fit: &Fit, rw: &RowWeights) -> Result<Analysis, Error> {
        let k = self.samples.len();
        let b = self.blocks(&fit.x, &fit.rates, true, rw)?;
        let mut n00: MatG = b.j00.tr_mul(&b.j00);
        let mut nii = Vec::with_capacity(k);
        let mut n0i = Vec::with_capacity(k);
        for i in 0..k {
            let (jii, j0i) = (&b.jii[i], &b.j0i[i]);
            n00 += j0i.tr_mul(j0i);
            nii.push(Matrix6::from_iterator(jii.tr_mul(jii).iter().copied()));
            n0i.push(j0i.tr_mul(jii));
        }
        let mut schur = n00;
        let mut inverses = Vec::with_capacity(k);
        for i in 0..k {
            let (rcond, dir) =
                conditioning(DMatrix::from_iterator(6, 6, nii[i].iter().copied()), 6);
            if rcond < RCOND_MIN {
                return Err(Error::Unobservable {
                    what: format!(
                        "measurement pose {} (t = {} s) along {}",
                        i + 1,
                        self.samples[i].t,
                        direction(&dir, &[0, 1, 2, 3, 4, 5], |i| self.global_name(i))
                    ),
                    rcond,
                });
            }
            let inv = DMatrix::from_iterator(
                6,
                6,
                nii[i]
                    .try_inverse()
                    .expect("checked well-conditioned")
                    .iter()
                    .copied(),
            );
            let y = &n0i[i] * &inv;
            schur -= &y * n0i[i].transpose();
            inverses.push(inv);
        }
        // The held rates' rows are their stiff priors: leave them out.
        let free = self.free_globals();
        let schur = schur.select_rows(&free).select_columns(&free);
        let (rcond, dir) = conditioning(schur.clone(), 6);
        if rcond < RCOND_MIN {
            return Err(Error::Unobservable {
                what: format!(
                    "initial pose along {}",
                    direction(&dir, &free, |i| self.global_name(i))
                ),
                rcond,
            });
        }
        let cov = schur.try_inverse().expect("checked well-conditioned");
        let mut covariance = [[0.0; 6]; 6];
        for (r, row) in covariance.iter_mut().enumerate() {
            for (c, v) in row.iter_mut().enumerate() {
                *v = cov[(r, c)];
            }
        }
        let (leverage, influence) = leverages(&b, &inverses, &n0i, &cov, &free);
        Ok(Analysis {
            covariance,
            residuals: b.r,
            leverage,
            influence,
        })
    }

    /// The result of a fit with the row weights `rw`.
    fn estimate(
        &self,
        fit: &Fit,
        at: &Analysis,
        rw: &RowWeights,
        reweightings: usize,
        warnings: Vec<String>,
    ) -> Result<Estimate, Error> {
        let mut cables = Vec::new();
        let m0 = self.model(&fit.x[0], false, &mut cables)?;
        let rms = self.rms(&fit.x, &fit.rates)?;
        Ok(Estimate {
            zeta0: fit.x[0],
            poses: fit.x[1..].to_vec(),
            l0: m0.lengths.iter().copied().collect(),
            sigma0: m0.sigma.iter().copied().collect(),
            chi0: fit.x[0][5],
            covariance: at.covariance,
            cost: fit.cost,
            iterations: fit.iterations,
            rms,
            yaw_drift: fit.rates[0],
            creep: Self::block_values(&fit.rates, self.creep_at(), self.n()),
            stretch: Self::block_values(&fit.rates, self.stretch_at(), self.n()),
            drum_scale: Self::block_values(&fit.rates, self.scale_at(), self.n()),
            ahrs_bias: Self::pair(&fit.rates, self.bias_at()),
            latency: Self::pair(&fit.rates, self.latency_at()),
            weighting: self.weighting,
            groups: variance::group_fits(
                self,
                at,
                rw,
                match self.weighting {
                    Weighting::Estimated(v) => v.huber,
                    Weighting::Fixed => None,
                },
            ),
            reweightings,
            warnings,
        })
    }

    fn rms(&self, x: &[[f64; 6]], rates: &[f64]) -> Result<ResidualRms, Error> {
        let n = self.n();
        let b = self.blocks(x, rates, false, &RowWeights::prior(&self.weights))?;
        let (mut t, mut nt, mut l, mut s, mut e) = (0.0, 0usize, 0.0, 0.0, 0.0);
        for (i, r) in b.r.iter().enumerate() {
            let mut row = 0;
            if self.has_tension_rows(&self.samples[i]) {
                t += r.rows(0, n).norm_squared();
                nt += n;
                row = n;
            }
            l += r.rows(row, n).norm_squared();
            s += r.rows(row + n, n).norm_squared();
            e += r.rows(row + 2 * n, 3).norm_squared();
        }
        let k = b.r.len() as f64;
        let w = &self.weights;
        Ok(ResidualRms {
            tension: (nt > 0).then(|| (t / nt as f64).sqrt() * w.tension),
            length: (l / (k * n as f64)).sqrt() * w.length,
            swivel: (s / (k * n as f64)).sqrt() * w.swivel,
            euler: (e / (k * 3.0)).sqrt() * w.euler,
        })
    }
}

/// Each row's leverage and its influence on zeta_0. Leverage of a row with
/// Jacobian [a (global), b (its pose)]: with N^-1 of the block-arrowhead
/// N, h = u^T S^-1 u + b^T N_ii^-1 b, u = a - N_0i N_ii^-1 b (S the Schur
/// complement on the free globals, `cov` its inverse). The same S^-1 u,
/// its zeta_0 part, is the row's influence: d zeta_0 / d y = S^-1 u /
/// sigma (up to sign; the agreement test's cross-covariance).
fn leverages(
    b: &Blocks,
    inverses: &[DMatrix<f64>],
    n0i: &[DMatrix<f64>],
    cov: &DMatrix<f64>,
    free: &[usize],
) -> (Vec<Vec<f64>>, Vec<DMatrix<f64>>) {
    let k = b.r.len();
    let mut leverage = Vec::with_capacity(k);
    let mut influence = Vec::with_capacity(k);
    for i in 0..k {
        let rows = b.r[i].len();
        let mut lev = Vec::with_capacity(rows);
        let mut inf = DMatrix::zeros(6, rows);
        for row in 0..rows {
            let bj = b.jii[i].row(row).transpose();
            let aj = b.j0i[i].row(row).transpose();
            let y = &inverses[i] * &bj;
            let u = (aj - &n0i[i] * &y).select_rows(free);
            let su = cov * &u;
            lev.push(u.dot(&su) + bj.dot(&y));
            inf.set_column(row, &su.rows(0, 6));
        }
        leverage.push(lev);
        influence.push(inf);
    }
    (leverage, influence)
}

/// One damped step: (N + lambda diag(N)) d = -g solved through the Schur
/// complement on the global unknowns. None when a block is not positive
/// definite.
fn schur_step(
    n00: &MatG,
    g0: &VecG,
    nii: &[Matrix6<f64>],
    n0i: &[MatG],
    gi: &[Vector6<f64>],
    lambda: f64,
) -> Option<(VecG, Vec<Vector6<f64>>)> {
    let damp = |m: &Matrix6<f64>| {
        let mut d = *m;
        for q in 0..6 {
            d[(q, q)] += lambda * m[(q, q)].max(1e-9);
        }
        d
    };
    let mut s = n00.clone();
    for q in 0..s.nrows() {
        s[(q, q)] += lambda * n00[(q, q)].max(1e-9);
    }
    let mut rhs = -g0;
    let mut chols = Vec::with_capacity(nii.len());
    for i in 0..nii.len() {
        let chol = damp(&nii[i]).cholesky()?;
        let inv = DMatrix::from_iterator(6, 6, chol.inverse().iter().copied());
        let y = &n0i[i] * &inv;
        s -= &y * n0i[i].transpose();
        rhs += &n0i[i] * DVector::from_column_slice(chol.solve(&gi[i]).as_slice());
        chols.push(chol);
    }
    let d0 = s.cholesky()?.solve(&rhs);
    let di = chols
        .iter()
        .enumerate()
        .map(|(i, c)| {
            let coupling = n0i[i].tr_mul(&d0);
            c.solve(&(-gi[i] - Vector6::from_column_slice(coupling.as_slice())))
        })
        .collect();
    Some((d0, di))
}

/// Initial guess as [UACDPR Sect. 3.3]: zeta_0 from the direct static problem with
/// the initial tensions; each measurement pose by a pose estimation from
/// l0_guess + dl, sigma0_guess + dsigma and the AHRS, in sequence (each from
/// the previous one). Needs no ideal poses.
pub fn initial_guess(problem: &Problem) -> Result<Vec<[f64; 6]>, Error> {
    problem.check()?;
    let (robot, geometry, conv) = (problem.robot, problem.geometry, problem.conv);
    let ini = problem.initial;
    let n = geometry.len();
    // Below the pulleys' centroid: where a hanging EE is.
    let c = geometry.pulleys.iter().map(|p| p.d).sum::<Vector3<f64>>() / n as f64;
    let mut zeta0 = None;
    let mut last_err = None;
    for drop in [1.0, 0.6, 1.4, 0.3, 1.8] {
        let guess = [c.x, c.y, c.z - drop, ini.roll, ini.pitch, 0.0];
        let attempt = if ini.tensions.len() == n {
            direct_static(robot, geometry, &ini.tensions, conv, &guess).map(|s| {
                let z = s.pose.zeta(conv);
                [z[0], z[1], z[2], s.euler.x, s.euler.y, s.euler.z]
            })
        } else {
            Err(Error::NotEnoughData(
                "the initial sample has no tensions: the direct static problem [UACDPR Sect. 3.3] needs them".into(),
            ))
        };
        match attempt {
            Ok(z) => {
                zeta0 = Some(z);
                break;
            }
            Err(e) => last_err = Some(e),
        }
    }
    let zeta0 = zeta0.ok_or_else(|| last_err.expect("tried at least once"))?;
    let mut cables = Vec::with_capacity(n);
    let m0 = problem.model(&zeta0, false, &mut cables)?;
    let mut out = vec![zeta0];
    let mut previous = zeta0;
    for s in problem.samples {
        let z = kinematic_pose(problem, &m0, &zeta0, s, &previous)?;
        out.push(z);
        previous = z;
    }
    Ok(out)
}

/// A sample's pose from its kinematic sensors alone, given the initial
/// pose (its model `m0`): lengths l_0 + dl, swivels sigma_0 + dsigma and
/// the AHRS, weighted by [UACDPR Eq. 17], from `guess`. An inconsistent fit
/// that stopped moving still gives its last pose.
fn kinematic_pose(
    problem: &Problem,
    m0: &PoseModel,
    zeta0: &[f64; 6],
    s: &Sample,
    guess: &[f64; 6],
) -> Result<[f64; 6], Error> {
    let (geometry, conv, ini) = (problem.geometry, problem.conv, problem.initial);
    let n = geometry.len();
    let w = &problem.weights;
    let mut cables = Vec::with_capacity(n);
    let l_ref: Vec<f64> = (0..n)
        .map(|c| m0.lengths[c] + s.lengths[c] - ini.lengths[c])
        .collect();
    let s_ref: Vec<f64> = (0..n)
        .map(|c| m0.sigma[c] + s.swivels[c] - ini.swivels[c])
        .collect();
    let yaw = zeta0[5] + s.yaw - ini.yaw;
    let mut residual = |z: &DVector<f64>| -> Option<DVector<f64>> {
        let zeta = [z[0], z[1], z[2], z[3], z[4], z[5]];
        let pose = crate::model::Pose::from_zeta(&zeta, conv);
        geometry.inverse_kinematics_into(&pose, &mut cables).ok()?;
        let mut r = DVector::zeros(2 * n + 3);
        for c in 0..n {
            r[c] = (cables[c].length - l_ref[c]) / w.length;
            r[n + c] = wrap(cables[c].sigma - s_ref[c]) / w.swivel;
        }
        r[2 * n] = wrap(z[3] - s.roll) / w.euler;
        r[2 * n + 1] = wrap(z[4] - s.pitch) / w.euler;
        r[2 * n + 2] = wrap(z[5] - yaw) / w.euler;
        Some(r)
    };
    let x = match levenberg_marquardt(
        "pose estimation (initial guess)",
        &mut residual,
        DVector::from_column_slice(guess),
        LmOptions {
            max_iterations: 100,
            residual_tol: 0.0,
            step_tol: 1e-10,
            fd_step: 1e-7,
        },
    ) {
        Ok(sol) => sol.x,
        Err(Error::NoConvergence { .. }) => DVector::from_column_slice(guess),
        Err(other) => return Err(other),
    };
    Ok([x[0], x[1], x[2], x[3], x[4], x[5]])
}

/// Guess, then solve.
pub fn calibrate(problem: &Problem, opts: SolveOptions) -> Result<Estimate, Error> {
    let guess = initial_guess(problem)?;
    problem.solve(guess, opts)
}

/// Rotation angle of R(euler) [UACDPR Eq. 20].
pub fn rotation_angle(euler: &Vector3<f64>, conv: EulerConvention) -> f64 {
    let r = crate::model::euler_to_matrix(euler, conv);
    ((r.trace() - 1.0) / 2.0).clamp(-1.0, 1.0).acos()
}

/// Angle of R_a^T R_b.
pub fn geodesic_angle(a: &Vector3<f64>, b: &Vector3<f64>, conv: EulerConvention) -> f64 {
    let ra = crate::model::euler_to_matrix(a, conv);
    let rb = crate::model::euler_to_matrix(b, conv);
    (((ra.transpose() * rb).trace() - 1.0) / 2.0)
        .clamp(-1.0, 1.0)
        .acos()
}

#[cfg(test)]
mod tests;
