//! Tasks: a lab's own paths for the EE, timed and checked against the
//! robot's limits before anything moves.
//!
//! - [`file`]: the task file (YAML or CSV) and its errors;
//! - [`timing`]: the path through the poses and its time scaling;
//! - [`check`]: the check along the timed path, and its refusal;
//! - [`workspace`]: the wrench-feasible workspace on a grid, with each
//!   point's capacity margin.
//!
//! [`plan`] puts them together: from where the EE is to the task's first
//! pose (when it is farther than 1 mm or 0.01 rad), then the task.

pub mod check;
pub mod file;
pub mod reconfigure;
pub mod site;
pub mod timing;
pub mod workspace;

use serde::Serialize;

pub use check::{BasesAt, Bounds, Checker, Refusal, Report};
pub use file::{Limits, Poses, Task, Zeta, parse_task, position_distance};
pub use timing::{Path, Segment};

use crate::control::trajectory::Circle;
use crate::model::{EulerConvention, PlanarPose, Pose, Robot};
use timing::{Profile, Row, both, time_optimal};

/// How close the EE must be to the first pose to start there [m, rad].
pub const START_TOLERANCE: (f64, f64) = (1e-3, 1e-2);

/// A checked task: its timed path, ready to run.
#[derive(Debug, Clone)]
pub struct Planned {
    /// The move to the first pose (if the EE was elsewhere), then the task.
    pub approach: Option<Path>,
    pub path: Path,
    pub duration: f64,
}

/// What `plan` found: the plan, or the refusal; the report either way.
#[derive(Debug, Clone, Serialize)]
pub struct Outcome {
    pub feasible: bool,
    pub duration: f64,
    pub refusal: Option<Refusal>,
    #[serde(flatten)]
    pub report: Report,
}

/// Times and checks `task` for `robot` with its bases at `bases`, the EE
/// at `start`, sampled every `step` [s] (at most the master's control
/// period: see `check`'s soundness).
pub fn plan(
    task: &Task,
    robot: &Robot,
    bases: &[PlanarPose],
    start: &Zeta,
    step: f64,
) -> (Outcome, Option<Planned>) {
    let checker = Checker::new(robot, bases, EulerConvention::Xyz, task.margin);
    plan_with(checker, task, robot, start, step)
}

/// [`plan`] with this checker (its TDA method: the benchmarks' QP).
pub fn plan_with(
    mut checker: Checker,
    task: &Task,
    robot: &Robot,
    start: &Zeta,
    step: f64,
) -> (Outcome, Option<Planned>) {
    let bounds = bounds(task, robot);
    let (approach, path) = timed(task, &mut checker, &bounds, start);
    let mut report = Report {
        min_margin: f64::INFINITY,
        min_clearance: f64::INFINITY,
        ..Default::default()
    };
    let mut t_offset = 0.0;
    for part in approach.iter().chain(std::iter::once(&path)) {
        checker.starting_at(t_offset);
        let (r, refusal) = checker.check(part, &bounds, step);
        merge(&mut report, r, t_offset);
        let (t0, t1) = part.span();
        if let Some(mut refusal) = refusal {
            refusal.t += t_offset;
            let outcome = Outcome {
                feasible: false,
                duration: t_offset + t1 - t0,
                refusal: Some(refusal),
                report,
            };
            return (outcome, None);
        }
        t_offset += t1 - t0;
    }
    let outcome = Outcome {
        feasible: true,
        duration: t_offset,
        refusal: None,
        report,
    };
    let planned = Planned {
        approach,
        path,
        duration: t_offset,
    };
    (outcome, Some(planned))
}

/// The bounds of `task` on `robot`.
pub fn bounds(task: &Task, robot: &Robot) -> Bounds {
    Bounds {
        margin: task.margin,
        limits: task.limits,
        winch_speed: robot.winch_limits.max_speed,
        winch_accel: robot.winch_limits.max_accel,
        clearance: robot.clearance,
    }
}

