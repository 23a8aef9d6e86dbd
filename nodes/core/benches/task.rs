//! A task checked and timed before it runs (taut_core::task::plan): a 60 s
//! path on the MCDPR, its poses untimed (the time scaling runs too), every
//! 10 ms sample checked with the exact TDA under the full wrench; against
//! the same check with a clarabel QP per sample, in the same run, on one
//! core. And a 100 x 100 slice of the workspace with each point's
//! capacity margin, against a QP per feasibility test.
//!
//! And the reconfiguration planner on two of its tasks.
//!
//!   cargo bench -p taut_core --bench task

use std::time::Duration;

use criterion::{Criterion, criterion_group, criterion_main};
use taut_core::model::{EulerConvention, Robot, parse_robot};
use taut_core::task::workspace::{Workspace, axis};
use taut_core::task::{Checker, Limits, Poses, Task, plan_with};
use taut_core::tda::Method;

fn robot() -> Robot {
    parse_robot(
        include_str!("../../../params/robots/mcdpr_4base_8cable.yaml"),
        "mcdpr",
    )
    .unwrap()
}

/// A pick-and-place round: up, across, down and back over a 30 cm
/// rectangle, twice round (about 60 s at 5 cm/s).
fn task() -> Task {
    let corner = |x: f64, y: f64, z: f64| [x, y, z, 0.0, 0.0, 0.0];
    let round = [
        corner(-0.15, -0.1, 0.45),
        corner(-0.15, -0.1, 0.55),
        corner(0.15, -0.1, 0.55),
        corner(0.15, -0.1, 0.45),
        corner(0.15, 0.1, 0.45),
        corner(0.15, 0.1, 0.55),
        corner(-0.15, 0.1, 0.55),
        corner(-0.15, 0.1, 0.45),
    ];
    let mut poses: Vec<_> = round.iter().chain(&round).copied().collect();
    poses.push(round[0]);
    Task {
        margin: 0.2,
        limits: Limits::default(),
        poses: Poses::Untimed(poses),
        reconfigure: None,
        hold_timeout: None,
    }
}

fn bench(c: &mut Criterion) {
    let (robot, task) = (robot(), task());
    let bases = robot.nominal_base_poses();
    let start = *task.poses.first().unwrap();
    let run = |method: Method| {
        let checker =
            Checker::new(&robot, &bases, EulerConvention::Xyz, task.margin).with_method(method);
        plan_with(checker, &task, &robot, &start, 0.01).0
    };
    let (exact, qp) = (run(Method::Exact), run(Method::Qp));
    println!(
        "path {:.1} s, {} samples, feasible {} (QP: {}), least margin {:.4} N (QP {:.4} N)",
        exact.duration,
        exact.report.samples,
        exact.feasible,
        qp.feasible,
        exact.report.min_margin,
        qp.report.min_margin
    );
    assert!(exact.feasible && qp.feasible && exact.duration > 55.0);
    let mut g = c.benchmark_group("task_60s_path");
    g.sample_size(20).measurement_time(Duration::from_secs(10));
    g.bench_function("exact_tda", |b| b.iter(|| run(Method::Exact)));
    g.bench_function("qp_per_sample", |b| b.iter(|| run(Method::Qp)));
    let planned = {
        let checker = Checker::new(&robot, &bases, EulerConvention::Xyz, task.margin);
        plan_with(checker, &task, &robot, &start, 0.01).1.unwrap()
    };
    let bounds = taut_core::task::Bounds {
        margin: task.margin,
        limits: task.limits,
        winch_speed: robot.winch_limits.max_speed,
        winch_accel: robot.winch_limits.max_accel,
        clearance: robot.clearance,
    };
    let mut checker = Checker::new(&robot, &bases, EulerConvention::Xyz, task.margin);
    g.bench_function("check_only", |b| {
        b.iter(|| checker.check(&planned.path, &bounds, 0.01))
    });
    g.finish();
}

/// A 100 x 100 slice of the workspace at z = 0.5 m over the bases' square
/// (1.6 m: 16 mm steps), each point's capacity margin to 1 mN; against the
/// same bisection with a clarabel QP per test.
fn workspace(c: &mut Criterion) {
    let robot = robot();
    let bases = robot.nominal_base_poses();
    let xs = axis(-0.8, 0.8, 100);
    let run = |method: Method| {
        let mut ws = Workspace::new(&robot, &bases).with_method(method);
        ws.grid(&xs, &xs, &[0.5], [0.0; 3], 0.0)
    };
    let (exact, qp) = (run(Method::Exact), run(Method::Qp));
    let feasible = exact.iter().filter(|p| p.feasible).count();
    let worst = exact
        .iter()
        .zip(&qp)
        .filter(|(a, _)| a.margin > -2.0)
        .map(|(a, b)| (a.margin - b.margin).abs())
        .fold(0.0, f64::max);
    println!(
        "workspace slice: {feasible} of 10000 feasible, margins above -2 N within {worst:.4} N of the QP's"
    );
    assert!(feasible > 3000 && worst < 0.01);
    let mut g = c.benchmark_group("workspace_100x100");
    g.sample_size(10).measurement_time(Duration::from_secs(10));
    g.bench_function("exact_tda", |b| b.iter(|| run(Method::Exact)));
    g.bench_function("qp_per_test", |b| b.iter(|| run(Method::Qp)));
    g.finish();
}

/// The reconfiguration planner (taut_core::task::reconfigure) on the
/// issue's tasks: the parked plan tried and refused, the carried one
/// built and checked every 10 ms (tasks in params/tasks).
fn reconfigure(c: &mut Criterion) {
    use taut_core::control::path::Drive;
    let robot = robot();
    let bases = robot.nominal_base_poses();
    let drive = Drive {
        max_speed: 0.1,
        max_turn_rate: 1.0,
        max_accel: 0.5,
        rate: 50.0,
    };
    let mut g = c.benchmark_group("reconfigure");
    g.sample_size(10).measurement_time(Duration::from_secs(10));
    for (name, text) in [
        (
            "carry_2m",
            include_str!("../../../params/tasks/carry_2m.yaml"),
        ),
        ("l_path", include_str!("../../../params/tasks/l_path.yaml")),
        (
            "turn_90",
            include_str!("../../../params/tasks/turn_90.yaml"),
        ),
    ] {
        let task = taut_core::task::parse_task(text, name).unwrap();
        let site = task.reconfigure.clone().unwrap();
        let start = *task.poses.first().unwrap();
        let request = taut_core::task::reconfigure::Request {
            task: &task,
            site: &site,
            robot: &robot,
            bases: &bases,
            drive: &drive,
            start: &start,
            step: 0.01,
        };
        let run = || taut_core::task::reconfigure::plan(&request);
        assert_eq!(run().expect("feasible").kind, "carried");
        g.bench_function(name, |b| b.iter(run));
    }
    g.finish();
}

criterion_group!(benches, bench, workspace, reconfigure);
criterion_main!(benches);
