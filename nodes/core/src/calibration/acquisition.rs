//! Data acquisition [UACDPR Sect. 3.2, Appendix A]: the
//! static workspace on a grid, an n_x x n_y x n_z grid of equilibrium poses
//! with their tension set-points, an order that shortens the transitions,
//! and the force-control schedule: 5th-degree polynomial tension
//! transitions, each followed by a wait for equilibrium (tension ripple).

use nalgebra::{DMatrix, DVector, Matrix3, Vector3};

use crate::error::Error;
use crate::model::statics::inverse_geometrico_static;
use crate::model::{EulerConvention, Geometry, Pose, Robot, euler_rate_matrix, jacobians_into};

/// A planned equilibrium pose and the tensions that hold it [UACDPR Eq. A2].
#[derive(Debug, Clone, PartialEq)]
pub struct PlannedPose {
    pub position: Vector3<f64>,
    pub euler: Vector3<f64>,
    pub tensions: Vec<f64>,
}

/// Why a position is not in the static workspace.
#[derive(Debug, Clone, PartialEq)]
pub enum Outside {
    NoEquilibrium(String),
    Tensions(Vec<f64>),
    Unstable(f64),
}

/// Gradient of the gravity potential m g z_G over zeta (d(R s') = -[R s']x H de).
fn gravity_gradient(robot: &Robot, zeta: &[f64; 6], conv: EulerConvention) -> DVector<f64> {
    let pose = Pose::from_zeta(zeta, conv);
    let mg = robot.platform.mass * robot.gravity;
    let rs = pose.rotation * robot.platform.com;
    let h = euler_rate_matrix(&Vector3::new(zeta[3], zeta[4], zeta[5]), conv);
    let skew = Matrix3::new(0.0, -rs.z, rs.y, rs.z, 0.0, -rs.x, -rs.y, rs.x, 0.0);
    let rot: nalgebra::RowVector3<f64> = (Vector3::<f64>::z().transpose() * (-skew * h)) * mg;
    DVector::from_vec(vec![0.0, 0.0, mg, rot[0], rot[1], rot[2]])
}

/// Static stability [UACDPR Eq. A4]: the potential V = m g z_G + tau . (l - l*) must
/// curve upward along every motion that keeps the cable lengths (the
/// nullspace of dl/dzeta). Returns the smallest eigenvalue of that reduced
/// Hessian (> 0: stable). The Hessian is the central difference of the
/// analytic gradient grad V_g + (dl/dzeta)^T tau.
pub fn stability_margin(
    robot: &Robot,
    geometry: &Geometry,
    conv: EulerConvention,
    zeta: &[f64; 6],
    tensions: &[f64],
) -> Result<f64, Error> {
    let n = geometry.len();
    let tau = DVector::from_column_slice(tensions);
    let mut cables = Vec::with_capacity(n);
    let mut dl = nalgebra::MatrixXx6::zeros(n);
    let mut ds = nalgebra::MatrixXx6::zeros(n);
    let mut gradient =
        |z: &[f64; 6], dl: &mut nalgebra::MatrixXx6<f64>| -> Result<DVector<f64>, Error> {
            geometry.inverse_kinematics_into(&Pose::from_zeta(z, conv), &mut cables)?;
            let h = euler_rate_matrix(&Vector3::new(z[3], z[4], z[5]), conv);
            jacobians_into(&cables, &h, dl, &mut ds);
            let cable = dl.transpose() * &tau;
            Ok(gravity_gradient(robot, z, conv) + DVector::from_iterator(6, cable.iter().copied()))
        };
    let mut hess = DMatrix::zeros(6, 6);
    let step = 1e-6;
    for j in 0..6 {
        let (mut zp, mut zm) = (*zeta, *zeta);
        zp[j] += step;
        zm[j] -= step;
        let gp = gradient(&zp, &mut dl)?;
        let gm = gradient(&zm, &mut dl)?;
        hess.set_column(j, &((gp - gm) / (2.0 * step)));
    }
    let hess = 0.5 * (&hess + hess.transpose());
    gradient(zeta, &mut dl)?;
    // Free motions: the nullspace of dl/dzeta (6 - n directions), as the
    // range of the projector I - J^+ J (singular values 1 there, 0 elsewhere).
    let free = 6 - n.min(6);
    if free == 0 {
        return Ok(f64::INFINITY);
    }
    let rows = DMatrix::from_iterator(n, 6, dl.iter().copied());
    let pinv = rows
        .clone()
        .pseudo_inverse(1e-12)
        .map_err(|e| Error::NotEnoughData(e.to_string()))?;
    let projector = DMatrix::identity(6, 6) - pinv * rows;
    let u = projector.svd(true, false).u.expect("asked for U");
    let basis = u.columns(0, free).into_owned();
    let reduced = basis.transpose() * hess * &basis;
    Ok(reduced.symmetric_eigen().eigenvalues.min())
}

