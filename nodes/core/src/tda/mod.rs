//! Tension distribution for redundant robots (n cables > 6 DoF): find cable
//! tensions f with W f + w = 0 and t_min <= f <= t_max, as close as possible
//! to f_ref = (t_min + t_max) / 2 [HTLCA Eq. 9].
//!
//! Three methods:
//! - `ClosedForm`: [HTLCA Eqs. 8-11], f = -W^+ w + (I - W^+ W) f_ref,
//!   the unconstrained minimiser; it ignores the bounds and only reports them.
//! - `Exact`: the bounded minimiser. Writing f = f_cf + N lambda (N an
//!   orthonormal basis of ker W, and f_cf - f_ref orthogonal to it), the cost
//!   is |lambda|^2 + const, so the problem is the point of the polytope
//!   {lo <= N lambda <= hi} nearest the origin: an interval for one degree
//!   of redundancy, a convex polygon for two (Gouttefarde et al. 2015; here
//!   clipped exactly in microseconds), and a least-distance program solved by
//!   NNLS (Lawson & Hanson 1974, ch. 23) for more.
//! - `Qp`: the same problem through clarabel, as reference and fallback.

mod exact;
mod nnls;
mod qp;

use nalgebra::{Cholesky, Matrix6, Matrix6xX, U6, Vector6};

use crate::error::Error;

pub use nnls::nnls;
pub use qp::QpTda;

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Method {
    ClosedForm,
    Exact,
    Qp,
}

impl Method {
    pub fn name(self) -> &'static str {
        match self {
            Self::ClosedForm => "closed-form",
            Self::Exact => "exact",
            Self::Qp => "qp",
        }
    }

    pub fn parse(s: &str) -> Option<Self> {
        [Self::ClosedForm, Self::Exact, Self::Qp]
            .into_iter()
            .find(|m| m.name() == s)
    }
}

/// One tension distribution problem. `wrench` is the external wrench on the
/// EE about P (gravity included), balanced by the cables: W f + wrench = 0.
#[derive(Debug, Clone, Copy)]
pub struct Problem<'a> {
    pub structure: &'a Matrix6xX<f64>,
    pub wrench: &'a Vector6<f64>,
    pub t_min: &'a [f64],
    pub t_max: &'a [f64],
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Bound {
    Min,
    Max,
}

/// A cable tension outside its bounds.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Violation {
    pub cable: usize,
    pub bound: Bound,
    pub tension: f64,
    pub limit: f64,
}

#[derive(Debug, Clone, PartialEq)]
pub struct Solution {
    pub tensions: Vec<f64>,
    pub feasible: bool,
    /// For the closed form: the bounds its tensions break. For the bounded
    /// methods when infeasible: the bounds that the reference-nearest
    /// equilibrium (the closed form) breaks, as the diagnostic to act on.
    pub violated: Vec<Violation>,
    pub method: Method,
}
// When infeasible, every method reports the closed-form tensions, so that
// `tensions` and `violated` always describe the same vector.

impl Solution {
    /// No tensions yet: a buffer for [`TdaSolver::solve_into`].
    pub fn empty(method: Method) -> Self {
        Self {
            tensions: Vec::new(),
            feasible: false,
            violated: Vec::new(),
            method,
        }
    }
}

/// Relative tolerance on the bounds (tensions are compared with
/// `bound +- BOUND_TOL * max(1, |bound|)`).
pub const BOUND_TOL: f64 = 1e-9;

fn bound_slack(limit: f64) -> f64 {
    BOUND_TOL * limit.abs().max(1.0)
}

/// Reusable solver: owns its workspaces (and clarabel's, for `Qp`) so that,
/// for one or two degrees of redundancy, solving allocates nothing once
/// sized (the least-distance program for three or more does allocate).
#[derive(Default)]
pub struct TdaSolver {
    f_ref: Vec<f64>,
    f_cf: Vec<f64>,
    /// G^-1 W, columns (6 x n), for the kernel projector.
    ginv_w: Vec<Vector6<f64>>,
    /// Columns of the kernel projector, then of the Gram-Schmidt remainder.
    proj: Vec<f64>,
    scratch: Vec<f64>,
    basis: Vec<f64>,
    lambda: Vec<f64>,
    check: Vec<Violation>,
    qp: Option<QpTda>,
    fallbacks: u64,
}

