//! Reconfiguration: the bases carry the workspace with the task.
//!
//! Two plans are made and the cheaper feasible one is taken (cost: its
//! duration [s] plus [`TRAVEL_COST`] per metre the bases drive, so that
//! bases that need not move stay parked):
//! - parked: the task as [`super::plan`] times and checks it, the bases
//!   where they are;
//! - carried: the bases move as one rigid formation with the EE's planar
//!   pose (x, y, yaw), so that the cables see the EE where they saw it at
//!   the start. A differential-drive base moves only along its heading, so
//!   each segment of the task is, for the bases, a turn in place to the
//!   heading of their motion (forward or backward, whichever is the smaller
//!   turn; the EE holds), then the carry, and at the end a turn back to the
//!   formation's headings. A segment that turns the EE's yaw in place turns
//!   the formation about the EE's vertical; its bases would have to drive
//!   along their circle, across the heading they face, and a base turned
//!   90 degrees there crosses or slackens its own cables. So they zigzag
//!   instead ([`Former::zigzag`]): legs that run an angle off their
//!   way to the centre, in and out, each carrying the EE's yaw by the
//!   angle it advances the base round the circle; of the [`ZIGS`] tried,
//!   the cheapest whose least tension margin is near the best one's is
//!   kept, and a leg reels the cables within [`WINCH_SHARE`] of the
//!   winches' limits. A segment that both moves and turns the EE's yaw is
//!   refused: split it.
//!
//! Both are checked along their whole timed path with the bases where the
//! plan puts them: the task check ([`super::Checker`]: tensions inside the
//! margin under the full wrench, the winches, clearance, the floor under
//! the EE) and the site's: every footprint on the floor, off the obstacles
//! and apart from the others, every cable off the obstacles and off the
//! other bases' bodies, every base's tipping margin positive (its centre of
//! pressure inside its footprint under its weight and its cables' pull at
//! the TDA's tensions). A base's planned yaw during a turn is linear at its
//! drive's turn rate (what the winches' limits are checked against; the
//! EE holds, so where the base is along its turn is what matters, not when).

use serde::Serialize;

use super::check::{Checker, Refusal, Rig};
use super::site::{self, Site};
use super::timing::{Path, Profile, Segment, State};
use super::{Planned, Task, Zeta, bounds, far};
use crate::control::path::{Drive, Waypoint};
use crate::model::{EulerConvention, PlanarPose, Pose, Robot, statics, wrap_angle};

/// Cost of a metre of base travel, in seconds of task.
pub const TRAVEL_COST: f64 = 10.0;

/// The share of a drive's limits a carry plans with (the follower's
/// headroom to catch up).
const DRIVE_SHARE: f64 = 0.8;

/// The share of the winches' limits a zigzag's leg plans with: a leg
/// reels the cables in and out as the bases come and go, and a winch that
/// lags its base by a tick at speed v is v / 50 Hz off, 1.3 N at 0.1 m/s
/// on a 1.5 m cable of EA 1000 N (at the full 0.2 m/s the cables of
/// turn_90.yaml went slack).
const WINCH_SHARE: f64 = 0.5;

/// After a turn, the bases hold this long for their follower to settle on
/// the new heading (it approaches it at twice the error per second) [s].
const TURN_SETTLE: f64 = 2.0;

/// A turn in place plans with this share of the drive's turn rate, and this
/// angular acceleration [rad/s^2]: a base's pulleys swing with it, and the
/// winches pay out the difference.
const TURN_SHARE: f64 = 0.5;
const TURN_ACCEL: f64 = 1.0;

/// A turn of the EE's yaw in place is carried in zigzags (an inward and an
/// outward leg each) of at most `step` [rad] of yaw, legs `angle` [rad] off
/// the line to the centre: the bases come in by about half the zig's arc
/// (0.11 m at 0.2 rad on this robot's 1.13 m circle), their headings that
/// far off the formation's.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Zig {
    step: f64,
    angle: f64,
}

/// The zigzags tried (0.3 rad of yaw each, legs 30, 20 and 15 degrees off
/// the centre line): of those whose least tension margin is within
/// [`ZIG_MARGIN_SHARE`] of the best one's, the cheapest. The margin left at
/// a leg's end is what the bases' tracking and the winches' lag eat: on
/// turn_90.yaml the least margin is 0.94 N at 30 degrees, 1.30 N at 20 and
/// 1.38 N at 15, where 45 degrees left 0.23 N and the cables went slack
/// (docs/TASKS.md, "Reconfiguration").
const ZIGS: [Zig; 3] = [
    Zig {
        step: 0.3,
        angle: 30.0 * DEG,
    },
    Zig {
        step: 0.3,
        angle: 20.0 * DEG,
    },
    Zig {
        step: 0.3,
        angle: 15.0 * DEG,
    },
];
const ZIG_MARGIN_SHARE: f64 = 0.9;
const DEG: f64 = std::f64::consts::PI / 180.0;

/// A carry's waypoints are this far apart in time [s].
const WAYPOINT_STEP: f64 = 0.2;

/// Height of a base's centre of mass for its tipping margin [m] (the
/// simulator's default).
pub const COM_HEIGHT: f64 = 0.1;

