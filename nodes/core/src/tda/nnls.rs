//! Non-negative least squares, Lawson & Hanson (1974), Algorithm NNLS
//! (ch. 23): min |A x - b| subject to x >= 0, by an active set that adds the
//! variable with the largest gradient and steps back while any goes negative.

use nalgebra::{DMatrix, DVector};

/// None when the iteration limit is reached (not expected in exact
/// arithmetic; a guard against cycling by rounding).
pub fn nnls(a: &DMatrix<f64>, b: &DVector<f64>) -> Option<DVector<f64>> {
    let n = a.ncols();
    let mut x = DVector::zeros(n);
    let mut passive = vec![false; n];
    // Variables whose entry failed by rounding (L&H step 6: set w_t = 0 and
    // pick another); cleared whenever x changes.
    let mut excluded = vec![false; n];
    let tol = 1e-12 * a.norm().max(1.0) * b.norm().max(1.0);
    for _outer in 0..3 * n + 3 {
        let w = a.transpose() * (b - a * &x);
        let candidate = w
            .iter()
            .enumerate()
            .filter(|(j, _)| !passive[*j] && !excluded[*j])
            .max_by(|p, q| p.1.total_cmp(q.1));
        let Some((t, &wt)) = candidate else {
            return Some(x);
        };
        if wt <= tol {
            return Some(x);
        }
        passive[t] = true;
        let mut first = true;
        loop {
            let z = passive_least_squares(a, b, &passive);
            if (0..n).all(|j| !passive[j] || z[j] > 0.0) {
                x = z;
                excluded.iter_mut().for_each(|e| *e = false);
                break;
            }
            if first && z[t] <= 0.0 {
                // The new variable cannot enter: rounding made its gradient look positive.
                passive[t] = false;
                excluded[t] = true;
                break;
            }
            first = false;
            // Step from x toward z until the first passive variable hits 0.
            let alpha = (0..n)
                .filter(|&j| passive[j] && z[j] <= 0.0 && x[j] - z[j] > 0.0)
                .map(|j| x[j] / (x[j] - z[j]))
                .fold(1.0, f64::min);
            x += (z - &x) * alpha;
            for j in 0..n {
                if passive[j] && x[j] <= tol {
                    passive[j] = false;
                    x[j] = 0.0;
                }
            }
        }
    }
    None
}

/// Least squares over the passive columns, zero elsewhere.
fn passive_least_squares(a: &DMatrix<f64>, b: &DVector<f64>, passive: &[bool]) -> DVector<f64> {
    let cols: Vec<usize> = (0..passive.len()).filter(|&j| passive[j]).collect();
    let sub = a.select_columns(&cols);
    let sol = sub
        .svd(true, true)
        .solve(b, 1e-13)
        .expect("SVD was computed with U and V");
    let mut z = DVector::zeros(passive.len());
    for (k, &j) in cols.iter().enumerate() {
        z[j] = sol[k];
    }
    z
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn matches_a_hand_solved_case() {
        // min |x - (1, -2)| over x >= 0 is (1, 0).
        let a = DMatrix::identity(2, 2);
        let b = DVector::from_vec(vec![1.0, -2.0]);
        let x = nnls(&a, &b).unwrap();
        assert!((x[0] - 1.0).abs() < 1e-12 && x[1].abs() < 1e-12, "{x}");
    }

    #[test]
    fn kkt_conditions_hold_on_random_problems() {
        for seed in 0..50u64 {
            let a = DMatrix::from_fn(7, 5, |i, j| {
                ((i * 7 + j * 3) as f64 + seed as f64 * 0.37).sin()
            });
            let b = DVector::from_fn(7, |i, _| ((i * 5) as f64 + seed as f64).cos());
            let x = nnls(&a, &b).unwrap();
            let grad = a.transpose() * (&a * &x - &b);
            for j in 0..5 {
                assert!(x[j] >= 0.0);
                if x[j] > 1e-10 {
                    assert!(
                        grad[j].abs() < 1e-9,
                        "seed {seed}: active gradient {j}: {}",
                        grad[j]
                    );
                } else {
                    assert!(
                        grad[j] > -1e-9,
                        "seed {seed}: bound gradient {j}: {}",
                        grad[j]
                    );
                }
            }
        }
    }
}