impl TdaSolver {
    pub fn new() -> Self {
        Self::default()
    }

    /// How often the exact method handed a problem to clarabel (rounding
    /// defeated it); expected to stay 0.
    pub fn fallbacks(&self) -> u64 {
        self.fallbacks
    }

    pub fn solve(&mut self, problem: &Problem, method: Method) -> Result<Solution, Error> {
        let mut out = Solution::empty(method);
        self.solve_into(problem, method, &mut out)?;
        Ok(out)
    }

    pub fn solve_into(
        &mut self,
        problem: &Problem,
        method: Method,
        out: &mut Solution,
    ) -> Result<(), Error> {
        check(problem)?;
        out.method = method;
        out.violated.clear();
        match method {
            Method::ClosedForm => {
                self.closed_form(problem)?;
                out.tensions.clear();
                out.tensions.extend_from_slice(&self.f_cf);
                violations(&out.tensions, problem, &mut out.violated);
                out.feasible = out.violated.is_empty();
            }
            Method::Exact => {
                let chol = self.closed_form(problem)?;
                out.tensions.clear();
                out.tensions.extend_from_slice(&self.f_cf);
                violations(&self.f_cf, problem, &mut out.violated);
                if out.violated.is_empty() {
                    out.feasible = true;
                } else {
                    self.kernel_basis(problem.structure, &chol);
                    match self.nearest_in_polytope(problem) {
                        Ok(false) => out.feasible = false,
                        Ok(true) => {
                            let n = self.f_cf.len();
                            let r = self.basis.len() / n;
                            for (c, t) in out.tensions.iter_mut().enumerate() {
                                *t += (0..r)
                                    .map(|q| self.basis[q * n + c] * self.lambda[q])
                                    .sum::<f64>();
                            }
                            // Trust but verify: bounds and balance of the final vector.
                            violations(&out.tensions, problem, &mut self.check);
                            if self.check.is_empty() && balanced(&out.tensions, problem) {
                                out.feasible = true;
                                out.violated.clear();
                            } else {
                                self.fallbacks += 1;
                                return self
                                    .solve_into(problem, Method::Qp, out)
                                    .map(|()| out.method = Method::Exact);
                            }
                        }
                        // Rounding defeated the active set: the QP decides.
                        Err(exact::NotConverged) => {
                            self.fallbacks += 1;
                            return self
                                .solve_into(problem, Method::Qp, out)
                                .map(|()| out.method = Method::Exact);
                        }
                    }
                }
            }
            Method::Qp => {
                let n = problem.t_min.len();
                if self.qp.as_ref().is_none_or(|q| q.cables() != n) {
                    self.qp = Some(QpTda::new(n)?);
                }
                let qp = self.qp.as_mut().expect("just built");
                out.feasible = qp.solve(problem, &mut out.tensions)?;
                if !out.feasible {
                    // Same report as the exact method: the reference-nearest
                    // equilibrium and the bounds it breaks.
                    self.closed_form(problem)?;
                    out.tensions.clear();
                    out.tensions.extend_from_slice(&self.f_cf);
                    violations(&self.f_cf, problem, &mut out.violated);
                }
            }
        }
        Ok(())
    }

    /// The capacity margin of `p`: the largest delta such that some
    /// equilibrium W f + w = 0 has t_min + delta <= f <= t_max - delta
    /// (negative: by how much the best one is out), to `resolution` [N].
    /// Bisection on delta, feasibility being monotone in it, each test on
    /// the kernel's polytope as the exact method clips it; it starts from
    /// the closed form's own margin (lambda = 0 achieves it). Margins below
    /// -(t_max - t_min) (far outside) are reported as that.
    pub fn capacity_margin(&mut self, p: &Problem, resolution: f64) -> Result<f64, Error> {
        self.capacity_margin_near(p, resolution, None)
    }

