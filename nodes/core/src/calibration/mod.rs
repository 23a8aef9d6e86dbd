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
pub mod extract;
pub mod model;
pub mod simulated;

use nalgebra::{DMatrix, DVector, Matrix6, SMatrix, SVector, SymmetricEigen, Vector3, Vector6};

/// The global unknowns: zeta_0 and the AHRS yaw drift rate [rad/s].
type MatG = SMatrix<f64, 7, 7>;
type VecG = SVector<f64, 7>;
type MatG6 = SMatrix<f64, 7, 6>;

use crate::error::Error;
use crate::model::statics::direct_static;
use crate::model::{CableState, EulerConvention, Geometry, Robot, wrap_angle as wrap};
use crate::solve::{LmOptions, levenberg_marquardt};
use model::{PoseModel, evaluate};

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
}

const NAMES: [&str; 7] = ["x", "y", "z", "roll", "pitch", "yaw", "yaw drift"];

/// Names the components of a weak direction.
fn direction(v: &DVector<f64>) -> String {
    let parts: Vec<String> = (0..v.len())
        .filter(|&i| v[i].abs() > 0.3)
        .map(|i| format!("{} {:+.2}", NAMES[i], v[i]))
        .collect();
    parts.join(", ")
}

/// Smallest/largest eigenvalue ratio and the weakest direction of a
/// symmetric matrix.
fn conditioning(m: DMatrix<f64>) -> (f64, DVector<f64>) {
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
    /// tensions and roll/pitch) and the prior on the yaw drift.
    r0: DVector<f64>,
    j00: DMatrix<f64>,
    /// Per sample: residual, d r / d zeta_i, d r / d [zeta_0, drift].
    r: Vec<DVector<f64>>,
    jii: Vec<DMatrix<f64>>,
    j0i: Vec<DMatrix<f64>>,
}

