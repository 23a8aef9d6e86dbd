//! The check of a timed path before anything moves: at every sample, IK
//! with the bases where they are given, the exact TDA under the platform's
//! full wrench (gravity, and mass and inertia times the path's
//! accelerations) inside [T_min + margin, T_max - margin], the winches'
//! speed and acceleration, the EE's limits, the clearance between cables,
//! the cables out of the platform's body, and the floor. The first failure
//! is the refusal.
//!
//! Soundness: the samples are `step` apart, at most one control period. A
//! bound broken for longer than one period is broken over an interval
//! longer than the step, which holds a sample: it is refused. A shorter
//! excursion between two samples can pass.

use nalgebra::{Matrix3, Matrix6xX, Vector3, Vector6};
use serde::Serialize;

use super::file::{Limits, Zeta};
use super::timing::{Path, Row, State};
use crate::model::kinematics::inverse_kinematics_into;
use crate::model::structure_matrix_into;
use crate::model::{CableState, EulerConvention, PlanarPose, Pose, Pulley, Robot};
use crate::tda::{Method, Problem, Solution, TdaSolver};

/// Why a path is refused: where, what, by how much.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Refusal {
    /// Time along the path [s].
    pub t: f64,
    pub pose: Zeta,
    /// `reach`, `tension`, `winch_speed`, `winch_accel`, `speed`, `accel`,
    /// `angular_speed`, `angular_accel`, `clearance`, `floor`.
    pub quantity: String,
    /// Cable ids concerned (none for the EE's own limits).
    pub cables: Vec<u32>,
    pub value: f64,
    pub limit: f64,
}

impl std::fmt::Display for Refusal {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let z = &self.pose;
        write!(
            f,
            "at t = {:.3} s, pose [{:.3}, {:.3}, {:.3}, {:.3}, {:.3}, {:.3}]: {} {:.4} against {:.4}",
            self.t, z[0], z[1], z[2], z[3], z[4], z[5], self.quantity, self.value, self.limit
        )?;
        if !self.cables.is_empty() {
            let ids: Vec<String> = self.cables.iter().map(|c| format!("cable_{c}")).collect();
            write!(f, " ({})", ids.join(", "))?;
        }
        Ok(())
    }
}

/// What the check found along a path that passed (or up to its refusal).
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct Report {
    pub samples: usize,
    /// Least distance of a tension from [T_min, T_max] over the path [N].
    pub min_margin: f64,
    /// Fastest winch [m/s], least clearance between cables [m].
    pub max_winch_speed: f64,
    pub min_clearance: f64,
    /// Per sample: t, the least margin and the fastest winch so far.
    pub trace: Vec<[f64; 3]>,
}

/// The robot's cables with its bases placed: the IK's and the statics'
/// buffers (the check's and the workspace's).
pub struct Rig {
    pulleys: Vec<Pulley>,
    anchors: Vec<Vector3<f64>>,
    pub ids: Vec<u32>,
    pub cables: Vec<CableState>,
    /// The structure matrix, after [`Rig::structure`].
    pub w: Matrix6xX<f64>,
}

impl Rig {
    pub fn new(robot: &Robot, bases: &[PlanarPose]) -> Self {
        let n = robot.cables.len();
        Self {
            pulleys: robot.world_pulleys(bases),
            anchors: robot.cables.iter().map(|c| c.anchor).collect(),
            ids: robot.cables.iter().map(|c| c.id).collect(),
            cables: Vec::with_capacity(n),
            w: Matrix6xX::zeros(n),
        }
    }

    /// The cables at `pose` (IK); false if unreachable.
    pub fn set(&mut self, pose: &Pose) -> bool {
        let ids = &self.ids;
        let (p, a) = (&self.pulleys, &self.anchors);
        inverse_kinematics_into(p, a, |i| ids[i], pose, &mut self.cables).is_ok()
    }

