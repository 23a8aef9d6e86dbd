//! A task the master runs (the /follow_path goal): its checked, timed path
//! on the master's trajectory clock, the pose reached, and the smooth stop
//! a cancel asks for. Pure: times in, references out.
//!
//! The stop is a time warp of the path itself: from the cancel on, the
//! task's own time runs at the rate r(u) = 1 - 3u^2 + 2u^3 (u from 0 to 1
//! over the stop's duration T), so the EE slows along its path (no new
//! geometry to check) and comes to rest T/2 of task time later. Its
//! acceleration is r^2 a + r' v with |r'| <= 1.5 / T: T is chosen so the
//! decelerating term alone stays within the EE's and the winches'
//! limits, then checked on the warped path and lengthened until the
//! whole stays within them.

use nalgebra::DVector;

use crate::model::{EulerConvention, PlanarPose, Pose, Robot};
use crate::solve::{LmOptions, levenberg_marquardt};
use crate::task::check::Rig;
use crate::task::{Bounds, Checker, Path, Planned, Poses, Task, Zeta, bounds};

/// Why a task was refused; nothing moves, a running motion goes on.
#[derive(Debug, Clone, PartialEq)]
pub enum TaskRefusal {
    /// Not a task: NaN, times not increasing, fewer than 2 poses, bad limits.
    BadGoal(String),
    EmergencyStop,
    BasesLost(Vec<u32>),
    /// Another task or a move is running.
    Busy(&'static str),
    /// Planned from a reference that moved on while it was planned (the
    /// planning's time over its lead) [s].
    Late(f64),
    /// The check found a bound broken along the path.
    Plan(crate::task::Refusal),
}

impl std::fmt::Display for TaskRefusal {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::BadGoal(why) => write!(f, "bad task: {why}"),
            Self::EmergencyStop => write!(f, "the emergency stop is engaged"),
            Self::BasesLost(ids) => write!(f, "bases {ids:?} are silent"),
            Self::Busy(what) => write!(f, "{what} is running"),
            Self::Late(by) => write!(
                f,
                "planned {by:.2} s too late: the reference had left the task's start"
            ),
            Self::Plan(r) => write!(f, "refused by the check: {r}"),
        }
    }
}

/// A task the master took in, with everything its planning needs, owned:
/// [`TaskRequest::plan`] may run off the master's control loop (a carried
/// task plans in 0.03-0.3 s here, longer than the bases' command
/// timeout), and [`super::master::MasterCore::accept_task`] takes the
/// result.
pub struct TaskRequest {
    pub task: Task,
    pub robot: Robot,
    /// Where the bases are, and where their start-up paths (if any) put
    /// them along the task from `t0`.
    pub bases: Vec<PlanarPose>,
    pub moving: Option<crate::task::BasesAt>,
    /// The reference at `t0`: where the task starts.
    pub start: Zeta,
    /// The check's sampling step (the control period) [s].
    pub step: f64,
    pub drive: crate::control::path::Drive,
    /// The trajectory time the task is planned to start at.
    pub t0: f64,
}

/// A task planned: the run, and for a carried task the bases' paths (in
/// time from the task's start).
pub struct PlannedTask {
    pub task: Task,
    pub t0: f64,
    pub start: Zeta,
    pub outcome: crate::task::Outcome,
    pub planned: Planned,
    pub base_paths: Option<Vec<Vec<crate::control::path::Waypoint>>>,
    /// The bases drove start-up paths during the check (the plan is for
    /// `t0`, not later).
    pub moving: bool,
}