/// [UACDPR Appendix A] at one position: inverse geometrico-static problem,
/// tension bounds [UACDPR Eq. A3], stability [UACDPR Eq. A4].
pub fn in_static_workspace(
    robot: &Robot,
    geometry: &Geometry,
    conv: EulerConvention,
    position: Vector3<f64>,
) -> Result<PlannedPose, Outside> {
    let s = inverse_geometrico_static(robot, geometry, position, conv, Vector3::zeros(), None)
        .map_err(|e| Outside::NoEquilibrium(e.to_string()))?;
    let tensions: Vec<f64> = s.tensions.iter().copied().collect();
    if !s.within_bounds {
        return Err(Outside::Tensions(tensions));
    }
    let zeta = [
        position.x, position.y, position.z, s.euler.x, s.euler.y, s.euler.z,
    ];
    let margin = stability_margin(robot, geometry, conv, &zeta, &tensions)
        .map_err(|e| Outside::NoEquilibrium(e.to_string()))?;
    if margin <= 0.0 {
        return Err(Outside::Unstable(margin));
    }
    Ok(PlannedPose {
        position,
        euler: s.euler,
        tensions,
    })
}

/// The static workspace on a grid of spacing `step` inside [lo, hi].
pub fn static_workspace(
    robot: &Robot,
    geometry: &Geometry,
    conv: EulerConvention,
    lo: Vector3<f64>,
    hi: Vector3<f64>,
    step: f64,
) -> Vec<PlannedPose> {
    let count = |a: f64, b: f64| ((b - a) / step).floor() as usize + 1;
    let (nx, ny, nz) = (count(lo.x, hi.x), count(lo.y, hi.y), count(lo.z, hi.z));
    let mut out = Vec::new();
    for i in 0..nx {
        for j in 0..ny {
            for k in 0..nz {
                let p = lo + Vector3::new(i as f64, j as f64, k as f64) * step;
                if let Ok(pose) = in_static_workspace(robot, geometry, conv, p) {
                    out.push(pose);
                }
            }
        }
    }
    out
}

/// The n_x x n_y x n_z grid of equilibrium poses between `lb` and `ub`
/// [UACDPR Sect. 3.2.1]; every point must be in the static workspace.
pub fn plan_grid(
    robot: &Robot,
    geometry: &Geometry,
    conv: EulerConvention,
    lb: Vector3<f64>,
    ub: Vector3<f64>,
    n: [usize; 3],
) -> Result<Vec<PlannedPose>, Error> {
    let axis = |a: f64, b: f64, m: usize, q: usize| {
        if m <= 1 {
            0.5 * (a + b)
        } else {
            a + (b - a) * q as f64 / (m - 1) as f64
        }
    };
    let mut out = Vec::new();
    for i in 0..n[0] {
        for j in 0..n[1] {
            for k in 0..n[2] {
                let p = Vector3::new(
                    axis(lb.x, ub.x, n[0], i),
                    axis(lb.y, ub.y, n[1], j),
                    axis(lb.z, ub.z, n[2], k),
                );
                let pose = in_static_workspace(robot, geometry, conv, p).map_err(|why| {
                    Error::NotEnoughData(format!(
                        "grid point [{:.3}, {:.3}, {:.3}] is outside the static workspace: {why:?}; choose bounds inside it",
                        p.x, p.y, p.z
                    ))
                })?;
                out.push(pose);
            }
        }
    }
    Ok(out)
}

/// An order of the poses that shortens the transitions: nearest neighbour
/// in tension space from `start`, then 2-opt until no swap helps.
pub fn order(poses: &[PlannedPose], start: &[f64]) -> Vec<usize> {
    let dist = |a: &[f64], b: &[f64]| {
        a.iter()
            .zip(b)
            .map(|(x, y)| (x - y).powi(2))
            .sum::<f64>()
            .sqrt()
    };
    let mut left: Vec<usize> = (0..poses.len()).collect();
    let mut route = Vec::with_capacity(poses.len());
    let mut at = start.to_vec();
    while !left.is_empty() {
        let (q, _) = left
            .iter()
            .enumerate()
            .map(|(q, &i)| (q, dist(&at, &poses[i].tensions)))
            .min_by(|a, b| a.1.total_cmp(&b.1))
            .expect("not empty");
        let i = left.swap_remove(q);
        at = poses[i].tensions.clone();
        route.push(i);
    }
    let point = |r: &[usize], q: usize| -> Vec<f64> {
        if q == 0 {
            start.to_vec()
        } else {
            poses[r[q - 1]].tensions.clone()
        }
    };
    let mut improved = true;
    while improved {
        improved = false;
        for a in 1..route.len() {
            for b in a + 1..=route.len() {
                // Reverse route[a-1..b): compare the two edges it changes.
                let before = point(&route, a - 1);
                let first = &poses[route[a - 1]].tensions;
                let last = &poses[route[b - 1]].tensions;
                let after = (b < route.len()).then(|| poses[route[b]].tensions.clone());
                let old = dist(&before, first) + after.as_ref().map_or(0.0, |x| dist(last, x));
                let new = dist(&before, last) + after.as_ref().map_or(0.0, |x| dist(first, x));
                if new + 1e-9 < old {
                    route[a - 1..b].reverse();
                    improved = true;
                }
            }
        }
    }
    route
}