/// A reconfiguration plan.
#[derive(Debug, Clone)]
pub struct Reconfigured {
    /// `parked` or `carried`.
    pub kind: &'static str,
    pub planned: Planned,
    /// Per base (robot order) its waypoints, times from the plan's start
    /// (none: it stays parked).
    pub base_paths: Vec<Vec<Waypoint>>,
    pub report: PlanReport,
}

/// What the plan's check found.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize)]
pub struct PlanReport {
    pub duration: f64,
    pub min_margin: f64,
    pub min_tipping_margin: f64,
    /// Least distance of a footprint from the floor's edge [m] (infinite:
    /// no floor).
    pub min_floor_margin: f64,
    /// The bases' travel, summed [m].
    pub base_travel: f64,
    pub cost: f64,
    pub samples: usize,
}

impl PlanReport {
    fn new(duration: f64, min_margin: f64) -> Self {
        Self {
            duration,
            min_margin,
            min_tipping_margin: f64::INFINITY,
            min_floor_margin: f64::INFINITY,
            ..Self::default()
        }
    }
}

/// Why no plan: each candidate's refusal.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct NoPlan {
    pub parked: String,
    pub carried: String,
    /// The carried plan's first failing sample, if it got that far.
    pub refusal: Option<Box<Refusal>>,
}

impl std::fmt::Display for NoPlan {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "no feasible plan: parked, {}; carried, {}",
            self.parked, self.carried
        )
    }
}

/// Where each base is at a time along a plan.
#[derive(Debug, Clone)]
struct Phase {
    t0: f64,
    duration: f64,
    /// The bases at the phase's start.
    start: Vec<PlanarPose>,
    motion: Motion,
}

#[derive(Debug, Clone)]
enum Motion {
    /// Standing (the EE alone moves, or waits for a turn to settle).
    Hold,
    /// Turning in place to these yaws, all by the share `s` of the profile
    /// (rest to rest within [`TURN_SHARE`] of the turn rate and
    /// [`TURN_ACCEL`]).
    Turn {
        to: Vec<f64>,
        profile: Profile,
    },
    /// Carried by the EE's segment (its time scaling): translated by `d`,
    /// or each base straight along its heading to its point in `to` (a
    /// zigzag's leg).
    Translate {
        d: [f64; 2],
        segment: usize,
    },
    Leg {
        to: Vec<[f64; 2]>,
        segment: usize,
    },
}

/// What to plan: `task` on `site` for `robot` with its bases at `bases`,
/// their drives `drive`, the EE at `start`; checked every `step` [s].
#[derive(Clone, Copy)]
pub struct Request<'a> {
    pub task: &'a Task,
    pub site: &'a Site,
    pub robot: &'a Robot,
    pub bases: &'a [PlanarPose],
    pub drive: &'a Drive,
    pub start: &'a Zeta,
    pub step: f64,
}

/// The cheaper feasible of the parked and the carried plan.
pub fn plan(r: &Request) -> Result<Reconfigured, NoPlan> {
    match (parked(r), carried(r)) {
        (Ok(p), Ok(c)) => Ok(if c.report.cost < p.report.cost { c } else { p }),
        (Ok(p), Err(_)) => Ok(p),
        (Err(_), Ok(c)) => Ok(c),
        (Err(p), Err((c, refusal))) => Err(NoPlan {
            parked: p,
            carried: c,
            refusal,
        }),
    }
}

fn parked(r: &Request) -> Result<Reconfigured, String> {
    let (outcome, planned) = super::plan(r.task, r.robot, r.bases, r.start, r.step);
    let planned = planned.ok_or_else(|| {
        outcome
            .refusal
            .map_or("refused".into(), |r| format!("the task check: {r}"))
    })?;
    let mut report = PlanReport::new(planned.duration, outcome.report.min_margin);
    report.samples = outcome.report.samples;
    let still = |_: f64, out: &mut Vec<PlanarPose>| {
        out.clear();
        out.extend_from_slice(r.bases);
    };
    let mut t0 = 0.0;
    for part in planned.approach.iter().chain([&planned.path]) {
        site_check(r, part, t0, &still, &mut report).map_err(|e| format!("the site: {e}"))?;
        t0 += part.span().1 - part.span().0;
    }
    report.cost = report.duration;
    Ok(Reconfigured {
        kind: "parked",
        planned,
        base_paths: vec![Vec::new(); r.bases.len()],
        report,
    })
}

fn carried(r: &Request) -> Result<Reconfigured, (String, Option<Box<Refusal>>)> {
    let super::Poses::Untimed(poses) = &r.task.poses else {
        let why = "the carried plan times the path itself: give the task untimed poses";
        return Err((why.into(), None));
    };
    let mut through = Vec::with_capacity(poses.len() + 1);
    if far(r.start, &poses[0], EulerConvention::Xyz) {
        through.push(*r.start);
    }
    through.extend_from_slice(poses);
    let turns = through
        .windows(2)
        .any(|w| wrap_angle(w[1][5] - w[0][5]).abs() > 1e-6);
    let zigs = if turns { &ZIGS[..] } else { &ZIGS[..1] };
    let plans: Vec<_> = zigs.iter().map(|z| carried_with(r, &through, *z)).collect();
    let best = (plans.iter().flatten())
        .map(|p| p.report.min_margin)
        .fold(f64::NEG_INFINITY, f64::max);
    let mut first_refusal = None;
    let mut chosen: Option<Reconfigured> = None;
    for plan in plans {
        match plan {
            Ok(p) if p.report.min_margin >= ZIG_MARGIN_SHARE * best => {
                if chosen
                    .as_ref()
                    .is_none_or(|c| p.report.cost < c.report.cost)
                {
                    chosen = Some(p);
                }
            }
            Ok(_) => {}
            Err(e) => {
                first_refusal.get_or_insert(e);
            }
        }
    }
    chosen.ok_or_else(|| first_refusal.expect("a plan or its refusal"))
}