impl TaskRequest {
    /// The check and timing ([`crate::task::plan_with`]), or the
    /// reconfiguration planner's plan ([`crate::task::reconfigure`]) for a
    /// `reconfigure: true` task. Pure.
    pub fn plan(self) -> Result<PlannedTask, TaskRefusal> {
        let moving = self.moving.is_some();
        let (outcome, planned, base_paths) = match &self.task.reconfigure {
            Some(site) => {
                let request = crate::task::reconfigure::Request {
                    task: &self.task,
                    site,
                    robot: &self.robot,
                    bases: &self.bases,
                    drive: &self.drive,
                    start: &self.start,
                    step: self.step,
                };
                let r = crate::task::reconfigure::plan(&request)
                    .map_err(|no| TaskRefusal::BadGoal(no.to_string()))?;
                let outcome = crate::task::Outcome {
                    feasible: true,
                    duration: r.report.duration,
                    refusal: None,
                    report: crate::task::Report {
                        samples: r.report.samples,
                        min_margin: r.report.min_margin,
                        ..Default::default()
                    },
                };
                let paths = (r.kind == "carried").then_some(r.base_paths);
                (outcome, r.planned, paths)
            }
            None => {
                let margin = self.task.margin;
                let mut checker =
                    Checker::new(&self.robot, &self.bases, EulerConvention::Xyz, margin);
                if let Some(at) = self.moving {
                    checker = checker.with_moving_bases(at);
                }
                let (outcome, planned) = crate::task::plan_with(
                    checker,
                    &self.task,
                    &self.robot,
                    &self.start,
                    self.step,
                );
                let Some(planned) = planned else {
                    let refusal = outcome.refusal.expect("a refused plan says why");
                    return Err(TaskRefusal::Plan(refusal));
                };
                (outcome, planned, None)
            }
        };
        Ok(PlannedTask {
            task: self.task,
            t0: self.t0,
            start: self.start,
            outcome,
            planned,
            base_paths,
            moving,
        })
    }
}

/// What became of the running task (the /follow_path goal).
#[derive(Debug, Clone, PartialEq)]
pub enum TaskUpdate {
    Feedback {
        /// Task time [s] (the approach included).
        time: f64,
        pose_index: usize,
        /// Least tension margin of the plans so far [N].
        min_margin: f64,
        /// Reference against the pose the cables' lengths give [m].
        tracking_error: f64,
    },
    /// The path's end reached (`canceled`: the stop's).
    Finished {
        canceled: bool,
        time: f64,
        pose: Zeta,
        min_margin: f64,
        /// The pose the cables' lengths give against the task's last pose [m].
        final_error: f64,
    },
    Aborted(String),
}

/// A task's checks on its values before any planning: finite, at least 2
/// poses, times increasing, limits positive, margin not negative.
pub fn validate(task: &Task) -> Result<(), String> {
    let l = task.limits;
    let limits = [l.speed, l.accel, l.angular_speed, l.angular_accel];
    if !limits.iter().all(|v| v.is_finite() && *v > 0.0) {
        return Err(format!("limits must be positive and finite: {limits:?}"));
    }
    if !(task.margin.is_finite() && task.margin >= 0.0) {
        return Err(format!("margin {} N must be finite and >= 0", task.margin));
    }
    if task.poses.len() < 2 {
        return Err(format!(
            "a task needs at least 2 poses, found {}",
            task.poses.len()
        ));
    }
    let poses: Vec<&Zeta> = match &task.poses {
        Poses::Untimed(p) => p.iter().collect(),
        Poses::Timed(p) => {
            for (k, w) in p.windows(2).enumerate() {
                if !(w[0].0.is_finite() && w[1].0.is_finite() && w[1].0 > w[0].0) {
                    return Err(format!(
                        "times must increase: pose {} at {} s after {} s",
                        k + 1,
                        w[1].0,
                        w[0].0
                    ));
                }
            }
            p.iter().map(|q| &q.1).collect()
        }
    };
    match poses.iter().position(|z| !z.iter().all(|v| v.is_finite())) {
        Some(k) => Err(format!("pose {k} is not finite")),
        None => Ok(()),
    }
}

/// The pose whose cable lengths best match `lengths` (least squares from
/// `guess`, bases at `bases`): the master's estimate of where the EE is.
pub fn pose_from_lengths(
    robot: &Robot,
    bases: &[PlanarPose],
    lengths: &[f64],
    guess: &Zeta,
) -> Option<Zeta> {
    let mut rig = Rig::new(robot, bases);
    let residual = |x: &DVector<f64>| {
        let zeta: Zeta = std::array::from_fn(|k| x[k]);
        rig.set(&Pose::from_zeta(&zeta, EulerConvention::Xyz))
            .then(|| {
                DVector::from_iterator(
                    lengths.len(),
                    rig.cables.iter().zip(lengths).map(|(c, l)| c.length - l),
                )
            })
    };
    let options = LmOptions {
        max_iterations: 30,
        residual_tol: 1e-9,
        ..LmOptions::default()
    };
    let sol = levenberg_marquardt(
        "pose from lengths",
        residual,
        DVector::from_column_slice(guess),
        options,
    )
    .ok()?;
    Some(std::array::from_fn(|k| sol.x[k]))
}