/// The move to the first pose (if the EE is farther than the tolerance)
/// and the task's own path, timed.
fn timed(
    task: &Task,
    checker: &mut Checker,
    bounds: &Bounds,
    start: &Zeta,
) -> (Option<Path>, Path) {
    let conv = EulerConvention::Xyz;
    let first = task.poses.first().copied().unwrap_or(*start);
    let approach =
        far(start, &first, conv).then(|| segments(&[*start, first], checker, bounds, conv));
    let path = match &task.poses {
        Poses::Untimed(p) => segments(p, checker, bounds, conv),
        Poses::Timed(p) => Path::timed(p, conv),
    };
    (approach, path)
}

/// The master's circle (`circle.*`) as a path: one ramp and one
/// revolution, a spline through its poses every [`CIRCLE_KNOT_STEP`]
/// (a 5 cm circle off by less than 1 um).
pub fn circle_path(circle: &Circle) -> Path {
    let end = circle.ramp + circle.period;
    let n = (end / CIRCLE_KNOT_STEP).ceil().max(2.0) as usize;
    let knots: Vec<(f64, Zeta)> = (0..=n)
        .map(|k| {
            let t = end * k as f64 / n as f64;
            (t, circle.pose(t))
        })
        .collect();
    Path::through(&knots, EulerConvention::Xyz)
}

/// Knot spacing of [`circle_path`] [s].
pub const CIRCLE_KNOT_STEP: f64 = 0.05;

/// The circle checked as a task is, before the master draws it: the
/// tensions (no margin), the winches' limits, clearance, platform and
/// floor with the bases at `bases`, every `step`. Its speed is its own
/// (its parameters), so the EE's limits do not apply. The first refusal.
pub fn check_circle(
    robot: &Robot,
    bases: &[PlanarPose],
    circle: &Circle,
    step: f64,
) -> Option<Refusal> {
    let unlimited = Limits {
        speed: f64::INFINITY,
        accel: f64::INFINITY,
        angular_speed: f64::INFINITY,
        angular_accel: f64::INFINITY,
    };
    let bounds = Bounds {
        margin: 0.0,
        limits: unlimited,
        winch_speed: robot.winch_limits.max_speed,
        winch_accel: robot.winch_limits.max_accel,
        clearance: robot.clearance,
    };
    let mut checker = Checker::new(robot, bases, EulerConvention::Xyz, 0.0);
    checker.check(&circle_path(circle), &bounds, step).1
}

/// [`plan`]'s timed parts without their check (a refused task's path,
/// for tests and pages).
pub fn timed_parts(task: &Task, robot: &Robot, bases: &[PlanarPose], start: &Zeta) -> Vec<Path> {
    let mut checker = Checker::new(robot, bases, EulerConvention::Xyz, task.margin);
    let (approach, path) = timed(task, &mut checker, &bounds(task, robot), start);
    approach.into_iter().chain(std::iter::once(path)).collect()
}

fn merge(into: &mut Report, r: Report, t_offset: f64) {
    into.samples += r.samples;
    into.min_margin = into.min_margin.min(r.min_margin);
    into.max_winch_speed = into.max_winch_speed.max(r.max_winch_speed);
    into.min_clearance = into.min_clearance.min(r.min_clearance);
    into.trace
        .extend(r.trace.into_iter().map(|[t, m, v]| [t + t_offset, m, v]));
}

/// Farther than [`START_TOLERANCE`] from `to`.
fn far(from: &Zeta, to: &Zeta, conv: EulerConvention) -> bool {
    let (a, b) = (Pose::from_zeta(from, conv), Pose::from_zeta(to, conv));
    let angle = a.quaternion().angle_to(&b.quaternion());
    (a.position - b.position).norm() > START_TOLERANCE.0 || angle > START_TOLERANCE.1
}