fn carried_with(
    r: &Request,
    through: &[Zeta],
    zig: Zig,
) -> Result<Reconfigured, (String, Option<Box<Refusal>>)> {
    let (task, robot, bases, step) = (r.task, r.robot, r.bases, r.step);
    let (segments, phases) =
        formation(through, bases, (r.drive, robot), task, zig).map_err(|e| (e, None))?;
    let path = Path::Segments(segments);
    let duration = path.span().1;
    let at = {
        let (phases, path) = (phases.clone(), path.clone());
        move |t: f64, out: &mut Vec<PlanarPose>| bases_at(&phases, &path, t, out)
    };
    let mut checker = Checker::new(robot, bases, EulerConvention::Xyz, task.margin)
        .with_moving_bases(Box::new(at.clone()));
    let (report, refusal) = checker.check(&path, &bounds(task, robot), step);
    if let Some(r) = refusal {
        return Err((format!("the task check: {r}"), Some(Box::new(r))));
    }
    let mut out = PlanReport::new(duration, report.min_margin);
    out.samples = report.samples;
    site_check(r, &path, 0.0, &at, &mut out)
        .map_err(|e| (format!("the site: {e}"), Some(Box::new(e))))?;
    let base_paths = waypoints(&phases, &path, bases.len());
    out.base_travel = travel(&base_paths, bases);
    out.cost = duration + TRAVEL_COST * out.base_travel;
    Ok(Reconfigured {
        kind: "carried",
        planned: Planned {
            approach: None,
            path,
            duration,
        },
        base_paths,
        report: out,
    })
}

/// The EE's segments through `poses` and the bases' phases: per segment
/// a turn to the carry's headings (with its settle), then the carry; at
/// the end a turn back to the formation's headings.
fn formation(
    poses: &[Zeta],
    bases: &[PlanarPose],
    (drive, robot): (&Drive, &Robot),
    task: &Task,
    zig: Zig,
) -> Result<(Vec<Segment>, Vec<Phase>), String> {
    let mut f = Former {
        segments: Vec::new(),
        phases: Vec::new(),
        t: 0.0,
        now: bases.to_vec(),
        home: bases.iter().map(|p| p.yaw).collect(),
        drive,
        robot,
    };
    for (k, w) in poses.windows(2).enumerate() {
        let (a, b) = (&w[0], &w[1]);
        let d = [b[0] - a[0], b[1] - a[1]];
        let planar = d[0].hypot(d[1]);
        let yaw = wrap_angle(b[5] - a[5]);
        if planar > 1e-6 && yaw.abs() > 1e-6 {
            return Err(format!(
                "segment {k} moves the EE {planar:.3} m and turns its yaw {yaw:.3} rad at once: split it into a move and a turn"
            ));
        }
        let segment = Segment::new(a, b, EulerConvention::Xyz);
        if planar > 1e-6 {
            let heading = d[1].atan2(d[0]);
            f.turn_to(&vec![heading; bases.len()], a);
            f.carry(segment, Motion::Translate { d, segment: 0 }, task);
        } else if yaw.abs() > 1e-6 {
            f.zigzag(&segment, yaw, task, zig);
        } else {
            f.carry(segment, Motion::Hold, task);
        }
    }
    // Back to the formation's headings, turned with the EE.
    let last = poses[poses.len() - 1];
    let home = f.home.clone();
    let to: Vec<f64> = (f.now.iter().zip(&home))
        .map(|(p, h)| p.yaw + wrap_angle(h - p.yaw))
        .collect();
    f.turn(to, &last);
    Ok((f.segments, f.phases))
}

/// A carried plan as it is built: the EE's segments, the bases' phases,
/// the time so far, where the bases are and their headings in the
/// formation (turned with the EE).
struct Former<'a> {
    segments: Vec<Segment>,
    phases: Vec<Phase>,
    t: f64,
    now: Vec<PlanarPose>,
    home: Vec<f64>,
    drive: &'a Drive,
    robot: &'a Robot,
}

