//! Leave-one-equilibrium-out cross-validation: how well an estimate of
//! zeta_0 predicts an equilibrium it has not seen. Model selection that
//! needs no ground truth (issue 29).
//!
//! For each measurement equilibrium j, zeta_0 is re-estimated without j and
//! without the kinematic samples of j's dwell (contiguous samples whose
//! tensions stay within the detection's ripple of j's: they hold the same
//! pose). That estimate is one Gauss-Newton step from the full solution on
//! the block-arrowhead normal equations: with S_i and g_i the Schur
//! complement and reduced gradient of sample i, removing the set R gives
//! d zeta_0 = (S - sum_R S_i)^-1 sum_R g_i (exact for linear least squares;
//! the rates, yaw drift and creep or compliance, keep the full fit's values).
//! Then j is predicted: its pose refitted to its own rows (tensions,
//! lengths, swivels, AHRS) with zeta_0 held at that estimate, the residuals
//! left are the prediction errors, weighted by the a-priori errors of
//! [UACDPR Eq. 18] for every estimator alike. (Predicting one kind of
//! sensor from the others alone does not work on an underactuated robot:
//! a pose from the lengths and the AHRS, 1 deg off in roll, moves the
//! model tensions by hundreds of N on the IRMA 4U; the direct static pose
//! from the measured tensions lands 30 cm away.)

use nalgebra::{DMatrix, DVector, Matrix6};

use super::variance::RowWeights;
use super::{Fit, Problem, SensorSet};
use crate::error::Error;

/// Prediction errors over the held-out equilibria.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CrossValidation {
    /// Equilibria held out (those whose direct static problem solved).
    pub folds: usize,
    /// RMS prediction residuals: tensions [N], length increments [m],
    /// swivel increments [rad], AHRS angles [rad].
    pub tension: f64,
    pub length: f64,
    pub swivel: f64,
    pub ahrs: f64,
    /// Mean squared prediction residual per row, each in units of its
    /// a-priori error [UACDPR Eq. 18]: the score to compare estimators.
    pub score: f64,
}

/// zeta_0 without each equilibrium and its dwell (one Gauss-Newton step).
pub(crate) fn held_out_zeta0(
    p: &Problem,
    fit: &Fit,
    rw: &RowWeights,
    folds: &[Vec<usize>],
) -> Result<Vec<[f64; 6]>, Error> {
    let b = p.blocks(&fit.x, &fit.rates, true, rw)?;
    let free = p.free_globals();
    let k = p.samples.len();
    let g = free.len();
    let mut s_total = b
        .j00
        .tr_mul(&b.j00)
        .select_rows(&free)
        .select_columns(&free);
    let mut s_i = Vec::with_capacity(k);
    let mut g_i = Vec::with_capacity(k);
    for i in 0..k {
        let (jii, j0i, r) = (&b.jii[i], b.j0i[i].select_columns(&free), &b.r[i]);
        let nii = Matrix6::from_iterator(jii.tr_mul(jii).iter().copied());
        let Some(inv) = nii.try_inverse() else {
            return Err(Error::NotEnoughData(format!(
                "cross-validation: measurement pose {} is not determined",
                i + 1
            )));
        };
        let inv = DMatrix::from_iterator(6, 6, inv.iter().copied());
        let n0i = j0i.tr_mul(jii);
        let y = &n0i * &inv;
        let si = j0i.tr_mul(&j0i) - &y * n0i.transpose();
        let gi = j0i.tr_mul(r) - &y * jii.tr_mul(r);
        s_total += &si;
        s_i.push(si);
        g_i.push(gi);
    }
    folds
        .iter()
        .map(|fold| {
            let mut s = s_total.clone();
            let mut rhs = DVector::zeros(g);
            for &i in fold {
                s -= &s_i[i];
                rhs += &g_i[i];
            }
            let d = s.cholesky().map(|c| c.solve(&rhs)).ok_or_else(|| {
                Error::NotEnoughData(format!(
                    "cross-validation: without measurement pose {} the initial pose is not determined",
                    fold[0] + 1
                ))
            })?;
            Ok(std::array::from_fn(|q| fit.x[0][q] + d[q]))
        })
        .collect()
}

