//! Small dense nonlinear least squares (Levenberg-Marquardt, Nielsen's damping
//! update) for the geometrico-static problems. The residual is a closure; the
//! Jacobian is by central differences, enough for these 3- to 10-residual
//! problems off the control path.

use nalgebra::{DMatrix, DVector};

use crate::error::Error;

#[derive(Debug, Clone, Copy)]
pub struct LmOptions {
    pub max_iterations: usize,
    /// Stop when the residual norm is below this.
    pub residual_tol: f64,
    /// Stop when the step is below this (relative to |x| + step_tol).
    pub step_tol: f64,
    /// Finite-difference step.
    pub fd_step: f64,
}

impl Default for LmOptions {
    fn default() -> Self {
        Self {
            max_iterations: 200,
            residual_tol: 1e-12,
            step_tol: 1e-14,
            fd_step: 1e-7,
        }
    }
}

#[derive(Debug, Clone)]
pub struct LmSolution {
    pub x: DVector<f64>,
    pub residual_norm: f64,
    pub iterations: usize,
}

/// Minimises |f(x)|^2. `f` returns None where it is undefined (e.g. an anchor
/// inside a pulley); such trial points are rejected like a cost increase.
pub fn levenberg_marquardt<F>(
    problem: &'static str,
    mut f: F,
    x0: DVector<f64>,
    opts: LmOptions,
) -> Result<LmSolution, Error>
where
    F: FnMut(&DVector<f64>) -> Option<DVector<f64>>,
{
    let mut x = x0;
    let mut r = f(&x).ok_or(Error::NoConvergence {
        problem,
        iterations: 0,
        residual: f64::INFINITY,
    })?;
    let n = x.len();
    let mut mu = 1e-3;
    let mut nu = 2.0;
    let mut jac = DMatrix::zeros(r.len(), n);
    for it in 0..opts.max_iterations {
        let norm = r.norm();
        if norm < opts.residual_tol {
            return Ok(LmSolution {
                x,
                residual_norm: norm,
                iterations: it,
            });
        }
        for c in 0..n {
            let h = opts.fd_step * (1.0 + x[c].abs());
            let mut xp = x.clone();
            xp[c] += h;
            let mut xm = x.clone();
            xm[c] -= h;
            match (f(&xp), f(&xm)) {
                (Some(rp), Some(rm)) => jac.set_column(c, &((rp - rm) / (2.0 * h))),
                _ => {
                    return Err(Error::NoConvergence {
                        problem,
                        iterations: it,
                        residual: norm,
                    });
                }
            }
        }
        let jtj = jac.transpose() * &jac;
        let g = jac.transpose() * &r;
        if mu == 1e-3 && it == 0 {
            mu = 1e-3 * jtj.diagonal().max().max(1e-12);
        }
        loop {
            let mut a = jtj.clone();
            for d in 0..n {
                a[(d, d)] += mu;
            }
            let Some(chol) = a.cholesky() else {
                mu *= nu;
                nu *= 2.0;
                continue;
            };
            let step = -chol.solve(&g);
            if step.norm() <= opts.step_tol * (x.norm() + opts.step_tol) {
                return Ok(LmSolution {
                    x,
                    residual_norm: norm,
                    iterations: it,
                });
            }
            let x_new = &x + &step;
            let accepted = f(&x_new).filter(|r_new| r_new.norm() < norm);
            if let Some(r_new) = accepted {
                // Gain ratio of Nielsen (1999): shrink mu on good steps.
                let predicted = -(step.dot(&g) + 0.5 * step.dot(&(&jtj * &step)));
                let actual = 0.5 * (norm * norm - r_new.norm_squared());
                let rho = if predicted > 0.0 {
                    actual / predicted
                } else {
                    0.0
                };
                mu *= (1.0f64 / 3.0).max(1.0 - (2.0 * rho - 1.0).powi(3));
                nu = 2.0;
                x = x_new;
                r = r_new;
                break;
            }
            mu *= nu;
            nu *= 2.0;
            if !mu.is_finite() || mu > 1e20 {
                return Err(Error::NoConvergence {
                    problem,
                    iterations: it,
                    residual: norm,
                });
            }
        }
    }
    let residual = r.norm();
    if residual < opts.residual_tol.sqrt() {
        return Ok(LmSolution {
            x,
            residual_norm: residual,
            iterations: opts.max_iterations,
        });
    }
    Err(Error::NoConvergence {
        problem,
        iterations: opts.max_iterations,
        residual,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn solves_rosenbrock_as_least_squares() {
        let f = |x: &DVector<f64>| {
            Some(DVector::from_vec(vec![
                10.0 * (x[1] - x[0] * x[0]),
                1.0 - x[0],
            ]))
        };
        let sol = levenberg_marquardt(
            "rosenbrock",
            f,
            DVector::from_vec(vec![-1.2, 1.0]),
            LmOptions::default(),
        )
        .unwrap();
        assert!(
            (sol.x[0] - 1.0).abs() < 1e-9 && (sol.x[1] - 1.0).abs() < 1e-9,
            "{:?}",
            sol.x
        );
    }

    #[test]
    fn inconsistent_system_stops_at_the_least_squares_point() {
        // x = 1 and x = 2 at once: the minimum is x = 1.5 with |r| = sqrt(0.5).
        let f = |x: &DVector<f64>| Some(DVector::from_vec(vec![x[0] - 1.0, x[0] - 2.0]));
        let sol = levenberg_marquardt(
            "inconsistent",
            f,
            DVector::from_vec(vec![0.0]),
            LmOptions::default(),
        )
        .unwrap();
        assert!((sol.x[0] - 1.5).abs() < 1e-9);
        assert!((sol.residual_norm - 0.5f64.sqrt()).abs() < 1e-9);
    }

    #[test]
    fn undefined_start_is_an_error() {
        let e = levenberg_marquardt(
            "undefined",
            |_| None,
            DVector::from_vec(vec![0.0]),
            LmOptions::default(),
        );
        assert!(matches!(e, Err(Error::NoConvergence { .. })), "{e:?}");
    }
}
