//! Benchmarks of the per-cycle maths of the master: IK + Jacobians of the
//! 8-cable MCDPR (with pulleys), and the three tension distributions.
//!
//! `cargo bench -p taut_core --bench model_tda` prints criterion's medians,
//! then a per-call latency pass with p50 / p99 (criterion reports means of
//! batches, not tails).

use std::hint::black_box;
use std::time::Instant;

use criterion::Criterion;
use nalgebra::{Matrix6xX, MatrixXx6, Vector3, Vector6};
use taut_core::model::statics::gravity_wrench;
use taut_core::model::{
    CableState, EulerConvention, Geometry, Pose, Robot, euler_rate_matrix, jacobians_into,
    parse_robot, structure_matrix, structure_matrix_into,
};
use taut_core::tda::{Method, Problem, Solution, TdaSolver};

fn robot() -> Robot {
    let path = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../params/robots/mcdpr_4base_8cable.yaml"
    );
    parse_robot(&std::fs::read_to_string(path).unwrap(), path).unwrap()
}

struct Case {
    zeta: [f64; 6],
    w: Matrix6xX<f64>,
    wrench: Vector6<f64>,
}

/// Deterministic poses around the workspace centre. `exact_only` keeps the
/// cases where the closed form breaks a bound but the bounded problem is
/// feasible: the exact method's slowest path.
fn cases(robot: &Robot, exact_only: bool) -> Vec<Case> {
    let geometry = Geometry::nominal(robot);
    let (t_min, t_max) = (robot.tension_min(), robot.tension_max());
    let mut solver = TdaSolver::new();
    let mut state = 0x2545F4914F6CDD1Du64;
    let mut uniform = |lo: f64, hi: f64| {
        state ^= state << 13;
        state ^= state >> 7;
        state ^= state << 17;
        lo + (hi - lo) * ((state >> 11) as f64 / (1u64 << 53) as f64)
    };
    let mut out = Vec::new();
    while out.len() < 64 {
        let zeta = [
            uniform(-0.25, 0.25),
            uniform(-0.25, 0.25),
            uniform(0.35, 0.65),
            uniform(-0.15, 0.15),
            uniform(-0.15, 0.15),
            uniform(-0.15, 0.15),
        ];
        let pose = Pose::from_zeta(&zeta, EulerConvention::Xyz);
        let w = structure_matrix(&geometry.inverse_kinematics(&pose).unwrap());
        let wrench = gravity_wrench(robot, &pose.rotation);
        let p = Problem {
            structure: &w,
            wrench: &wrench,
            t_min: &t_min,
            t_max: &t_max,
        };
        let cf = solver.solve(&p, Method::ClosedForm).unwrap().feasible;
        let ex = solver.solve(&p, Method::Exact).unwrap().feasible;
        if !exact_only || (!cf && ex) {
            out.push(Case { zeta, w, wrench });
        }
    }
    out
}

struct IkWork {
    cables: Vec<CableState>,
    w: Matrix6xX<f64>,
    dl: MatrixXx6<f64>,
    ds: MatrixXx6<f64>,
}

fn ik_and_jacobians(geometry: &Geometry, zeta: &[f64; 6], work: &mut IkWork) {
    let conv = EulerConvention::Xyz;
    geometry
        .inverse_kinematics_into(&Pose::from_zeta(zeta, conv), &mut work.cables)
        .unwrap();
    structure_matrix_into(&work.cables, &mut work.w);
    let h = euler_rate_matrix(&Vector3::new(zeta[3], zeta[4], zeta[5]), conv);
    jacobians_into(&work.cables, &h, &mut work.dl, &mut work.ds);
}

const METHODS: [Method; 3] = [Method::ClosedForm, Method::Exact, Method::Qp];