impl Former<'_> {
    /// The EE holds at `at` for `d` while the bases do `motion`.
    fn hold(&mut self, at: &Zeta, motion: Motion, d: f64) {
        let mut s = Segment::new(at, at, EulerConvention::Xyz);
        s.profile = Profile {
            x: vec![0.0, 0.0],
            times: vec![0.0, d],
        };
        self.segments.push(s);
        self.phases.push(Phase {
            t0: self.t,
            duration: d,
            start: self.now.clone(),
            motion,
        });
        self.t += d;
    }

    /// The bases turn to move along `directions` (or against them), the
    /// EE holding at `at`.
    fn turn_to(&mut self, directions: &[f64], at: &Zeta) {
        let to: Vec<f64> = (self.now.iter().zip(&self.home).zip(directions))
            .map(|((p, home), d)| closest(p.yaw, *home, *d))
            .collect();
        self.turn(to, at);
    }

    /// The EE's `segment` turns its yaw by `angle` in place, the bases
    /// turning the formation with it about the EE's vertical in zigzags of
    /// at most `zig.step`: per half, each base turns to and drives a leg
    /// `zig.angle` off its line to the centre (inward, then back out to
    /// its circle), which advances it round by the half's angle while the
    /// EE turns by the same. A leg of a base at radius r in by the half
    /// angle h ends, by the sine rule in the triangle of the centre, the
    /// base and the leg's end, at r sin(zig.angle) / sin(zig.angle + |h|).
    fn zigzag(&mut self, segment: &Segment, angle: f64, task: &Task, zig: Zig) {
        let halves = 2 * (angle.abs() / zig.step).ceil().max(1.0) as usize;
        let h = angle / halves as f64;
        let centre = segment.p0;
        let shrink = zig.angle.sin() / (zig.angle + h.abs()).sin();
        let at = |k: usize| {
            segment
                .pose_at(k as f64 / halves as f64)
                .zeta(EulerConvention::Xyz)
        };
        for k in 0..halves {
            let scale = if k % 2 == 0 { shrink } else { 1.0 / shrink };
            let (s, c) = h.sin_cos();
            let to: Vec<[f64; 2]> = (self.now.iter())
                .map(|p| {
                    let (x, y) = ((p.x - centre.x) * scale, (p.y - centre.y) * scale);
                    [centre.x + c * x - s * y, centre.y + s * x + c * y]
                })
                .collect();
            let directions: Vec<f64> = (self.now.iter().zip(&to))
                .map(|(p, e)| (e[1] - p.y).atan2(e[0] - p.x))
                .collect();
            let (from, next) = (at(k), at(k + 1));
            self.turn_to(&directions, &from);
            let leg = Segment::new(&from, &next, EulerConvention::Xyz);
            self.carry(leg, Motion::Leg { to, segment: 0 }, task);
            self.home.iter_mut().for_each(|yaw| *yaw += h);
        }
    }

    /// The bases turn in place to the yaws `to`, then settle.
    fn turn(&mut self, to: Vec<f64>, at: &Zeta) {
        let turn = (self.now.iter().zip(&to))
            .map(|(p, h)| (h - p.yaw).abs())
            .fold(0.0, f64::max);
        if turn <= 1e-6 {
            return;
        }
        let profile = turn_profile(turn, self.drive);
        let d = profile.duration();
        let turned: Vec<PlanarPose> = (self.now.iter().zip(&to))
            .map(|(p, h)| PlanarPose::new(p.x, p.y, *h))
            .collect();
        self.hold(at, Motion::Turn { to, profile }, d);
        self.now = turned;
        self.hold(at, Motion::Hold, TURN_SETTLE);
    }

    /// The EE's segment `seg`, the bases doing `motion` with it, timed
    /// within the task's and the drives' limits.
    fn carry(&mut self, mut seg: Segment, motion: Motion, task: &Task) {
        let (v, a) = carry_limits(&motion, &self.now, (self.drive, self.robot), task, &seg);
        seg.profile = trapezoid(v, a);
        let duration = seg.profile.duration();
        let segment = self.segments.len();
        let motion = match motion {
            Motion::Translate { d, .. } => Motion::Translate { d, segment },
            Motion::Leg { to, .. } => Motion::Leg { to, segment },
            m => m,
        };
        self.segments.push(seg);
        self.phases.push(Phase {
            t0: self.t,
            duration,
            start: self.now.clone(),
            motion: motion.clone(),
        });
        self.t += duration;
        self.now = moved(&self.now, &motion, 1.0);
    }
}

/// A turn in place by `angle` (the largest of the bases'): rest to rest.
fn turn_profile(angle: f64, drive: &Drive) -> Profile {
    trapezoid(TURN_SHARE * drive.max_turn_rate / angle, TURN_ACCEL / angle)
}

/// The heading of `direction` or its reverse, whichever is nearer the
/// base's heading in the formation, `home` (a base turned half round
/// would cross its cables), as the angle a turn from `yaw` ends at.
fn closest(yaw: f64, home: f64, direction: f64) -> f64 {
    let fwd = wrap_angle(direction - home);
    let back = wrap_angle(direction + std::f64::consts::PI - home);
    let h = home + if fwd.abs() <= back.abs() { fwd } else { back };
    yaw + wrap_angle(h - yaw)
}

