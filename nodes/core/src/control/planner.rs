//! The master's planner: for an EE reference pose and every base's estimated
//! pose, the cable lengths (IK with the bases as moving exit points) and the
//! tensions (exact TDA), split per base. A reference that is not finite, not
//! reachable or not wrench-feasible is refused, and the caller keeps sending
//! the last good plan.

use nalgebra::{Matrix6xX, MatrixXx6, Vector3};

use crate::error::Error;
use crate::model::statics::gravity_wrench;
use crate::model::{
    CableState, EulerConvention, PlanarPose, Pose, Robot, euler_rate_matrix, structure_matrix_into,
};
use crate::tda::{Method, Problem, Solution, TdaSolver};

#[derive(Debug, Clone, PartialEq)]
pub struct Plan {
    /// Geometric cable lengths [m] and TDA tensions [N], one per cable.
    pub lengths: Vec<f64>,
    pub tensions: Vec<f64>,
}

#[derive(Debug, Clone, PartialEq)]
pub enum Refusal {
    NotFinite,
    Unreachable(String),
    Infeasible { violated: usize },
}

impl std::fmt::Display for Refusal {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::NotFinite => write!(f, "reference pose is not finite"),
            Self::Unreachable(e) => write!(f, "reference pose is not reachable: {e}"),
            Self::Infeasible { violated } => {
                write!(
                    f,
                    "reference pose is outside the wrench-feasible workspace ({violated} tension bounds violated)"
                )
            }
        }
    }
}

pub struct Planner {
    robot: Robot,
    conv: EulerConvention,
    pulleys: Vec<crate::model::Pulley>,
    anchors: Vec<nalgebra::Vector3<f64>>,
    cables: Vec<CableState>,
    w: Matrix6xX<f64>,
    /// Scratch of `length_jacobian_into` (the swivel angles' Jacobian).
    dsigma: MatrixXx6<f64>,
    tda: TdaSolver,
    solution: Solution,
    t_min: Vec<f64>,
    t_max: Vec<f64>,
    /// Tension margin [N] planned inside the bounds when it can be (a task's).
    margin: f64,
    t_min_inner: Vec<f64>,
    t_max_inner: Vec<f64>,
}

impl Planner {
    pub fn new(robot: Robot, conv: EulerConvention) -> Self {
        let n = robot.cables.len();
        Self {
            conv,
            pulleys: robot.world_pulleys(&robot.nominal_base_poses()),
            anchors: robot.cables.iter().map(|c| c.anchor).collect(),
            cables: Vec::with_capacity(n),
            w: Matrix6xX::zeros(n),
            dsigma: MatrixXx6::zeros(n),
            tda: TdaSolver::new(),
            solution: Solution::empty(Method::Exact),
            t_min: robot.tension_min(),
            t_max: robot.tension_max(),
            margin: 0.0,
            t_min_inner: robot.tension_min(),
            t_max_inner: robot.tension_max(),
            robot,
        }
    }

    /// Plan tensions inside [T_min + m, T_max - m] where that is feasible
    /// (the margin a task was checked with: a distribution at T_min exactly
    /// leaves the load cells' noise to decide whether a cable is slack),
    /// else inside the full bounds. `m` <= 0 (or not finite): full bounds.
    pub fn set_margin(&mut self, m: f64) {
        let m = if m.is_finite() { m.max(0.0) } else { 0.0 };
        if m == self.margin {
            return;
        }
        self.margin = m;
        for (i, (lo, hi)) in self.t_min.iter().zip(&self.t_max).enumerate() {
            // Never cross: at most half the band each side.
            let m = m.min(0.5 * (hi - lo));
            self.t_min_inner[i] = lo + m;
            self.t_max_inner[i] = hi - m;
        }
    }

    pub fn plan(
        &mut self,
        zeta: &[f64; 6],
        base_poses: &[PlanarPose],
    ) -> Result<Result<Plan, Refusal>, Error> {
        if zeta.iter().any(|v| !v.is_finite())
            || base_poses
                .iter()
                .any(|b| !(b.x.is_finite() && b.y.is_finite() && b.yaw.is_finite()))
        {
            return Ok(Err(Refusal::NotFinite));
        }
        if base_poses.len() != self.robot.bases.len() {
            return Err(Error::WrongSize {
                what: "base poses",
                expected: self.robot.bases.len(),
                got: base_poses.len(),
            });
        }
        self.robot.world_pulleys_into(base_poses, &mut self.pulleys);
        let pose = Pose::from_zeta(zeta, self.conv);
        let ids: Vec<u32> = self.robot.cables.iter().map(|c| c.id).collect();
        if let Err(e) = crate::model::kinematics::inverse_kinematics_into(
            &self.pulleys,
            &self.anchors,
            |i| ids[i],
            &pose,
            &mut self.cables,
        ) {
            return Ok(Err(Refusal::Unreachable(e.to_string())));
        }
        structure_matrix_into(&self.cables, &mut self.w);
        let wrench = gravity_wrench(&self.robot, &pose.rotation);
        if let Err(e) = self.distribute(&wrench) {
            return Ok(Err(Refusal::Unreachable(e.to_string())));
        }
        if !self.solution.feasible {
            return Ok(Err(Refusal::Infeasible {
                violated: self.solution.violated.len(),
            }));
        }
        Ok(Ok(Plan {
            lengths: self.cables.iter().map(|c| c.length).collect(),
            tensions: self.solution.tensions.clone(),
        }))
    }