/// Straight segments through `poses`, each from rest to rest,
/// time-optimal under the EE's, the winches' and the tensions' limits.
fn segments(poses: &[Zeta], checker: &mut Checker, b: &Bounds, conv: EulerConvention) -> Path {
    let mut out = Vec::with_capacity(poses.len().saturating_sub(1));
    for w in poses.windows(2) {
        let mut seg = Segment::new(&w[0], &w[1], conv);
        let (limits, tensions) = stages(&seg, checker, b);
        let unbound = time_optimal(&limits);
        let both: Vec<Vec<Row>> = limits
            .into_iter()
            .zip(tensions)
            .map(|(mut l, t)| {
                l.extend(t);
                l
            })
            .collect();
        let bound = time_optimal(&both);
        // The tension rows are sufficient, not necessary: where a segment
        // ends at the workspace's edge they ask for a crawl. Such a segment
        // is timed by the other limits, and the check says if its
        // accelerations break the tensions.
        let slower = |p: &Profile, q: &Profile| p.duration() > MAX_TENSION_SLOWDOWN * q.duration();
        seg.profile = match (bound, unbound) {
            (Some(p), Some(q)) if slower(&p, &q) => q,
            (Some(p), _) | (None, Some(p)) => p,
            (None, None) => seg.profile,
        };
        out.push(seg);
    }
    Path::Segments(out)
}

/// How much slower than the EE's and the winches' limits alone the
/// tension rows may time a segment (see `segments`).
const MAX_TENSION_SLOWDOWN: f64 = 4.0;

