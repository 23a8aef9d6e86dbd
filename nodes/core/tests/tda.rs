//! Tension distribution: the exact bounded method and clarabel agree
//! everywhere; all three agree where the closed form is feasible; every
//! feasible answer balances the wrench and respects the bounds. On the parked
//! MCDPR's circle, the paper's peak tension against the least possible.

mod common;

use nalgebra::{Matrix3, Matrix6xX, Vector3, Vector6};
use taut_core::Error;
use taut_core::model::statics::gravity_wrench;
use taut_core::model::{EulerConvention, Geometry, Pose, Robot, structure_matrix};
use taut_core::tda::{Method, Problem, Solution, TdaSolver};

/// xorshift64: deterministic test randomness without a dependency.
struct Rng(u64);
impl Rng {
    fn uniform(&mut self, lo: f64, hi: f64) -> f64 {
        self.0 ^= self.0 << 13;
        self.0 ^= self.0 >> 7;
        self.0 ^= self.0 << 17;
        lo + (hi - lo) * ((self.0 >> 11) as f64 / (1u64 << 53) as f64)
    }
}

#[derive(Default, Debug)]
struct Coverage {
    closed_form_feasible: usize,
    only_bounded_feasible: usize,
    infeasible: usize,
}

fn check_solution(sol: &Solution, p: &Problem) {
    let f = nalgebra::DVector::from_column_slice(&sol.tensions);
    let residual = (p.structure * &f + p.wrench).norm();
    assert!(
        residual < 1e-6 * (1.0 + p.wrench.norm()),
        "{:?}: wrench residual {residual:e}",
        sol.method
    );
    for (c, &t) in sol.tensions.iter().enumerate() {
        let slack = 1e-6 * p.t_max[c];
        assert!(
            t >= p.t_min[c] - slack && t <= p.t_max[c] + slack,
            "{:?}: cable {c} tension {t} outside bounds",
            sol.method
        );
    }
}

fn compare(solver: &mut TdaSolver, p: &Problem, cov: &mut Coverage) {
    let cf = solver.solve(p, Method::ClosedForm).unwrap();
    let ex = solver.solve(p, Method::Exact).unwrap();
    let qp = solver.solve(p, Method::Qp).unwrap();
    assert_eq!(
        ex.feasible, qp.feasible,
        "exact and QP disagree on feasibility\nexact {ex:?}\nqp {qp:?}"
    );
    let scale = p.t_max.iter().cloned().fold(0.0, f64::max);
    if cf.feasible {
        cov.closed_form_feasible += 1;
        assert!(cf.violated.is_empty());
        for (a, b) in cf.tensions.iter().zip(&ex.tensions) {
            assert!((a - b).abs() < 1e-9 * scale, "closed form {a} vs exact {b}");
        }
    } else if ex.feasible {
        cov.only_bounded_feasible += 1;
    } else {
        cov.infeasible += 1;
        assert!(
            !ex.violated.is_empty(),
            "an infeasible answer names the violated bounds"
        );
        assert_eq!(ex.violated, qp.violated);
    }
    if ex.feasible {
        check_solution(&ex, p);
        check_solution(&qp, p);
        for (a, b) in ex.tensions.iter().zip(&qp.tensions) {
            assert!(
                (a - b).abs() < 1e-5 * scale,
                "exact {a} vs QP {b}\nexact {:?}\nqp {:?}",
                ex.tensions,
                qp.tensions
            );
        }
    }
}

fn random_poses(
    robot: &Robot,
    centre: Vector3<f64>,
    half: [f64; 6],
    seed: u64,
    wrench_scale: f64,
) -> Coverage {
    let geometry = Geometry::nominal(robot);
    let (t_min, t_max) = (robot.tension_min(), robot.tension_max());
    let mut rng = Rng(seed);
    let mut solver = TdaSolver::new();
    let mut cov = Coverage::default();
    for _ in 0..600 {
        let zeta: [f64; 6] = std::array::from_fn(
            |q| if q < 3 { centre[q] } else { 0.0 } + rng.uniform(-half[q], half[q]),
        );
        let pose = Pose::from_zeta(&zeta, EulerConvention::Xyz);
        let cables = geometry.inverse_kinematics(&pose).unwrap();
        let w = structure_matrix(&cables);
        let extra = Vector6::from_fn(|q, _| {
            rng.uniform(-wrench_scale, wrench_scale) * if q < 3 { 1.0 } else { 0.1 }
        });
        let wrench = gravity_wrench(robot, &pose.rotation) + extra;
        let p = Problem {
            structure: &w,
            wrench: &wrench,
            t_min: &t_min,
            t_max: &t_max,
        };
        compare(&mut solver, &p, &mut cov);
    }
    assert_eq!(
        solver.fallbacks(),
        0,
        "the exact method fell back to the QP"
    );
    cov
}