/// 5th-degree polynomial 0 -> 1 with zero velocity and acceleration at both ends.
pub fn quintic(s: f64) -> f64 {
    let s = s.clamp(0.0, 1.0);
    s * s * s * (10.0 - 15.0 * s + 6.0 * s * s)
}

/// The force-control schedule as a state machine: transition to a
/// set-point along a quintic, wait until the measured tensions are quiet
/// (ripple over a trailing window), dwell, next set-point.
#[derive(Debug, Clone)]
pub struct Acquisition {
    setpoints: Vec<Vec<f64>>,
    transition: f64,
    dwell: f64,
    window: f64,
    ripple: f64,
    /// Give up waiting for a quiet window after this long [s].
    timeout: f64,
    index: usize,
    from: Vec<f64>,
    phase: Phase,
    phase_start: f64,
    history: Vec<(f64, Vec<f64>)>,
    /// (set-point index, time) of each equilibrium reached.
    pub reached: Vec<(usize, f64)>,
    pub timeouts: usize,
}

#[derive(Debug, Clone, Copy, PartialEq)]
enum Phase {
    Transition,
    Settling,
    Dwell,
    Done,
}

impl Acquisition {
    /// `start`: the tensions measured at power-on; `setpoints`: tau_0 first
    /// (the home pose that the initial guess needs), then the grid in order.
    pub fn new(start: Vec<f64>, setpoints: Vec<Vec<f64>>, transition: f64, dwell: f64) -> Self {
        Self {
            setpoints,
            transition,
            dwell,
            window: 2.0,
            ripple: 5.0,
            timeout: 30.0,
            index: 0,
            from: start,
            phase: Phase::Transition,
            phase_start: 0.0,
            history: Vec::new(),
            reached: Vec::new(),
            timeouts: 0,
        }
    }

    pub fn with_detection(mut self, window: f64, ripple: f64) -> Self {
        self.window = window;
        self.ripple = ripple;
        self
    }

    pub fn done(&self) -> bool {
        self.phase == Phase::Done
    }