/// A carry's speed and acceleration along its segment's s [1/s, 1/s^2]:
/// the EE's limits, and the drives' share at the farthest base.
fn carry_limits(
    motion: &Motion,
    bases: &[PlanarPose],
    (drive, robot): (&Drive, &Robot),
    task: &Task,
    seg: &Segment,
) -> (f64, f64) {
    let l = &task.limits;
    let (len, angle) = (seg.dp.norm(), seg.angle().abs());
    let mut v = f64::INFINITY;
    let mut a = f64::INFINITY;
    if len > 1e-9 {
        v = v.min(l.speed / len);
        a = a.min(l.accel / len);
    }
    if angle > 1e-9 {
        v = v.min(l.angular_speed / angle);
        a = a.min(l.angular_accel / angle);
    }
    match motion {
        Motion::Translate { d, .. } => {
            let planar = d[0].hypot(d[1]);
            v = v.min(DRIVE_SHARE * drive.max_speed / planar);
            a = a.min(DRIVE_SHARE * drive.max_accel / planar);
        }
        Motion::Leg { to, .. } => {
            let planar = (bases.iter().zip(to))
                .map(|(p, e)| (e[0] - p.x).hypot(e[1] - p.y))
                .fold(1e-9, f64::max);
            v = v.min(DRIVE_SHARE * drive.max_speed / planar);
            a = a.min(DRIVE_SHARE * drive.max_accel / planar);
            // The cables' change over the leg, reeled within the winches'.
            let reel = leg_reel(robot, bases, &moved(bases, motion, 1.0), seg);
            let w = &robot.winch_limits;
            v = v.min(WINCH_SHARE * w.max_speed / reel);
            a = a.min(WINCH_SHARE * w.max_accel / reel);
        }
        _ => {}
    }
    (v, a)
}

/// The most any cable's length changes over a leg from bases `from` to
/// `to` while the EE does `seg` [m] (1 mm at least; the IK of a checked
/// formation does not fail, and an unreachable end is the check's to
/// refuse).
fn leg_reel(robot: &Robot, from: &[PlanarPose], to: &[PlanarPose], seg: &Segment) -> f64 {
    let lengths = |bases: &[PlanarPose], s: f64| {
        let mut rig = Rig::new(robot, bases);
        let set = rig.set(&seg.pose_at(s));
        (rig.cables.iter())
            .map(|c| if set { c.length } else { f64::NAN })
            .collect::<Vec<f64>>()
    };
    let (a, b) = (lengths(from, 0.0), lengths(to, 1.0));
    (a.iter().zip(&b))
        .map(|(a, b)| (b - a).abs())
        .filter(|d| d.is_finite())
        .fold(1e-3, f64::max)
}

/// Rest to rest over s in [0, 1] at speed `v` and acceleration `a`
/// (trapezoidal, or triangular when it cannot reach `v`), on the grid the
/// time scaling uses (s'^2 at each point, constant s'' between).
fn trapezoid(v: f64, a: f64) -> Profile {
    let n = 200;
    let ds = 1.0 / n as f64;
    let x: Vec<f64> = (0..=n)
        .map(|k| {
            let s = k as f64 * ds;
            (2.0 * a * s).min(2.0 * a * (1.0 - s)).min(v * v).max(0.0)
        })
        .collect();
    let mut times = vec![0.0];
    for k in 0..n {
        let (v0, v1) = (x[k].sqrt(), x[k + 1].sqrt());
        times.push(times[k] + 2.0 * ds / (v0 + v1).max(1e-12));
    }
    Profile { x, times }
}

/// The bases `share` of the way through a carry from `from`.
fn moved(from: &[PlanarPose], motion: &Motion, share: f64) -> Vec<PlanarPose> {
    match motion {
        Motion::Translate { d, .. } => from
            .iter()
            .map(|p| PlanarPose::new(p.x + d[0] * share, p.y + d[1] * share, p.yaw))
            .collect(),
        Motion::Leg { to, .. } => (from.iter().zip(to))
            .map(|(p, e)| {
                let (x, y) = (p.x + (e[0] - p.x) * share, p.y + (e[1] - p.y) * share);
                PlanarPose::new(x, y, p.yaw)
            })
            .collect(),
        _ => from.to_vec(),
    }
}

/// Where the plan puts the bases at `t` [s from its start].
fn bases_at(phases: &[Phase], path: &Path, t: f64, out: &mut Vec<PlanarPose>) {
    let k = phases.partition_point(|p| p.t0 <= t).max(1) - 1;
    let p = &phases[k];
    let tau = (t - p.t0).clamp(0.0, p.duration);
    *out = match &p.motion {
        Motion::Hold => p.start.clone(),
        Motion::Turn { to, profile } => {
            let (s, _, _) = profile.at(tau);
            (p.start.iter().zip(to))
                .map(|(b, h)| PlanarPose::new(b.x, b.y, b.yaw + (h - b.yaw) * s))
                .collect()
        }
        Motion::Translate { segment, .. } | Motion::Leg { segment, .. } => {
            let Path::Segments(segments) = path else {
                unreachable!("a carried plan is segments")
            };
            let (s, _, _) = segments[*segment].profile.at(tau);
            moved(&p.start, &p.motion, s)
        }
    };
}