/// The limits at each grid point of a segment as rows in (u = s'',
/// x = s'^2): |dp| sqrt(x) <= v, |dp| |u| <= a (and the same in angle);
/// per winch, with l' and l'' its length's derivatives in s (central
/// differences over the grid), |l'| sqrt(x) <= v_w, |l'' x + l' u| <= a_w;
/// and apart, the tensions inside the margin under the full wrench
/// (`Checker::tension_rows`).
fn stages(seg: &Segment, checker: &mut Checker, b: &Bounds) -> (Vec<Vec<Row>>, Vec<Vec<Row>>) {
    let (len, angle) = (seg.dp.norm(), seg.angle().abs());
    let n = ((len / 4e-3).max(angle / 2e-2).ceil() as usize).clamp(20, 2000);
    let ds = 1.0 / n as f64;
    // The lengths one grid step beyond each end too, for the differences.
    let lengths: Vec<Option<Vec<f64>>> = (0..=n + 2)
        .map(|i| checker.lengths(&seg.pose_at((i as f64 - 1.0) * ds)))
        .collect();
    let limits = (0..=n)
        .map(|i| {
            let mut rows = vec![
                Row {
                    a: 0.0,
                    b: len * len,
                    c: b.limits.speed.powi(2),
                },
                Row {
                    a: 0.0,
                    b: angle * angle,
                    c: b.limits.angular_speed.powi(2),
                },
            ];
            rows.extend(both(len, 0.0, b.limits.accel));
            rows.extend(both(angle, 0.0, b.limits.angular_accel));
            if let [Some(lm), Some(l0), Some(lp)] = &lengths[i..i + 3] {
                for c in 0..l0.len() {
                    let d1 = (lp[c] - lm[c]) / (2.0 * ds);
                    let d2 = (lp[c] - 2.0 * l0[c] + lm[c]) / (ds * ds);
                    rows.push(Row {
                        a: 0.0,
                        b: d1 * d1,
                        c: b.winch_speed.powi(2),
                    });
                    rows.extend(both(d1, d2, b.winch_accel));
                }
            }
            rows
        })
        .collect();
    let tensions = (0..=n)
        .map(|i| {
            let s = i as f64 * ds;
            checker.tension_rows(|u, x| seg.state_with(s, u, x))
        })
        .collect();
    (limits, tensions)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn robot() -> Robot {
        crate::node::fixtures::mcdpr()
    }

    const HOME: Zeta = [0.0, 0.0, 0.5, 0.0, 0.0, 0.0];

    fn run(text: &str) -> (Outcome, Option<Planned>) {
        let task = parse_task(text, "t.yaml").unwrap();
        let r = robot();
        plan(&task, &r, &r.nominal_base_poses(), &HOME, 0.01)
    }

    #[test]
    fn a_square_inside_the_workspace_is_timed_and_passes() {
        let (o, p) = run(
            "margin: 0.2\nlimits: {speed: 0.05, accel: 0.2}\nposes:\n  - [0, 0, 0.5, 0, 0, 0]\n  - [0.1, 0, 0.5, 0, 0, 0]\n  - [0.1, 0.1, 0.5, 0, 0, 0]\n  - [0, 0.1, 0.5, 0, 0, 0]\n  - [0, 0, 0.5, 0, 0, 0]\n",
        );
        assert!(o.feasible, "{:?}", o.refusal);
        // Four 0.1 m sides from rest to rest at 0.05 m/s and 0.2 m/s^2:
        // 0.1 / 0.05 + 0.05 / 0.2 = 2.25 s each.
        assert!((o.duration - 9.0).abs() < 0.05, "{}", o.duration);
        assert!(p.unwrap().approach.is_none());
        assert!(
            o.report.min_margin > 0.2 && o.report.max_winch_speed < 0.06,
            "{:?}",
            o.report.min_margin
        );
        eprintln!(
            "clearance {} m, margin {} N",
            o.report.min_clearance, o.report.min_margin
        );
    }

    #[test]
    fn the_time_scaling_keeps_the_tensions_inside_the_margin_when_they_bind() {
        // Winches and EE allowed 50 m/s^2: the 0.3 kg platform's inertial
        // force (15 N) would take cables far out of [0.7, 4.8] N, so the
        // tension rows are what slows the segment.
        let mut r = robot();
        r.winch_limits.max_speed = 10.0;
        r.winch_limits.max_accel = 100.0;
        let task = parse_task(
            "margin: 0.2\nlimits: {speed: 1.0, accel: 50.0, angular_speed: 10, angular_accel: 100}\nposes:\n  - [0, 0, 0.5, 0, 0, 0]\n  - [0.2, 0, 0.5, 0, 0, 0]\n",
            "t.yaml",
        )
        .unwrap();
        let (o, p) = plan(&task, &r, &r.nominal_base_poses(), &HOME, 0.001);
        assert!(o.feasible, "{:?}", o.refusal);
        assert!(o.report.min_margin >= 0.2 - 1e-6, "{}", o.report.min_margin);
        // Slower than the EE's own limits (0.2 m from rest to rest at 1 m/s
        // and 50 m/s^2: 0.2 / 1 + 1 / 50 = 0.22 s), accelerating as hard as
        // the tensions let it.
        assert!(o.duration > 0.225, "{}", o.duration);
        let path = p.unwrap().path;
        let peak = (0..=1000)
            .map(|k| {
                path.state(o.duration * k as f64 / 1000.0)
                    .acceleration
                    .norm()
            })
            .fold(0.0, f64::max);
        assert!(peak > 2.0 && peak < 45.0, "{peak}");
        // The EE's limits alone (the trapezoid) are refused on tension.
        let mut seg = Segment::new(&HOME, &[0.2, 0.0, 0.5, 0.0, 0.0, 0.0], EulerConvention::Xyz);
        let mut rows = vec![timing::Row {
            a: 0.0,
            b: 0.04,
            c: 1.0,
        }];
        rows.extend(timing::both(0.2, 0.0, 50.0));
        seg.profile = timing::time_optimal(&vec![rows; 51]).unwrap();
        let d = seg.profile.duration();
        assert!((d - 0.22).abs() < 5e-3, "{d}");
        let mut checker = Checker::new(&r, &r.nominal_base_poses(), EulerConvention::Xyz, 0.2);
        let (_, refusal) = checker.check(&Path::Segments(vec![seg]), &bounds(&task, &r), 0.001);
        assert_eq!(refusal.expect("refused").quantity, "tension");
    }

    #[test]
    fn the_circle_is_checked_as_a_path_before_it_is_drawn() {
        let r = robot();
        let bases = r.nominal_base_poses();
        let circle = |radius: f64| Circle {
            centre: [0.0, 0.0, 0.5],
            radius,
            period: 10.0,
            ramp: 2.0,
            orientation: [0.0; 3],
        };
        // The master's default: inside, its spline on the circle.
        assert!(check_circle(&r, &bases, &circle(0.05), 0.01).is_none());
        let path = circle_path(&circle(0.05));
        for t in [0.7, 3.3, 7.9, 11.1] {
            let p = path.state(t).pose.position;
            let q = circle(0.05).pose(t);
            let e = (0..3).map(|k| (p[k] - q[k]).powi(2)).sum::<f64>().sqrt();
            assert!(e < 1e-6, "{t}: {e}");
        }
        // 0.6 m, slowly: out where the workspace ends (x = 0.5-0.6 m at
        // z = 0.5).
        let wide = Circle {
            period: 60.0,
            ramp: 20.0,
            ..circle(0.6)
        };
        let refusal = check_circle(&r, &bases, &wide, 0.01).expect("refused");
        assert_eq!(refusal.quantity, "tension");
        let p = refusal.pose;
        let out = p[0].hypot(p[1]);
        assert!(out > 0.45 && out < 0.6, "{refusal:?}");
        // Fast: 5 cm in 0.2 s asks the winches for more than 0.5 m/s.
        let fast = Circle {
            period: 0.2,
            ..circle(0.05)
        };
        let refusal = check_circle(&r, &bases, &fast, 0.01).expect("refused");
        assert!(refusal.quantity.starts_with("winch"), "{refusal:?}");
    }

    #[test]
    fn the_check_sees_the_bases_where_they_will_be() {
        // The EE held at home for 5 s while base 1 drives out along its
        // diagonal at 1 m/s from t = 1 s: its cables pay out faster than
        // the winches' 0.5 m/s.
        let r = robot();
        let parked = r.nominal_base_poses();
        let task = parse_task(
            "poses:\n  - {t: 0, pose: [0, 0, 0.5, 0, 0, 0]}\n  - {t: 5, pose: [0, 0, 0.5, 0, 0, 0]}\n",
            "t.yaml",
        )
        .unwrap();
        let (o, _) = plan(&task, &r, &parked, &HOME, 0.01);
        assert!(o.feasible, "parked: {:?}", o.refusal);
        let home = parked.clone();
        let out = std::f64::consts::FRAC_1_SQRT_2;
        let driving = move |t: f64, poses: &mut Vec<PlanarPose>| {
            poses.clone_from(&home);
            let d = (t - 1.0).max(0.0);
            poses[0].x += d * out;
            poses[0].y -= d * out;
        };
        let checker = Checker::new(&r, &parked, EulerConvention::Xyz, task.margin)
            .with_moving_bases(Box::new(driving));
        let (o, _) = plan_with(checker, &task, &r, &HOME, 0.01);
        let refusal = o.refusal.expect("refused");
        assert_eq!(refusal.quantity, "winch_speed", "{refusal:?}");
        assert!(
            refusal.cables == [1] || refusal.cables == [2],
            "{refusal:?}"
        );
        // Just after the base starts (its first backward difference).
        assert!(refusal.t > 1.0 && refusal.t < 1.05, "{refusal:?}");
        assert!(refusal.value > 0.5 && refusal.value < 1.0, "{refusal:?}");
    }

    #[test]
    fn a_cable_through_the_platform_is_refused_with_its_length_inside() {
        // Each cable leaves its corner of the 10 cm cube outward in x and
        // y, toward its base: turned by 2.5 rad in yaw, every cable runs
        // through the cube (turned by 1 or 1.6 rad, or rolled by 1.2 rad,
        // none does: out of a corner, one face it leaves suffices).
        let r = robot();
        let bases = r.nominal_base_poses();
        let b = bounds(&parse_task(SQUARE_ONLY, "t.yaml").unwrap(), &r);
        let mut checker = Checker::new(&r, &bases, EulerConvention::Xyz, 0.0);
        let held = |yaw: f64| {
            let pose = [0.0, 0.0, 0.5, 0.0, 0.0, yaw];
            Path::timed(&[(0.0, pose), (1.0, pose)], EulerConvention::Xyz)
        };
        let (_, refusal) = checker.check(&held(2.5), &b, 0.1);
        let r1 = refusal.expect("refused");
        assert_eq!(r1.quantity, "platform", "{r1:?}");
        assert_eq!(r1.t, 0.0);
        assert_eq!(r1.cables.len(), 1);
        // Inside for about 11 cm (the cube's diagonal is 17 cm).
        assert!(r1.value > 0.1 && r1.value < 0.12, "{r1:?}");
        assert_eq!(r1.limit, 0.0);
        // At home no cable enters it (a tension bound, if any, refuses).
        let (_, refusal) = checker.check(&held(0.0), &b, 0.1);
        assert!(refusal.is_none(), "{refusal:?}");
        for yaw in [1.0, 1.6] {
            let (_, refusal) = checker.check(&held(yaw), &b, 0.1);
            assert_ne!(refusal.expect("out of the workspace").quantity, "platform");
        }
    }

    const SQUARE_ONLY: &str = "poses:\n  - [0, 0, 0.5, 0, 0, 0]\n  - [0.1, 0, 0.5, 0, 0, 0]\n";

    #[test]
    fn a_path_out_of_the_workspace_is_refused_where_it_leaves() {
        // Feasible to x = 0.5 m at z = 0.5 m, not at 0.6 m (`taut model
        // tda`): the refusal names the tension, between the two.
        let (o, p) = run("poses:\n  - [0, 0, 0.5, 0, 0, 0]\n  - [0.7, 0, 0.5, 0, 0, 0]\n");
        assert!(!o.feasible && p.is_none());
        let r = o.refusal.unwrap();
        assert_eq!(r.quantity, "tension", "{r}");
        assert!((0.5..0.6).contains(&r.pose[0]), "{r}");
        assert!(!r.cables.is_empty() && r.t > 0.0, "{r}");
        // A yaw of 0.2 rad is already infeasible.
        let (o, _) = run("poses:\n  - [0, 0, 0.5, 0, 0, 0]\n  - [0, 0, 0.5, 0, 0, 0.2]\n");
        assert_eq!(o.refusal.unwrap().quantity, "tension");
    }

    #[test]
    fn a_timed_path_faster_than_its_limits_is_refused_and_a_far_start_is_approached() {
        let (o, _) = run(
            "poses:\n  - {t: 0, pose: [0, 0, 0.5, 0, 0, 0]}\n  - {t: 0.5, pose: [0.1, 0, 0.5, 0, 0, 0]}\n",
        );
        // From rest to rest in 0.5 s (the spline is clamped): its start's
        // acceleration breaks the limit first.
        let r = o.refusal.unwrap();
        assert_eq!(r.quantity, "accel", "{r}");
        assert!(r.value > 2.0 && r.limit == 0.2 && r.t < 0.02, "{r}");
        // 0.1 m in 2 s: its 0.075 m/s peak breaks the speed (its 0.15
        // m/s^2 the acceleration does not).
        let (o, _) = run(
            "poses:\n  - {t: 0, pose: [0, 0, 0.5, 0, 0, 0]}\n  - {t: 2, pose: [0.1, 0, 0.5, 0, 0, 0]}\n",
        );
        let r = o.refusal.unwrap();
        assert_eq!(r.quantity, "speed", "{r}");
        assert!(r.value > 0.05 && r.limit == 0.05, "{r}");
        let (o, p) = run(
            "poses:\n  - {t: 0, pose: [0.05, 0, 0.5, 0, 0, 0]}\n  - {t: 10, pose: [0.1, 0, 0.5, 0, 0, 0]}\n",
        );
        assert!(o.feasible, "{:?}", o.refusal);
        let p = p.unwrap();
        let approach = p.approach.expect("a move to the first pose");
        let (_, end) = approach.span();
        // 5 cm at 0.05 m/s from rest to rest: 1.25 s, then the 10 s task.
        assert!(
            (end - 1.25).abs() < 0.02 && (o.duration - 11.25).abs() < 0.02,
            "{end} {}",
            o.duration
        );
    }

    #[test]
    fn the_full_wrench_adds_the_inertial_force_and_moment() {
        let r = robot();
        let mut s = timing::Segment::new(&HOME, &HOME, EulerConvention::Xyz).state(0.0);
        let w0 = check::platform_wrench(&r, &s);
        assert!((w0[2] + r.platform.mass * r.gravity).abs() < 1e-12);
        s.acceleration = nalgebra::Vector3::new(1.0, 0.0, 0.0);
        s.alpha = nalgebra::Vector3::new(0.0, 0.0, 2.0);
        let w = check::platform_wrench(&r, &s);
        assert!((w[0] + r.platform.mass).abs() < 1e-12, "{w}");
        assert!(
            (w[5] + 2.0 * r.platform.inertia[(2, 2)]).abs() < 1e-12,
            "{w}"
        );
    }
}