/// The held-out sets: each measurement equilibrium with its dwell's
/// kinematic samples (`ripple` [N]: the equilibrium detection's).
pub fn folds(p: &Problem, ripple: f64) -> Vec<Vec<usize>> {
    let same_dwell = |a: usize, b: usize| {
        let (ta, tb) = (&p.samples[a].tensions, &p.samples[b].tensions);
        ta.len() == tb.len() && ta.iter().zip(tb).all(|(x, y)| (x - y).abs() <= ripple)
    };
    let mut order: Vec<usize> = (0..p.samples.len()).collect();
    order.sort_by(|&a, &b| p.samples[a].t.total_cmp(&p.samples[b].t));
    let mut out = Vec::new();
    for (at, &j) in order.iter().enumerate() {
        if !p.samples[j].equilibrium {
            continue;
        }
        let mut fold = vec![j];
        for dir in [-1isize, 1] {
            let mut q = at as isize + dir;
            while let Some(&i) = usize::try_from(q).ok().and_then(|q| order.get(q)) {
                if p.samples[i].equilibrium || !same_dwell(i, j) {
                    break;
                }
                fold.push(i);
                q += dir;
            }
        }
        out.push(fold);
    }
    out
}

/// The cross-validation of the solution `fit` (row weights `rw`) of `p`.
pub(crate) fn cross_validate(
    p: &Problem,
    fit: &Fit,
    rw: &RowWeights,
    ripple: f64,
) -> Result<CrossValidation, Error> {
    let n = p.n();
    let folds = folds(p, ripple);
    let zetas = held_out_zeta0(p, fit, rw, &folds)?;
    let prior = RowWeights::prior(&p.weights);
    let (mut sums, mut used) = ([0.0; 4], 0);
    for (fold, z0) in folds.iter().zip(&zetas) {
        let j = fold[0];
        // j's every row (tlse's rows of one sample), its pose refitted with
        // zeta_0 held at the estimate that has not seen it.
        let one = Problem {
            set: SensorSet::Tlse,
            samples: std::slice::from_ref(&p.samples[j]),
            initial_residuals: false,
            ..*p
        };
        let Some(r) = refit_pose(&one, z0, fit.x[j + 1], &fit.rates, &prior) else {
            continue;
        };
        // Rows: tensions, lengths, swivels (n each), then the AHRS (3).
        for (row, v) in r.iter().enumerate() {
            sums[(row / n).min(3)] += v * v;
        }
        used += 1;
    }
    let w = &p.weights;
    let per = (used * n).max(1) as f64;
    let rms = |q: usize, sigma: f64, rows: f64| (sums[q] / rows).sqrt() * sigma;
    Ok(CrossValidation {
        folds: used,
        tension: rms(0, w.tension, per),
        length: rms(1, w.length, per),
        swivel: rms(2, w.swivel, per),
        ahrs: rms(3, w.euler, (3 * used).max(1) as f64),
        score: sums.iter().sum::<f64>() / (used * (3 * n + 3)).max(1) as f64,
    })
}

/// Gauss-Newton on a one-sample problem's pose with zeta_0 held: the
/// sample's weighted residuals at the end (None if the model fails).
fn refit_pose(
    one: &Problem,
    zeta0: &[f64; 6],
    pose: [f64; 6],
    rates: &[f64],
    rw: &RowWeights,
) -> Option<DVector<f64>> {
    let mut x = vec![*zeta0, pose];
    for _ in 0..10 {
        let b = one.blocks(&x, rates, true, rw).ok()?;
        let (j, r) = (&b.jii[0], &b.r[0]);
        let step = (j.tr_mul(j)).cholesky()?.solve(&(-j.tr_mul(r)));
        for q in 0..6 {
            x[1][q] += step[q];
        }
        if step.amax() < 1e-10 {
            break;
        }
    }
    let b = one.blocks(&x, rates, false, rw).ok()?;
    Some(b.r[0].clone())
}