    /// [`TdaSolver::capacity_margin`] knowing it is likely near `hint` (a
    /// prediction from the neighbouring grid points): the bisection starts
    /// from a bracket of +-0.02 N around it when the two tests around it
    /// say so.
    pub fn capacity_margin_near(
        &mut self,
        p: &Problem,
        resolution: f64,
        hint: Option<f64>,
    ) -> Result<f64, Error> {
        check(p)?;
        let chol = self.closed_form(p)?;
        self.kernel_basis(p.structure, &chol);
        const NEAR: f64 = 0.02;
        if let Some(h) = hint.filter(|h| h.is_finite())
            && self.holds_shrunk(p, h - NEAR)
            && !self.holds_shrunk(p, h + NEAR)
        {
            return Ok(self.bisect(p, h - NEAR, h + NEAR, resolution));
        }
        let n = self.f_cf.len();
        let own = |c: usize| (self.f_cf[c] - p.t_min[c]).min(p.t_max[c] - self.f_cf[c]);
        let hi = (0..n)
            .map(|c| 0.5 * (p.t_max[c] - p.t_min[c]))
            .fold(f64::INFINITY, f64::min);
        let floor = -2.0 * hi;
        let mut lo = (0..n).map(own).fold(f64::INFINITY, f64::min);
        if lo < floor {
            if !self.holds_shrunk(p, floor) {
                return Ok(floor);
            }
            lo = floor;
        }
        Ok(self.bisect(p, lo, hi, resolution))
    }

    /// The largest delta in [lo, hi] that holds (lo does), to `resolution`.
    fn bisect(&self, p: &Problem, mut lo: f64, mut hi: f64, resolution: f64) -> f64 {
        while hi - lo > resolution {
            let mid = 0.5 * (lo + hi);
            if self.holds_shrunk(p, mid) {
                lo = mid;
            } else {
                hi = mid;
            }
        }
        lo
    }

    /// Some f = f_cf + N lambda inside the bounds shrunk by `delta`.
    fn holds_shrunk(&self, p: &Problem, delta: f64) -> bool {
        let n = self.f_cf.len();
        let r = self.basis.len() / n;
        let lo = |c: usize| p.t_min[c] + delta - self.f_cf[c];
        let hi = |c: usize| p.t_max[c] - delta - self.f_cf[c];
        match r {
            0 => (0..n).all(|c| lo(c) <= 0.0 && hi(c) >= 0.0),
            1 => exact::nearest_in_interval(&self.basis, lo, hi).is_some(),
            2 => matches!(exact::nearest_in_polygon(&self.basis, lo, hi), Ok(Some(_))),
            _ => matches!(exact::least_distance(&self.basis, r, lo, hi), Ok(Some(_))),
        }
    }

    /// f_cf = f_ref + W^T G^-1 (-w - W f_ref), G = W W^T [HTLCA Eqs. 10-11].
    fn closed_form(&mut self, p: &Problem) -> Result<Cholesky<f64, U6>, Error> {
        let w = p.structure;
        let n = w.ncols();
        let mut gram = Matrix6::zeros();
        for c in 0..n {
            let col = w.fixed_view::<6, 1>(0, c);
            gram += col * col.transpose();
        }
        let chol = gram.cholesky().ok_or(Error::Singular { rcond: 0.0 })?;
        // cond(G) = cond(W)^2 is estimated by the spread of the Cholesky
        // diagonal; past 1e12 the kernel basis and f_cf lose all accuracy.
        let diag = chol.l_dirty().diagonal();
        let rcond = (diag.min() / diag.max()).powi(2);
        if rcond.is_nan() || rcond <= 1e-12 {
            return Err(Error::Singular { rcond });
        }
        self.f_ref.clear();
        self.f_ref
            .extend(p.t_min.iter().zip(p.t_max).map(|(lo, hi)| 0.5 * (lo + hi)));
        let mut rhs = -p.wrench;
        for c in 0..n {
            rhs -= w.fixed_view::<6, 1>(0, c) * self.f_ref[c];
        }
        let y = chol.solve(&rhs);
        self.f_cf.clear();
        self.f_cf
            .extend((0..n).map(|c| self.f_ref[c] + w.fixed_view::<6, 1>(0, c).dot(&y)));
        Ok(chol)
    }