    /// The structure matrix of the cables as last set.
    pub fn structure(&mut self) {
        structure_matrix_into(&self.cables, &mut self.w);
    }
}

/// The robot's limits a path is checked against.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Bounds {
    pub margin: f64,
    pub limits: Limits,
    pub winch_speed: f64,
    pub winch_accel: f64,
    pub clearance: f64,
}

pub struct Checker {
    robot: Robot,
    conv: EulerConvention,
    rig: Rig,
    tda: TdaSolver,
    solution: Solution,
    lo: Vec<f64>,
    hi: Vec<f64>,
    method: Method,
    /// The platform's body: the box of its anchors in its own frame
    /// (least and greatest corner).
    body: (Vector3<f64>, Vector3<f64>),
    /// Where the bases will be at a time along the task (None: where
    /// `new` put them, all along), and the time the path being checked
    /// starts at along the task.
    moving: Option<BasesAt>,
    offset: f64,
}

/// The bases' poses at a time [s] along the task (into the buffer).
pub type BasesAt = Box<dyn Fn(f64, &mut Vec<PlanarPose>) + Send + Sync>;

impl Checker {
    pub fn new(robot: &Robot, bases: &[PlanarPose], conv: EulerConvention, margin: f64) -> Self {
        Self {
            rig: Rig::new(robot, bases),
            tda: TdaSolver::new(),
            solution: Solution::empty(Method::Exact),
            lo: robot.tension_min().iter().map(|t| t + margin).collect(),
            hi: robot.tension_max().iter().map(|t| t - margin).collect(),
            robot: robot.clone(),
            conv,
            method: Method::Exact,
            body: anchor_box(robot),
            moving: None,
            offset: 0.0,
        }
    }

    /// The TDA method the tensions are checked with (the exact one by
    /// default; the QP is the benchmarks' reference).
    pub fn with_method(mut self, method: Method) -> Self {
        self.method = method;
        self
    }

    /// Checks with the bases where `at` says they will be at each sample
    /// (time along the task), not where `new` put them.
    pub fn with_moving_bases(mut self, at: BasesAt) -> Self {
        self.moving = Some(at);
        self
    }

    /// The time along the task the next checked path starts at.
    pub fn starting_at(&mut self, offset: f64) {
        self.offset = offset;
    }

    /// The cables' lengths at `pose` (None: unreachable).
    pub fn lengths(&mut self, pose: &Pose) -> Option<Vec<f64>> {
        let mut out = Vec::with_capacity(self.rig.ids.len());
        self.lengths_into(pose, &mut out).then_some(out)
    }

    /// The tensions the exact TDA plans at `state` under the platform's full
    /// wrench inside the margin (None: unreachable or infeasible): what a
    /// page plots along a checked path.
    pub fn tensions(&mut self, state: &State) -> Option<Vec<f64>> {
        if !self.rig.set(&state.pose) {
            return None;
        }
        self.tension_margin(state).ok()?;
        Some(self.solution.tensions.clone())
    }

    /// The tension bounds at one grid point of a straight segment as rows
    /// in (u = s'', x = s'^2), for the time scaling. `at(u, x)` is the EE's
    /// state there; the platform's wrench is affine in (u, x) (its
    /// acceleration is linear in u, its velocity products in x), w = w_0 +
    /// A u + B x. With f_0 the exact TDA's tensions under w_0, f_0 - W^T (W
    /// W^T)^-1 (A u + B x) balances w (W f + w = 0), so keeping it inside
    /// [T_min + margin, T_max - margin] suffices: 2 rows per cable. Empty
    /// where the EE is unreachable or no tensions hold it at rest (the
    /// check refuses it there).
    pub fn tension_rows(&mut self, at: impl Fn(f64, f64) -> State) -> Vec<Row> {
        let rest = at(0.0, 0.0);
        if !self.rig.set(&rest.pose) || self.tension_margin(&rest).is_err() {
            return Vec::new();
        }
        let w0 = platform_wrench(&self.robot, &rest);
        let a = platform_wrench(&self.robot, &at(1.0, 0.0)) - w0;
        let b = platform_wrench(&self.robot, &at(0.0, 1.0)) - w0;
        let w = &self.rig.w;
        let Some(gram) = (w * w.transpose()).cholesky() else {
            return Vec::new();
        };
        let (da, db) = (
            w.transpose() * gram.solve(&a),
            w.transpose() * gram.solve(&b),
        );
        let mut rows = Vec::with_capacity(2 * da.len());
        for c in 0..da.len() {
            let f0 = self.solution.tensions[c];
            // f_c = f0 - da_c u - db_c x in [lo_c, hi_c].
            rows.push(Row {
                a: -da[c],
                b: -db[c],
                c: self.hi[c] - f0,
            });
            rows.push(Row {
                a: da[c],
                b: db[c],
                c: f0 - self.lo[c],
            });
        }
        rows
    }