#[derive(Debug, Clone)]
pub struct TaskRun {
    /// The approach (when the EE started elsewhere), then the task's path.
    parts: Vec<Path>,
    /// Task time [s] each part starts at.
    starts: Vec<f64>,
    /// Task time each of the task's poses is reached at.
    pose_times: Vec<f64>,
    pub duration: f64,
    /// Trajectory time the task starts at.
    pub t0: f64,
    pub bounds: Bounds,
    pub stop: Option<Stop>,
    /// The task's last pose (what a finished task is measured against).
    pub last_pose: Zeta,
    /// Least tension margin of the plans so far [N].
    pub min_margin: f64,
    /// Held this long [s], the task aborts (None: it waits).
    pub hold_timeout: Option<f64>,
    /// Since when the task's clock has stood (held, frozen), if it does.
    pub held_since: Option<crate::time::Stamp>,
}

/// A cancel's stop: from trajectory time `at` (task time `tau`) over `duration`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Stop {
    pub at: f64,
    pub tau: f64,
    pub duration: f64,
}

/// The share of task time covered u in [0, 1] into a stop: the integral of
/// r from 0 to u (1/2 at the end).
fn warp(u: f64) -> f64 {
    let u = u.clamp(0.0, 1.0);
    u - u.powi(3) + 0.5 * u.powi(4)
}

impl TaskRun {
    pub fn new(task: &Task, robot: &Robot, planned: Planned, t0: f64) -> Self {
        let mut parts = Vec::with_capacity(2);
        let mut starts = Vec::with_capacity(2);
        let mut at = 0.0;
        for part in planned.approach.into_iter().chain([planned.path]) {
            let (a, b) = part.span();
            starts.push(at);
            at += b - a;
            parts.push(part);
        }
        let path_start = *starts.last().unwrap_or(&0.0);
        let pose_times = match (&task.poses, parts.last()) {
            (Poses::Timed(p), _) => {
                let first = p.first().map_or(0.0, |q| q.0);
                p.iter().map(|q| path_start + q.0 - first).collect()
            }
            (Poses::Untimed(p), Some(Path::Segments(segments))) => {
                let mut t = path_start;
                std::iter::once(t)
                    .chain(segments.iter().map(|s| {
                        t += s.profile.duration();
                        t
                    }))
                    .take(p.len())
                    .collect()
            }
            _ => vec![path_start],
        };
        let last_pose = *task.poses.last().expect("a checked task has poses");
        Self {
            parts,
            starts,
            pose_times,
            duration: planned.duration,
            t0,
            bounds: bounds(task, robot),
            stop: None,
            last_pose,
            min_margin: f64::INFINITY,
            hold_timeout: task.hold_timeout,
            held_since: None,
        }
    }

    /// Task time at trajectory time `t`: the clock from `t0`, warped by a
    /// stop, within [0, duration].
    pub fn task_time(&self, t: f64) -> f64 {
        let tau = match self.stop {
            Some(s) if t > s.at => s.tau + s.duration * warp((t - s.at) / s.duration),
            _ => t - self.t0,
        };
        tau.clamp(0.0, self.duration)
    }

    /// The EE's state at task time `tau`.
    fn state_at(&self, tau: f64) -> crate::task::timing::State {
        let k = self.starts.partition_point(|&s| s <= tau).max(1) - 1;
        let (a, _) = self.parts[k].span();
        self.parts[k].state(a + tau - self.starts[k])
    }

    /// The reference at trajectory time `t`.
    pub fn reference(&self, t: f64) -> Zeta {
        self.state_at(self.task_time(t))
            .pose
            .zeta(EulerConvention::Xyz)
    }

    /// The path's poses every `step` of task time, its end included.
    pub fn samples(&self, step: f64) -> Vec<Zeta> {
        let n = (self.duration / step).ceil() as usize;
        (0..=n)
            .map(|k| {
                let tau = (k as f64 * step).min(self.duration);
                self.state_at(tau).pose.zeta(EulerConvention::Xyz)
            })
            .collect()
    }

    /// Over at trajectory time `t`: the path's end reached, or the stop's.
    pub fn done(&self, t: f64) -> bool {
        match self.stop {
            None => t - self.t0 >= self.duration,
            Some(s) => t >= s.at + s.duration || self.task_time(t) >= self.duration,
        }
    }