    fn quiet(&self, now: f64) -> bool {
        let w: Vec<&Vec<f64>> = self
            .history
            .iter()
            .filter(|(t, _)| now - t <= self.window)
            .map(|(_, v)| v)
            .collect();
        if w.is_empty() || now - self.history[0].0 < self.window {
            return false;
        }
        (0..w[0].len()).all(|c| {
            let (lo, hi) = w
                .iter()
                .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), v| {
                    (lo.min(v[c]), hi.max(v[c]))
                });
            hi - lo <= self.ripple
        })
    }

    /// The tension set-points at time `t` given the tensions measured now.
    pub fn step(&mut self, t: f64, measured: &[f64]) -> Vec<f64> {
        self.history.push((t, measured.to_vec()));
        let keep_from = self
            .history
            .partition_point(|(s, _)| t - s > self.window + 1.0);
        self.history.drain(..keep_from);
        let Some(target) = self.setpoints.get(self.index).cloned() else {
            self.phase = Phase::Done;
            return self.from.clone();
        };
        let elapsed = t - self.phase_start;
        match self.phase {
            Phase::Transition => {
                if elapsed >= self.transition {
                    self.phase = Phase::Settling;
                    self.phase_start = t;
                    self.history.clear();
                    return target;
                }
                let s = quintic(elapsed / self.transition);
                self.from
                    .iter()
                    .zip(&target)
                    .map(|(a, b)| a + (b - a) * s)
                    .collect()
            }
            Phase::Settling => {
                if self.quiet(t) || elapsed > self.timeout {
                    if elapsed > self.timeout {
                        self.timeouts += 1;
                    }
                    self.reached.push((self.index, t));
                    self.phase = Phase::Dwell;
                    self.phase_start = t;
                }
                target
            }
            Phase::Dwell => {
                if elapsed >= self.dwell {
                    self.index += 1;
                    self.from = target.clone();
                    self.phase = if self.index < self.setpoints.len() {
                        Phase::Transition
                    } else {
                        Phase::Done
                    };
                    self.phase_start = t;
                }
                target
            }
            Phase::Done => target,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::parse_robot;

    fn irma() -> Robot {
        parse_robot(
            include_str!("../../../../params/robots/uacdpr_irma4u.yaml"),
            "irma",
        )
        .unwrap()
    }

    #[test]
    fn the_papers_grid_is_in_the_static_workspace_with_table_ii_tensions() {
        let robot = irma();
        let g = Geometry::nominal(&robot);
        let grid = plan_grid(
            &robot,
            &g,
            EulerConvention::Xyz,
            Vector3::new(-0.4, -0.4, 0.6),
            Vector3::new(0.4, 0.4, 1.2),
            [2, 2, 2],
        )
        .unwrap();
        assert_eq!(grid.len(), 8);
        for p in &grid {
            // Equilibrium tensions of the order of [UACDPR Table II] (31-171 N).
            assert!(
                p.tensions.iter().all(|&t| (25.0..=180.0).contains(&t)),
                "{:?}",
                p.tensions
            );
            let sum: f64 = p.tensions.iter().sum();
            assert!(sum > 127.0, "the tensions must carry the weight: {sum}");
        }
        // Outside: far beyond the pulleys.
        assert!(
            in_static_workspace(
                &robot,
                &g,
                EulerConvention::Xyz,
                Vector3::new(1.5, 0.0, 0.9)
            )
            .is_err()
        );
        let ws = static_workspace(
            &robot,
            &g,
            EulerConvention::Xyz,
            Vector3::new(-0.6, -0.6, 0.4),
            Vector3::new(0.6, 0.6, 1.4),
            0.2,
        );
        assert!(ws.len() > 20, "{} points", ws.len());
    }

    #[test]
    fn a_hanging_platform_is_stable_and_a_raised_com_is_not() {
        let mut robot = irma();
        let g = Geometry::nominal(&robot);
        let p = in_static_workspace(
            &robot,
            &g,
            EulerConvention::Xyz,
            Vector3::new(0.0, 0.0, 0.9),
        )
        .unwrap();
        let z = [0.0, 0.0, 0.9, p.euler.x, p.euler.y, p.euler.z];
        let stable = stability_margin(&robot, &g, EulerConvention::Xyz, &z, &p.tensions).unwrap();
        assert!(stable > 0.0, "{stable}");
        // The centre of mass far above the anchors: an inverted pendulum.
        robot.platform.com = Vector3::new(0.0, 0.0, 1.5);
        let s = inverse_geometrico_static(
            &robot,
            &g,
            Vector3::new(0.0, 0.0, 0.9),
            EulerConvention::Xyz,
            Vector3::zeros(),
            None,
        )
        .unwrap();
        let t: Vec<f64> = s.tensions.iter().copied().collect();
        let z = [0.0, 0.0, 0.9, s.euler.x, s.euler.y, s.euler.z];
        assert!(stability_margin(&robot, &g, EulerConvention::Xyz, &z, &t).unwrap() < 0.0);
    }

    #[test]
    fn ordering_shortens_the_route_and_quintic_is_smooth() {
        let poses: Vec<PlannedPose> = [[0.0, 0.0], [10.0, 0.0], [1.0, 0.0], [9.0, 0.0], [2.0, 0.0]]
            .iter()
            .map(|t| PlannedPose {
                position: Vector3::zeros(),
                euler: Vector3::zeros(),
                tensions: t.to_vec(),
            })
            .collect();
        let route = order(&poses, &[0.0, 0.0]);
        assert_eq!(route, vec![0, 2, 4, 3, 1]);
        assert_eq!((quintic(0.0), quintic(0.5), quintic(1.0)), (0.0, 0.5, 1.0));
        let h = 1e-6;
        assert!(
            ((quintic(h) - quintic(0.0)) / h).abs() < 1e-6,
            "zero velocity at the start"
        );
    }

    #[test]
    fn the_schedule_waits_for_quiet_tensions() {
        let mut a = Acquisition::new(vec![50.0], vec![vec![100.0], vec![80.0]], 2.0, 1.0);
        let mut t = 0.0;
        let mut measured = 50.0;
        let mut log = Vec::new();
        while !a.done() && t < 60.0 {
            let sp = a.step(t, &[measured]);
            // A first-order tension loop with a wobble that decays.
            measured += (sp[0] - measured) * 0.2 + 3.0 * (-t / 3.0f64).exp() * (t * 9.0).sin();
            log.push((t, sp[0]));
            t += 0.1;
        }
        assert!(a.done());
        assert_eq!(a.reached.len(), 2);
        assert_eq!(a.timeouts, 0);
        // Mid-transition the set-point is on the quintic.
        let mid = log.iter().find(|(s, _)| (*s - 1.0).abs() < 1e-9).unwrap().1;
        assert!((mid - 75.0).abs() < 1e-9, "{mid}");
    }
}