    /// The cables' lengths at `pose` into `out`; false if unreachable.
    fn lengths_into(&mut self, pose: &Pose, out: &mut Vec<f64>) -> bool {
        let reached = self.rig.set(pose);
        out.clear();
        out.extend(self.rig.cables.iter().map(|c| c.length));
        reached
    }

    /// The whole path at `step` [s]: the first refusal, and the report.
    pub fn check(&mut self, path: &Path, bounds: &Bounds, step: f64) -> (Report, Option<Refusal>) {
        let mut refusal = None;
        let report = self.scan(path, bounds, step, |r| {
            refusal = Some(r);
            false
        });
        (report, refusal)
    }

    /// Every sample that breaks a bound, not only the first (the brute
    /// force the soundness test compares the check with).
    pub fn violations(&mut self, path: &Path, bounds: &Bounds, step: f64) -> Vec<Refusal> {
        let mut all = Vec::new();
        self.scan(path, bounds, step, |r| {
            all.push(r);
            true
        });
        all
    }

    /// Samples the path every `step`; each broken bound goes to `found`,
    /// which says whether to go on.
    fn scan(
        &mut self,
        path: &Path,
        bounds: &Bounds,
        step: f64,
        mut found: impl FnMut(Refusal) -> bool,
    ) -> Report {
        let (t0, t1) = path.span();
        let n = ((t1 - t0) / step).ceil().max(1.0) as usize;
        let mut report = Report {
            min_margin: f64::INFINITY,
            min_clearance: f64::INFINITY,
            ..Default::default()
        };
        // The last three samples' lengths, oldest first (buffers reused).
        let mut history: std::collections::VecDeque<Vec<f64>> =
            (0..3).map(|_| Vec::new()).collect();
        // Their times (the last sample is at the path's end, nearer than a
        // step), and how many are known (consecutive reachable samples).
        let mut times = [f64::NAN; 3];
        let mut known = 0;
        let mut bases = Vec::new();
        for k in 0..=n {
            let t = (t0 + k as f64 * step).min(t1);
            if let Some(at) = &self.moving {
                at(self.offset + t - t0, &mut bases);
                self.robot.world_pulleys_into(&bases, &mut self.rig.pulleys);
            }
            let state = path.state(t);
            report.samples += 1;
            history.rotate_left(1);
            times = [times[1], times[2], t];
            let reached = self.lengths_into(&state.pose, &mut history[2]);
            known = if reached { (known + 1).min(3) } else { 0 };
            let broken = match reached {
                true => self.sample(&state, &mut history, &times, known, bounds, &mut report),
                false => Some(("reach", vec![], f64::NAN, f64::NAN)),
            };
            report
                .trace
                .push([t - t0, report.min_margin, report.max_winch_speed]);
            if let Some((quantity, cables, value, limit)) = broken {
                let r = Refusal {
                    t: t - t0,
                    pose: state.pose.zeta(self.conv),
                    quantity: quantity.into(),
                    cables,
                    value,
                    limit,
                };
                if !found(r) {
                    break;
                }
            }
        }
        report
    }