    /// The index of the last of the task's poses reached by task time `tau`
    /// (0 until the first; the approach counts as before it).
    pub fn pose_index(&self, tau: f64) -> usize {
        self.pose_times.partition_point(|&p| p <= tau + 1e-9).max(1) - 1
    }

    /// A cancel at trajectory time `t`: the stop, its duration within the
    /// task's EE limits and the winches' (bases at `bases`).
    pub fn cancel(&mut self, t: f64, robot: &Robot, bases: &[PlanarPose]) {
        if self.stop.is_some() || self.done(t) {
            return;
        }
        let tau = self.task_time(t);
        let b = self.bounds;
        let mut checker = Checker::new(robot, bases, EulerConvention::Xyz, 0.0);
        let s = self.state_at(tau);
        let h = 1e-3;
        let winch = match (
            checker.lengths(&self.state_at((tau - h).max(0.0)).pose),
            checker.lengths(&self.state_at((tau + h).min(self.duration)).pose),
        ) {
            (Some(a), Some(c)) => a
                .iter()
                .zip(&c)
                .map(|(a, c)| (c - a).abs() / (2.0 * h))
                .fold(0.0, f64::max),
            _ => 0.0,
        };
        let decel = [
            s.velocity.norm() / b.limits.accel,
            s.omega.norm() / b.limits.angular_accel,
            winch / b.winch_accel,
        ];
        let mut duration = (1.5 * decel.into_iter().fold(0.0, f64::max)).max(0.05);
        // Longer until within the limits (30 tries: 800 times the first).
        for k in 0..30 {
            let stop = Stop {
                at: t,
                tau,
                duration,
            };
            if self.stop_within_limits(stop, &mut checker) || k == 29 {
                break;
            }
            duration *= 1.25;
        }
        self.stop = Some(Stop {
            at: t,
            tau,
            duration,
        });
    }