/// Each base's waypoints for its follower: where it starts, at the plan's
/// time zero (before it, and until then, it stands: a base that only knew
/// its first turn's end turned to it at once at its full rate, on
/// receiving the plan, while the cable commands already sent had it
/// standing: 20 mm of EE bounce over DDS); a turn and a carry every
/// [`WAYPOINT_STEP`] along their profiles, rest to rest as planned; a
/// hold's end.
fn waypoints(phases: &[Phase], path: &Path, n: usize) -> Vec<Vec<Waypoint>> {
    let mut out = vec![Vec::new(); n];
    let mut poses = Vec::new();
    let mut push = |t: f64, poses: &[PlanarPose]| {
        for (w, p) in out.iter_mut().zip(poses) {
            if w.last().is_none_or(|l: &Waypoint| t > l.t + 1e-9) {
                w.push(Waypoint {
                    t,
                    x: p.x,
                    y: p.y,
                    yaw: p.yaw,
                });
            }
        }
    };
    if let Some(first) = phases.first() {
        push(first.t0, &first.start);
    }
    for p in phases {
        let end = p.t0 + p.duration;
        if let Motion::Translate { .. } | Motion::Leg { .. } | Motion::Turn { .. } = p.motion {
            let steps = (p.duration / WAYPOINT_STEP).ceil().max(1.0) as usize;
            for k in 1..=steps {
                let t = p.t0 + p.duration * k as f64 / steps as f64;
                bases_at(phases, path, t.min(end - 1e-9), &mut poses);
                push(t, &poses);
            }
        } else {
            bases_at(phases, path, end - 1e-9, &mut poses);
            push(end, &poses);
        }
    }
    out
}

/// The bases' path lengths, summed [m].
fn travel(paths: &[Vec<Waypoint>], start: &[PlanarPose]) -> f64 {
    paths
        .iter()
        .zip(start)
        .map(|(w, s)| {
            let mut last = (s.x, s.y);
            w.iter()
                .map(|p| {
                    let d = (p.x - last.0).hypot(p.y - last.1);
                    last = (p.x, p.y);
                    d
                })
                .sum::<f64>()
        })
        .sum()
}

/// The site along `path` (its time from `t0` in the plan), the bases where
/// `at` puts them: the first broken bound as a refusal.
fn site_check(
    r: &Request,
    path: &Path,
    t0: f64,
    at: &dyn Fn(f64, &mut Vec<PlanarPose>),
    report: &mut PlanReport,
) -> Result<(), Refusal> {
    let (site, robot, margin, step) = (r.site, r.robot, r.task.margin, r.step);
    let (a, b) = path.span();
    let n = ((b - a) / step).ceil().max(1.0) as usize;
    let mut bases = Vec::new();
    for k in 0..=n {
        let t = (a + k as f64 * step).min(b);
        let state = path.state(t);
        at(t0 + t - a, &mut bases);
        let refuse = |quantity: &str, cables: Vec<u32>, value: f64, limit: f64| Refusal {
            t: t0 + t - a,
            pose: state.pose.zeta(EulerConvention::Xyz),
            quantity: quantity.into(),
            cables,
            value,
            limit,
        };
        if let Some((q, value)) = footprints(robot, &bases, site, report) {
            return Err(refuse(q, vec![], value, 0.0));
        }
        let mut rig = Rig::new(robot, &bases);
        if !rig.set(&state.pose) {
            return Err(refuse("reach", vec![], f64::NAN, f64::NAN));
        }
        if let Some((q, cable)) = cables_off(robot, &bases, &rig, &state.pose, site) {
            return Err(refuse(q, vec![cable], 0.0, 0.0));
        }
        let mut checker = Checker::new(robot, &bases, EulerConvention::Xyz, margin);
        let Some(tensions) = checker.tensions(&state) else {
            return Err(refuse("tension", vec![], f64::NAN, f64::NAN));
        };
        let (base, tip) = tipping(robot, &bases, &rig, &tensions);
        report.min_tipping_margin = report.min_tipping_margin.min(tip);
        if tip < 0.0 {
            let id = robot.bases[base].id;
            let r = refuse("tipping", vec![], tip, 0.0);
            return Err(Refusal {
                quantity: format!("tipping (base_{id})"),
                ..r
            });
        }
        report.samples += 1;
    }
    Ok(())
}

/// The footprints on the floor, off the obstacles and apart: the first
/// broken, (what, by how much).
fn footprints(
    robot: &Robot,
    bases: &[PlanarPose],
    site: &Site,
    report: &mut PlanReport,
) -> Option<(&'static str, f64)> {
    let prints: Vec<[[f64; 2]; 4]> = bases
        .iter()
        .zip(&robot.bases)
        .map(|(p, b)| site::footprint(b.footprint, p))
        .collect();
    for f in &prints {
        if let Some(floor) = &site.floor {
            let inside = floor.inside(f);
            report.min_floor_margin = report.min_floor_margin.min(inside);
            if inside < 0.0 {
                return Some(("floor (a base's footprint)", inside));
            }
        }
        if site.obstacles.iter().any(|o| site::overlap(f, &o.polygon)) {
            return Some(("obstacle (a base's footprint)", 0.0));
        }
    }
    for i in 0..prints.len() {
        for j in i + 1..prints.len() {
            if site::overlap(&prints[i], &prints[j]) {
                return Some(("bases (footprints overlap)", 0.0));
            }
        }
    }
    None
}