    /// One reachable sample (its IK done): the first bound it breaks
    /// (quantity, cables, value, limit). The last `known` of `history` are
    /// this and the previous samples' lengths.
    #[allow(clippy::type_complexity)]
    fn sample(
        &mut self,
        state: &State,
        history: &mut std::collections::VecDeque<Vec<f64>>,
        times: &[f64; 3],
        known: usize,
        bounds: &Bounds,
        report: &mut Report,
    ) -> Option<(&'static str, Vec<u32>, f64, f64)> {
        if let Some((q, v, lim)) = ee_limits(state, &bounds.limits) {
            return Some((q, vec![], v, lim));
        }
        if let Some(r) = self.floor_and_clearance(&state.pose, bounds, report) {
            return Some(r);
        }
        match self.tension_margin(state) {
            Err((cables, value, limit)) => return Some(("tension", cables, value, limit)),
            Ok(m) => report.min_margin = report.min_margin.min(m),
        }
        let from = 3 - known;
        let lengths = &history.make_contiguous()[from..];
        let (fastest, broken) = self.winch_rates(lengths, &times[from..], bounds);
        report.max_winch_speed = report.max_winch_speed.max(fastest);
        broken.map(|(q, c, v, lim)| (q, vec![self.rig.ids[c]], v, lim))
    }

