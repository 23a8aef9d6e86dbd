//! Nearest point to the origin in {lambda : lo_c <= N_c lambda <= hi_c},
//! N (n x r) orthonormal, given column-major in `basis`.

use nalgebra::{DMatrix, DVector};

use super::nnls::nnls;

/// Rows of N whose norm is below this constrain nothing but the constant part.
const ZERO_ROW: f64 = 1e-12;
/// Polygon clipping keeps at most this many vertices (4 + 2 n for n <= 30).
const MAX_VERTICES: usize = 64;

/// One degree of redundancy: intersect the intervals, clamp 0 into them.
pub fn nearest_in_interval(
    basis: &[f64],
    lo: impl Fn(usize) -> f64,
    hi: impl Fn(usize) -> f64,
) -> Option<f64> {
    let (mut low, mut high) = (f64::NEG_INFINITY, f64::INFINITY);
    for (c, &a) in basis.iter().enumerate() {
        let (l, h) = (lo(c), hi(c));
        if a.abs() < ZERO_ROW {
            if l > 0.0 || h < 0.0 {
                return None;
            }
            continue;
        }
        let (a0, a1) = if a > 0.0 {
            (l / a, h / a)
        } else {
            (h / a, l / a)
        };
        low = low.max(a0);
        high = high.min(a1);
    }
    (low <= high).then(|| 0.0f64.clamp(low, high))
}

/// The general method could not finish (NNLS hit its iteration guard).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct NotConverged;

/// Two degrees of redundancy: clip a bounding square by the 2n half-planes
/// (Sutherland-Hodgman on a convex polygon, exact up to rounding), then take
/// the nearest point of the polygon to the origin.
pub fn nearest_in_polygon(
    basis: &[f64],
    lo: impl Fn(usize) -> f64,
    hi: impl Fn(usize) -> f64,
) -> Result<Option<[f64; 2]>, NotConverged> {
    let n = basis.len() / 2;
    if 4 + 2 * n > MAX_VERTICES {
        return least_distance(basis, 2, lo, hi).map(|o| o.map(|v| [v[0], v[1]]));
    }
    // |lambda| = |N lambda| <= |(max(|lo_c|, |hi_c|))_c|: the square holds the set.
    let radius = (0..n)
        .map(|c| lo(c).abs().max(hi(c).abs()).powi(2))
        .sum::<f64>()
        .sqrt()
        + 1.0;
    let (mut a_buf, mut b_buf) = ([[0.0f64; 2]; MAX_VERTICES], [[0.0f64; 2]; MAX_VERTICES]);
    // The polygon and the clip's output swap as references: swapping the
    // arrays themselves copied 2 KB per half-plane.
    let (mut poly, mut next) = (&mut a_buf, &mut b_buf);
    poly[..4].copy_from_slice(&[
        [-radius, -radius],
        [radius, -radius],
        [radius, radius],
        [-radius, radius],
    ]);
    let mut len = 4;
    for c in 0..n {
        let a = [basis[c], basis[n + c]];
        let (l, h) = (lo(c), hi(c));
        if a[0].hypot(a[1]) < ZERO_ROW {
            if l > 0.0 || h < 0.0 {
                return Ok(None);
            }
            continue;
        }
        // a . x <= h  and  -a . x <= -l
        for (sa, b) in [(1.0, h), (-1.0, -l)] {
            let mut out = 0;
            for v in 0..len {
                let p = poly[v];
                let q = poly[(v + 1) % len];
                let dp = sa * (a[0] * p[0] + a[1] * p[1]) - b;
                let dq = sa * (a[0] * q[0] + a[1] * q[1]) - b;
                if out + 2 > MAX_VERTICES {
                    // Rounding broke convexity: take the general method.
                    return least_distance(basis, 2, &lo, &hi).map(|o| o.map(|v| [v[0], v[1]]));
                }
                if dp <= 0.0 {
                    next[out] = p;
                    out += 1;
                }
                if (dp < 0.0 && dq > 0.0) || (dp > 0.0 && dq < 0.0) {
                    let s = dp / (dp - dq);
                    next[out] = [p[0] + s * (q[0] - p[0]), p[1] + s * (q[1] - p[1])];
                    out += 1;
                }
            }
            len = out;
            if len == 0 {
                return Ok(None);
            }
            std::mem::swap(&mut poly, &mut next);
        }
    }
    if (0..n).all(|c| lo(c) <= 0.0 && hi(c) >= 0.0) {
        return Ok(Some([0.0, 0.0]));
    }
    // Nearest point of the boundary: project the origin on every edge.
    let mut best = poly[0];
    let mut best_d = best[0] * best[0] + best[1] * best[1];
    for v in 0..len {
        let p = poly[v];
        let q = poly[(v + 1) % len];
        let e = [q[0] - p[0], q[1] - p[1]];
        let ee = e[0] * e[0] + e[1] * e[1];
        let s = if ee > 0.0 {
            (-(p[0] * e[0] + p[1] * e[1]) / ee).clamp(0.0, 1.0)
        } else {
            0.0
        };
        let x = [p[0] + s * e[0], p[1] + s * e[1]];
        let d = x[0] * x[0] + x[1] * x[1];
        if d < best_d {
            (best, best_d) = (x, d);
        }
    }
    Ok(Some(best))
}

/// Any redundancy: the least-distance program min |lambda| s.t. G lambda >= g
/// through NNLS (Lawson & Hanson 1974, Algorithm LDP, ch. 23): with
/// E = [G^T; g^T] and e = (0, .., 0, 1), u = argmin_{u >= 0} |E u - e|,
/// residual rr = E u - e; the set is empty iff rr = 0, else
/// lambda = -rr[..r] / rr[r].
pub fn least_distance(
    basis: &[f64],
    r: usize,
    lo: impl Fn(usize) -> f64,
    hi: impl Fn(usize) -> f64,
) -> Result<Option<Vec<f64>>, NotConverged> {
    let n = basis.len() / r;
    // Work in units of the largest bound so the emptiness test is relative
    // (|lambda| ~ 1 / |rr| otherwise depends on the tension units).
    let scale = (0..n)
        .map(|c| lo(c).abs().max(hi(c).abs()))
        .fold(0.0, f64::max)
        .max(f64::MIN_POSITIVE);
    let lo = |c: usize| lo(c) / scale;
    let hi = |c: usize| hi(c) / scale;
    let m = 2 * n;
    let mut e = DMatrix::zeros(r + 1, m);
    for c in 0..n {
        for q in 0..r {
            let a = basis[q * n + c];
            e[(q, 2 * c)] = a; //  N_c lambda >= lo_c
            e[(q, 2 * c + 1)] = -a; // -N_c lambda >= -hi_c
        }
        e[(r, 2 * c)] = lo(c);
        e[(r, 2 * c + 1)] = -hi(c);
    }
    let mut target = DVector::zeros(r + 1);
    target[r] = 1.0;
    let u = nnls(&e, &target).ok_or(NotConverged)?;
    let rr = &e * u - target;
    // At the optimum rr[r] = -|rr|^2; an empty set gives rr = 0.
    if rr.norm() < 1e-9 {
        return Ok(None);
    }
    Ok(Some((0..r).map(|q| -rr[q] / rr[r] * scale).collect()))
}
