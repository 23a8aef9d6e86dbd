//! The tension distribution as a QP through clarabel:
//! min 1/2 |f|^2 - f_ref . f  s.t.  W f = -w,  f <= t_max,  -f <= -t_min.
//! The solver is built once per cable count and its data updated in place
//! (same sparsity pattern), which keeps the symbolic factorisation.

use clarabel::algebra::CscMatrix;
use clarabel::solver::{
    DefaultSettings, DefaultSettingsBuilder, DefaultSolver, IPSolver, NonnegativeConeT,
    SolverStatus, ZeroConeT,
};

use super::Problem;
use crate::error::Error;

pub struct QpTda {
    n: usize,
    solver: DefaultSolver<f64>,
    a_values: Vec<f64>,
    b: Vec<f64>,
    q: Vec<f64>,
}

fn settings() -> DefaultSettings<f64> {
    DefaultSettingsBuilder::default()
        .verbose(false)
        .presolve_enable(false) // data updates need it off
        // P = I and unit-norm columns of W: the problem is well scaled, so
        // equilibration and iterative refinement only cost time (together
        // they took the median from ~55 us to ~27 us; the agreement with the
        // exact method, tests/tda.rs, is unchanged).
        .equilibrate_enable(false)
        .iterative_refinement_enable(false)
        .build()
        .expect("valid clarabel settings")
}

impl QpTda {
    pub fn new(n: usize) -> Result<Self, Error> {
        // P = I (upper triangle).
        let p = CscMatrix::new(n, n, (0..=n).collect(), (0..n).collect(), vec![1.0; n]);
        // A = [W; I; -I], 8 entries per column, W entries kept even when zero.
        let rows = 6 + 2 * n;
        let mut colptr = Vec::with_capacity(n + 1);
        let mut rowval = Vec::with_capacity(8 * n);
        for c in 0..n {
            colptr.push(rowval.len());
            rowval.extend(0..6);
            rowval.push(6 + c);
            rowval.push(6 + n + c);
        }
        colptr.push(rowval.len());
        let a_values = (0..n)
            .flat_map(|_| [1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0, -1.0])
            .collect::<Vec<_>>();
        let a = CscMatrix::new(rows, n, colptr, rowval, a_values.clone());
        let b = vec![1.0; rows];
        let q = vec![0.0; n];
        let cones = [ZeroConeT(6), NonnegativeConeT(2 * n)];
        let solver = DefaultSolver::new(&p, &q, &a, &b, &cones, settings())
            .map_err(|e| Error::Qp(e.to_string()))?;
        Ok(Self {
            n,
            solver,
            a_values,
            b,
            q,
        })
    }

    pub fn cables(&self) -> usize {
        self.n
    }

    /// Solves into `tensions`; returns whether the problem is feasible.
    pub fn solve(&mut self, p: &Problem, tensions: &mut Vec<f64>) -> Result<bool, Error> {
        let n = self.n;
        for c in 0..n {
            for r in 0..6 {
                self.a_values[8 * c + r] = p.structure[(r, c)];
            }
            self.b[6 + c] = p.t_max[c];
            self.b[6 + n + c] = -p.t_min[c];
            self.q[c] = -0.5 * (p.t_min[c] + p.t_max[c]);
        }
        for r in 0..6 {
            self.b[r] = -p.wrench[r];
        }
        let err = |e: clarabel::solver::DataUpdateError| Error::Qp(e.to_string());
        self.solver.update_A(&self.a_values).map_err(err)?;
        self.solver.update_b(&self.b).map_err(err)?;
        self.solver.update_q(&self.q).map_err(err)?;
        self.solver.solve();
        tensions.clear();
        tensions.extend_from_slice(&self.solver.solution.x);
        match self.solver.solution.status {
            SolverStatus::Solved | SolverStatus::AlmostSolved => Ok(true),
            SolverStatus::PrimalInfeasible | SolverStatus::AlmostPrimalInfeasible => Ok(false),
            other => Err(Error::Qp(format!("clarabel stopped with status {other:?}"))),
        }
    }
}