    /// The fastest winch [m/s] and a winch limit broken: backward
    /// differences over the last samples `h` at `t` (the last step may be
    /// shorter: the path's end).
    #[allow(clippy::type_complexity)]
    fn winch_rates(
        &self,
        h: &[Vec<f64>],
        t: &[f64],
        bounds: &Bounds,
    ) -> (f64, Option<(&'static str, usize, f64, f64)>) {
        let Some(k) = h.len().checked_sub(2) else {
            return (0.0, None);
        };
        let (a, b, dt) = (&h[k], &h[k + 1], t[k + 1] - t[k]);
        let mut fastest = (0.0f64, None);
        if dt <= 0.0 {
            return fastest;
        }
        for c in 0..b.len() {
            let v = (b[c] - a[c]) / dt;
            fastest.0 = fastest.0.max(v.abs());
            if v.abs() > bounds.winch_speed && fastest.1.is_none() {
                fastest.1 = Some(("winch_speed", c, v.abs(), bounds.winch_speed));
            }
            if h.len() == 3 && fastest.1.is_none() {
                let v0 = (a[c] - h[0][c]) / (t[1] - t[0]);
                let acc = 2.0 * (v - v0) / (t[2] - t[0]);
                if acc.abs() > bounds.winch_accel {
                    fastest.1 = Some(("winch_accel", c, acc.abs(), bounds.winch_accel));
                }
            }
        }
        fastest
    }

    /// The EE's lowest anchor above the floor (z = 0), every cable out of
    /// the platform's body, and every pair of cables apart by the
    /// clearance.
    #[allow(clippy::type_complexity)]
    fn floor_and_clearance(
        &self,
        pose: &Pose,
        bounds: &Bounds,
        report: &mut Report,
    ) -> Option<(&'static str, Vec<u32>, f64, f64)> {
        for (c, s) in self.rig.cables.iter().enumerate() {
            let z = pose.position.z + s.arm.z;
            if z < 0.0 {
                return Some(("floor", vec![self.rig.ids[c]], z, 0.0));
            }
        }
        for (c, s) in self.rig.cables.iter().enumerate() {
            let into = inside_body(self.body, &self.rig.anchors[c], pose, s);
            if into > PLATFORM_TOLERANCE {
                return Some(("platform", vec![self.rig.ids[c]], into, 0.0));
            }
        }
        let seg = |s: &CableState| (pose.position + s.arm, s.exit);
        for i in 0..self.rig.cables.len() {
            for j in i + 1..self.rig.cables.len() {
                let (a, b) = (seg(&self.rig.cables[i]), seg(&self.rig.cables[j]));
                // Boxes apart by more than anything that counts: the exact
                // distance could neither break the clearance nor lower the
                // least one seen.
                let gap = box_gap(a, b);
                if gap >= bounds.clearance && gap >= report.min_clearance {
                    continue;
                }
                let d = segment_distance(a.0, a.1, b.0, b.1);
                report.min_clearance = report.min_clearance.min(d);
                if d < bounds.clearance {
                    return Some((
                        "clearance",
                        vec![self.rig.ids[i], self.rig.ids[j]],
                        d,
                        bounds.clearance,
                    ));
                }
            }
        }
        None
    }

    /// The least distance of the exact TDA's tensions from the bounds,
    /// under the full wrench; or the worst violated bound (cable ids,
    /// tension, limit).
    fn tension_margin(&mut self, state: &State) -> Result<f64, (Vec<u32>, f64, f64)> {
        self.rig.structure();
        let wrench = platform_wrench(&self.robot, state);
        let problem = Problem {
            structure: &self.rig.w,
            wrench: &wrench,
            t_min: &self.lo,
            t_max: &self.hi,
        };
        let solved = self
            .tda
            .solve_into(&problem, self.method, &mut self.solution);
        if solved.is_err() || !self.solution.feasible {
            let worst = self.solution.violated.iter().max_by(|a, b| {
                (a.tension - a.limit)
                    .abs()
                    .total_cmp(&(b.tension - b.limit).abs())
            });
            return Err(match worst {
                Some(v) => (vec![self.rig.ids[v.cable]], v.tension, v.limit),
                None => (self.rig.ids.clone(), f64::NAN, f64::NAN),
            });
        }
        let (t_min, t_max) = (self.robot.tension_min(), self.robot.tension_max());
        Ok(self
            .solution
            .tensions
            .iter()
            .enumerate()
            .map(|(c, f)| (f - t_min[c]).min(t_max[c] - f))
            .fold(f64::INFINITY, f64::min))
    }
}

/// The EE's limits broken at this state: (quantity, value, limit).
fn ee_limits(s: &State, l: &Limits) -> Option<(&'static str, f64, f64)> {
    // A hair over the limit is the time scaling's rounding, not a breach.
    let over = |v: f64, lim: f64| v > lim * (1.0 + 1e-6);
    [
        ("speed", s.velocity.norm(), l.speed),
        ("accel", s.acceleration.norm(), l.accel),
        ("angular_speed", s.omega.norm(), l.angular_speed),
        ("angular_accel", s.alpha.norm(), l.angular_accel),
    ]
    .into_iter()
    .find(|&(_, v, lim)| over(v, lim))
}

/// The wrench the cables must balance [HTLCA Eq. 7 with the dynamics]:
/// gravity minus the platform's inertial force and moment about its
/// reference point, W f + w = 0 with
/// w = [F; R c x F - (I_w alpha + omega x I_w omega)], F = m (g - a_c),
/// a_c = a + alpha x R c + omega x (omega x R c), I_w = R I R^T.
pub fn platform_wrench(robot: &Robot, s: &State) -> Vector6<f64> {
    let p = &robot.platform;
    let rot: Matrix3<f64> = s.pose.rotation;
    let c = rot * p.com;
    let a_c = s.acceleration + s.alpha.cross(&c) + s.omega.cross(&s.omega.cross(&c));
    let g = Vector3::new(0.0, 0.0, -robot.gravity);
    let force = (g - a_c) * p.mass;
    let inertia = rot * p.inertia * rot.transpose();
    let moment = c.cross(&force) - (inertia * s.alpha + s.omega.cross(&(inertia * s.omega)));
    Vector6::new(force.x, force.y, force.z, moment.x, moment.y, moment.z)
}

/// Length of cable inside the platform's body below which it only grazes
/// it [m] (rounding of a cable along a face).
const PLATFORM_TOLERANCE: f64 = 1e-6;

/// The box of the robot's anchors in the platform frame: the platform's
/// body where the robot file gives no other (a cube's corners on the
/// MCDPR). A flat side (all anchors in one plane) is no body.
fn anchor_box(robot: &Robot) -> (Vector3<f64>, Vector3<f64>) {
    let first = robot.cables.first().map_or(Vector3::zeros(), |c| c.anchor);
    robot.cables.iter().fold((first, first), |(lo, hi), c| {
        (lo.inf(&c.anchor), hi.sup(&c.anchor))
    })
}

/// How much of a cable runs inside the platform's body [m]: the segment
/// from its anchor to its pulley's exit, in the platform frame, clipped to
/// the body's box (slabs). 0 for a cable that leaves its anchor outward.
fn inside_body(
    (lo, hi): (Vector3<f64>, Vector3<f64>),
    anchor: &Vector3<f64>,
    pose: &Pose,
    s: &CableState,
) -> f64 {
    // The cable from the anchor to the exit, in the platform frame.
    let d = pose.rotation.transpose() * (s.exit - pose.position - s.arm);
    let (mut enter, mut leave) = (0.0f64, 1.0f64);
    for k in 0..3 {
        if hi[k] - lo[k] <= 1e-12 {
            return 0.0;
        }
        if d[k].abs() < 1e-15 {
            if anchor[k] < lo[k] || anchor[k] > hi[k] {
                return 0.0;
            }
            continue;
        }
        let (t1, t2) = ((lo[k] - anchor[k]) / d[k], (hi[k] - anchor[k]) / d[k]);
        enter = enter.max(t1.min(t2));
        leave = leave.min(t1.max(t2));
    }
    (leave - enter).max(0.0) * d.norm()
}

/// A lower bound of the distance between two segments: the gap between
/// their bounding boxes.
fn box_gap(a: (Vector3<f64>, Vector3<f64>), b: (Vector3<f64>, Vector3<f64>)) -> f64 {
    let gap = |k: usize| {
        let (a0, a1) = (a.0[k].min(a.1[k]), a.0[k].max(a.1[k]));
        let (b0, b1) = (b.0[k].min(b.1[k]), b.0[k].max(b.1[k]));
        (b0 - a1).max(a0 - b1).max(0.0)
    };
    (gap(0).powi(2) + gap(1).powi(2) + gap(2).powi(2)).sqrt()
}

/// Least distance between segments [p0, p1] and [q0, q1] (Ericson,
/// Real-Time Collision Detection, 5.1.9).
pub fn segment_distance(
    p0: Vector3<f64>,
    p1: Vector3<f64>,
    q0: Vector3<f64>,
    q1: Vector3<f64>,
) -> f64 {
    let (d1, d2, r) = (p1 - p0, q1 - q0, p0 - q0);
    let (a, e, f) = (d1.dot(&d1), d2.dot(&d2), d2.dot(&r));
    let (s, t) = if a <= 1e-18 && e <= 1e-18 {
        (0.0, 0.0)
    } else if a <= 1e-18 {
        (0.0, (f / e).clamp(0.0, 1.0))
    } else {
        let c = d1.dot(&r);
        if e <= 1e-18 {
            ((-c / a).clamp(0.0, 1.0), 0.0)
        } else {
            let b = d1.dot(&d2);
            let denom = a * e - b * b;
            let mut s = if denom > 1e-18 {
                ((b * f - c * e) / denom).clamp(0.0, 1.0)
            } else {
                0.0
            };
            let mut t = (b * s + f) / e;
            if t < 0.0 {
                t = 0.0;
                s = (-c / a).clamp(0.0, 1.0);
            } else if t > 1.0 {
                t = 1.0;
                s = ((b - c) / a).clamp(0.0, 1.0);
            }
            (s, t)
        }
    };
    ((p0 + d1 * s) - (q0 + d2 * t)).norm()
}