/// Every cable off the obstacles and off the other bases' bodies: the
/// first that is not, (what, its id).
fn cables_off(
    robot: &Robot,
    bases: &[PlanarPose],
    rig: &Rig,
    pose: &Pose,
    site: &Site,
) -> Option<(&'static str, u32)> {
    for (c, s) in rig.cables.iter().enumerate() {
        let anchor = pose.position + s.arm;
        // The cable stops short of its exit: it leaves its own base there.
        let exit = anchor + (s.exit - anchor) * (1.0 - 1e-6);
        for o in &site.obstacles {
            if site::segment_hits_prism(&anchor, &exit, &o.polygon, o.height) {
                return Some(("obstacle (a cable)", rig.ids[c]));
            }
        }
        for (b, (p, spec)) in bases.iter().zip(&robot.bases).enumerate() {
            if robot.cables[c].base == Some(b) {
                continue;
            }
            let body = site::footprint(spec.footprint, p);
            if site::segment_hits_prism(&anchor, &exit, &body, site::base_height(robot, b)) {
                return Some(("bases (a cable through another base)", rig.ids[c]));
            }
        }
    }
    None
}

/// The least tipping margin over the bases and whose it is
/// ([`crate::model::statics::tipping_margin`], the weight at
/// [`COM_HEIGHT`]).
fn tipping(robot: &Robot, bases: &[PlanarPose], rig: &Rig, tensions: &[f64]) -> (usize, f64) {
    let mut worst = (0, f64::INFINITY);
    for (b, (p, spec)) in bases.iter().zip(&robot.bases).enumerate() {
        let mine = (rig.cables.iter().zip(tensions).enumerate())
            .filter(|(c, _)| robot.cables[*c].base == Some(b))
            .map(|(_, (s, &t))| (s, t));
        let (margin, _) = statics::tipping_margin(spec, p, robot.gravity, COM_HEIGHT, mine);
        if margin < worst.1 {
            worst = (b, margin);
        }
    }
    worst
}