#[test]
fn fixed_frame_robot_over_random_poses_and_wrenches() {
    let robot = common::robot("cdpr_8cable_fixed");
    let cov = random_poses(
        &robot,
        Vector3::new(0.0, 0.0, 1.0),
        [0.5, 0.5, 0.5, 0.3, 0.3, 0.4],
        7,
        200.0,
    );
    eprintln!("{cov:?}");
    assert!(
        cov.closed_form_feasible > 30 && cov.only_bounded_feasible > 30 && cov.infeasible > 30,
        "{cov:?}"
    );
}

#[test]
fn mobile_robot_over_random_poses_and_wrenches() {
    let robot = common::robot("mcdpr_4base_8cable");
    let cov = random_poses(
        &robot,
        Vector3::new(0.0, 0.0, 0.5),
        [0.25, 0.25, 0.15, 0.15, 0.15, 0.15],
        11,
        1.5,
    );
    eprintln!("{cov:?}");
    assert!(
        cov.closed_form_feasible > 30 && cov.only_bounded_feasible > 30 && cov.infeasible > 30,
        "{cov:?}"
    );
}

/// Structure matrices with n != 8 exercise the interval (n = 7) and the
/// least-distance program (n = 9, 10, 12).
#[test]
fn other_redundancies_against_the_qp() {
    let mut rng = Rng(12345);
    for n in [7usize, 9, 10, 12] {
        let mut solver = TdaSolver::new();
        let mut cov = Coverage::default();
        let (t_min, t_max) = (vec![1.0; n], vec![10.0; n]);
        for _ in 0..300 {
            let w = Matrix6xX::from_fn(n, |_, _| rng.uniform(-1.0, 1.0));
            // A wrench the mid tensions nearly balance, so some cases are feasible.
            let f_mid = nalgebra::DVector::from_fn(n, |_, _| rng.uniform(2.0, 9.0));
            let wrench: Vector6<f64> =
                -(&w * f_mid) + Vector6::from_fn(|_, _| rng.uniform(-1.0, 1.0) * (n as f64 - 4.0));
            let p = Problem {
                structure: &w,
                wrench: &wrench,
                t_min: &t_min,
                t_max: &t_max,
            };
            compare(&mut solver, &p, &mut cov);
        }
        eprintln!("n = {n}: {cov:?}");
        assert!(
            cov.only_bounded_feasible > 5 && cov.infeasible > 5,
            "n = {n}: {cov:?}"
        );
    }
}

#[test]
fn bad_input_is_rejected_with_the_data() {
    let robot = common::robot("cdpr_8cable_fixed");
    let cables = Geometry::nominal(&robot)
        .inverse_kinematics(&Pose::identity())
        .unwrap();
    let mut w = structure_matrix(&cables);
    let wrench = Vector6::new(0.0, 0.0, -49.05, 0.0, 0.0, f64::NAN);
    let (t_min, t_max) = (robot.tension_min(), robot.tension_max());
    let p = Problem {
        structure: &w,
        wrench: &wrench,
        t_min: &t_min,
        t_max: &t_max,
    };
    let e = TdaSolver::new().solve(&p, Method::Exact).unwrap_err();
    assert!(
        matches!(&e, Error::NotFinite { what, .. } if what == "wrench component 5"),
        "{e}"
    );
    let short = vec![1.0; 7];
    let wrench = Vector6::zeros();
    let p = Problem {
        structure: &w,
        wrench: &wrench,
        t_min: &short,
        t_max: &t_max,
    };
    let e = TdaSolver::new().solve(&p, Method::ClosedForm).unwrap_err();
    assert_eq!(
        e,
        Error::WrongSize {
            what: "t_min entries",
            expected: 8,
            got: 7
        }
    );
    w.set_column(0, &Vector6::zeros());
    w.set_column(1, &Vector6::zeros());
    w.set_column(2, &Vector6::zeros());
    let p = Problem {
        structure: &w,
        wrench: &wrench,
        t_min: &t_min,
        t_max: &t_max,
    };
    let e = TdaSolver::new().solve(&p, Method::Exact).unwrap_err();
    assert!(matches!(e, Error::Singular { .. }), "{e}");
}

