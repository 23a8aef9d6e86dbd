//! Do the static and the kinematic parts of a unified calibration agree?
//!
//! The unified set joins two estimators of zeta_0 that can each stand
//! alone: the static part (tlse: tensions, lengths, swivels and AHRS at
//! the equilibria, [UACDPR Eq. 13]) and the kinematic part (lengths,
//! swivels and AHRS at every sample, the equilibria included). Where the
//! kinematic rows' data or model are biased (a drum radius off, cables
//! stretching with their tension), the joint fit follows the far more
//! numerous kinematic rows and its residuals stay small: the poses absorb
//! the bias. The two parts' estimates then differ by more than their
//! covariances allow, which is what this test sees.
//!
//! d = zeta_0(kinematic) - zeta_0(static), Cov(d) = C_s + C_k - C_sk - C_ks,
//! the cross-covariance from the rows both parts share (the equilibria's
//! kinematic rows): C_sk = sum over them of (d zeta_s / d y)(d zeta_k / d y)^T,
//! each factor S^-1 u of the row (`Analysis::influence`). chi^2 = d^T
//! Cov(d)^+ d along the directions where d is well determined: Cov(d)'s
//! eigenvectors, in units of the a-priori errors of [UACDPR Eq. 18] (the
//! length error for x, y, z, the AHRS error for the angles), whose standard
//! deviation is below 1 (the difference known better than a sensor
//! measures). Both parts are solved with the a-priori weights.

use nalgebra::{DMatrix, Matrix6, SymmetricEigen, Vector6};

use super::crossval::{CrossValidation, cross_validate};
use super::variance::{Group, RowWeights, group_fits};
use super::{Estimate, Fit, Problem, Sample, SensorSet, SolveOptions, Weighting, initial_guess};
use crate::error::Error;
use crate::model::wrap_angle;

/// The test's result.
#[derive(Debug, Clone, PartialEq)]
pub struct Agreement {
    /// zeta_0 of the static part (tlse over the equilibria).
    pub static_zeta0: [f64; 6],
    /// zeta_0 of the kinematic part (lse over every sample).
    pub kinematic_zeta0: [f64; 6],
    /// d^T Cov(d)^+ d over `dof` well-determined directions.
    pub chi2: f64,
    pub dof: usize,
    /// chi^2's 99 % quantile at `dof`.
    pub threshold: f64,
    /// |d| in position [m].
    pub position_difference: f64,
    /// The largest |d| among the three angles [rad].
    pub angle_difference: f64,
}

impl Agreement {
    pub fn agree(&self) -> bool {
        self.chi2 <= self.threshold
    }

    /// The warning for a disagreement, with its numbers.
    pub fn warning(&self) -> Option<String> {
        (!self.agree()).then(|| {
            format!(
                "the static (tlse) and kinematic (lse) parts disagree: chi2 {:.1} on {} directions > {:.1} (99 %); they differ by {:.1} mm and up to {:.2} deg",
                self.chi2,
                self.dof,
                self.threshold,
                self.position_difference * 1e3,
                self.angle_difference.to_degrees()
            )
        })
    }
}

/// One part solved with the a-priori weights: its zeta_0, its
/// cross-validation, and each row's influence on zeta_0 times the row's
/// noise as the part's residuals show it.
struct Part {
    zeta0: [f64; 6],
    cv: CrossValidation,
    /// Per sample, 6 x rows: d zeta_0 / d y times sigma-hat of the row.
    influence: Vec<DMatrix<f64>>,
}

impl Part {
    /// The sandwich covariance: the sum of i i^T over the rows.
    fn covariance(&self) -> Matrix6<f64> {
        self.influence
            .iter()
            .map(|m| Matrix6::from_iterator((m * m.transpose()).iter().copied()))
            .sum()
    }
}

fn solve_part(p: &Problem, opts: SolveOptions, ripple: f64) -> Result<Part, Error> {
    let guess = initial_guess(p)?;
    let rw = RowWeights::prior(&p.weights);
    let fit: Fit = p.fit(guess, p.no_rates(), opts, &rw)?;
    let analysis = p.analyse(&fit, &rw)?;
    let cv = cross_validate(p, &fit, &rw, ripple)?;
    // sigma-hat / sigma-prior per group (1 where the group has too little
    // redundancy to say).
    let fits = group_fits(p, &analysis, &rw, None);
    let factor = |g: Group| {
        fits.iter()
            .find(|f| f.group == g)
            .and_then(|f| f.estimated.map(|e| e / f.prior))
            .unwrap_or(1.0)
    };
    let influence = p
        .samples
        .iter()
        .zip(analysis.influence)
        .map(|(s, mut inf)| {
            for (row, g) in p.row_groups(s).enumerate() {
                inf.column_mut(row).scale_mut(factor(g));
            }
            inf
        })
        .collect();
    Ok(Part {
        zeta0: fit.x[0],
        cv,
        influence,
    })
}