fn bench(c: &mut Criterion, robot: &Robot, all: &[Case], exact_only: &[Case]) {
    let geometry = Geometry::nominal(robot);
    let mut work = IkWork {
        cables: Vec::new(),
        w: Matrix6xX::zeros(8),
        dl: MatrixXx6::zeros(8),
        ds: MatrixXx6::zeros(8),
    };
    let mut i = 0;
    c.bench_function("ik_jacobians_8cable_pulleys", |b| {
        b.iter(|| {
            i = (i + 1) % all.len();
            ik_and_jacobians(&geometry, black_box(&all[i].zeta), &mut work);
            black_box(&work.dl);
        })
    });
    let (t_min, t_max) = (robot.tension_min(), robot.tension_max());
    for (label, set) in [("mixed", all), ("closed_form_infeasible", exact_only)] {
        let mut group = c.benchmark_group(format!("tda_8cable_{label}"));
        for method in METHODS {
            let mut solver = TdaSolver::new();
            let mut out = Solution {
                tensions: Vec::new(),
                feasible: false,
                violated: Vec::new(),
                method,
            };
            let mut i = 0;
            group.bench_function(method.name(), |b| {
                b.iter(|| {
                    i = (i + 1) % set.len();
                    let p = Problem {
                        structure: &set[i].w,
                        wrench: &set[i].wrench,
                        t_min: &t_min,
                        t_max: &t_max,
                    };
                    solver.solve_into(black_box(&p), method, &mut out).unwrap();
                    black_box(&out.tensions);
                })
            });
        }
        group.finish();
    }
}

/// p50 / p99 over single timed calls (Instant costs ~20-30 ns, included).
fn percentiles(robot: &Robot, all: &[Case], exact_only: &[Case]) {
    let geometry = Geometry::nominal(robot);
    let (t_min, t_max) = (robot.tension_min(), robot.tension_max());
    let report = |name: &str, mut ns: Vec<f64>| {
        ns.sort_by(f64::total_cmp);
        let q = |p: f64| ns[((ns.len() - 1) as f64 * p) as usize];
        println!(
            "latency {name:<40} p50 {:>9.0} ns   p99 {:>9.0} ns   ({} calls)",
            q(0.5),
            q(0.99),
            ns.len()
        );
    };
    let calls = 50_000;
    let mut work = IkWork {
        cables: Vec::new(),
        w: Matrix6xX::zeros(8),
        dl: MatrixXx6::zeros(8),
        ds: MatrixXx6::zeros(8),
    };
    let mut ns = Vec::with_capacity(calls);
    for k in 0..calls {
        let t = Instant::now();
        ik_and_jacobians(&geometry, black_box(&all[k % all.len()].zeta), &mut work);
        ns.push(t.elapsed().as_nanos() as f64);
    }
    report("ik_jacobians_8cable_pulleys", ns);
    for (label, set) in [("mixed", all), ("closed_form_infeasible", exact_only)] {
        for method in METHODS {
            let mut solver = TdaSolver::new();
            let mut out = Solution {
                tensions: Vec::new(),
                feasible: false,
                violated: Vec::new(),
                method,
            };
            let n_calls = if method == Method::Qp {
                calls / 10
            } else {
                calls
            };
            let mut ns = Vec::with_capacity(n_calls);
            for k in 0..n_calls {
                let case = &set[k % set.len()];
                let p = Problem {
                    structure: &case.w,
                    wrench: &case.wrench,
                    t_min: &t_min,
                    t_max: &t_max,
                };
                let t = Instant::now();
                solver.solve_into(black_box(&p), method, &mut out).unwrap();
                ns.push(t.elapsed().as_nanos() as f64);
            }
            report(&format!("tda_8cable_{label}/{}", method.name()), ns);
        }
    }
}

fn main() {
    let robot = robot();
    let all = cases(&robot, false);
    let exact_only = cases(&robot, true);
    let mut c = Criterion::default().configure_from_args();
    bench(&mut c, &robot, &all, &exact_only);
    c.final_summary();
    percentiles(&robot, &all, &exact_only);
}