    /// Orthonormal basis of ker W (n x r, column-major in `basis`), from the
    /// columns of the projector I - W^T G^-1 W by pivoted Gram-Schmidt.
    fn kernel_basis(&mut self, w: &Matrix6xX<f64>, chol: &Cholesky<f64, U6>) {
        let n = w.ncols();
        let r = n.saturating_sub(6);
        self.ginv_w.clear();
        self.ginv_w
            .extend((0..n).map(|c| chol.solve(&w.fixed_view::<6, 1>(0, c).into_owned())));
        // Candidate columns of the projector.
        let cols = &mut self.proj;
        cols.clear();
        for c in 0..n {
            for a in 0..n {
                let delta = if a == c { 1.0 } else { 0.0 };
                cols.push(delta - w.fixed_view::<6, 1>(0, a).dot(&self.ginv_w[c]));
            }
        }
        self.basis.clear();
        for _ in 0..r {
            // Pick the candidate with the largest remainder, orthogonalise twice.
            let (mut best, mut best_norm) = (0, -1.0);
            for c in 0..n {
                let norm: f64 = cols[c * n..(c + 1) * n].iter().map(|v| v * v).sum();
                if norm > best_norm {
                    (best, best_norm) = (c, norm);
                }
            }
            let v = &mut self.scratch;
            v.clear();
            v.extend_from_slice(&cols[best * n..(best + 1) * n]);
            for _ in 0..2 {
                for q in 0..self.basis.len() / n {
                    let b = &self.basis[q * n..(q + 1) * n];
                    let d: f64 = b.iter().zip(v.iter()).map(|(x, y)| x * y).sum();
                    v.iter_mut().zip(b).for_each(|(x, y)| *x -= d * y);
                }
            }
            let norm = v.iter().map(|x| x * x).sum::<f64>().sqrt();
            v.iter_mut().for_each(|x| *x /= norm);
            // Remove the new direction from every candidate.
            for c in 0..n {
                let col = &mut cols[c * n..(c + 1) * n];
                let d: f64 = col.iter().zip(v.iter()).map(|(x, y)| x * y).sum();
                col.iter_mut().zip(v.iter()).for_each(|(x, y)| *x -= d * y);
            }
            self.basis.extend_from_slice(v);
        }
    }

    /// lambda = the point of {lo <= N lambda <= hi} nearest the origin, with
    /// lo = t_min - f_cf, hi = t_max - f_cf. False when the set is empty.
    fn nearest_in_polytope(&mut self, p: &Problem) -> Result<bool, exact::NotConverged> {
        let n = self.f_cf.len();
        let r = self.basis.len() / n;
        self.lambda.clear();
        self.lambda.resize(r, 0.0);
        // The exact bounds: the answer lies on them, and the final check
        // (with BOUND_TOL of slack) then never trips on rounding.
        let lo = |c: usize| p.t_min[c] - self.f_cf[c];
        let hi = |c: usize| p.t_max[c] - self.f_cf[c];
        Ok(match r {
            0 => false, // unique solution, already known to break a bound
            1 => exact::nearest_in_interval(&self.basis, lo, hi)
                .map(|l| self.lambda[0] = l)
                .is_some(),
            2 => exact::nearest_in_polygon(&self.basis, lo, hi)?
                .map(|l| self.lambda.copy_from_slice(&l))
                .is_some(),
            _ => exact::least_distance(&self.basis, r, lo, hi)?
                .map(|l| self.lambda.copy_from_slice(&l))
                .is_some(),
        })
    }
}

fn check(p: &Problem) -> Result<(), Error> {
    let n = p.structure.ncols();
    for (what, len) in [
        ("t_min entries", p.t_min.len()),
        ("t_max entries", p.t_max.len()),
    ] {
        if len != n {
            return Err(Error::WrongSize {
                what,
                expected: n,
                got: len,
            });
        }
    }
    if n < 6 {
        return Err(Error::WrongSize {
            what: "cables for a 6-DoF tension distribution (at least)",
            expected: 6,
            got: n,
        });
    }
    for (i, v) in p.structure.iter().enumerate() {
        if !v.is_finite() {
            return Err(Error::NotFinite {
                what: format!("structure matrix entry ({}, {})", i % 6, i / 6),
                value: *v,
            });
        }
    }
    for (i, v) in p.wrench.iter().enumerate() {
        if !v.is_finite() {
            return Err(Error::NotFinite {
                what: format!("wrench component {i}"),
                value: *v,
            });
        }
    }
    for c in 0..n {
        if !(p.t_min[c].is_finite() && p.t_max[c].is_finite()) || p.t_min[c] > p.t_max[c] {
            return Err(Error::NotFinite {
                what: format!(
                    "tension bounds of cable {c} ([{}, {}])",
                    p.t_min[c], p.t_max[c]
                ),
                value: p.t_min[c],
            });
        }
    }
    Ok(())
}