    /// Each cable's length gradient with respect to its base's pose, d L /
    /// d[x, y, yaw], at `zeta` with the bases at `base_poses` (central
    /// differences; zeros for a cable on no base). None where the pose is
    /// out of reach. Uses the planner's scratch: `plan` recomputes it.
    pub fn length_gradients(
        &mut self,
        zeta: &[f64; 6],
        base_poses: &[PlanarPose],
    ) -> Option<Vec<[f64; 3]>> {
        const STEP: f64 = 1e-6;
        let pose = Pose::from_zeta(zeta, self.conv);
        let ids: Vec<u32> = self.robot.cables.iter().map(|c| c.id).collect();
        let mut out = vec![[0.0; 3]; ids.len()];
        let mut poses = base_poses.to_vec();
        let mut lengths = [vec![0.0; ids.len()], vec![0.0; ids.len()]];
        for b in 0..poses.len() {
            for axis in 0..3 {
                for (k, sign) in [1.0, -1.0].into_iter().enumerate() {
                    let p = &mut poses[b];
                    *p = base_poses[b];
                    *[&mut p.x, &mut p.y, &mut p.yaw][axis] += sign * STEP;
                    self.robot.world_pulleys_into(&poses, &mut self.pulleys);
                    crate::model::kinematics::inverse_kinematics_into(
                        &self.pulleys,
                        &self.anchors,
                        |i| ids[i],
                        &pose,
                        &mut self.cables,
                    )
                    .ok()?;
                    (lengths[k].iter_mut().zip(&self.cables)).for_each(|(l, c)| *l = c.length);
                }
                poses[b] = base_poses[b];
                for (i, c) in self.robot.cables.iter().enumerate() {
                    if c.base == Some(b) {
                        out[i][axis] = (lengths[0][i] - lengths[1][i]) / (2.0 * STEP);
                    }
                }
            }
        }
        Some(out)
    }

    /// The exact TDA of `wrench` on the structure matrix set, inside the
    /// margin's bounds where that is feasible, else the full ones.
    fn distribute(&mut self, wrench: &nalgebra::Vector6<f64>) -> Result<(), crate::error::Error> {
        let bounds: &[(&[f64], &[f64])] = if self.margin > 0.0 {
            &[
                (&self.t_min_inner, &self.t_max_inner),
                (&self.t_min, &self.t_max),
            ]
        } else {
            &[(&self.t_min, &self.t_max)]
        };
        for (t_min, t_max) in bounds {
            let problem = Problem {
                structure: &self.w,
                wrench,
                t_min,
                t_max,
            };
            self.tda
                .solve_into(&problem, Method::Exact, &mut self.solution)?;
            if self.solution.feasible {
                break;
            }
        }
        Ok(())
    }

    /// The cables' length Jacobian dl/dzeta at the last pose planned (its
    /// Euler angles `euler`), n x 6, into `dl`.
    pub fn length_jacobian_into(&mut self, euler: [f64; 3], dl: &mut MatrixXx6<f64>) {
        let h = euler_rate_matrix(&Vector3::from(euler), self.conv);
        crate::model::kinematics::jacobians_into(&self.cables, &h, dl, &mut self.dsigma);
    }

    /// Indices of the cables of base `b` (in the robot file's order).
    pub fn cables_of_base(&self, b: usize) -> Vec<usize> {
        self.robot
            .cables
            .iter()
            .enumerate()
            .filter(|(_, c)| c.base == Some(b))
            .map(|(i, _)| i)
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::parse_robot;

    fn mcdpr() -> Robot {
        let path = concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/../../params/robots/mcdpr_4base_8cable.yaml"
        );
        parse_robot(&std::fs::read_to_string(path).unwrap(), path).unwrap()
    }

    #[test]
    fn plans_feasible_references_and_refuses_bad_ones() {
        let robot = mcdpr();
        let bases = robot.nominal_base_poses();
        let mut p = Planner::new(robot, EulerConvention::Xyz);
        let plan = p
            .plan(&[0.05, 0.0, 0.5, 0.0, 0.0, 0.0], &bases)
            .unwrap()
            .unwrap();
        assert_eq!(plan.lengths.len(), 8);
        assert!(plan.tensions.iter().all(|&t| (0.5..=5.0).contains(&t)));
        assert_eq!(
            p.plan(&[f64::NAN, 0.0, 0.5, 0.0, 0.0, 0.0], &bases)
                .unwrap(),
            Err(Refusal::NotFinite)
        );
        // 3 m up: far outside what 0.5-5 N cables can hold.
        assert!(matches!(
            p.plan(&[0.0, 0.0, 3.0, 0.0, 0.0, 0.0], &bases).unwrap(),
            Err(Refusal::Infeasible { .. })
        ));
        assert_eq!(p.cables_of_base(1), vec![2, 3]);
    }
}