/// What a unified solve is checked by: whether its parts agree, and how
/// well each of the three estimates predicts held-out equilibria.
#[derive(Debug, Clone, PartialEq)]
pub struct Check {
    pub agreement: Agreement,
    pub unified: CrossValidation,
    /// tlse over the equilibria.
    pub static_part: CrossValidation,
    /// lse over every sample.
    pub kinematic_part: CrossValidation,
}

/// Guess and solve a unified problem, then check it (`ripple` [N]: the
/// equilibrium detection's, which bounds a dwell for the cross-validation).
pub fn calibrate_checked(
    p: &Problem,
    opts: SolveOptions,
    ripple: f64,
) -> Result<(Estimate, Check), Error> {
    let solved = p.solve_full(initial_guess(p)?, opts)?;
    let unified = cross_validate(p, &solved.fit, &solved.rw, ripple)?;
    let (agreement, static_part, kinematic_part) = agreement(p, opts, ripple)?;
    let mut estimate = solved.estimate;
    estimate.warnings.extend(agreement.warning());
    Ok((
        estimate,
        Check {
            agreement,
            unified,
            static_part,
            kinematic_part,
        },
    ))
}

/// The test on a unified problem's samples (its equilibria and its
/// kinematic samples), with the parts' cross-validations.
fn agreement(
    p: &Problem,
    opts: SolveOptions,
    ripple: f64,
) -> Result<(Agreement, CrossValidation, CrossValidation), Error> {
    let n = p.n();
    let equilibria: Vec<Sample> = p
        .samples
        .iter()
        .filter(|s| s.equilibrium)
        .cloned()
        .collect();
    let fixed = |set, samples| Problem {
        set,
        samples,
        weighting: Weighting::Fixed,
        ..*p
    };
    // The static part cannot see a latency, the kinematic part an AHRS
    // bias (see `Problem::check`).
    let stationary = Problem {
        estimate_latency: false,
        ..fixed(SensorSet::Tlse, &equilibria)
    };
    let stat = solve_part(&stationary, opts, ripple)?;
    let kinematic = Problem {
        estimate_ahrs_bias: false,
        ..fixed(SensorSet::Lse, p.samples)
    };
    let kin = solve_part(&kinematic, opts, ripple)?;
    // The shared rows: an equilibrium's lengths, swivels and AHRS (rows n..
    // of the static part's sample, every row of the kinematic part's).
    let mut cross = Matrix6::zeros();
    let mut e = 0;
    for (i, s) in p.samples.iter().enumerate() {
        if !s.equilibrium {
            continue;
        }
        let a = stat.influence[e].columns(n, 2 * n + 3);
        cross += Matrix6::from_iterator((a * kin.influence[i].transpose()).iter().copied());
        e += 1;
    }
    let cov = stat.covariance() + kin.covariance() - cross - cross.transpose();
    let d = Vector6::from_fn(|q, _| {
        let v = kin.zeta0[q] - stat.zeta0[q];
        if q < 3 { v } else { wrap_angle(v) }
    });
    let unit = Vector6::from_fn(|q, _| {
        if q < 3 {
            p.weights.length
        } else {
            p.weights.euler
        }
    });
    let scaled = Matrix6::from_fn(|r, c| cov[(r, c)] / (unit[r] * unit[c]));
    let ds = d.component_div(&unit);
    let eig = SymmetricEigen::new(scaled);
    let top = eig.eigenvalues.amax();
    let (mut chi2, mut dof) = (0.0, 0);
    for (j, &lambda) in eig.eigenvalues.iter().enumerate() {
        if lambda <= 1.0 && lambda > 1e-12 * top {
            chi2 += eig.eigenvectors.column(j).dot(&ds).powi(2) / lambda;
            dof += 1;
        }
    }
    let agreement = Agreement {
        static_zeta0: stat.zeta0,
        kinematic_zeta0: kin.zeta0,
        chi2,
        dof,
        threshold: chi2_quantile_99(dof),
        position_difference: d.fixed_rows::<3>(0).norm(),
        angle_difference: d.fixed_rows::<3>(3).amax(),
    };
    Ok((agreement, stat.cv, kin.cv))
}

/// chi^2's 99 % quantile at `dof` degrees of freedom (Wilson-Hilferty:
/// within 1 % from 1 degree of freedom up).
pub fn chi2_quantile_99(dof: usize) -> f64 {
    if dof == 0 {
        return 0.0;
    }
    let k = dof as f64;
    let z = 2.326_347_874; // the standard normal's 99 % quantile
    let h = 2.0 / (9.0 * k);
    k * (1.0 - h + z * h.sqrt()).powi(3)
}