/// The EE's state along a plan at `t` (for pages and the master).
pub fn state_at(planned: &Planned, t: f64) -> State {
    match &planned.approach {
        Some(a) if t < a.span().1 => a.state(t),
        Some(a) => planned.path.state(t - a.span().1),
        None => planned.path.state(t),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::task::parse_task;

    const HOME: Zeta = [0.0, 0.0, 0.5, 0.0, 0.0, 0.0];
    const DRIVE: Drive = Drive {
        max_speed: 0.1,
        max_turn_rate: 1.0,
        max_accel: 0.5,
        rate: 50.0,
    };

    fn run(text: &str) -> (Result<Reconfigured, NoPlan>, Robot) {
        let task = parse_task(text, "t.yaml").unwrap();
        let robot = crate::node::fixtures::mcdpr();
        let site = task.reconfigure.clone().unwrap_or_default();
        let bases = robot.nominal_base_poses();
        let plan = plan(&Request {
            task: &task,
            site: &site,
            robot: &robot,
            bases: &bases,
            drive: &DRIVE,
            start: &HOME,
            step: 0.01,
        });
        (plan, robot)
    }

    const CARRY: &str = "margin: 0.2\nreconfigure: true\nfloor: {min: [-1.5, -1.5], max: [3.5, 1.5]}\nposes:\n  - [0, 0, 0.5, 0, 0, 0]\n  - [2, 0, 0.5, 0, 0, 0]\n";

    /// 2 m along x (parked, the EE leaves the workspace at x = 0.5 m): the
    /// bases turn 45 degrees to the x axis, carry the EE as one rigid
    /// formation and turn back; every base ends 2 m on, as it started.
    #[test]
    fn a_carry_beyond_the_parked_workspace_moves_the_bases_with_the_ee() {
        let (plan, robot) = run(CARRY);
        let p = plan.unwrap();
        assert_eq!(p.kind, "carried");
        let r = p.report;
        assert!((r.base_travel - 8.0).abs() < 1e-6, "{r:?}");
        assert!(r.min_margin > 0.2 && r.min_tipping_margin > 0.0, "{r:?}");
        assert!(r.min_floor_margin > 0.0, "{r:?}");
        // The carry at 0.8 of the drive's 0.1 m/s and the EE's 0.05: the
        // EE's limit; two 45-degree turns at 0.5 rad/s and their settles.
        assert!(
            r.duration > 40.0 + 2.0 * (2.0 * 0.785 + 2.0) && r.duration < 50.0,
            "{r:?}"
        );
        for (path, start) in p.base_paths.iter().zip(robot.nominal_base_poses()) {
            let end = path.last().unwrap();
            assert!((end.x - start.x - 2.0).abs() < 1e-9 && (end.y - start.y).abs() < 1e-9);
            assert!(wrap_angle(end.yaw - start.yaw).abs() < 1e-9, "{end:?}");
            assert!(path.windows(2).all(|w| w[1].t > w[0].t));
        }
        // While carried, each base keeps its place relative to the EE.
        let mid = r.duration / 2.0;
        let ee = state_at(&p.planned, mid).pose.position;
        let (w, b) = (&p.base_paths[0], robot.nominal_base_poses()[0]);
        let k = w.partition_point(|w| w.t <= mid);
        let (x, y) = (w[k].x - (b.x + ee.x), w[k].y - b.y);
        assert!(x.abs() < 0.03 && y.abs() < 1e-9, "{x} {y}");
    }

    #[test]
    fn a_task_the_parked_bases_can_do_leaves_them_parked() {
        let (plan, _) = run(
            "margin: 0.2\nreconfigure: true\nposes:\n  - [0, 0, 0.5, 0, 0, 0]\n  - [0.1, 0, 0.5, 0, 0, 0]\n",
        );
        let p = plan.unwrap();
        assert_eq!(p.kind, "parked");
        assert!(p.base_paths.iter().all(Vec::is_empty));
        assert_eq!(p.report.base_travel, 0.0);
    }

    /// No plan: each candidate says why, the first failing sample named.
    #[test]
    fn a_floor_too_small_an_obstacle_in_the_way_or_a_move_that_also_turns_is_refused() {
        let refused = |text: &str| run(text).0.expect_err("refused");
        let small = refused(&CARRY.replace("3.5, 1.5", "2.0, 1.5"));
        assert!(
            small.carried.contains("floor (a base's footprint)"),
            "{small}"
        );
        assert!(small.parked.contains("tension"), "{small}");
        // A pillar on base 1's lane (y = -0.8).
        let pillar = "obstacles:\n  - {polygon: [[1.5, -1.0], [1.7, -1.0], [1.7, -0.6], [1.5, -0.6]], height: 2.0}\n";
        let blocked = refused(&CARRY.replace("poses:", &format!("{pillar}poses:")));
        assert!(
            blocked.carried.contains("obstacle (a base's footprint)"),
            "{blocked}"
        );
        // A box under the EE's way, taller than the lower cables there.
        let tall = "obstacles:\n  - {polygon: [[0.15, -0.15], [0.45, -0.15], [0.45, 0.15], [0.15, 0.15]], height: 0.45}\n";
        let cable = refused(&CARRY.replace("poses:", &format!("{tall}poses:")));
        assert!(cable.carried.contains("obstacle (a cable)"), "{cable}");
        assert_eq!(cable.refusal.as_ref().unwrap().cables.len(), 1);
        let low = tall.replace("0.45}", "0.3}");
        assert!(
            run(&CARRY.replace("poses:", &format!("{low}poses:")))
                .0
                .is_ok()
        );
        let mixed = refused(
            "reconfigure: true\nposes:\n  - [0, 0, 0.5, 0, 0, 0]\n  - [2, 0, 0.5, 0, 0, 0.5]\n",
        );
        assert!(mixed.carried.contains("split it"), "{mixed}");
    }

    /// The EE's yaw 90 degrees in place (parked, 0.2 rad is out of reach):
    /// carried in zigzags, the formation turned with the EE, so every base
    /// ends where the next one started, facing as it did; the zigzag kept
    /// is the cheapest of those within 90 % of the best least margin,
    /// above 1 N here (45-degree legs left 0.23 N).
    #[test]
    fn a_yaw_turn_in_place_is_carried_in_zigzags_that_turn_the_formation() {
        let (plan, robot) = run(
            "margin: 0.2\nreconfigure: true\nposes:\n  - [0, 0, 0.5, 0, 0, 0]\n  - [0, 0, 0.5, 0, 0, 1.5707963267948966]\n",
        );
        let p = plan.unwrap();
        assert_eq!(p.kind, "carried");
        let r = &p.report;
        assert!(r.min_margin > 1.0 && r.min_tipping_margin > 0.0, "{r:?}");
        let start = robot.nominal_base_poses();
        for (i, path) in p.base_paths.iter().enumerate() {
            let (end, next) = (path.last().unwrap(), start[(i + 1) % start.len()]);
            let off = (end.x - next.x).hypot(end.y - next.y);
            assert!(off < 1e-6, "base {i} ends {off} m off");
            assert!(wrap_angle(end.yaw - next.yaw).abs() < 1e-6, "{end:?}");
        }
        let last = p.planned.path.state(p.planned.duration).pose;
        let yaw = last.zeta(EulerConvention::Xyz)[5];
        assert!((yaw - std::f64::consts::FRAC_PI_2).abs() < 1e-9, "{yaw}");
        // The cables reel within the share of the winches' speed a leg
        // plans with (by the bases' waypoints, 0.2 s apart, and the EE's
        // path at the same times; 10 % for the difference quotient).
        let lengths = |t: f64| {
            let bases: Vec<PlanarPose> = (p.base_paths.iter())
                .map(|w| crate::control::path::planned_pose(w, t).unwrap())
                .collect();
            let mut rig = Rig::new(&robot, &bases);
            assert!(rig.set(&p.planned.path.state(t).pose));
            rig.cables.iter().map(|c| c.length).collect::<Vec<f64>>()
        };
        let times: Vec<f64> = p.base_paths[0].iter().map(|w| w.t).collect();
        let fastest = (times.windows(2))
            .map(|w| {
                let (a, b) = (lengths(w[0]), lengths(w[1]));
                let reel = a
                    .iter()
                    .zip(&b)
                    .map(|(a, b)| (b - a).abs())
                    .fold(0.0, f64::max);
                reel / (w[1] - w[0])
            })
            .fold(0.0, f64::max);
        let share = WINCH_SHARE * robot.winch_limits.max_speed;
        assert!(
            fastest > 0.5 * share && fastest < 1.1 * share,
            "{fastest} m/s"
        );
    }
}
