//! The wrench-feasible workspace on a grid: at each point, with the EE at
//! a given orientation and the bases where they are, whether the cables
//! can hold it statically inside [T_min + margin, T_max - margin], and its
//! capacity margin: how far the best tensions can stay inside their
//! bounds, max delta such that some f with W f + w = 0 has T_min + delta
//! <= f <= T_max - delta (negative: by how much it is out; reported down
//! to -(T_max - T_min), the far outside).

use serde::Serialize;

use super::check::Rig;
use super::file::Zeta;
use crate::model::statics::gravity_wrench;
use crate::model::{EulerConvention, PlanarPose, Pose, Robot};
use crate::tda::{Method, Problem, Solution, TdaSolver};

/// One grid point.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Point {
    pub x: f64,
    pub y: f64,
    pub z: f64,
    pub feasible: bool,
    /// The capacity margin [N] (NaN: unreachable).
    pub margin: f64,
}

/// Resolution of the capacity margin's bisection [N].
pub const MARGIN_RESOLUTION: f64 = 1e-3;

pub struct Workspace {
    robot: Robot,
    rig: Rig,
    tda: TdaSolver,
    solution: Solution,
    lo: Vec<f64>,
    hi: Vec<f64>,
    method: Method,
}

impl Workspace {
    pub fn new(robot: &Robot, bases: &[PlanarPose]) -> Self {
        let n = robot.cables.len();
        Self {
            rig: Rig::new(robot, bases),
            tda: TdaSolver::new(),
            solution: Solution::empty(Method::Exact),
            lo: vec![0.0; n],
            hi: vec![0.0; n],
            robot: robot.clone(),
            method: Method::Exact,
        }
    }

    /// The TDA method of the feasibility tests (the QP: the benchmarks'
    /// reference).
    pub fn with_method(mut self, method: Method) -> Self {
        self.method = method;
        self
    }

    /// Feasible inside bounds shrunk by `delta` [N] on both sides (the
    /// QP's test, for the baseline).
    fn holds(&mut self, wrench: &nalgebra::Vector6<f64>, delta: f64) -> bool {
        let (t_min, t_max) = (self.robot.tension_min(), self.robot.tension_max());
        for c in 0..self.lo.len() {
            self.lo[c] = t_min[c] + delta;
            self.hi[c] = t_max[c] - delta;
            if self.lo[c] > self.hi[c] {
                return false;
            }
        }
        let problem = Problem {
            structure: &self.rig.w,
            wrench,
            t_min: &self.lo,
            t_max: &self.hi,
        };
        self.tda
            .solve_into(&problem, self.method, &mut self.solution)
            .is_ok()
            && self.solution.feasible
    }

    /// The capacity margin at `zeta` [N], to [`MARGIN_RESOLUTION`]; None if
    /// unreachable (`TdaSolver::capacity_margin`; with the QP method, the
    /// same bisection with a QP per test).
    pub fn margin(&mut self, zeta: &Zeta) -> Option<f64> {
        self.margin_near(zeta, None)
    }

    /// [`Workspace::margin`] likely near `hint` (predicted from the last
    /// grid points').
    fn margin_near(&mut self, zeta: &Zeta, hint: Option<f64>) -> Option<f64> {
        let pose = Pose::from_zeta(zeta, EulerConvention::Xyz);
        if !self.rig.set(&pose) {
            return None;
        }
        self.rig.structure();
        let wrench = gravity_wrench(&self.robot, &pose.rotation);
        let (t_min, t_max) = (self.robot.tension_min(), self.robot.tension_max());
        if self.method != Method::Qp {
            let problem = Problem {
                structure: &self.rig.w,
                wrench: &wrench,
                t_min: &t_min,
                t_max: &t_max,
            };
            return self
                .tda
                .capacity_margin_near(&problem, MARGIN_RESOLUTION, hint)
                .ok();
        }
        let half = (0..t_min.len())
            .map(|c| 0.5 * (t_max[c] - t_min[c]))
            .fold(f64::INFINITY, f64::min);
        let (mut lo, mut hi) = (-2.0 * half, half);
        if !self.holds(&wrench, lo) {
            return Some(lo);
        }
        while hi - lo > MARGIN_RESOLUTION {
            let mid = 0.5 * (lo + hi);
            if self.holds(&wrench, mid) {
                lo = mid;
            } else {
                hi = mid;
            }
        }
        Some(lo)
    }