    /// The warped path's EE, angular and winch accelerations (second
    /// differences over 200 steps) within the bounds.
    fn stop_within_limits(&self, stop: Stop, checker: &mut Checker) -> bool {
        let mut run = self.clone();
        run.stop = Some(stop);
        let n = 200;
        let dt = stop.duration / n as f64;
        let mut samples = Vec::with_capacity(n + 3);
        for k in 0..n + 3 {
            let pose = run
                .state_at(run.task_time(stop.at + (k as f64 - 1.0) * dt))
                .pose;
            let Some(lengths) = checker.lengths(&pose) else {
                return false;
            };
            samples.push((pose, lengths));
        }
        let b = self.bounds;
        let slack = 1.0 + 1e-2;
        // The rotation from one sample to the next, as a world-frame
        // rotation vector.
        let turn = |a: &Pose, c: &Pose| (c.quaternion() * a.quaternion().inverse()).scaled_axis();
        samples.windows(3).all(|w| {
            let acc = (w[2].0.position - 2.0 * w[1].0.position + w[0].0.position) / (dt * dt);
            let alpha = (turn(&w[1].0, &w[2].0) - turn(&w[0].0, &w[1].0)) / (dt * dt);
            let winch = (0..w[1].1.len())
                .map(|c| ((w[2].1[c] - 2.0 * w[1].1[c] + w[0].1[c]) / (dt * dt)).abs())
                .fold(0.0, f64::max);
            acc.norm() <= b.limits.accel * slack
                && alpha.norm() <= b.limits.angular_accel * slack
                && winch <= b.winch_accel * slack
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::node::fixtures::mcdpr as robot;
    use crate::task::{Limits, plan};

    fn square() -> Task {
        let z = 0.5;
        Task {
            margin: 0.2,
            limits: Limits::default(),
            poses: Poses::Untimed(vec![
                [0.0, 0.0, z, 0.0, 0.0, 0.0],
                [0.05, 0.0, z, 0.0, 0.0, 0.0],
                [0.05, 0.05, z, 0.0, 0.0, 0.0],
            ]),
            reconfigure: None,
            hold_timeout: None,
        }
    }

    #[test]
    fn runs_its_path_from_t0_and_reports_the_poses_reached() {
        let robot = robot();
        let bases = robot.nominal_base_poses();
        let task = square();
        let (outcome, planned) = plan(&task, &robot, &bases, &[0.0, 0.0, 0.5, 0.0, 0.0, 0.0], 0.01);
        let run = TaskRun::new(&task, &robot, planned.expect("feasible"), 2.0);
        assert!(outcome.feasible);
        assert_eq!(run.reference(1.0), [0.0, 0.0, 0.5, 0.0, 0.0, 0.0]);
        assert_eq!(run.pose_index(0.0), 0);
        let end = run.reference(2.0 + run.duration);
        assert!((end[0] - 0.05).abs() < 1e-9 && (end[1] - 0.05).abs() < 1e-9);
        assert_eq!(run.pose_index(run.duration), 2);
        let corner = run.pose_times[1];
        assert_eq!(run.pose_index(corner - 1e-3), 0);
        assert_eq!(run.pose_index(corner + 1e-3), 1);
        assert!(!run.done(2.0 + run.duration - 1e-3) && run.done(2.0 + run.duration));
    }

    #[test]
    fn a_cancel_stops_smoothly_within_the_limits_and_holds() {
        let robot = robot();
        let bases = robot.nominal_base_poses();
        let task = square();
        let (_, planned) = plan(&task, &robot, &bases, &[0.0, 0.0, 0.5, 0.0, 0.0, 0.0], 0.01);
        let mut run = TaskRun::new(&task, &robot, planned.unwrap(), 0.0);
        // Mid-segment, at speed.
        let t = run.pose_times[1] / 2.0;
        run.cancel(t, &robot, &bases);
        let stop = run.stop.expect("stopping");
        assert!(stop.duration > 0.1 && stop.duration < 2.0, "{stop:?}");
        // Position continuous at the cancel, at rest after T, and the
        // acceleration of the whole stop within the limit (1 % slack of
        // the differences).
        let dt = 1e-3;
        let x = |t: f64| run.reference(t)[0];
        assert!((x(t) - x(t - dt) - (x(t + dt) - x(t))).abs() < 1e-7);
        let rest = x(t + stop.duration);
        assert!((x(t + stop.duration + 1.0) - rest).abs() < 1e-12);
        assert!(run.done(t + stop.duration));
        let mut peak: f64 = 0.0;
        let mut k = 0.0;
        while k < stop.duration {
            let tk = t + k;
            peak = peak.max(((x(tk + dt) - 2.0 * x(tk) + x(tk - dt)) / (dt * dt)).abs());
            k += dt;
        }
        assert!(peak <= 0.2 * 1.02, "peak {peak}");
        assert!(peak > 0.05, "it did decelerate: {peak}");
        // Stopped short of the corner.
        assert!(rest < 0.05 && rest > x(t));
    }

    #[test]
    fn a_canceled_turn_stops_within_the_angular_acceleration() {
        let robot = robot();
        let bases = robot.nominal_base_poses();
        // A yaw of 0.06 rad in place at 0.3 rad/s and 1 rad/s^2.
        let task = Task {
            margin: 0.0,
            limits: Limits::default(),
            poses: Poses::Untimed(vec![
                [0.0, 0.0, 0.5, 0.0, 0.0, 0.0],
                [0.0, 0.0, 0.5, 0.0, 0.0, 0.06],
            ]),
            reconfigure: None,
            hold_timeout: None,
        };
        let (outcome, planned) = plan(&task, &robot, &bases, &[0.0, 0.0, 0.5, 0.0, 0.0, 0.0], 0.01);
        assert!(outcome.feasible, "{:?}", outcome.refusal);
        let mut run = TaskRun::new(&task, &robot, planned.unwrap(), 0.0);
        // A quarter in, still turning faster.
        let t = run.duration / 4.0;
        run.cancel(t, &robot, &bases);
        let stop = run.stop.expect("stopping");
        let dt = 1e-3;
        let yaw = |t: f64| run.reference(t)[5];
        let peak = (0..(stop.duration / dt) as usize)
            .map(|k| t + k as f64 * dt)
            .map(|tk| ((yaw(tk + dt) - 2.0 * yaw(tk) + yaw(tk - dt)) / (dt * dt)).abs())
            .fold(0.0, f64::max);
        assert!(peak <= 1.0 * 1.02 && peak > 0.2, "peak {peak}");
        // The path's own deceleration to its end lies inside the stop's
        // window, and the warp's adds to it: the stop lengthens until the
        // sum is within the limit, and here ends where the path does.
        let rest = yaw(t + stop.duration);
        assert!(rest > yaw(t) && rest <= 0.06 + 1e-12, "{rest}");
        assert!((yaw(t + stop.duration + 1.0) - rest).abs() < 1e-12);
    }
}