impl<'a> Problem<'a> {
    fn n(&self) -> usize {
        self.geometry.len()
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
            if self.has_tension_rows(s) && s.tensions.len() != n {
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

    /// Weighted residuals ([UACDPR Eq. 13], divided by the errors of
    /// [UACDPR Eq. 17]) and their Jacobians, sample by sample.
    fn blocks(&self, x: &[[f64; 6]], drift: f64, jacobians: bool) -> Result<Blocks, Error> {
        let n = self.n();
        let w = &self.weights;
        let mut cables = Vec::with_capacity(n);
        let ini = self.initial;
        let t0_rows = self.initial_residuals && self.set != SensorSet::Lse;
        let m0 = self.model(&x[0], t0_rows, &mut cables)?;
        let rows0 = 1 + if self.initial_residuals {
            2 + if t0_rows { n } else { 0 }
        } else {
            0
        };
        let mut r0 = DVector::zeros(rows0);
        let mut j00 = DMatrix::zeros(if jacobians { rows0 } else { 0 }, 7);
        // Held at 0 unless estimated (a stiff prior keeps one code path);
        // estimated, a prior of 1 rad/s (no information) keeps N definite.
        let drift_sd = if self.estimate_yaw_drift { 1.0 } else { 1e-12 };
        r0[rows0 - 1] = drift / drift_sd;
        if jacobians {
            j00[(rows0 - 1, 6)] = 1.0 / drift_sd;
        }
        if self.initial_residuals {
            let mut row = 0;
            if let Some((tau, dtau)) = &m0.tensions {
                for c in 0..n {
                    r0[row] = (tau[c] - ini.tensions[c]) / w.tension;
                    if jacobians {
                        for q in 0..6 {
                            j00[(row, q)] = dtau[(c, q)] / w.tension;
                        }
                    }
                    row += 1;
                }
            }
            r0[row] = wrap(x[0][3] - ini.roll) / w.euler;
            r0[row + 1] = wrap(x[0][4] - ini.pitch) / w.euler;
            if jacobians {
                j00[(row, 3)] = 1.0 / w.euler;
                j00[(row + 1, 4)] = 1.0 / w.euler;
            }
        }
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
            let mi = self.model(z, with_t, &mut cables)?;
            let rows = 2 * n + 3 + if with_t { n } else { 0 };
            let mut r = DVector::zeros(rows);
            let mut jii = DMatrix::zeros(if jacobians { rows } else { 0 }, 6);
            let mut j0i = DMatrix::zeros(if jacobians { rows } else { 0 }, 7);
            let mut row = 0;
            if let Some((tau, dtau)) = &mi.tensions {
                for c in 0..n {
                    r[row] = (tau[c] - s.tensions[c]) / w.tension;
                    if jacobians {
                        for q in 0..6 {
                            jii[(row, q)] = dtau[(c, q)] / w.tension;
                        }
                    }
                    row += 1;
                }
            }
            for c in 0..n {
                let dl = s.lengths[c] - ini.lengths[c];
                r[row] = (mi.lengths[c] - m0.lengths[c] - dl) / w.length;
                if jacobians {
                    for q in 0..6 {
                        jii[(row, q)] = mi.dl[(c, q)] / w.length;
                        j0i[(row, q)] = -m0.dl[(c, q)] / w.length;
                    }
                }
                row += 1;
            }
            for c in 0..n {
                let ds = s.swivels[c] - ini.swivels[c];
                r[row] = wrap(mi.sigma[c] - m0.sigma[c] - ds) / w.swivel;
                if jacobians {
                    for q in 0..6 {
                        jii[(row, q)] = mi.dsigma[(c, q)] / w.swivel;
                        j0i[(row, q)] = -m0.dsigma[(c, q)] / w.swivel;
                    }
                }
                row += 1;
            }
            r[row] = wrap(z[3] - s.roll) / w.euler;
            r[row + 1] = wrap(z[4] - s.pitch) / w.euler;
            // The AHRS yaw increment drifts: true increment = measured - drift dt.
            let dt = s.t - ini.t;
            r[row + 2] = wrap(z[5] - x[0][5] - (s.yaw - ini.yaw) + drift * dt) / w.euler;
            if jacobians {
                jii[(row, 3)] = 1.0 / w.euler;
                jii[(row + 1, 4)] = 1.0 / w.euler;
                jii[(row + 2, 5)] = 1.0 / w.euler;
                j0i[(row + 2, 5)] = -1.0 / w.euler;
                j0i[(row + 2, 6)] = dt / w.euler;
            }
            out.r.push(r);
            if jacobians {
                out.jii.push(jii);
                out.j0i.push(j0i);
            }
        }
        Ok(out)
    }

    fn cost(&self, x: &[[f64; 6]], drift: f64) -> Option<f64> {
        self.blocks(x, drift, false).ok().map(|b| {
            0.5 * (b.r0.norm_squared() + b.r.iter().map(|r| r.norm_squared()).sum::<f64>())
        })
    }

    /// Levenberg-Marquardt from `guess` = [zeta_0, zeta_1..zeta_k].
    pub fn solve(&self, guess: Vec<[f64; 6]>, opts: SolveOptions) -> Result<Estimate, Error> {
        self.check()?;
        if guess.len() != self.samples.len() + 1 {
            return Err(Error::WrongSize {
                what: "guessed poses (initial + measurement)",
                expected: self.samples.len() + 1,
                got: guess.len(),
            });
        }
        let k = self.samples.len();
        let mut x = guess;
        let mut drift = 0.0;
        let mut cost = self.cost(&x, drift).ok_or(Error::NoConvergence {
            problem: "initial-pose calibration (the initial guess is outside the model's domain)",
            iterations: 0,
            residual: f64::INFINITY,
        })?;
        let mut lambda = 1e-3;
        let mut nu = 2.0;
        let mut iterations = 0;
        let mut normal = None;
        let mut converged = false;
        while iterations < opts.max_iterations {
            iterations += 1;
            let b = self.blocks(&x, drift, true)?;
            // Block-arrowhead normal equations.
            let mut n00 = MatG::from_iterator((b.j00.transpose() * &b.j00).iter().copied());
            let mut g0 = VecG::from_iterator((b.j00.transpose() * &b.r0).iter().copied());
            let mut nii = Vec::with_capacity(k);
            let mut n0i = Vec::with_capacity(k);
            let mut gi = Vec::with_capacity(k);
            for i in 0..k {
                let (jii, j0i, r) = (&b.jii[i], &b.j0i[i], &b.r[i]);
                n00 += MatG::from_iterator((j0i.transpose() * j0i).iter().copied());
                g0 += VecG::from_iterator((j0i.transpose() * r).iter().copied());
                nii.push(Matrix6::from_iterator(
                    (jii.transpose() * jii).iter().copied(),
                ));
                n0i.push(MatG6::from_iterator(
                    (j0i.transpose() * jii).iter().copied(),
                ));
                gi.push(Vector6::from_iterator(
                    (jii.transpose() * r).iter().copied(),
                ));
            }
            let gmax = gi.iter().map(|g| g.amax()).fold(g0.amax(), f64::max);
            if gmax < 1e-12 {
                normal = Some((n00, nii, n0i));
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
                let trial_drift = drift + d0[6];
                for (i, d) in di.iter().enumerate() {
                    for q in 0..6 {
                        trial[i + 1][q] += d[q];
                    }
                }
                match self.cost(&trial, trial_drift) {
                    Some(c) if c <= cost => {
                        // Gain ratio: predicted = -(d.g) - 1/2 d^T N d.
                        let mut dg = d0.dot(&g0);
                        let mut dnd = d0.dot(&(n00 * d0));
                        for i in 0..k {
                            dg += di[i].dot(&gi[i]);
                            dnd += di[i].dot(&(nii[i] * di[i])) + 2.0 * d0.dot(&(n0i[i] * di[i]));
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
                        drift = trial_drift;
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
        // Undamped normal equations at the solution: observability and the
        // covariance of zeta_0.
        let (n00, nii, n0i) = match normal {
            Some(n) => n,
            None => {
                let b = self.blocks(&x, drift, true)?;
                let mut n00 = MatG::from_iterator((b.j00.transpose() * &b.j00).iter().copied());
                let mut nii = Vec::with_capacity(k);
                let mut n0i = Vec::with_capacity(k);
                for i in 0..k {
                    let (jii, j0i) = (&b.jii[i], &b.j0i[i]);
                    n00 += MatG::from_iterator((j0i.transpose() * j0i).iter().copied());
                    nii.push(Matrix6::from_iterator(
                        (jii.transpose() * jii).iter().copied(),
                    ));
                    n0i.push(MatG6::from_iterator(
                        (j0i.transpose() * jii).iter().copied(),
                    ));
                }
                (n00, nii, n0i)
            }
        };
        let mut schur = n00;
        for i in 0..k {
            let (rcond, dir) = conditioning(DMatrix::from_iterator(6, 6, nii[i].iter().copied()));
            if rcond < RCOND_MIN {
                return Err(Error::Unobservable {
                    what: format!(
                        "measurement pose {} (t = {} s) along {}",
                        i + 1,
                        self.samples[i].t,
                        direction(&dir)
                    ),
                    rcond,
                });
            }
            let inv = nii[i].try_inverse().expect("checked well-conditioned");
            schur -= n0i[i] * inv * n0i[i].transpose();
        }
        // Without drift estimation its row is the stiff prior: leave it out.
        let g = if self.estimate_yaw_drift { 7 } else { 6 };
        let (rcond, dir) = conditioning(schur.view((0, 0), (g, g)).into_owned().resize(g, g, 0.0));
        if rcond < RCOND_MIN {
            return Err(Error::Unobservable {
                what: format!("initial pose along {}", direction(&dir)),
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
        let mut cables = Vec::new();
        let m0 = self.model(&x[0], false, &mut cables)?;
        let rms = self.rms(&x, drift)?;
        Ok(Estimate {
            zeta0: x[0],
            poses: x[1..].to_vec(),
            l0: m0.lengths.iter().copied().collect(),
            sigma0: m0.sigma.iter().copied().collect(),
            chi0: x[0][5],
            covariance,
            cost,
            iterations,
            rms,
            yaw_drift: drift,
        })
    }

    fn rms(&self, x: &[[f64; 6]], drift: f64) -> Result<ResidualRms, Error> {
        let n = self.n();
        let b = self.blocks(x, drift, false)?;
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

/// One damped step: (N + lambda diag(N)) d = -g solved through the Schur
/// complement on zeta_0. None when a block is not positive definite.
fn schur_step(
    n00: &MatG,
    g0: &VecG,
    nii: &[Matrix6<f64>],
    n0i: &[MatG6],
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
    let mut s = *n00;
    for q in 0..7 {
        s[(q, q)] += lambda * n00[(q, q)].max(1e-9);
    }
    let mut rhs = -g0;
    let mut chols = Vec::with_capacity(nii.len());
    for i in 0..nii.len() {
        let chol = damp(&nii[i]).cholesky()?;
        let y = chol.solve(&n0i[i].transpose());
        s -= n0i[i] * y;
        rhs += n0i[i] * chol.solve(&gi[i]);
        chols.push(chol);
    }
    let d0 = s.cholesky()?.solve(&rhs);
    let di = chols
        .iter()
        .enumerate()
        .map(|(i, c)| c.solve(&(-gi[i] - n0i[i].transpose() * d0)))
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
    let w = &problem.weights;
    let mut out = vec![zeta0];
    let mut previous = zeta0;
    for s in problem.samples {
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
        let sol = levenberg_marquardt(
            "pose estimation (initial guess)",
            &mut residual,
            DVector::from_column_slice(&previous),
            LmOptions {
                max_iterations: 100,
                residual_tol: 0.0,
                step_tol: 1e-10,
                fd_step: 1e-7,
            },
        )
        .or_else(|e| match e {
            // An inconsistent fit that stopped moving is still a guess.
            Error::NoConvergence { .. } => Ok(crate::solve::LmSolution {
                x: DVector::from_column_slice(&previous),
                residual_norm: f64::INFINITY,
                iterations: 0,
            }),
            other => Err(other),
        })?;
        let z = [sol.x[0], sol.x[1], sol.x[2], sol.x[3], sol.x[4], sol.x[5]];
        out.push(z);
        previous = z;
    }
    Ok(out)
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