/// |W f + w| small against the wrench and the tensions involved.
fn balanced(f: &[f64], p: &Problem) -> bool {
    let mut r = *p.wrench;
    let mut scale = p.wrench.norm();
    for (c, t) in f.iter().enumerate() {
        r += p.structure.fixed_view::<6, 1>(0, c) * *t;
        scale += t.abs();
    }
    r.norm() <= 1e-8 * scale.max(1.0)
}

fn violations(f: &[f64], p: &Problem, out: &mut Vec<Violation>) {
    out.clear();
    for (c, &t) in f.iter().enumerate() {
        if t < p.t_min[c] - bound_slack(p.t_min[c]) {
            out.push(Violation {
                cable: c,
                bound: Bound::Min,
                tension: t,
                limit: p.t_min[c],
            });
        } else if t > p.t_max[c] + bound_slack(p.t_max[c]) {
            out.push(Violation {
                cable: c,
                bound: Bound::Max,
                tension: t,
                limit: p.t_max[c],
            });
        }
    }
}

#[cfg(test)]
mod tests {
    use super::exact::{least_distance, nearest_in_polygon};

    #[test]
    fn polygon_clipping_agrees_with_the_least_distance_program() {
        // Random 2-D polytopes {lo <= N lambda <= hi}, N with orthonormal columns.
        let mut state = 0x9E3779B97F4A7C15u64;
        let mut rand = move || {
            state ^= state << 13;
            state ^= state >> 7;
            state ^= state << 17;
            (state >> 11) as f64 / (1u64 << 53) as f64
        };
        let (mut empty, mut inside, mut boundary) = (0, 0, 0);
        for _ in 0..2000 {
            let n = 8;
            let mut basis = vec![0.0; 2 * n];
            for v in basis.iter_mut() {
                *v = rand() - 0.5;
            }
            // Gram-Schmidt on the two columns.
            let norm0 = basis[..n].iter().map(|x| x * x).sum::<f64>().sqrt();
            basis[..n].iter_mut().for_each(|x| *x /= norm0);
            let d: f64 = (0..n).map(|c| basis[c] * basis[n + c]).sum();
            for c in 0..n {
                basis[n + c] -= d * basis[c];
            }
            let norm1 = basis[n..].iter().map(|x| x * x).sum::<f64>().sqrt();
            basis[n..].iter_mut().for_each(|x| *x /= norm1);
            // Slabs around a random point, jittered so that some sets are empty.
            let scale = rand();
            let l0 = [scale * (2.0 * rand() - 1.0), scale * (2.0 * rand() - 1.0)];
            let centre: Vec<f64> = (0..n)
                .map(|c| basis[c] * l0[0] + basis[n + c] * l0[1] + 0.2 * (rand() - 0.5))
                .collect();
            let lo: Vec<f64> = centre.iter().map(|c| c - 0.3 * rand()).collect();
            let hi: Vec<f64> = centre.iter().map(|c| c + 0.3 * rand()).collect();
            let poly = nearest_in_polygon(&basis, |c| lo[c], |c| hi[c]).unwrap();
            let ldp = least_distance(&basis, 2, |c| lo[c], |c| hi[c]).unwrap();
            match (poly, ldp) {
                (None, None) => empty += 1,
                (Some(p), Some(l)) => {
                    assert!(
                        (p[0] - l[0]).abs() < 1e-7 && (p[1] - l[1]).abs() < 1e-7,
                        "{p:?} vs {l:?}"
                    );
                    if p == [0.0, 0.0] {
                        inside += 1
                    } else {
                        boundary += 1
                    }
                }
                other => panic!("feasibility disagrees: {other:?}"),
            }
        }
        assert!(
            empty > 50 && inside > 20 && boundary > 50,
            "coverage: {empty} empty, {inside} inside, {boundary} boundary"
        );
    }
}