/// The least largest tension any distribution can have at one pose: the
/// linear program min t over f = f0 + N lambda (N a basis of ker W), with
/// t_min <= f <= t, for two degrees of redundancy. Its optimum is a vertex
/// of three of the constraints in (lambda_1, lambda_2, t): all are tried.
fn least_peak(w: &Matrix6xX<f64>, f0: &[f64], t_min: &[f64]) -> f64 {
    let eig = (w.transpose() * w).symmetric_eigen();
    let mut order: Vec<usize> = (0..f0.len()).collect();
    order.sort_by(|&a, &b| eig.eigenvalues[a].total_cmp(&eig.eigenvalues[b]));
    let (n1, n2) = (
        eig.eigenvectors.column(order[0]),
        eig.eigenvectors.column(order[1]),
    );
    // a . (lambda_1, lambda_2, t) <= b
    let mut rows = Vec::new();
    for i in 0..f0.len() {
        rows.push((Vector3::new(n1[i], n2[i], -1.0), -f0[i]));
        rows.push((Vector3::new(-n1[i], -n2[i], 0.0), f0[i] - t_min[i]));
    }
    let mut best = f64::INFINITY;
    for a in 0..rows.len() {
        for b in a + 1..rows.len() {
            for c in b + 1..rows.len() {
                let m = Matrix3::from_rows(&[
                    rows[a].0.transpose(),
                    rows[b].0.transpose(),
                    rows[c].0.transpose(),
                ]);
                let Some(x) = m.lu().solve(&Vector3::new(rows[a].1, rows[b].1, rows[c].1)) else {
                    continue;
                };
                if rows.iter().all(|(r, lim)| r.dot(&x) <= lim + 1e-9) {
                    best = best.min(x[2]);
                }
            }
        }
    }
    best
}

/// The parked experiment's 5 cm circle (docs/EXPERIMENTS.md, issue 18's
/// max-tension target): the paper's distribution [HTLCA Eq. 9] peaks at
/// 3.565 N along it with the robot's bounds [0.5, 5] N, lower with a lower
/// T_max (so a lower f_ref), and no distribution keeping every cable at
/// t_min or more can peak below 2.071 N.
#[test]
fn the_parked_circles_peak_tension_against_the_least_any_distribution_has() {
    let robot = common::robot("mcdpr_4base_8cable");
    let geometry = Geometry::nominal(&robot);
    let t_min = robot.tension_min();
    let mut solver = TdaSolver::new();
    let mut least = 0.0f64;
    for (t_max, expected) in [
        (5.0, 3.565),
        (4.0, 3.077),
        (3.5, 2.833),
        (3.0, 2.589),
        (2.5, 2.345),
    ] {
        let t_max = vec![t_max; t_min.len()];
        let mut paper = 0.0f64;
        for k in 0..360 {
            let angle = (k as f64).to_radians();
            let pose = Pose {
                position: Vector3::new(0.05 * angle.cos(), 0.05 * angle.sin(), 0.5),
                rotation: Matrix3::identity(),
            };
            let w = structure_matrix(&geometry.inverse_kinematics(&pose).unwrap());
            let wrench = gravity_wrench(&robot, &pose.rotation);
            let p = Problem {
                structure: &w,
                wrench: &wrench,
                t_min: &t_min,
                t_max: &t_max,
            };
            let sol = solver.solve(&p, Method::Exact).unwrap();
            check_solution(&sol, &p);
            let peak = sol.tensions.iter().cloned().fold(0.0, f64::max);
            let bound = least_peak(&w, &sol.tensions, &t_min);
            assert!(bound <= peak + 1e-9, "at {k} deg: {bound} above {peak}");
            paper = paper.max(peak);
            least = least.max(bound);
        }
        assert!(
            (paper - expected).abs() < 5e-4,
            "Eq. 9 peak {paper} for T_max {t_max:?}"
        );
    }
    assert!((least - 2.071).abs() < 5e-4, "least peak {least}");
}
