//! The path check against a brute force: 1000 random tasks on the MCDPR,
//! timed and checked at the master's control period (10 ms), then every
//! 1 ms sample of the same timed path checked on its own. A task the check
//! passes breaks no bound over more than one control period; a task it
//! refuses breaks one at 1 ms too, within 10 ms of the refusal.

use rand::{RngExt, SeedableRng};
use rand_pcg::Pcg64;
use taut_core::model::{EulerConvention, Robot, parse_robot};
use taut_core::task::{Bounds, Checker, Limits, Path, Poses, Task, Zeta, plan};

const PERIOD: f64 = 0.01;
const FINE: f64 = 0.001;

fn robot() -> Robot {
    parse_robot(
        include_str!("../../../params/robots/mcdpr_4base_8cable.yaml"),
        "mcdpr",
    )
    .unwrap()
}

/// Poses out to the workspace's edge (feasible to about x = 0.5 m at
/// z = 0.5 m, not to a yaw of 0.2 rad), so that many tasks leave it.
fn random_pose(rng: &mut Pcg64) -> Zeta {
    let mut u = |a: f64| rng.random_range(-a..=a);
    [u(0.25), u(0.25), 0.5 + u(0.1), u(0.02), u(0.02), u(0.08)]
}

fn random_task(rng: &mut Pcg64) -> Task {
    let n = rng.random_range(2..=4);
    let poses: Vec<Zeta> = (0..n).map(|_| random_pose(rng)).collect();
    let limits = Limits {
        speed: rng.random_range(0.03..0.2),
        accel: rng.random_range(0.1..1.0),
        angular_speed: rng.random_range(0.1..0.6),
        angular_accel: rng.random_range(0.5..3.0),
    };
    let margin = rng.random_range(0.0..0.3);
    let poses = if rng.random_bool(0.5) {
        Poses::Untimed(poses)
    } else {
        // Timed: some too fast for their limits.
        let mut t = 0.0;
        Poses::Timed(
            poses
                .into_iter()
                .map(|p| {
                    let at = t;
                    t += rng.random_range(1.0..8.0);
                    (at, p)
                })
                .collect(),
        )
    };
    Task {
        margin,
        limits,
        poses,
        reconfigure: None,
        hold_timeout: None,
    }
}

/// The longest run of consecutive violating samples `FINE` apart [s].
fn longest_violation(times: &[f64]) -> f64 {
    let (mut longest, mut run_start, mut last) = (0.0f64, None::<f64>, f64::NEG_INFINITY);
    for &t in times {
        let start = match run_start {
            Some(s) if t - last <= FINE * 1.5 => s,
            _ => t,
        };
        run_start = Some(start);
        longest = longest.max(t - start + FINE);
        last = t;
    }
    longest
}

#[test]
fn no_task_the_check_passes_breaks_a_bound_for_longer_than_a_control_period() {
    let robot = robot();
    let bases = robot.nominal_base_poses();
    let mut rng = Pcg64::seed_from_u64(2026);
    let (mut passed, mut refused, mut worst) = (0, 0, 0.0f64);
    let mut quantities = std::collections::BTreeMap::new();
    for k in 0..1000 {
        let task = random_task(&mut rng);
        let start = *task.poses.first().unwrap();
        let (outcome, planned) = plan(&task, &robot, &bases, &start, PERIOD);
        let bounds: Bounds = taut_core::task::bounds(&task, &robot);
        let mut brute = Checker::new(&robot, &bases, EulerConvention::Xyz, task.margin);
        match (planned, outcome.refusal) {
            (Some(p), None) => {
                passed += 1;
                let parts: Vec<&Path> = p.approach.iter().chain(std::iter::once(&p.path)).collect();
                for part in parts {
                    let times: Vec<f64> = brute
                        .violations(part, &bounds, FINE)
                        .iter()
                        .map(|v| v.t)
                        .collect();
                    let longest = longest_violation(&times);
                    worst = worst.max(longest);
                    assert!(
                        longest <= PERIOD + 1e-9,
                        "task {k} passed but breaks a bound for {longest} s: {:?}",
                        brute.violations(part, &bounds, FINE).first()
                    );
                }
            }
            (None, Some(r)) => {
                refused += 1;
                *quantities.entry(r.quantity.clone()).or_insert(0) += 1;
                // The refusal is real: at 1 ms the first broken bound comes
                // no later than the refusal (its sample is on the 1 ms grid).
                let mut offset = 0.0;
                let mut first = None;
                for part in taut_core::task::timed_parts(&task, &robot, &bases, &start) {
                    if let (_, Some(v)) = brute.check(&part, &bounds, FINE) {
                        first = Some(offset + v.t);
                        break;
                    }
                    let (t0, t1) = part.span();
                    offset += t1 - t0;
                }
                let first = first.unwrap_or_else(|| {
                    panic!("task {k}: refused ({r}), the brute force finds nothing")
                });
                assert!(
                    first <= r.t + 1e-9,
                    "task {k}: refused at {} s ({r}), brute force first at {first} s",
                    r.t
                );
            }
            _ => unreachable!("a plan or a refusal"),
        }
    }
    eprintln!(
        "{passed} passed, {refused} refused {quantities:?}, longest violation in a passed task {worst} s"
    );
    assert!(
        passed > 100 && refused > 100,
        "{passed} passed, {refused} refused"
    );
}