    /// Every point of the grid `xs` x `ys` x `zs` at `orientation` [roll,
    /// pitch, yaw], feasible when its margin is at least `margin`.
    pub fn grid(
        &mut self,
        xs: &[f64],
        ys: &[f64],
        zs: &[f64],
        orientation: [f64; 3],
        margin: f64,
    ) -> Vec<Point> {
        let mut out = Vec::with_capacity(xs.len() * ys.len() * zs.len());
        for &z in zs {
            for &y in ys {
                // Along a row the margin is smooth: the next one is predicted
                // from the last two (a bracket of +-0.02 N around it).
                let (mut m1, mut m2): (Option<f64>, Option<f64>) = (None, None);
                for &x in xs {
                    let [r, p, w] = orientation;
                    let hint = match (m1, m2) {
                        (Some(a), Some(b)) => Some(2.0 * a - b),
                        (a, _) => a,
                    };
                    let m = self.margin_near(&[x, y, z, r, p, w], hint);
                    (m1, m2) = (m, m1);
                    out.push(Point {
                        x,
                        y,
                        z,
                        feasible: m.is_some_and(|m| m >= margin),
                        margin: m.unwrap_or(f64::NAN),
                    });
                }
            }
        }
        out
    }
}

/// `n` points from `a` to `b` (n >= 2), or `a` alone.
pub fn axis(a: f64, b: f64, n: usize) -> Vec<f64> {
    if n < 2 || a == b {
        return vec![a];
    }
    (0..n)
        .map(|k| a + (b - a) * k as f64 / (n - 1) as f64)
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_capacity_margin_says_where_the_workspace_ends_as_the_qp_does() {
        let robot = crate::node::fixtures::mcdpr();
        let bases = robot.nominal_base_poses();
        let mut ws = Workspace::new(&robot, &bases);
        let mut qp = Workspace::new(&robot, &bases).with_method(Method::Qp);
        // At z = 0.5 m feasible out to x = 0.5 m and not at 0.6 m (`taut
        // model tda --method exact`); a yaw of 0.2 rad is out.
        let m = |ws: &mut Workspace, x: f64, yaw: f64| {
            ws.margin(&[x, 0.0, 0.5, 0.0, 0.0, yaw]).unwrap()
        };
        assert!(m(&mut ws, 0.5, 0.0) > 0.0 && m(&mut ws, 0.6, 0.0) < 0.0);
        assert!(m(&mut ws, 0.0, 0.2) < 0.0);
        for x in [0.0, 0.3, 0.5, 0.6] {
            let (a, b) = (m(&mut ws, x, 0.0), m(&mut qp, x, 0.0));
            assert!(
                (a - b).abs() <= 2.0 * MARGIN_RESOLUTION,
                "x {x}: {a} against the QP's {b}"
            );
        }
        // The centre: every cable can be 1.657 N inside its bounds.
        assert!((m(&mut ws, 0.0, 0.0) - 1.657).abs() < 2e-3);
        // A grid row agrees with the points one by one (its predicted
        // brackets change nothing).
        let xs = axis(-0.6, 0.6, 13);
        let row = ws.grid(&xs, &[0.1], &[0.5], [0.0; 3], 0.2);
        for p in &row {
            let alone = ws.margin(&[p.x, p.y, p.z, 0.0, 0.0, 0.0]).unwrap();
            assert!(
                (p.margin - alone).abs() <= MARGIN_RESOLUTION,
                "{p:?} {alone}"
            );
            assert_eq!(p.feasible, p.margin >= 0.2);
        }
        assert_eq!(axis(1.0, 1.0, 5), vec![1.0]);
    }
}
