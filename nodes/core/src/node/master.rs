//! The master's core [HTLCA Sect. 2.2-2.3]: the EE reference (a circle, a
//! pose received as a target, or a timed move), every base's estimated pose
//! as the moving exit points, IK + exact TDA [HTLCA Eqs. 9-11] for the
//! moment the command's control time ends, and one command per base.
//!
//! - The reference is planned for `now + control_time`: each command is
//!   due at its stamp + control time [HTLCA Sect. 2.4], so the master plans
//!   for then, and each base's pose is predicted that far ahead (by its
//!   planned path where it follows one, else by its odometry twist).
//! - A base whose odometry is silent for `base_timeout` is lost: the
//!   reference and the trajectory's clock stand still until it is back
//!   (moving the others would pull against its holding winches).
//! - A target or reference that is not finite or leaves the
//!   wrench-feasible workspace is refused; the last good plan goes on.

use serde::Serialize;

use super::frames::frame_name;
use super::ports::{Ports, Qos};
use super::task_run::{
    PlannedTask, TaskRefusal, TaskRequest, TaskRun, TaskUpdate, pose_from_lengths, validate,
};
use super::{Diagnostic, Level, PoseQ};
use crate::control::assumed_pose::Assumed;
use crate::control::ee_feedback::{EeFeedback, Step};
use crate::control::path::{Drive, Waypoint, follow, planned_pose, waypoints_from_flat};
use crate::control::planner::{Plan, Planner, Refusal};
use crate::control::trajectory::{Circle, quintic};
use crate::error::{Error, ParamsError};
use crate::model::{EulerConvention, PlanarPose, Robot};
use crate::params::{Parameters, Reader};
use crate::task::{BasesAt, Task, position_distance};
use crate::time::{Span, Stamp};
use nalgebra::MatrixXx6;

/// A driving base farther than this from its plan holds the fleet [m]
/// (its follower trails the plan by about a waypoint's step, 1 cm at 5
/// cm/s).
pub const PLAN_TOLERANCE: f64 = 0.02;

/// A base this far off its plan [m], standing (its speed under a tick's
/// change) for this many of its drive's ticks where its follower wants it
/// driving, is predicted stalled (where it stands): a base reversing
/// passes through that speed band in two ticks at most.
const STALL_OFF_PLAN: f64 = 0.002;
const STALL_TICKS: f64 = 2.5;

/// A base (its track `t`, at `at` s along `path`) standing off its plan
/// where its follower wants it driving (its drive blocked): it will stay
/// where it stands, not be where it would had it driven on (a stopped
/// base predicted 6 mm on is 5 N on these cables). At a leg's start a
/// base is on its plan.
fn stalled(drive: &Drive, path: &[Waypoint], at: f64, rate: f64, t: &Track) -> bool {
    let standing =
        (t.stood.zip(t.stamp)).is_some_and(|(s, now)| (now - s).secs() * drive.rate >= STALL_TICKS);
    if !standing {
        return false;
    }
    let dv = drive.max_accel / drive.rate;
    let limits = (drive.max_speed, drive.max_turn_rate);
    let (wanted, _) = follow(path, at, rate, &t.pose, limits);
    let off = planned_pose(path, at).map_or(0.0, |p| (p.x - t.pose.x).hypot(p.y - t.pose.y));
    wanted.abs() > 3.0 * dv && off > STALL_OFF_PLAN
}

/// A soft hold slows the trajectory's clock from full speed to a stop, and
/// back, over this long [s].
const SOFT_STOP: f64 = 0.5;

/// /ee_path's poses are this far apart in the task's time [s].
pub const PATH_STEP: f64 = 0.1;

/// The master node's parameters.
#[derive(Debug, Clone, PartialEq)]
pub struct MasterParams {
    /// Robot description file.
    pub robot: String,
    /// Command rate [Hz].
    pub rate: f64,
    /// Control time of each command [s] [HTLCA Sect. 2.4, t_c].
    pub control_time: f64,
    pub circle: Circle,
    /// The start pose is held this long after the first command before the
    /// circle begins [s]: the settling of the hanging EE under its
    /// controller (the metrics of a run start after it).
    pub hold_time: f64,
    /// Pretensioning [s]: the commands' tensions ramp from what the cables
    /// carry at the start to the TDA's; the trajectory waits (within the
    /// hold) until every cable is within [T_min, T_max], or until
    /// `pretension_timeout`.
    pub pretension_time: Span,
    pub pretension_timeout: Span,
    /// Bases with a path drive it from this long after pretensioning [s]
    /// (the commands' `drive_from`; the master predicts them parked until
    /// then): a base driving while its cables are still pretensioned
    /// strained them past what its loop catches (stiff cables, a lossy
    /// link: the fleet stopped on a slack cable, docs/EXPERIMENTS.md).
    pub drive_settle_time: Span,
    /// The bases run HTLCA (`htlca`, as theirs): pretensioning then sends
    /// the plan's lengths from the first command and ramps only the
    /// tensions, each base taking the difference to where its winches stand
    /// (the placement errors) as its starting correction. Length-only
    /// bases (false) get lengths ramped from the measured ones too.
    pub htlca: bool,
    /// Time to reach a pose received on /ee_target [s].
    pub move_time: f64,
    /// A base whose odometry is silent this long is lost.
    pub base_timeout: Span,
    /// Planned paths of driving bases, by base id (times from `drive_from`).
    pub base_paths: Vec<(u32, Vec<Waypoint>)>,
    /// The driving bases' follower, as theirs (`drive.*`): the master
    /// predicts a driving base by running it from the base's last odometry.
    /// The planned path alone missed how the follower takes each reversal
    /// (0.072 against 0.066 N moving; with 4x stiffer cables, seed 1, the
    /// fleet tripped on slack at the first one: docs/EXPERIMENTS.md).
    pub drive: Drive,
    /// TF: the fixed frame and the EE's (`frames.world`, `frames.ee`).
    pub frame_world: String,
    pub frame_ee: String,
    /// Time constant [s] of the EE's pose feedback from the cables'
    /// lengths (`control::ee_feedback`; 0: off): the plans' pose moves
    /// until the lengths put the EE at its reference.
    pub ee_feedback_tau: f64,
}

impl MasterParams {
    /// What may change while the node runs (set_parameters).
    pub const LIVE: &[&str] = &[
        "circle.centre",
        "circle.radius",
        "circle.period",
        "circle.ramp",
        "move_time",
    ];

    /// The circle checked as a path before it is drawn
    /// (`task::check_circle`, the bases parked, at the control period): a
    /// circle that would leave the robot's limits stops the node, or is
    /// refused as a parameter set, naming its field in `p`.
    pub fn check_circle(&self, p: &Parameters, robot: &Robot) -> Result<(), ParamsError> {
        let bases = robot.nominal_base_poses();
        let step = 1.0 / self.rate;
        match crate::task::check_circle(robot, &bases, &self.circle, step) {
            None => Ok(()),
            Some(r) => {
                // The winches' limits are the circle's speed: its period.
                let field = if r.quantity.starts_with("winch") {
                    "circle.period"
                } else if self.circle.radius > 0.0 {
                    "circle.radius"
                } else {
                    "circle.centre"
                };
                Err(p.error(field, format!("the circle leaves the robot's limits: {r}")))
            }
        }
    }

    pub fn from_params(p: &Parameters) -> Result<Self, ParamsError> {
        let r = Reader::new(p);
        let robot = r.string("robot", "params/robots/mcdpr_4base_8cable.yaml")?;
        let rate = r.f64_in("rate", 100.0, 1.0, 10_000.0)?;
        // Ten command periods: longer than a lossy link's delay, so a base
        // gets each target before it is due (at 50 ms delay and 5 % loss
        // two periods let a driving fleet go slack: docs/EXPERIMENTS.md);
        // each base reaches it on time by its stamp, so a long one costs no
        // lag in steady motion.
        let control_time = r.f64_in("control_time", 10.0 / rate, 1e-3, 10.0)?;
        let circle = Circle {
            centre: r.array("circle.centre", [0.0, 0.0, 0.5])?,
            radius: r.f64_in("circle.radius", 0.05, 0.0, 10.0)?,
            period: r.f64_in("circle.period", 10.0, 0.1, 1e6)?,
            ramp: r.f64_in("circle.ramp", 2.0, 1e-3, 1e6)?,
            orientation: [0.0; 3],
        };
        let hold_time = r.f64_in("hold_time", 2.0, 0.0, 1e6)?;
        let pretension_time = r.f64_in("pretension_time", 1.0, 0.0, 1e3)?;
        let pretension_timeout = r.span_in("pretension_timeout", 10.0, pretension_time, 1e4)?;
        let pretension_time = Span::from_secs(pretension_time);
        let drive_settle_time = r.span_in("drive_settle_time", 0.5, 0.0, 1e3)?;
        let htlca = r.bool("htlca", true)?;
        let move_time = r.f64_in("move_time", 2.0, 1e-3, 1e6)?;
        // Short: until then the other bases move on while the lost base's
        // winches hold, which strains its cables. Odometry comes at 50 Hz.
        let base_timeout = r.span_in("base_timeout", 0.2, 1e-3, 60.0)?;
        let mut base_paths = Vec::new();
        for (name, value) in r.family("base_paths.") {
            let id = name
                .strip_prefix("base_paths.base_")
                .and_then(|id| id.parse::<u32>().ok())
                .ok_or_else(|| r.error(&name, "expected base_paths.base_<id>"))?;
            let flat = match value {
                crate::params::ParamValue::DoubleArray(v) => v,
                crate::params::ParamValue::IntegerArray(v) => v.iter().map(|&x| x as f64).collect(),
                other => {
                    return Err(r.error(
                        &name,
                        format!("expected [t, x, y, yaw, ...], found {}", other.type_name()),
                    ));
                }
            };
            let path = waypoints_from_flat(&flat).ok_or_else(|| {
                r.error(
                    &name,
                    format!(
                        "expected [t, x, y, yaw, ...] with increasing t ({} numbers)",
                        flat.len()
                    ),
                )
            })?;
            base_paths.push((id, path));
        }
        let drive = super::drive_params(&r)?;
        let frame_world = frame_name(&r, "frames.world", "world")?;
        let frame_ee = frame_name(&r, "frames.ee", "ee")?;
        let ee_feedback_tau = r.f64_in("ee_feedback_tau", 1.0, 0.0, 1e3)?;
        r.finish()?;
        Ok(Self {
            robot,
            rate,
            control_time,
            circle,
            hold_time,
            pretension_time,
            pretension_timeout,
            drive_settle_time,
            htlca,
            move_time,
            base_timeout,
            base_paths,
            drive,
            frame_world,
            frame_ee,
            ee_feedback_tau,
        })
    }
}

/// A base's odometry (nav_msgs/Odometry of its EKF).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct OdometryIn {
    /// Index of the base in the robot file.
    pub base: usize,
    pub stamp: Stamp,
    pub x: f64,
    pub y: f64,
    /// Orientation quaternion (x, y, z, w).
    pub orientation: [f64; 4],
    /// Forward speed [m/s] and turn rate [rad/s].
    pub v: f64,
    pub w: f64,
}

/// A base's `cable_state`, its cables in their order: the lengths [m]
/// and the load cells' tensions [N].
#[derive(Debug, Clone, PartialEq)]
pub struct CableStateIn {
    pub base: usize,
    /// When the lengths were measured.
    pub stamp: Stamp,
    pub tensions: Vec<f64>,
    pub lengths: Vec<f64>,
}

/// A base's `tension_estimate` (friction-aware, the EE side's) [N].
#[derive(Debug, Clone, PartialEq)]
pub struct EstimateIn {
    pub base: usize,
    pub tensions: Vec<f64>,
}

#[derive(Debug, Clone, Copy, Default)]
pub struct MasterInputs<'a> {
    pub odometry: &'a [OdometryIn],
    /// Poses received on /ee_target.
    pub targets: &'a [PoseQ],
    pub cable_states: &'a [CableStateIn],
    /// The tension that counts for a base is its loop's: its estimate once
    /// it has sent one, else its load cells.
    pub estimates: &'a [EstimateIn],
    /// The fleet's emergency stop, when it changed (`/emergency_stop`).
    pub emergency_stop: Option<bool>,
}

/// One base's command [HTLCA Sect. 2.3]: its cables' target lengths and TDA
/// tensions, due at stamp + control time.
#[derive(Debug, Clone, PartialEq)]
pub struct BaseCommand {
    pub base: usize,
    pub stamp: Stamp,
    pub sequence: u64,
    /// Cable names (`cable_<id>`) in the base's order.
    pub names: Vec<String>,
    pub lengths: Vec<f64>,
    pub tensions: Vec<f64>,
    pub control_time: f64,
    /// Bases with a path drive it from this time on (None: hold).
    pub drive_from: Option<Stamp>,
    /// A base on a path: where the plan had it at the due time, and its
    /// lengths' gradients there (`CableCommand.base_pose`,
    /// `length_gradient`).
    pub assumed: Option<Assumed>,
}

/// What became of the running move (the /move_to goal).
#[derive(Debug, Clone, PartialEq)]
pub enum MoveUpdate {
    /// Share of the move's duration done.
    Progress(f64),
    Succeeded {
        position_error: f64,
    },
    Aborted(String),
}

/// Why a move was refused.
#[derive(Debug, Clone, PartialEq)]
pub enum MoveRefusal {
    NotFinite,
    BadDuration(f64),
    /// A task is running (cancel it first).
    Busy,
    Plan(Refusal),
}

impl std::fmt::Display for MoveRefusal {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::NotFinite => write!(f, "target pose is not finite"),
            Self::BadDuration(d) => write!(f, "duration {d} s is not positive"),
            Self::Busy => write!(f, "a task is running"),
            Self::Plan(r) => r.fmt(f),
        }
    }
}

/// A diagnostic-worthy event of the master.
#[derive(Debug, Clone, PartialEq)]
pub enum MasterEvent {
    OdometryRefused {
        base_id: u32,
    },
    BasesLost {
        ids: Vec<u32>,
    },
    BaseBack {
        base_id: u32,
        after: f64,
    },
    TargetRefused {
        target: [f64; 6],
        refusal: Refusal,
    },
    MoveRefused(MoveRefusal),
    TaskRefused(TaskRefusal),
    ReferenceRefused(Refusal),
    /// Pretensioning is over after `after` seconds; `in_band` false when it
    /// timed out with a cable out of [T_min, T_max].
    Pretensioned {
        after: f64,
        in_band: bool,
    },
    /// The fleet's emergency stop engaged (true) or released.
    EmergencyStop {
        engaged: bool,
    },
    /// These driving bases are off their plans (none: all back on them).
    BehindPlan {
        ids: Vec<u32>,
    },
}

impl MasterEvent {
    pub fn diagnostic(&self) -> Diagnostic {
        match self {
            Self::OdometryRefused { base_id } => Diagnostic::new(
                Level::Error,
                format!("refused non-finite odometry of base {base_id}"),
            ),
            Self::BasesLost { ids } => Diagnostic::new(
                Level::Warn,
                format!("no odometry from bases {ids:?}: holding the reference"),
            ),
            Self::BaseBack { base_id, after } => Diagnostic::new(
                Level::Ok,
                format!("base {base_id} is back after {after:.2} s"),
            ),
            Self::TargetRefused { target, refusal } => {
                Diagnostic::new(Level::Error, format!("refused /ee_target: {refusal}"))
                    .with("target", format!("{target:?}"))
            }
            Self::MoveRefused(r) => {
                Diagnostic::new(Level::Error, format!("refused /move_to goal: {r}"))
            }
            Self::TaskRefused(r) => {
                Diagnostic::new(Level::Error, format!("refused /follow_path goal: {r}"))
            }
            Self::ReferenceRefused(r) => {
                Diagnostic::new(Level::Error, format!("reference refused: {r}"))
            }
            Self::EmergencyStop { engaged: true } => Diagnostic::new(
                Level::Error,
                "emergency stop: the trajectory waits until it is released",
            ),
            Self::BehindPlan { ids } if ids.is_empty() => {
                Diagnostic::new(Level::Ok, "every base on its plan: the trajectory resumes")
            }
            Self::BehindPlan { ids } => Diagnostic::new(
                Level::Warn,
                format!(
                    "bases {ids:?} are more than {PLAN_TOLERANCE} m off their plans: the fleet holds"
                ),
            ),
            Self::EmergencyStop { engaged: false } => {
                Diagnostic::new(Level::Ok, "emergency stop released: the trajectory resumes")
            }
            Self::Pretensioned { after, in_band } => {
                if *in_band {
                    Diagnostic::new(
                        Level::Ok,
                        format!("pretensioned after {after:.2} s: every cable within its bounds"),
                    )
                } else {
                    Diagnostic::new(
                        Level::Warn,
                        format!(
                            "pretension timed out after {after:.2} s: a cable is out of its bounds"
                        ),
                    )
                }
            }
        }
    }
}

#[derive(Debug, Clone, Default)]
pub struct MasterOutputs {
    /// One per base, or none before the first good plan.
    pub commands: Vec<BaseCommand>,
    /// The reference of this instant (/ee_reference), once planned.
    pub reference: Option<[f64; 6]>,
    pub events: Vec<MasterEvent>,
    pub move_update: Option<MoveUpdate>,
    pub task_update: Option<TaskUpdate>,
    /// An accepted task's path (/ee_path), sampled along its time.
    pub path: Option<Vec<[f64; 6]>>,
    /// New paths for bases (index, waypoints in time from `drive_from`),
    /// for `/base_<i>/plan`.
    pub plans: Vec<(usize, Vec<Waypoint>)>,
}

/// A base's silence [s, the master's clock].
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct LostInterval {
    pub base: u32,
    pub from: f64,
    pub to: f64,
}

/// What the master did (its JSON summary).
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct MasterSummary {
    pub commands_sent: u64,
    pub references_refused: u64,
    pub odometry_refused: u64,
    pub targets_refused: u64,
    pub moves_accepted: u64,
    pub moves_refused: u64,
    pub moves_succeeded: u64,
    pub tasks_accepted: u64,
    pub tasks_refused: u64,
    pub tasks_succeeded: u64,
    pub tasks_canceled: u64,
    /// Tasks aborted: held longer than their `hold_timeout`, or a
    /// reference on the way refused.
    pub tasks_aborted: u64,
    pub final_reference: [f64; 6],
    pub bases_lost: Vec<LostInterval>,
    pub bases_lost_at_end: Vec<u32>,
    /// Stamp of the first command, and when the trajectory began (after
    /// the hold) [s].
    pub first_command: Option<f64>,
    pub trajectory_start: Option<f64>,
    /// How long pretensioning took [s].
    pub pretensioned_after: Option<f64>,
    /// Every emergency stop the master saw: (engaged at, released at) [s].
    pub emergency_stops: Vec<(f64, Option<f64>)>,
}

/// What a base told the master last.
#[derive(Debug, Clone, Copy)]
struct Track {
    pose: PlanarPose,
    v: f64,
    w: f64,
    /// The odometry's stamp (None: none yet).
    stamp: Option<Stamp>,
    /// When it was heard (None: not yet; the parked pose counts as fresh
    /// for one timeout from the first step).
    heard: Option<Stamp>,
    lost_since: Option<Stamp>,
    /// Since when its odometry says it stands (under a tick's speed change).
    stood: Option<Stamp>,
}

/// A live change of the circle, faded in with a quintic over `duration`
/// (the move time): a new centre or radius must not step the reference
/// the cables follow.
#[derive(Debug, Clone, Copy)]
struct Fade {
    to: Circle,
    /// Start on the trajectory's clock [s].
    t0: f64,
    duration: f64,
}

#[derive(Debug, Clone, Copy)]
struct Move {
    from: [f64; 6],
    to: [f64; 6],
    /// Start on the trajectory's clock [s].
    t0: f64,
    duration: f64,
    /// A /move_to goal (reports progress); false for an /ee_target.
    goal: bool,
}

/// A move's share done, its target, and whether it is a /move_to goal.
#[derive(Debug, Clone, Copy)]
struct Progress {
    done: f64,
    to: [f64; 6],
    goal: bool,
}

pub struct MasterCore {
    params: MasterParams,
    robot: Robot,
    planner: Planner,
    groups: Vec<Vec<usize>>,
    names: Vec<Vec<String>>,
    paths: Vec<Vec<Waypoint>>,
    tracks: Vec<Track>,
    /// Per base, the twist the last prediction gave each of its drive ticks
    /// (tick index from drive_from, v, w): where the next one picks up the
    /// drive's speed ramp (`Drive::max_accel`; the odometry's filtered
    /// speed lags a ramp) and the twist in effect between ticks.
    ramps: Vec<Vec<(i64, f64, f64)>>,
    /// First step; the trajectory's clock counts from it.
    started: Option<Stamp>,
    /// Time the trajectory stood still (lost bases).
    paused: Span,
    frozen_since: Option<Stamp>,
    /// Deactivated (a managed master): the trajectory's time stands still.
    held: bool,
    motion: Option<Move>,
    /// The running /follow_path task; it takes over from `motion`.
    task: Option<TaskRun>,
    /// When the task's last feedback went out.
    task_feedback: Option<Stamp>,
    /// An accepted task's path, out with the next step.
    pending_path: Option<Vec<[f64; 6]>>,
    /// A carried task's base paths (base index, waypoints), out with the
    /// next step on `/base_<i>/plan`.
    pending_plans: Vec<(usize, Vec<Waypoint>)>,
    /// Live changes of the circle still fading in, oldest first, from
    /// `faded_from`; the last one's circle is `params.circle`.
    fades: Vec<Fade>,
    faded_from: Circle,
    /// Per cable (robot order): the tension heard at the start (where the
    /// pretension ramp starts) and the latest.
    start_tensions: Vec<Option<f64>>,
    tensions: Vec<Option<f64>>,
    /// Per base: it sends a tension estimate (see [`MasterInputs::estimates`]).
    estimating: Vec<bool>,
    /// Per cable: the length heard before the ramp (where it starts).
    start_lengths: Vec<Option<f64>>,
    /// Per cable: the geometric length last heard.
    lengths: Vec<Option<f64>>,
    /// The EE's pose from those lengths against the reference, and the
    /// plans' offset that takes it there.
    feedback: EeFeedback,
    /// The pose the last plan was made at (the reference and the offset),
    /// and its lengths' Jacobian.
    last_planned: [f64; 6],
    plan_jacobian: MatrixXx6<f64>,
    /// When pretensioning began (every cable heard, or none in time).
    ramp_start: Option<Stamp>,
    pretensioned: bool,
    /// When the bases may drive their paths (`MasterParams::drive_settle_time`),
    /// moved on by every time the trajectory stood since (the paths wait
    /// with it: a fleet on hold holds its bases too).
    drive_from: Option<Stamp>,
    /// The first `drive_from`, and how long the trajectory had stood when
    /// it ran again after it.
    drive_origin: Option<Stamp>,
    stood_at_origin: Option<Span>,
    /// The driving bases off their plans (ids), as last reported.
    behind: Vec<u32>,
    /// The running task's bases drive the paths of its carried plan.
    carried: bool,
    /// How fast the trajectory's clock runs (1; down to 0 in a soft hold),
    /// and the last step's time.
    clock_rate: f64,
    last_step: Option<Stamp>,
    emergency_stop: bool,
    last_reference: [f64; 6],
    last_plan: Option<Plan>,
    /// Per base, where `last_plan` had it and its lengths' gradients there
    /// (bases on a path; None for the others).
    last_assumed: Vec<Option<Assumed>>,
    sequence: u64,
    out: MasterOutputs,
    /// Events between steps (refused moves), out with the next step.
    pending: Vec<MasterEvent>,
    summary: MasterSummary,
}

impl MasterCore {
    pub fn new(params: MasterParams, robot: Robot) -> Result<Self, Error> {
        let n_cables = robot.cables.len();
        let planner = Planner::new(robot.clone(), EulerConvention::Xyz);
        let nb = robot.bases.len();
        let groups: Vec<Vec<usize>> = (0..nb).map(|b| planner.cables_of_base(b)).collect();
        let names = groups
            .iter()
            .map(|g| {
                g.iter()
                    .map(|&c| format!("cable_{}", robot.cables[c].id))
                    .collect()
            })
            .collect();
        let paths = robot
            .bases
            .iter()
            .map(|b| {
                params
                    .base_paths
                    .iter()
                    .find(|(id, _)| *id == b.id)
                    .map(|(_, p)| p.clone())
                    .unwrap_or_default()
            })
            .collect();
        let tracks: Vec<Track> = robot
            .nominal_base_poses()
            .into_iter()
            .map(|pose| Track {
                pose,
                v: 0.0,
                w: 0.0,
                stamp: None,
                heard: None,
                lost_since: None,
                stood: None,
            })
            .collect();
        let last_reference = params.circle.pose(0.0);
        let faded_from = params.circle;
        let feedback = EeFeedback::new(n_cables, params.ee_feedback_tau);
        Ok(Self {
            params,
            robot,
            planner,
            groups,
            names,
            paths,
            ramps: vec![Vec::new(); tracks.len()],
            tracks,
            started: None,
            paused: Span::ZERO,
            frozen_since: None,
            held: false,
            motion: None,
            task: None,
            task_feedback: None,
            pending_path: None,
            pending_plans: Vec::new(),
            fades: Vec::new(),
            faded_from,
            start_tensions: vec![None; n_cables],
            start_lengths: vec![None; n_cables],
            lengths: vec![None; n_cables],
            feedback,
            last_planned: last_reference,
            plan_jacobian: MatrixXx6::zeros(0),
            ramp_start: None,
            tensions: vec![None; n_cables],
            estimating: vec![false; nb],
            pretensioned: false,
            drive_from: None,
            drive_origin: None,
            stood_at_origin: None,
            behind: Vec::new(),
            carried: false,
            clock_rate: 1.0,
            last_step: None,
            emergency_stop: false,
            last_reference,
            last_plan: None,
            last_assumed: Vec::new(),
            sequence: 0,
            out: MasterOutputs::default(),
            pending: Vec::new(),
            summary: MasterSummary::default(),
        })
    }

    /// The robot as the master sees it: the EE at its last reference, the
    /// bases at their estimates, the tensions last heard.
    pub fn scene(&self) -> super::scene::Scene {
        let bases: Vec<PlanarPose> = self.tracks.iter().map(|t| t.pose).collect();
        super::scene::scene(&self.robot, &self.last_reference, &bases, &self.tensions)
    }

    /// What the last step gave.
    /// The master's status, its heartbeat on /diagnostics: the bases
    /// (every one heard, or which are lost), the tension distribution (the
    /// last plan's least margin to [T_min, T_max], ERROR before a feasible
    /// one), and the motion (pretensioning, stopped, a task or a move
    /// running, the circle or holding).
    pub fn status(&self, now: Stamp) -> Vec<Diagnostic> {
        let lost: Vec<u32> = (self.tracks.iter().enumerate())
            .filter(|(_, t)| self.silent(t, now))
            .map(|(b, _)| self.robot.bases[b].id)
            .collect();
        let bases = if lost.is_empty() {
            Diagnostic::new(Level::Ok, "every base heard")
        } else {
            Diagnostic::new(
                Level::Warn,
                format!("no odometry from bases {lost:?}: holding"),
            )
        };
        let tda = match &self.last_plan {
            None => Diagnostic::new(Level::Error, "no feasible tension distribution yet"),
            Some(plan) => {
                let margin = (plan.tensions.iter().zip(&self.robot.cables))
                    .map(|(t, c)| (t - c.tension_min).min(c.tension_max - t))
                    .fold(f64::INFINITY, f64::min);
                Diagnostic::new(Level::Ok, format!("least tension margin {margin:.3} N"))
                    .with("min_margin_n", format!("{margin:.4}"))
            }
        };
        let motion = if self.emergency_stop {
            Diagnostic::new(Level::Error, "emergency stop: holding")
        } else if self.held {
            Diagnostic::new(Level::Ok, "deactivated: holding")
        } else if !self.pretensioned {
            Diagnostic::new(Level::Ok, "pretensioning")
        } else if self.task.is_some() {
            Diagnostic::new(Level::Ok, "running a task")
        } else if self.motion.is_some() {
            Diagnostic::new(Level::Ok, "moving to a pose")
        } else {
            Diagnostic::new(Level::Ok, "following the reference")
        };
        vec![
            bases.of("bases"),
            tda.of("tda"),
            motion.of("motion"),
            self.feedback_status().of("ee_feedback"),
        ]
    }

    /// The EE pose feedback: correcting (the EE's error by the lengths,
    /// the offset), stopped, or waiting and for what. A cable's lengths
    /// stamped off the master's clock (hosts' clocks not synchronised) or
    /// a zero missed (off for good) are WARN.
    fn feedback_status(&self) -> Diagnostic {
        let offset = self.feedback.offset();
        let norm = |v: &[f64]| v.iter().map(|x| x * x).sum::<f64>().sqrt();
        let (level, text) = match (self.feedback.error(), self.feedback.holding()) {
            _ if self.params.ee_feedback_tau <= 0.0 => {
                (Level::Ok, "off (ee_feedback_tau 0)".to_string())
            }
            (Some(d), _) => (
                Level::Ok,
                format!(
                    "EE {:.2} mm off its reference by the lengths",
                    1e3 * norm(&d[..3])
                ),
            ),
            (None, None) => (Level::Ok, "not started".to_string()),
            (None, Some(h)) => self.holding_text(h),
        };
        Diagnostic::new(level, text)
            .with("offset_mm", format!("{:.3}", 1e3 * norm(&offset[..3])))
            .with("offset_rad", format!("{:.4}", norm(&offset[3..])))
    }

    fn holding_text(&self, h: crate::control::ee_feedback::Holding) -> (Level, String) {
        use crate::control::ee_feedback::Holding;
        let cable = |c: usize| format!("cable_{}", self.robot.cables[c].id);
        match h {
            Holding::Stopped => (Level::Ok, "stopped: a base has a path".to_string()),
            Holding::NoPlan => (Level::Ok, "waiting for a plan".to_string()),
            Holding::NoZero => {
                let why = (self.feedback.missed_zero())
                    .filter(|m| *m != Holding::NoZero)
                    .map_or(String::new(), |m| {
                        format!(" (last: {})", self.holding_text(m).1)
                    });
                let text = "off: the cables' lengths were not all heard while the start \
                            pose was held";
                (Level::Warn, format!("{text}{why}"))
            }
            Holding::NotHeard { cable: c } => {
                (Level::Ok, format!("waiting for {}'s length", cable(c)))
            }
            Holding::Stale { cable: c, age } => (
                Level::Warn,
                format!(
                    "holding: {}'s length stamped {age:.3} s before the master's clock \
                     (a silent base, or its host's clock behind)",
                    cable(c)
                ),
            ),
            // Heard before the oldest plan kept: plans have just begun.
            Holding::Unplanned { cable: c, ahead } if ahead <= 0.0 => (
                Level::Ok,
                format!("waiting for plans as old as {}'s length", cable(c)),
            ),
            Holding::Unplanned { cable: c, ahead } => (
                Level::Warn,
                format!(
                    "holding: {}'s length stamped {ahead:+.3} s from the master's clock, \
                     after the plans sent (synchronise the hosts' clocks)",
                    cable(c)
                ),
            ),
            Holding::Singular => (
                Level::Warn,
                "holding: the lengths do not fix the EE's pose".to_string(),
            ),
        }
    }

    pub fn outputs(&self) -> &MasterOutputs {
        &self.out
    }

    /// A managed master's deactivation at `now`: the trajectory's time
    /// stops here (the next step commands where the EE is due now, again
    /// and again: the bases hold), until [`MasterCore::activate`].
    pub fn deactivate(&mut self, now: Stamp) {
        self.held = true;
        self.frozen_since.get_or_insert(now);
    }

    /// Activated again: the trajectory goes on from where it stopped (once
    /// the bases are heard again, as after a lost base).
    pub fn activate(&mut self) {
        self.held = false;
    }

    pub fn params(&self) -> &MasterParams {
        &self.params
    }

    /// Takes the [`MasterParams::LIVE`] values of `p` at `now`: the move
    /// time for the next move, and a new circle, which the reference fades
    /// into over the move time. The rest of `p` is not looked at.
    pub fn set_live(&mut self, p: &MasterParams, now: Stamp) {
        self.params.move_time = p.move_time;
        if p.circle != self.params.circle {
            let t0 = self.trajectory_time(now);
            self.drop_faded(t0);
            if self.fades.is_empty() {
                self.faded_from = self.params.circle;
            }
            self.fades.push(Fade {
                to: p.circle,
                t0,
                duration: p.move_time,
            });
            self.params.circle = p.circle;
        }
    }

    /// Fades done by trajectory time `t` become the circle they start from.
    fn drop_faded(&mut self, t: f64) {
        while let Some(f) = self.fades.first().filter(|f| t >= f.t0 + f.duration) {
            self.faded_from = f.to;
            self.fades.remove(0);
        }
    }

    pub fn summary(&self) -> MasterSummary {
        let mut s = self.summary.clone();
        s.final_reference = self.last_reference;
        s.bases_lost_at_end = self
            .tracks
            .iter()
            .enumerate()
            .filter(|(_, t)| t.lost_since.is_some())
            .map(|(b, _)| self.robot.bases[b].id)
            .collect();
        s
    }

    /// The trajectory's clock at `now` [s] (standing still while bases
    /// are lost).
    fn trajectory_time(&self, now: Stamp) -> f64 {
        (self.frozen_since.unwrap_or(now) - self.paused - self.started.unwrap_or(now)).secs()
    }

    /// The EE reference at trajectory time `t`, and how far the move is.
    fn reference_at(&self, t: f64) -> ([f64; 6], Option<Progress>) {
        if let Some(task) = &self.task {
            return (task.reference(t), None);
        }
        match self.motion {
            Some(m) => {
                let u = ((t - m.t0) / m.duration).clamp(0.0, 1.0);
                let s = quintic(u);
                let r = std::array::from_fn(|k| m.from[k] + (m.to[k] - m.from[k]) * s);
                (
                    r,
                    Some(Progress {
                        done: u,
                        to: m.to,
                        goal: m.goal,
                    }),
                )
            }
            None => {
                let tc = (t - self.params.hold_time).max(0.0);
                let mut r = self.faded_from.pose(tc);
                if self.fades.is_empty() {
                    r = self.params.circle.pose(tc);
                }
                for f in &self.fades {
                    let s = quintic((t - f.t0) / f.duration);
                    let to = f.to.pose(tc);
                    r = std::array::from_fn(|k| r[k] + (to[k] - r[k]) * s);
                }
                (r, None)
            }
        }
    }

    /// The trajectory's clock at `now`: it stands while a base is lost, the
    /// stop is engaged, pretensioning goes on or the master is deactivated;
    /// it slows down and up in a soft hold; the bases' `drive_from` moves
    /// on with it.
    fn run_clock(&mut self, now: Stamp) {
        // While bases are lost, the fleet is stopped or the cables are not
        // tensioned yet, time stands still for the trajectory (on release
        // it resumes where the bases hold).
        let frozen = self.tracks.iter().any(|t| self.silent(t, now))
            || self.emergency_stop
            || !self.pretensioned
            || self.held;
        if frozen {
            self.frozen_since.get_or_insert(now);
        } else if let Some(f) = self.frozen_since.take() {
            self.paused += now - f;
        }
        // A carrying fleet whose base fell behind, or a cable out of its
        // bounds, holds smoothly: the trajectory's clock slows to a stop
        // over SOFT_STOP and starts again the same way (a stop within a
        // period asks the winches for more than they give).
        let behind = !self.behind_plan().is_empty();
        let hold = behind || (self.carrying() && self.live_margin() <= 0.0);
        let dt = self.last_step.map_or(0.0, |l| (now - l).secs().max(0.0));
        self.last_step = Some(now);
        let slew = dt / SOFT_STOP;
        self.clock_rate = match hold {
            true => (self.clock_rate - slew).max(0.0),
            false => (self.clock_rate + slew).min(1.0),
        };
        if !frozen {
            self.paused += Span::from_secs(dt * (1.0 - self.clock_rate));
        }
        if let Some(origin) = self.drive_origin {
            let stood = self.paused + self.frozen_since.map_or(Span::ZERO, |f| now - f);
            let before = *self.stood_at_origin.get_or_insert(stood);
            self.drive_from = Some(origin + (stood - before));
        }
    }

    /// Where each base will be when a command sent now is due: its estimate
    /// (older than now by its transport) moved by its planned path over
    /// that time where it follows one, else by its twist; a silent base is
    /// not extrapolated.
    fn predicted(&mut self, now: Stamp) -> Vec<PlanarPose> {
        let mut ramps = std::mem::take(&mut self.ramps);
        let poses = self
            .tracks
            .iter()
            .zip(&mut ramps)
            .enumerate()
            .map(|(b, (t, ramp))| {
                let Some(stamp) = t.stamp.filter(|_| !self.silent(t, now)) else {
                    return t.pose;
                };
                let lead = (now - stamp).max(Span::ZERO).min(self.params.base_timeout)
                    + Span::from_secs(self.params.control_time);
                let path = &self.paths[b];
                if path.is_empty() {
                    return t.pose.advanced(t.v, t.w, lead.secs());
                }
                // The base's own follower on its drive ticks, in time from
                // when the bases may drive (the paths' time zero).
                let drive = &self.params.drive;
                // The paths' time runs at the trajectory clock's pace.
                let rate = self.clock_rate;
                let mut pose = t.pose;
                let Some(from) = self.drive_from else {
                    return pose;
                };
                let (mut at, end) = ((stamp - from).max(Span::ZERO), stamp + lead - from);
                if stalled(drive, path, at.secs(), rate, t) {
                    ramp.clear();
                    return t.pose;
                }
                let period = drive.period();
                let index = |tick: Span| tick.ticks(period);
                // What the last prediction gave a tick, unless the odometry
                // says otherwise by more than two ticks' change (the base
                // stopped, or nothing was predicted): then the odometry's.
                let remembered = |k: i64| {
                    ramp.iter()
                        .find(|e| e.0 == k)
                        .filter(|e| (e.1 - t.v).abs() <= 2.0 * drive.max_accel / drive.rate)
                        .map(|&(_, v, w)| (v, w))
                };
                let first = index(drive.tick(at));
                // The ramp goes on from the tick before's speed.
                let mut speed = remembered(first - 1).map_or(t.v, |(v, _)| v);
                // Between ticks, the twist the base set at the tick (from
                // its pose then, not the estimate's now).
                let mut carried =
                    remembered(first).filter(|&(_, w)| w.is_finite() && at > drive.tick(at));
                // Refilled in place: its buffer serves every cycle. The tick
                // before's entry has its speed only (no twist to carry, if
                // an older estimate comes in next).
                ramp.clear();
                ramp.push((first - 1, speed, f64::NAN));
                while at < end {
                    let tick = drive.tick(at);
                    let next = (tick + period).min(end);
                    let (v, w) = carried
                        .take()
                        .unwrap_or_else(|| drive.follow(path, tick.secs(), rate, &pose, speed));
                    ramp.push((index(tick), v, w));
                    pose = pose.advanced(v, w, (next - at).secs());
                    speed = v;
                    at = next;
                }
                pose
            })
            .collect();
        self.ramps = ramps;
        poses
    }

    /// For each base on a path, where `predicted` has it and its cables'
    /// gradients at `reference`: the base moves its lengths by where it is
    /// against that (its drive blocked, or off the prediction;
    /// `control::assumed_pose`). Parked bases get none.
    fn assumed(&mut self, reference: &[f64; 6], predicted: &[PlanarPose]) -> Vec<Option<Assumed>> {
        if self.paths.iter().all(|p| p.is_empty()) {
            return Vec::new();
        }
        let Some(gradients) = self.planner.length_gradients(reference, predicted) else {
            return Vec::new();
        };
        (self.groups.iter().enumerate())
            .map(|(b, cables)| {
                let p = predicted[b];
                (!self.paths[b].is_empty()).then(|| Assumed {
                    pose: [p.x, p.y, p.yaw],
                    gradient: cables.iter().map(|&c| gradients[c]).collect(),
                })
            })
            .collect()
    }

    fn silent(&self, t: &Track, now: Stamp) -> bool {
        let heard = t.heard.or(self.started).unwrap_or(now);
        now - heard > self.params.base_timeout
    }

    /// Checks a pose against the workspace with the bases where they are.
    fn check(&mut self, target: &[f64; 6]) -> Result<Result<(), Refusal>, Error> {
        let bases: Vec<PlanarPose> = self.tracks.iter().map(|t| t.pose).collect();
        Ok(self.planner.plan(target, &bases)?.map(|_| ()))
    }

    /// A /move_to goal: the reference moves to `target` within `duration`.
    /// Accepted (the running move is replaced) or refused with the reason.
    pub fn request_move(
        &mut self,
        target: &PoseQ,
        duration: f64,
        now: Stamp,
    ) -> Result<Result<(), MoveRefusal>, Error> {
        let refused = |s: &mut Self, r: MoveRefusal| {
            s.summary.moves_refused += 1;
            s.pending.push(MasterEvent::MoveRefused(r.clone()));
            Ok(Err(r))
        };
        let Some(zeta) = target.zeta() else {
            return refused(self, MoveRefusal::NotFinite);
        };
        if !(duration.is_finite() && duration > 0.0) {
            return refused(self, MoveRefusal::BadDuration(duration));
        }
        if self.task.is_some() {
            return refused(self, MoveRefusal::Busy);
        }
        if let Err(r) = self.check(&zeta)? {
            return refused(self, MoveRefusal::Plan(r));
        }
        self.summary.moves_accepted += 1;
        self.motion = Some(Move {
            from: self.last_reference,
            to: zeta,
            t0: self.trajectory_time(now),
            duration,
            goal: true,
        });
        Ok(Ok(()))
    }

    /// A /follow_path goal: checked along its whole timed path (from where
    /// the reference will be when it starts, bases where they are), then
    /// run after the hold; or refused with the reason, nothing moving. The
    /// planning within this call: [`Self::prepare_task`],
    /// [`TaskRequest::plan`] and [`Self::accept_task`] in one.
    pub fn request_task(
        &mut self,
        task: &Task,
        now: Stamp,
    ) -> Result<crate::task::Outcome, TaskRefusal> {
        let request = self.prepare_task(task, now, 0.0)?;
        self.accept_task(request.plan(), now)
    }

    /// A goal taken in for planning: refused at once if it is no task, the
    /// stop is engaged, a base is silent or a task or a move runs; else
    /// what its planning needs, the task to start `lead` [s] after the
    /// first reference not yet sent (the planning's time, where it runs
    /// off the control loop; the start is pulled in if the reference holds
    /// when it is accepted).
    pub fn prepare_task(
        &mut self,
        task: &Task,
        now: Stamp,
        lead: f64,
    ) -> Result<TaskRequest, TaskRefusal> {
        if let Err(why) = validate(task) {
            return self.refuse_task(TaskRefusal::BadGoal(why));
        }
        self.can_take_task(now)?;
        let tt = self.trajectory_time(now);
        // The bases are commanded `control_time` ahead of today: the task
        // starts at the first reference not yet sent.
        let t0 = (tt + self.params.control_time + lead).max(self.params.hold_time);
        Ok(TaskRequest {
            task: task.clone(),
            robot: self.robot.clone(),
            bases: self.tracks.iter().map(|t| t.pose).collect(),
            moving: self.bases_along(now, t0 - tt),
            start: self.reference_at(t0).0,
            step: 1.0 / self.params.rate,
            drive: self.params.drive,
            t0,
        })
    }

    /// A task's planning's result, taken at `now`: refused if it was (or if
    /// since the stop was engaged, a base fell silent, or the reference
    /// left the task's start); else the task runs from its start (earlier,
    /// if the reference holds till then and no base drives), a carried
    /// plan's paths sent to the bases on the next step.
    pub fn accept_task(
        &mut self,
        planned: Result<PlannedTask, TaskRefusal>,
        now: Stamp,
    ) -> Result<crate::task::Outcome, TaskRefusal> {
        let p = match planned {
            Ok(p) => p,
            Err(r) => return self.refuse_task(r),
        };
        self.can_take_task(now)?;
        let tt = self.trajectory_time(now);
        let earliest = (tt + self.params.control_time).max(self.params.hold_time);
        let holds = !p.moving && self.reference_holds(earliest, p.t0.max(earliest), &p.start);
        let t0 = match (holds, p.t0 >= earliest) {
            (true, _) => earliest,
            (false, true) => p.t0,
            (false, false) => return self.refuse_task(TaskRefusal::Late(earliest - p.t0)),
        };
        self.carried = p.base_paths.is_some();
        if let Some(paths) = &p.base_paths {
            let shift = self.path_shift(now, t0 - tt);
            for (b, path) in paths.iter().enumerate() {
                let shifted: Vec<Waypoint> = (path.iter())
                    .map(|w| Waypoint {
                        t: w.t + shift,
                        ..*w
                    })
                    .collect();
                self.paths[b].clone_from(&shifted);
                self.pending_plans.push((b, shifted));
            }
        }
        self.summary.tasks_accepted += 1;
        let run = TaskRun::new(&p.task, &self.robot, p.planned, t0);
        self.pending_path = Some(run.samples(PATH_STEP));
        self.task = Some(run);
        self.task_feedback = None;
        Ok(p.outcome)
    }

    /// A refusal, counted and reported.
    fn refuse_task<T>(&mut self, r: TaskRefusal) -> Result<T, TaskRefusal> {
        self.summary.tasks_refused += 1;
        self.pending.push(MasterEvent::TaskRefused(r.clone()));
        Err(r)
    }

    /// Whether a task may start now: no stop, no base silent, no task and
    /// no move running (the hold a finished task leaves is none).
    fn can_take_task(&mut self, now: Stamp) -> Result<(), TaskRefusal> {
        if self.emergency_stop {
            return self.refuse_task(TaskRefusal::EmergencyStop);
        }
        let lost: Vec<u32> = (self.tracks.iter().enumerate())
            .filter(|(_, t)| self.silent(t, now))
            .map(|(b, _)| self.robot.bases[b].id)
            .collect();
        if !lost.is_empty() {
            return self.refuse_task(TaskRefusal::BasesLost(lost));
        }
        if self.task.is_some() {
            return self.refuse_task(TaskRefusal::Busy("another task"));
        }
        let tt = self.trajectory_time(now);
        if let Some(m) = self.motion
            && m.from != m.to
            && tt < m.t0 + m.duration
        {
            return self.refuse_task(TaskRefusal::Busy("a move"));
        }
        Ok(())
    }

    /// The reference stands at `at` over trajectory times [a, b] (sampled
    /// at the control period).
    fn reference_holds(&self, a: f64, b: f64, at: &[f64; 6]) -> bool {
        let step = 1.0 / self.params.rate;
        let n = ((b - a) / step).ceil() as usize;
        (0..=n).all(|k| self.reference_at((a + k as f64 * step).min(b)).0 == *at)
    }

    /// The bases' paths' time [s from `drive_from`] when a task starts
    /// `lead` [s] of trajectory time from now: before pretensioning the
    /// trajectory's clock stands, and the bases drive from
    /// `drive_settle_time` after it resumes.
    fn path_shift(&self, now: Stamp, lead: f64) -> f64 {
        match self.drive_from {
            Some(from) => (now - from).secs() + lead,
            None => lead - self.params.drive_settle_time.secs(),
        }
    }

    /// Where the bases will be along a task that starts `lead` [s] of
    /// trajectory time from now, for its check: a base with a path where
    /// the path puts it then (its follower tracks it), the others where
    /// they are. None when no base has a path.
    fn bases_along(&self, now: Stamp, lead: f64) -> Option<BasesAt> {
        let shift = self.path_shift(now, lead);
        let parked: Vec<PlanarPose> = self.tracks.iter().map(|t| t.pose).collect();
        let paths: Vec<(usize, Vec<Waypoint>)> = (self.params.base_paths.iter())
            .filter_map(|(id, path)| {
                let b = self.robot.bases.iter().position(|b| b.id == *id)?;
                Some((b, path.clone()))
            })
            .collect();
        if paths.is_empty() {
            return None;
        }
        Some(Box::new(move |tau, out| {
            out.clone_from(&parked);
            for (b, path) in &paths {
                if let Some(p) = planned_pose(path, shift + tau) {
                    out[*b] = p;
                }
            }
        }))
    }

    /// Cancels the running task: it stops along its path within the EE's
    /// and the winches' acceleration limits, then holds. False: none runs.
    pub fn cancel_task(&mut self, now: Stamp) -> bool {
        // References up to `control_time` ahead were sent: the stop starts
        // after them.
        let t = self.trajectory_time(now) + self.params.control_time;
        let bases: Vec<PlanarPose> = self.tracks.iter().map(|t| t.pose).collect();
        match self.task.as_mut() {
            Some(task) => {
                task.cancel(t, &self.robot, &bases);
                true
            }
            None => false,
        }
    }

    /// Where the EE is, near `reference`: by the pose feedback's error
    /// (the lengths' change since the start) while it runs, else fitted to
    /// the lengths (off by the geometry's error: 5 mm on misplaced bases).
    fn ee_estimate(&self, reference: &[f64; 6]) -> Option<[f64; 6]> {
        match self.feedback.error() {
            Some(d) => Some(std::array::from_fn(|k| reference[k] + d[k])),
            None => self.estimated_pose(reference),
        }
    }

    /// The EE's pose from the cables' lengths last heard (None: not all
    /// heard, or no fit).
    fn estimated_pose(&self, guess: &[f64; 6]) -> Option<[f64; 6]> {
        let lengths: Option<Vec<f64>> = self.lengths.iter().copied().collect();
        let bases: Vec<PlanarPose> = self.tracks.iter().map(|t| t.pose).collect();
        pose_from_lengths(&self.robot, &bases, &lengths?, guess)
    }

    /// The running task after this step's plan: its least tension margin,
    /// feedback every 0.1 s, and at its end (or its stop's) the result and
    /// a hold where it ended.
    fn follow_task(&mut self, tt: f64, now: Stamp) {
        let Some(task) = self.task.as_mut() else {
            return;
        };
        if let Some(plan) = &self.last_plan {
            let margin = (self.robot.cables.iter().zip(&plan.tensions))
                .map(|(c, &t)| (t - c.tension_min).min(c.tension_max - t))
                .fold(f64::INFINITY, f64::min);
            task.min_margin = task.min_margin.min(margin);
        }
        let (time, reference) = (task.task_time(tt), task.reference(tt));
        let (done, canceled, last, min_margin) = (
            task.done(tt),
            task.stop.is_some(),
            task.last_pose,
            task.min_margin,
        );
        let pose_index = task.pose_index(time);
        if done {
            let pose = self.ee_estimate(&reference).unwrap_or(reference);
            self.out.task_update = Some(TaskUpdate::Finished {
                canceled,
                time,
                pose,
                min_margin,
                final_error: position_distance(&pose, &last),
            });
            match canceled {
                true => self.summary.tasks_canceled += 1,
                false => self.summary.tasks_succeeded += 1,
            }
            self.hold(reference, tt);
        } else if self
            .task_feedback
            .is_none_or(|f| now - f >= Span::from_secs(0.1))
        {
            self.task_feedback = Some(now);
            let tracking_error = self
                .ee_estimate(&reference)
                .map_or(f64::NAN, |e| position_distance(&e, &reference));
            self.out.task_update = Some(TaskUpdate::Feedback {
                time,
                pose_index,
                min_margin,
                tracking_error,
            });
        }
    }

    /// A running task whose clock has stood (a soft hold at its stop, or
    /// frozen) for its `hold_timeout` aborts.
    fn abort_if_held(&mut self, tt: f64, now: Stamp) {
        let stands = self.frozen_since.is_some() || self.clock_rate == 0.0;
        let Some(task) = self
            .task
            .as_mut()
            .filter(|t| tt >= t.t0 && t.stop.is_none())
        else {
            return;
        };
        let Some(timeout) = task.hold_timeout else {
            return;
        };
        if !stands {
            task.held_since = None;
            return;
        }
        let held = (now - *task.held_since.get_or_insert(now)).secs();
        if held < timeout {
            return;
        }
        let why = match (self.behind.is_empty(), self.live_margin() <= 0.0) {
            (false, _) => format!("bases {:?} behind their plans", self.behind),
            (true, true) => "a cable at its tension bound".to_string(),
            (true, false) => "the fleet stopped".to_string(),
        };
        self.abort_task(format!("aborted: held {held:.1} s ({why})"), tt);
    }

    /// Ends the running task as aborted: the reference holds the last one
    /// sent, and a carried task's bases get a plan that stands where each
    /// is (else, released, they would drive on after it without the EE).
    fn abort_task(&mut self, why: String, tt: f64) {
        self.summary.tasks_aborted += 1;
        if self.carrying() {
            for (track, path) in self.tracks.iter().zip(&mut self.paths) {
                let p = track.pose;
                *path = vec![Waypoint {
                    t: 0.0,
                    x: p.x,
                    y: p.y,
                    yaw: p.yaw,
                }];
            }
            self.out
                .plans
                .extend(self.paths.iter().cloned().enumerate());
        }
        let why = match self.carrying() {
            true => format!("{why}; the EE and the bases stand where they are"),
            false => why,
        };
        self.out.task_update = Some(TaskUpdate::Aborted(why));
        self.hold(self.last_reference, tt);
    }

    /// Ends the task: the reference holds `at` from trajectory time `tt`.
    fn hold(&mut self, at: [f64; 6], tt: f64) {
        self.task = None;
        self.motion = Some(Move {
            from: at,
            to: at,
            t0: tt,
            duration: 1.0,
            goal: false,
        });
    }

    /// The node's topics: each base's (in `/base_<i>`) and the fleet's.
    pub fn ports(&self) -> Ports {
        use super::ports::types::*;
        let mut ports = Ports::default();
        for base in &self.robot.bases {
            let ns = format!("/base_{}", base.id);
            ports = ports
                .output(format!("{ns}/cable_command"), CABLE_COMMAND, Qos::Command)
                .input(format!("{ns}/odom"), ODOMETRY, Qos::Sensor)
                .input(format!("{ns}/cable_state"), JOINT_STATE, Qos::Sensor)
                .input(format!("{ns}/tension_estimate"), JOINT_STATE, Qos::Sensor)
                .output(format!("{ns}/plan"), PATH, Qos::Latched);
        }
        ports
            .input("/ee_target", POSE_STAMPED, Qos::Command)
            .input("/emergency_stop", BOOL, Qos::Latched)
            .output("/ee_reference", POSE_STAMPED, Qos::Sensor)
            .output("/ee_path", PATH, Qos::Latched)
            .output("/tf", TF, Qos::Tf)
            .output("/robot_description", STRING, Qos::Latched)
            .output("/robot_markers", MARKERS, Qos::Command)
            .output("/diagnostics", DIAGNOSTICS, Qos::Command)
    }

    /// One control period at `now`.
    pub fn step(&mut self, inputs: MasterInputs, now: Stamp) -> Result<&MasterOutputs, Error> {
        // Events of request_move since the last step go out with this one.
        self.out = MasterOutputs {
            events: std::mem::take(&mut self.pending),
            path: self.pending_path.take(),
            plans: std::mem::take(&mut self.pending_plans),
            ..Default::default()
        };
        let started = *self.started.get_or_insert(now);
        self.take_odometry(inputs.odometry, now);
        self.take_tensions(inputs.cable_states, inputs.estimates);
        if let Some(engaged) = inputs.emergency_stop {
            self.take_emergency_stop(engaged, now);
        }
        self.watch_bases(now);
        for target in inputs.targets {
            self.take_target(target, now)?;
        }
        // Pretensioning ramps from where every cable is: it begins once all
        // were heard; a master that hears no cable in `pretension_time`
        // (no feedback: bases without cable_state) starts from the plan.
        let p = &self.params;
        let heard_all = self.start_lengths.iter().all(Option::is_some)
            && self.start_tensions.iter().all(Option::is_some);
        let unheard = self.tensions.iter().all(Option::is_none);
        if self.ramp_start.is_none()
            && (p.pretension_time == Span::ZERO
                || heard_all
                || (unheard && now - started >= p.pretension_time)
                || now - started >= p.pretension_timeout)
        {
            self.ramp_start = Some(now);
        }
        let ramp = match self.ramp_start {
            None => 0.0,
            Some(_) if p.pretension_time == Span::ZERO || !heard_all => 1.0,
            Some(r) => ((now - r).secs() / p.pretension_time.secs()).clamp(0.0, 1.0),
        };
        if !self.pretensioned && self.ramp_start.is_some() && ramp >= 1.0 {
            let in_band = self.in_band();
            if in_band || unheard || now - started >= self.params.pretension_timeout {
                self.pretensioned = true;
                self.drive_from = Some(now + self.params.drive_settle_time);
                self.drive_origin = Some(now + self.params.drive_settle_time);
                self.summary.pretensioned_after = Some((now - started).secs());
                self.out.events.push(MasterEvent::Pretensioned {
                    after: (now - started).secs(),
                    in_band,
                });
            }
        }
        self.run_clock(now);
        let tt = self.trajectory_time(now);
        self.drop_faded(tt);
        // Commanded: the reference due when this command's control time
        // ends; reported (/ee_reference, the move's progress): today's.
        let (reference, _) = self.reference_at(tt + self.params.control_time);
        let (reference_now, progress) = self.reference_at(tt);
        let predicted = self.predicted(now);
        self.planner
            .set_margin(self.task.as_ref().map_or(0.0, |run| run.bounds.margin));
        let mut planned = self.with_feedback(&reference, tt, now);
        let mut result = self.planner.plan(&planned, &predicted)?;
        if result.is_err() && planned != reference {
            // The offset must not refuse a reference that was checked (a
            // task's path near the workspace's edge): plan it as it is.
            planned = reference;
            result = self.planner.plan(&planned, &predicted)?;
        }
        match result {
            Ok(plan) => {
                let due = now + Span::from_secs(self.params.control_time);
                let offset = std::array::from_fn(|k| planned[k] - reference[k]);
                self.feedback.planned(due, &plan.lengths, offset);
                // The planner's cables are scratch (a check overwrites
                // them): the plan's Jacobian is kept with it.
                let euler = [planned[3], planned[4], planned[5]];
                (self.planner).length_jacobian_into(euler, &mut self.plan_jacobian);
                self.last_plan = Some(plan);
                self.last_planned = planned;
                self.last_assumed = self.assumed(&planned, &predicted);
                self.last_reference = reference;
                self.out.reference = Some(reference_now);
                if let Some(Progress {
                    done: u,
                    to,
                    goal: true,
                }) = progress
                {
                    let error = position_distance(&reference_now, &to);
                    self.out.move_update = Some(if u >= 1.0 {
                        self.summary.moves_succeeded += 1;
                        self.motion = self.motion.map(|m| Move { goal: false, ..m });
                        MoveUpdate::Succeeded {
                            position_error: error,
                        }
                    } else {
                        MoveUpdate::Progress(u)
                    });
                }
            }
            Err(refusal) => {
                self.summary.references_refused += 1;
                if self.task.is_some() {
                    self.abort_task(format!("aborted: {refusal}"), tt);
                }
                if self.motion.is_some_and(|m| m.goal) {
                    self.out.move_update = Some(MoveUpdate::Aborted(format!("aborted: {refusal}")));
                    self.motion = self.motion.map(|m| Move { goal: false, ..m });
                }
                self.out.events.push(MasterEvent::ReferenceRefused(refusal));
            }
        }
        self.abort_if_held(tt, now);
        self.follow_task(tt, now);
        if let Some(plan) = self
            .last_plan
            .as_ref()
            .filter(|_| self.ramp_start.is_some())
        {
            self.sequence += 1;
            if self.summary.first_command.is_none() {
                self.summary.first_command = Some(now.secs());
                self.summary.trajectory_start = Some(now.secs() + self.params.hold_time);
            }
            // Pretensioning: from the tensions the cables had to the plan's,
            // smoothly. Length-only bases get their lengths ramped too (the
            // placement errors make them differ); HTLCA bases take the
            // plan's at once (see `MasterParams::htlca`): a length ramp
            // would be a disturbance their loops lag behind, and with 15 mm
            // of placement error it slackened cables (docs/EXPERIMENTS.md).
            let s = quintic(ramp);
            let blend = |from: Option<f64>, to: f64| match from {
                Some(from) if s < 1.0 => from + (to - from) * s,
                _ => to,
            };
            let tension = |c: usize| blend(self.start_tensions[c], plan.tensions[c]);
            let length = |c: usize| {
                if self.params.htlca {
                    plan.lengths[c]
                } else {
                    blend(self.start_lengths[c], plan.lengths[c])
                }
            };

            for (b, cables) in self.groups.iter().enumerate() {
                self.out.commands.push(BaseCommand {
                    base: b,
                    stamp: now,
                    sequence: self.sequence,
                    names: self.names[b].clone(),
                    lengths: cables.iter().map(|&c| length(c)).collect(),
                    tensions: cables.iter().map(|&c| tension(c)).collect(),
                    control_time: self.params.control_time,
                    drive_from: self.drive_from,
                    assumed: self.last_assumed.get(b).cloned().flatten(),
                });
            }
            self.summary.commands_sent += self.groups.len() as u64;
        }
        Ok(&self.out)
    }

    /// The pose to plan `reference` at: moved by the EE's pose feedback
    /// once the cables are tensioned and the trajectory runs (a stopped or
    /// frozen fleet's winches do not follow the plans), while every base
    /// stands where it stood at the start. A base that drives counts its
    /// odometry's error into the lengths' change (mcdpr_moving's dead
    /// reckoning, 7 cm: the EE 11.6 / 25.7 mm off with the feedback, 5.9 /
    /// 9.2 mm without); from then on the offset stands.
    fn with_feedback(&mut self, reference: &[f64; 6], tt: f64, now: Stamp) -> [f64; 6] {
        if self.params.ee_feedback_tau <= 0.0 {
            return *reference;
        }
        if self.paths.iter().any(|p| !p.is_empty()) {
            self.feedback.stop();
        }
        // A cable out of its bounds is a fault or a transient the lengths'
        // change would pass for the EE's (a load cell reading 6 N high
        // for 0.5 s: its base's loop pays the cable out).
        let step = Step {
            may_zero: !self.pretensioned || tt < self.params.hold_time,
            integrate: self.pretensioned
                && !self.emergency_stop
                && self.frozen_since.is_none()
                && self.in_band(),
        };
        self.feedback.update(now, &self.plan_jacobian, step);
        let offset = self.feedback.offset();
        std::array::from_fn(|k| reference[k] + offset[k])
    }

    fn take_emergency_stop(&mut self, engaged: bool, now: Stamp) {
        if engaged == self.emergency_stop {
            return;
        }
        self.emergency_stop = engaged;
        if engaged {
            self.summary.emergency_stops.push((now.secs(), None));
        } else if let Some(last) = self.summary.emergency_stops.last_mut() {
            last.1 = Some(now.secs());
        }
        self.out.events.push(MasterEvent::EmergencyStop { engaged });
    }

    /// The tensions each base regulates: its friction-aware estimate from
    /// the first one it sends, else its load cells; the lengths from its
    /// cable state.
    fn take_tensions(&mut self, states: &[CableStateIn], estimates: &[EstimateIn]) {
        let before = self.ramp_start.is_none();
        for e in estimates {
            if let Some(seen) = self.estimating.get_mut(e.base) {
                *seen = true;
                self.take_base_tensions(e.base, &e.tensions, before);
            }
        }
        let nb = self.groups.len();
        for s in states.iter().filter(|s| s.base < nb) {
            if !self.estimating[s.base] {
                self.take_base_tensions(s.base, &s.tensions, before);
            }
            for (&c, &l) in self.groups[s.base].iter().zip(&s.lengths) {
                if l.is_finite() && l > 0.0 {
                    self.lengths[c] = Some(l);
                    self.feedback.hear(c, s.stamp, l);
                    if before {
                        self.start_lengths[c] = Some(l);
                    }
                }
            }
        }
    }

    fn take_base_tensions(&mut self, base: usize, tensions: &[f64], before_ramp: bool) {
        for (&c, &v) in self.groups[base].iter().zip(tensions) {
            if v.is_finite() {
                self.tensions[c] = Some(v);
                if before_ramp {
                    self.start_tensions[c] = Some(v.max(0.0));
                }
            }
        }
    }

    /// Every cable heard and within its bounds.
    /// The driving bases farther than [`PLAN_TOLERANCE`] from where their
    /// plans put them by now (their odometry against the path's pose at its
    /// stamp); a change of the set is reported.
    fn behind_plan(&mut self) -> Vec<u32> {
        let Some(from) = self.drive_from.filter(|_| self.carrying()) else {
            return Vec::new();
        };
        let behind: Vec<u32> = (self.tracks.iter().zip(&self.paths).enumerate())
            .filter(|(_, (t, path))| {
                let Some(stamp) = t.stamp.filter(|_| !path.is_empty()) else {
                    return false;
                };
                planned_pose(path, (stamp - from).secs())
                    .is_some_and(|p| (p.x - t.pose.x).hypot(p.y - t.pose.y) > PLAN_TOLERANCE)
            })
            .map(|(b, _)| self.robot.bases[b].id)
            .collect();
        if behind != self.behind {
            self.out.events.push(MasterEvent::BehindPlan {
                ids: behind.clone(),
            });
            self.behind.clone_from(&behind);
        }
        behind
    }

    /// A task whose bases carry the workspace runs (its plan's paths were
    /// sent): the fleet holds when a base falls behind or a tension leaves
    /// its bounds.
    fn carrying(&self) -> bool {
        self.carried && self.task.is_some()
    }

    /// The least margin of the tensions last heard to [T_min, T_max] [N]
    /// (infinite before any).
    fn live_margin(&self) -> f64 {
        (self.robot.cables.iter().zip(&self.tensions))
            .filter_map(|(c, t)| t.map(|t| (t - c.tension_min).min(c.tension_max - t)))
            .fold(f64::INFINITY, f64::min)
    }

    fn in_band(&self) -> bool {
        self.robot
            .cables
            .iter()
            .zip(&self.tensions)
            .all(|(c, t)| t.is_some_and(|t| t >= c.tension_min && t <= c.tension_max))
    }

    fn take_odometry(&mut self, odometry: &[OdometryIn], now: Stamp) {
        for o in odometry {
            let Some(track) = self.tracks.get_mut(o.base) else {
                continue;
            };
            let yaw = super::yaw_of(o.orientation);
            if [o.x, o.y, yaw, o.v, o.w].iter().all(|q| q.is_finite()) {
                track.pose = PlanarPose::new(o.x, o.y, yaw);
                (track.v, track.w, track.stamp) = (o.v, o.w, Some(o.stamp));
                let drive = &self.params.drive;
                track.stood = match o.v.abs() < drive.max_accel / drive.rate {
                    true => track.stood.or(Some(o.stamp)),
                    false => None,
                };
                track.heard = Some(now);
            } else {
                self.summary.odometry_refused += 1;
                self.out.events.push(MasterEvent::OdometryRefused {
                    base_id: self.robot.bases[o.base].id,
                });
            }
        }
    }

    /// Lost and recovered bases: a diagnostic when the reference freezes,
    /// and each silence's interval once it ends.
    fn watch_bases(&mut self, now: Stamp) {
        let silent: Vec<bool> = self.tracks.iter().map(|t| self.silent(t, now)).collect();
        let newly: Vec<u32> = (0..self.tracks.len())
            .filter(|&b| silent[b])
            .map(|b| self.robot.bases[b].id)
            .collect();
        let was_frozen = self.tracks.iter().any(|t| t.lost_since.is_some());
        if !newly.is_empty() && !was_frozen {
            self.out
                .events
                .push(MasterEvent::BasesLost { ids: newly.clone() });
        }
        for (b, track) in self.tracks.iter_mut().enumerate() {
            let id = self.robot.bases[b].id;
            match (silent[b], track.lost_since) {
                (true, None) => track.lost_since = Some(now),
                (false, Some(since)) => {
                    track.lost_since = None;
                    self.summary.bases_lost.push(LostInterval {
                        base: id,
                        from: since.secs(),
                        to: now.secs(),
                    });
                    self.out.events.push(MasterEvent::BaseBack {
                        base_id: id,
                        after: (now - since).secs(),
                    });
                }
                _ => {}
            }
        }
    }

    /// A pose received on /ee_target: a move there within `move_time`.
    fn take_target(&mut self, target: &PoseQ, now: Stamp) -> Result<(), Error> {
        let Some(zeta) = target.zeta() else {
            self.summary.targets_refused += 1;
            self.out.events.push(MasterEvent::TargetRefused {
                target: [f64::NAN; 6],
                refusal: Refusal::NotFinite,
            });
            return Ok(());
        };
        if self.task.is_some() {
            self.summary.targets_refused += 1;
            self.out
                .events
                .push(MasterEvent::MoveRefused(MoveRefusal::Busy));
            return Ok(());
        }
        // A target repeated by its publisher does not restart the move.
        if self
            .motion
            .is_some_and(|m| !m.goal && m.to.iter().zip(&zeta).all(|(a, b)| (a - b).abs() < 1e-9))
        {
            return Ok(());
        }
        match self.check(&zeta)? {
            Ok(()) => {
                if self.motion.is_some_and(|m| m.goal) {
                    self.out.move_update =
                        Some(MoveUpdate::Aborted("preempted by /ee_target".into()));
                }
                self.motion = Some(Move {
                    from: self.last_reference,
                    to: zeta,
                    t0: self.trajectory_time(now),
                    duration: self.params.move_time,
                    goal: false,
                });
            }
            Err(refusal) => {
                self.summary.targets_refused += 1;
                self.out.events.push(MasterEvent::TargetRefused {
                    target: zeta,
                    refusal,
                });
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::params::ParamValue;

    use super::super::fixtures::{given, mcdpr as robot};

    /// The tests' master commands from its first step (no pretensioning)
    /// unless they say otherwise.
    fn params(g: &[(&str, ParamValue)]) -> Result<MasterParams, ParamsError> {
        let mut all = vec![("pretension_time", ParamValue::Double(0.0))];
        all.extend(g.iter().cloned());
        MasterParams::from_params(&given(&all, "/master"))
    }

    /// One step with this odometry and no target.
    fn step<'a>(m: &'a mut MasterCore, odometry: &[OdometryIn], now: f64) -> &'a MasterOutputs {
        let inputs = MasterInputs {
            odometry,
            ..Default::default()
        };
        m.step(inputs, stamp_at(now)).unwrap()
    }

    fn stamp_at(s: f64) -> Stamp {
        Stamp::from_secs(s)
    }

    fn odometry(base: usize, stamp: f64, robot: &Robot) -> OdometryIn {
        let p = robot.bases[base].pose;
        OdometryIn {
            base,
            stamp: stamp_at(stamp),
            x: p.x,
            y: p.y,
            orientation: super::super::yaw_quaternion(p.yaw),
            v: 0.0,
            w: 0.0,
        }
    }

    #[test]
    fn parameters_are_typed_ranged_and_located() {
        let p = params(&[]).unwrap();
        assert_eq!(p.rate, 100.0);
        assert!((p.control_time - 0.1).abs() < 1e-15);
        let e = params(&[("circle.centre", ParamValue::DoubleArray(vec![0.0, 1.0]))]).unwrap_err();
        assert_eq!(e.field, "circle.centre");
        assert!(e.message.contains("expected 3 numbers, got 2"), "{e}");
        let e = params(&[("rate", ParamValue::Double(0.0))]).unwrap_err();
        assert_eq!(e.field, "rate");
        let e = params(&[("circle.radus", ParamValue::Double(0.1))]).unwrap_err();
        assert!(e.message.contains("unknown parameter"), "{e}");
        let path = ParamValue::DoubleArray(vec![1.0, 0.1, 0.2, 0.0, 2.0, 0.3, 0.2, 0.0]);
        let p = params(&[("base_paths.base_2", path)]).unwrap();
        assert_eq!(p.base_paths[0].0, 2);
        assert_eq!(p.base_paths[0].1.len(), 2);
        let bad = ParamValue::DoubleArray(vec![1.0, 0.1, 0.2]);
        let e = params(&[("base_paths.base_2", bad)]).unwrap_err();
        assert_eq!(e.field, "base_paths.base_2");
    }

    #[test]
    fn a_driving_base_is_predicted_by_its_own_follower_through_a_reversal() {
        // Base 1 drives 0.1 m out along its diagonal and back (waypoints at
        // 1 s and 2 s); the "true" base runs the follower at 50 Hz, and
        // its odometry reaches the master every 20 ms. The master's
        // prediction one lead ahead is where the base then is; by the
        // planned path alone it was off by up to the follower's catch-up
        // at the reversal.
        let robot = robot();
        let start = robot.bases[0].pose;
        let out = (start.x + 0.0707, start.y - 0.0707);
        let flat = vec![
            1.0, out.0, out.1, start.yaw, 2.0, start.x, start.y, start.yaw,
        ];
        let p = params(&[
            ("base_paths.base_1", ParamValue::DoubleArray(flat)),
            // The base drives from the start (no pretensioning here).
            ("drive_settle_time", ParamValue::Double(0.0)),
        ])
        .unwrap();
        let (path, drive) = (p.base_paths[0].1.clone(), p.drive);
        let mut m = MasterCore::new(p, robot.clone()).unwrap();
        let dt = 0.02;
        let truth: Vec<(PlanarPose, f64)> = (0..=150)
            .scan((start, 0.0), |(pose, speed), k| {
                let now = (*pose, *speed);
                let (v, w) = drive.follow(&path, k as f64 * dt, 1.0, pose, *speed);
                *pose = pose.advanced(v, w, dt);
                *speed = v;
                Some(now)
            })
            .collect();
        let (mut worst, mut worst_planned) = (0.0f64, 0.0f64);
        for k in 0..140 {
            let (now, (pose, speed)) = (k as f64 * dt, truth[k]);
            let mut all: Vec<_> = (0..4).map(|b| odometry(b, now, &robot)).collect();
            all[0] = OdometryIn {
                x: pose.x,
                y: pose.y,
                orientation: super::super::yaw_quaternion(pose.yaw),
                v: speed,
                ..all[0]
            };
            step(&mut m, &all, now);
            // Lead = the control time (0.1 s, odometry fresh): 5 steps.
            let predicted = m.predicted(stamp_at(now))[0];
            let then = truth[k + 5].0;
            worst = worst.max((predicted.x - then.x).hypot(predicted.y - then.y));
            let planned = |t: f64| crate::control::path::planned_pose(&path, t).unwrap();
            let (a, z) = (planned(now), planned(now + 0.1));
            let by_plan = (pose.x + z.x - a.x - then.x).hypot(pose.y + z.y - a.y - then.y);
            worst_planned = worst_planned.max(by_plan);
        }
        assert!(worst < 1e-9, "{worst}");
        assert!(worst_planned > 1e-3, "{worst_planned}");

        // Odometry every 10 ms, half of it between drive ticks, its speed a
        // tick behind the ramp's (as a filtered speed lags): the master
        // carries the ramp from its own last prediction.
        let mut m = MasterCore::new(m.params.clone(), robot.clone()).unwrap();
        let at = |k: usize, half: bool| {
            let (pose, _) = truth[k];
            let twist = drive.follow(&path, k as f64 * dt, 1.0, &pose, truth[k].1);
            if half {
                pose.advanced(twist.0, twist.1, dt / 2.0)
            } else {
                pose
            }
        };
        let mut worst = 0.0f64;
        for j in 0..280 {
            let (k, half) = (j / 2, j % 2 == 1);
            let now = j as f64 * dt / 2.0;
            let pose = at(k, half);
            let mut all: Vec<_> = (0..4).map(|b| odometry(b, now, &robot)).collect();
            all[0] = OdometryIn {
                x: pose.x,
                y: pose.y,
                orientation: super::super::yaw_quaternion(pose.yaw),
                v: truth[k.saturating_sub(1)].1,
                ..all[0]
            };
            step(&mut m, &all, now);
            let predicted = m.predicted(stamp_at(now))[0];
            let then = at(k + 5, half);
            let e = (predicted.x - then.x).hypot(predicted.y - then.y);
            worst = worst.max(e);
        }
        assert!(worst < 1e-6, "{worst}");
    }

    #[test]
    fn commands_every_base_and_holds_the_reference_while_a_base_is_lost() {
        let robot = robot();
        let mut m = MasterCore::new(params(&[]).unwrap(), robot.clone()).unwrap();
        let all: Vec<OdometryIn> = (0..4).map(|b| odometry(b, 0.0, &robot)).collect();
        let out = step(&mut m, &all, 0.0);
        assert_eq!(out.commands.len(), 4);
        assert!(
            out.commands
                .iter()
                .all(|c| c.lengths.len() == 2 && c.sequence == 1)
        );
        // Bases 1-3 keep talking, base 4 goes silent: after the timeout the
        // reference stands still.
        let mut t = 0.0;
        let mut lost_at = None;
        let mut reference = [0.0; 6];
        for k in 1..600 {
            t = k as f64 * 0.01;
            let some: Vec<OdometryIn> = (0..3).map(|b| odometry(b, t, &robot)).collect();
            let out = step(&mut m, &some, t);
            if out.events.iter().any(
                |e| matches!(e, MasterEvent::BasesLost { ids } if ids == &vec![robot.bases[3].id]),
            ) {
                lost_at = Some(t);
                reference = out.reference.unwrap();
            }
        }
        let lost_at = lost_at.expect("base 4 reported lost");
        assert!((lost_at - 0.21).abs() < 0.015, "{lost_at}");
        // Frozen: the reference of 5.9 s is the one of the loss.
        let out = m.step(MasterInputs::default(), stamp_at(t + 0.01)).unwrap();
        assert_eq!(out.reference.unwrap(), reference);
        // Back: the interval is reported.
        let all: Vec<OdometryIn> = (0..4).map(|b| odometry(b, t, &robot)).collect();
        let out = step(&mut m, &all, t + 0.02);
        assert!(
            out.events
                .iter()
                .any(|e| matches!(e, MasterEvent::BaseBack { .. }))
        );
        let s = m.summary();
        assert_eq!(s.bases_lost.len(), 1, "{:?}", s.bases_lost);
        assert_eq!(s.bases_lost[0].base, robot.bases[3].id);
    }

    /// A managed master deactivated mid-circle: its last command is where
    /// the EE is due then, and after a pause the circle goes on from there,
    /// not from where the pause would have put it.
    #[test]
    fn a_deactivated_master_holds_its_reference_and_resumes_where_it_stopped() {
        let robot = robot();
        let circle = [
            ("hold_time", ParamValue::Double(0.0)),
            ("circle.radius", ParamValue::Double(0.05)),
            ("circle.period", ParamValue::Double(4.0)),
        ];
        let mut m = MasterCore::new(params(&circle).unwrap(), robot.clone()).unwrap();
        let run = |m: &mut MasterCore, from: usize, to: usize| {
            let mut last = None;
            for k in from..to {
                let t = k as f64 * 0.01;
                let all: Vec<OdometryIn> = (0..4).map(|b| odometry(b, t, &robot)).collect();
                last = step(m, &all, t).reference;
            }
            last.unwrap()
        };
        let before = run(&mut m, 0, 300);
        m.deactivate(stamp_at(3.0));
        let held = m.step(MasterInputs::default(), stamp_at(3.0)).unwrap();
        let held_reference = held.reference.unwrap();
        let dist = |a: &[f64; 6], b: &[f64; 6]| (a[0] - b[0]).hypot(a[1] - b[1]);
        // On the circle (0.05 m at 4 s a turn: 0.8 mm a period), one period on.
        assert!(dist(&held_reference, &before) < 1e-3, "{held_reference:?}");
        assert!(dist(&held_reference, &before) > 0.0);
        let status = m.status(stamp_at(3.0));
        assert!(status[2].message.contains("deactivated"), "{status:?}");
        // Two seconds inactive (no steps), then activated: the reference
        // moves on from the held one by a period's worth, not half a turn.
        m.activate();
        let after = run(&mut m, 500, 501);
        assert!(
            dist(&after, &held_reference) < 1e-3,
            "{after:?} {held_reference:?}"
        );
        let status = m.status(stamp_at(5.01));
        assert!(status[2].message.contains("following"), "{status:?}");
    }

    #[test]
    fn a_live_circle_fades_in_over_the_move_time_without_a_step() {
        let robot = robot();
        let start = [
            ("hold_time", ParamValue::Double(0.0)),
            ("circle.radius", ParamValue::Double(0.02)),
        ];
        let mut m = MasterCore::new(params(&start).unwrap(), robot.clone()).unwrap();
        let mut live = params(&[
            ("hold_time", ParamValue::Double(0.0)),
            ("circle.radius", ParamValue::Double(0.06)),
            ("move_time", ParamValue::Double(1.0)),
        ])
        .unwrap();
        let (dt, mut last, mut max_step) = (0.01, None::<[f64; 6]>, 0.0f64);
        let at = |m: &mut MasterCore, k: usize, last: &mut Option<[f64; 6]>| {
            let t = k as f64 * dt;
            let all: Vec<OdometryIn> = (0..4).map(|b| odometry(b, t, &robot)).collect();
            let r = step(m, &all, t).reference.unwrap();
            let moved = last.map_or(0.0, |l| {
                ((r[0] - l[0]).powi(2) + (r[1] - l[1]).powi(2)).sqrt()
            });
            *last = Some(r);
            (r, moved)
        };
        for k in 0..300 {
            if k == 150 {
                m.set_live(&live, stamp_at(k as f64 * dt));
            }
            // A second change in the middle of the fade.
            if k == 200 {
                live.circle.centre[0] = 0.01;
                m.set_live(&live, stamp_at(k as f64 * dt));
            }
            let (_, moved) = at(&mut m, k, &mut last);
            if k > 0 {
                max_step = max_step.max(moved);
            }
        }
        // The reference moves at most as fast as on the largest circle
        // (0.06 m x 2 pi / 10 s x 10 ms = 0.38 mm a step), plus the fade.
        assert!(max_step < 1.2e-3, "a step of {max_step} m");
        // After the fades: on the new circle (radius 0.06 about x = 0.01).
        for k in 300..420 {
            at(&mut m, k, &mut last);
        }
        let (r, _) = at(&mut m, 420, &mut last);
        let radius = ((r[0] - 0.01).powi(2) + r[1].powi(2)).sqrt();
        assert!((radius - 0.06).abs() < 1e-3, "radius {radius} at {r:?}");
        assert_eq!(m.params().move_time, 1.0);
    }

    #[test]
    fn moves_are_refused_with_a_typed_reason_and_run_to_success() {
        let robot = robot();
        let mut m = MasterCore::new(params(&[]).unwrap(), robot.clone()).unwrap();
        m.step(MasterInputs::default(), stamp_at(0.0)).unwrap();
        let up = PoseQ::from_zeta(&[0.0, 0.0, 3.0, 0.0, 0.0, 0.0]);
        assert!(matches!(
            m.request_move(&up, 1.0, stamp_at(0.0)).unwrap(),
            Err(MoveRefusal::Plan(Refusal::Infeasible { .. }))
        ));
        let nan = PoseQ {
            position: [f64::NAN, 0.0, 0.5],
            orientation: [0.0, 0.0, 0.0, 1.0],
        };
        assert_eq!(
            m.request_move(&nan, 1.0, stamp_at(0.0)).unwrap(),
            Err(MoveRefusal::NotFinite)
        );
        let near = PoseQ::from_zeta(&[0.03, 0.0, 0.5, 0.0, 0.0, 0.0]);
        assert_eq!(
            m.request_move(&near, 0.0, stamp_at(0.0)).unwrap(),
            Err(MoveRefusal::BadDuration(0.0))
        );
        m.request_move(&near, 0.5, stamp_at(0.0)).unwrap().unwrap();
        let mut done = None;
        for k in 1..100 {
            let t = k as f64 * 0.01;
            let all: Vec<OdometryIn> = (0..4).map(|b| odometry(b, t, &robot)).collect();
            let out = step(&mut m, &all, t);
            if let Some(MoveUpdate::Succeeded { position_error }) = out.move_update {
                done = Some((t, position_error));
            }
        }
        let (t, error) = done.expect("the move succeeded");
        assert!((t - 0.5).abs() < 0.011 && error < 1e-9, "{t} {error}");
        assert_eq!(m.summary().moves_refused, 3);
    }

    fn still(hold: f64) -> MasterCore {
        let p = params(&[
            ("circle.radius", ParamValue::Double(0.0)),
            ("hold_time", ParamValue::Double(hold)),
        ]);
        MasterCore::new(p.unwrap(), robot()).unwrap()
    }

    fn untimed(poses: &[[f64; 6]]) -> Task {
        Task {
            margin: 0.2,
            limits: crate::task::Limits::default(),
            poses: crate::task::Poses::Untimed(poses.to_vec()),
            reconfigure: None,
            hold_timeout: None,
        }
    }

    /// Steps `m` from `from` for `secs` with every base's odometry; the
    /// references and the task's updates.
    fn run(m: &mut MasterCore, from: f64, secs: f64) -> (Vec<[f64; 6]>, Vec<TaskUpdate>) {
        let (refs, updates, _) = run_commanded(m, from, secs);
        (refs, updates)
    }

    /// [`run`], and the references commanded (`control_time` ahead).
    #[allow(clippy::type_complexity)]
    fn run_commanded(
        m: &mut MasterCore,
        from: f64,
        secs: f64,
    ) -> (Vec<[f64; 6]>, Vec<TaskUpdate>, Vec<[f64; 6]>) {
        let robot = robot();
        let (mut refs, mut updates, mut commanded) = (Vec::new(), Vec::new(), Vec::new());
        for k in 0..(secs * 100.0).round() as usize {
            let t = from + k as f64 * 0.01;
            let all: Vec<OdometryIn> = (0..4).map(|b| odometry(b, t, &robot)).collect();
            let out = step(m, &all, t);
            refs.extend(out.reference);
            updates.extend(out.task_update.clone());
            commanded.push(m.last_reference);
        }
        (refs, updates, commanded)
    }

    /// The largest second difference of `x` over steps of 10 ms.
    fn peak_accel(x: &[f64]) -> f64 {
        (x.windows(3))
            .map(|w| ((w[2] - 2.0 * w[1] + w[0]) / 1e-4).abs())
            .fold(0.0, f64::max)
    }

    #[test]
    fn a_task_is_checked_with_the_bases_where_their_paths_put_them() {
        let robot = robot();
        let b0 = robot.bases[0].pose;
        let d = 1.5 * std::f64::consts::FRAC_1_SQRT_2;
        // Base 1 drives 1.5 m out along its diagonal in 2 s once it may
        // (0.5 s after pretensioning, which needs no cable here).
        let path = ParamValue::DoubleArray(vec![
            0.0,
            b0.x,
            b0.y,
            b0.yaw,
            2.0,
            b0.x + d,
            b0.y - d,
            b0.yaw,
        ]);
        let key = format!("base_paths.base_{}", robot.bases[0].id);
        let home = [0.0, 0.0, 0.5, 0.0, 0.0, 0.0];
        let hold = Task {
            margin: 0.2,
            limits: crate::task::Limits::default(),
            poses: crate::task::Poses::Timed(vec![(0.0, home), (3.0, home)]),
            reconfigure: None,
            hold_timeout: None,
        };
        let master = |paths: bool, secs: f64| {
            let mut given = vec![
                ("pretension_time", ParamValue::Double(0.0)),
                ("circle.radius", ParamValue::Double(0.0)),
                ("hold_time", ParamValue::Double(0.0)),
            ];
            if paths {
                given.push((key.as_str(), path.clone()));
            }
            let mut m = MasterCore::new(params(&given).unwrap(), robot.clone()).unwrap();
            run(&mut m, 0.0, secs);
            m
        };
        let refused_at = |m: &mut MasterCore, now: f64| match m.request_task(&hold, stamp_at(now)) {
            Err(TaskRefusal::Plan(r)) => {
                assert_eq!(r.quantity, "winch_speed", "{r:?}");
                assert!(r.cables == [1] || r.cables == [2], "{r:?}");
                r.t
            }
            other => panic!("{other:?}"),
        };
        // Parked, the hold passes; with the path, base 1's cables would pay
        // out faster than the winches' 0.5 m/s once it drives.
        assert!(
            master(false, 0.3)
                .request_task(&hold, stamp_at(0.3))
                .is_ok()
        );
        // Pretensioned at 0 s, the bases drive from 0.5 s; the task starts
        // control_time (0.1 s) ahead of 0.3 s: the drive 0.1 s into it.
        let t = refused_at(&mut master(true, 0.3), 0.3);
        assert!(t > 0.1 && t < 0.2, "{t}");
        // Asked before pretensioning, when the drive's start is not known:
        // the drive begins drive_settle_time (0.5 s) after the task's clock
        // does, 0.4 s into the task.
        let t = refused_at(&mut master(true, 0.0), 0.0);
        assert!(t > 0.4 && t < 0.5, "{t}");
    }

    #[test]
    fn bad_tasks_are_refused_with_the_reason_and_nothing_moves() {
        let mut m = still(0.0);
        let (before, _) = run(&mut m, 0.0, 0.1);
        let z = 0.5;
        let nan = untimed(&[
            [0.0, 0.0, z, 0.0, 0.0, 0.0],
            [f64::NAN, 0.0, z, 0.0, 0.0, 0.0],
        ]);
        let one = untimed(&[[0.0, 0.0, z, 0.0, 0.0, 0.0]]);
        let mut back = one.clone();
        back.poses = crate::task::Poses::Timed(vec![
            (0.0, [0.0, 0.0, z, 0.0, 0.0, 0.0]),
            (1.0, [0.01, 0.0, z, 0.0, 0.0, 0.0]),
            (1.0, [0.02, 0.0, z, 0.0, 0.0, 0.0]),
        ]);
        let mut slow = untimed(&[[0.0, 0.0, z, 0.0, 0.0, 0.0], [0.1, 0.0, z, 0.0, 0.0, 0.0]]);
        slow.limits.speed = -1.0;
        let far = untimed(&[[0.0, 0.0, z, 0.0, 0.0, 0.0], [0.9, 0.0, z, 0.0, 0.0, 0.0]]);
        let now = stamp_at(0.1);
        for (task, why) in [
            (&nan, "pose 1 is not finite"),
            (&one, "at least 2 poses, found 1"),
            (&back, "times must increase: pose 2 at 1 s after 1 s"),
            (&slow, "limits must be positive"),
        ] {
            match m.request_task(task, now) {
                Err(TaskRefusal::BadGoal(w)) => assert!(w.contains(why), "{w}"),
                other => panic!("{other:?}"),
            }
        }
        // Out of the workspace: refused by the check, where and what.
        match m.request_task(&far, now) {
            Err(TaskRefusal::Plan(r)) => {
                assert_eq!(r.quantity, "tension");
                assert!(r.pose[0] > 0.5 && r.pose[0] < 0.7, "{r}");
            }
            other => panic!("{other:?}"),
        }
        // Nothing moved, and the refusals went out as diagnostics.
        let (after, _) = run(&mut m, 0.1, 0.5);
        assert_eq!(before.last(), after.last());
        assert_eq!(m.summary().tasks_refused, 5);
        // While e-stopped.
        let inputs = MasterInputs {
            emergency_stop: Some(true),
            ..Default::default()
        };
        m.step(inputs, stamp_at(0.61)).unwrap();
        let good = untimed(&[[0.0, 0.0, z, 0.0, 0.0, 0.0], [0.02, 0.0, z, 0.0, 0.0, 0.0]]);
        assert_eq!(
            m.request_task(&good, stamp_at(0.62)).unwrap_err(),
            TaskRefusal::EmergencyStop
        );
    }

    #[test]
    fn a_task_runs_from_the_hold_to_its_last_pose_and_a_second_waits() {
        let mut m = still(0.5);
        run(&mut m, 0.0, 0.1);
        let z = 0.5;
        // The EE is at the circle's centre: an approach of 2 cm first.
        let task = untimed(&[
            [0.02, 0.0, z, 0.0, 0.0, 0.0],
            [0.1, 0.0, z, 0.0, 0.0, 0.0],
            [0.1, 0.1, z, 0.0, 0.0, 0.0],
        ]);
        let outcome = m.request_task(&task, stamp_at(0.1)).unwrap();
        assert!(outcome.feasible && outcome.duration > 4.0, "{outcome:?}");
        // A second task, a move, a target: refused while it runs.
        assert_eq!(
            m.request_task(&task, stamp_at(0.1)).unwrap_err(),
            TaskRefusal::Busy("another task")
        );
        let pose = PoseQ::from_zeta(&[0.0, 0.0, z, 0.0, 0.0, 0.0]);
        assert_eq!(
            m.request_move(&pose, 1.0, stamp_at(0.1)).unwrap(),
            Err(MoveRefusal::Busy)
        );
        let (refs, updates, sent) = run_commanded(&mut m, 0.1, outcome.duration + 1.5);
        // What the bases were sent starts from rest too (the task begins at
        // the first reference not yet sent).
        let x_sent: Vec<f64> = sent.iter().map(|r| r[0]).collect();
        assert!(peak_accel(&x_sent) <= 0.2 * 1.05, "{}", peak_accel(&x_sent));
        // The hold first (0.5 s of trajectory time), then the path, with
        // no step in the reference above the EE's speed limit.
        assert!(refs[..30].iter().all(|r| r[0].abs() < 1e-12));
        let steps = refs
            .windows(2)
            .map(|w| (w[1][0] - w[0][0]).hypot(w[1][1] - w[0][1]));
        let fastest = steps.fold(0.0, f64::max) / 0.01;
        assert!(fastest <= 0.05 * 1.001, "{fastest}");
        let end = refs.last().unwrap();
        assert!(
            (end[0] - 0.1).abs() < 1e-9 && (end[1] - 0.1).abs() < 1e-9,
            "{end:?}"
        );
        // Feedback at 10 Hz through the poses, then the result.
        let feedback: Vec<(f64, usize, f64)> = (updates.iter())
            .filter_map(|u| match u {
                TaskUpdate::Feedback {
                    time,
                    pose_index,
                    min_margin,
                    ..
                } => Some((*time, *pose_index, *min_margin)),
                _ => None,
            })
            .collect();
        let expected = (outcome.duration + 0.5) * 10.0;
        assert!(
            (feedback.len() as f64 - expected).abs() < 3.0,
            "{}",
            feedback.len()
        );
        assert!(
            feedback
                .windows(2)
                .all(|w| w[1].0 >= w[0].0 && w[1].1 >= w[0].1)
        );
        assert_eq!(feedback.last().unwrap().1, 1);
        assert!(feedback.iter().all(|f| f.2 > 0.2), "inside the margin");
        match updates.last() {
            Some(TaskUpdate::Finished {
                canceled: false,
                time,
                ..
            }) => assert!((time - outcome.duration).abs() < 1e-9),
            other => panic!("{other:?}"),
        }
        assert_eq!(m.summary().tasks_succeeded, 1);
        // Done: the next is taken at once (the hold is no move).
        let home = untimed(&[[0.1, 0.1, z, 0.0, 0.0, 0.0], [0.0, 0.0, z, 0.0, 0.0, 0.0]]);
        let done_at = updates
            .iter()
            .position(|u| matches!(u, TaskUpdate::Finished { .. }))
            .unwrap();
        let t = 0.1 + (done_at + 1) as f64 * 0.01;
        assert!(t < 0.1 + outcome.duration + 1.0, "{t}");
        assert!(m.request_task(&home, stamp_at(t)).is_ok());
    }

    #[test]
    fn a_canceled_task_stops_along_its_path_and_holds() {
        let mut m = still(0.0);
        run(&mut m, 0.0, 0.1);
        let z = 0.5;
        let task = untimed(&[[0.0, 0.0, z, 0.0, 0.0, 0.0], [0.2, 0.0, z, 0.0, 0.0, 0.0]]);
        m.request_task(&task, stamp_at(0.1)).unwrap();
        let (moving, _, sent) = run_commanded(&mut m, 0.1, 2.0);
        assert!(m.cancel_task(stamp_at(2.1)));
        let (stopping, updates, sent_stopping) = run_commanded(&mut m, 2.1, 2.0);
        // Within the EE's 0.2 m/s^2 from the start to the rest: today's
        // references and those commanded control_time ahead, through the
        // cancel (its stop begins after what was already sent).
        let x: Vec<f64> = moving.iter().chain(&stopping).map(|r| r[0]).collect();
        assert!(peak_accel(&x) <= 0.2 * 1.05, "{}", peak_accel(&x));
        let x_sent: Vec<f64> = sent.iter().chain(&sent_stopping).map(|r| r[0]).collect();
        assert!(peak_accel(&x_sent) <= 0.2 * 1.05, "{}", peak_accel(&x_sent));
        let rest = *x.last().unwrap();
        assert!(rest > 0.05 && rest < 0.2, "{rest}");
        assert!(matches!(
            updates.last(),
            Some(TaskUpdate::Finished { canceled: true, .. })
        ));
        assert_eq!(m.summary().tasks_canceled, 1);
        assert!(!m.cancel_task(stamp_at(4.2)));
    }

    /// Steps a master whose EE stands 3 mm off in x from where it plans it
    /// from 1 s on (its tensions balance it there), the cables heard 10 ms
    /// after their plan's due time; the master's planned x at 6 s and the
    /// feedback's error then.
    fn crept(extra: &[(&str, ParamValue)]) -> (f64, Option<[f64; 6]>) {
        let (shift, error, _) = crept_on(extra, 0.0);
        (shift, error)
    }

    /// [`crept`] with the bases' clocks `skew` [s] off the master's; also
    /// the master's word on its feedback at the end.
    fn crept_on(extra: &[(&str, ParamValue)], skew: f64) -> (f64, Option<[f64; 6]>, Diagnostic) {
        let robot = robot();
        let mut g = vec![("circle.radius", ParamValue::Double(0.0))];
        g.extend(extra.iter().cloned());
        let mut m = MasterCore::new(params(&g).unwrap(), robot.clone()).unwrap();
        let mut planned: Vec<(f64, Vec<f64>, [f64; 6])> = Vec::new();
        for k in 0..600 {
            let t = k as f64 * 0.01;
            let all: Vec<OdometryIn> = (0..4).map(|b| odometry(b, t, &robot)).collect();
            let heard_at = t - 0.01;
            let states: Vec<CableStateIn> = match planned
                .iter()
                .find(|(due, _, _)| (due - heard_at).abs() < 1e-6)
            {
                None => Vec::new(),
                Some((_, lengths, pose)) => {
                    let creep = if t >= 1.0 { 0.003 } else { 0.0 };
                    let mut j = MatrixXx6::zeros(0);
                    (m.planner).length_jacobian_into([pose[3], pose[4], pose[5]], &mut j);
                    (m.groups.iter().enumerate())
                        .map(|(b, cables)| CableStateIn {
                            base: b,
                            stamp: stamp_at(heard_at + skew),
                            tensions: vec![2.5; cables.len()],
                            lengths: cables
                                .iter()
                                .map(|&c| lengths[c] + j[(c, 0)] * creep)
                                .collect(),
                        })
                        .collect()
                }
            };
            let inputs = MasterInputs {
                odometry: &all,
                cable_states: &states,
                ..Default::default()
            };
            m.step(inputs, stamp_at(t)).unwrap();
            let plan = m.last_plan.as_ref().unwrap();
            planned.push((
                t + m.params.control_time,
                plan.lengths.clone(),
                m.last_planned,
            ));
        }
        let status = m.status(stamp_at(6.0));
        let word = status.into_iter().find(|d| d.component == "ee_feedback");
        let shift = m.last_planned[0] - m.last_reference[0];
        (shift, m.feedback.error(), word.unwrap())
    }

    /// Cable states stamped on clocks off the master's: 0.5 s behind
    /// (older than the 0.25 s a length is used for), or 0.2 s ahead (past
    /// the plans, due 0.1 s on): the loop holds, and the master's
    /// diagnostics say why, naming the cable and the offset.
    #[test]
    fn lengths_stamped_off_the_masters_clock_hold_the_feedback_and_say_so() {
        let (shift, error, word) = crept_on(&[], 0.0);
        assert!(shift < -0.0029 && error.is_some());
        assert_eq!(word.level, Level::Ok, "{word:?}");
        assert!(word.message.starts_with("EE 0.0"), "{word:?}");
        // Past the start pose's hold the zero can no longer be taken: off,
        // and why it was not.
        let (shift, error, word) = crept_on(&[], -0.5);
        assert_eq!((shift, error), (0.0, None));
        assert_eq!(word.level, Level::Warn);
        assert!(
            word.message
                .starts_with("off: the cables' lengths were not all heard")
                && word
                    .message
                    .contains("(last: holding: cable_1's length stamped 0.51")
                && word.message.contains("before the master's clock"),
            "{}",
            word.message
        );
        let (shift, _, word) = crept_on(&[], 0.2);
        assert_eq!(shift, 0.0);
        assert_eq!(word.level, Level::Warn);
        assert!(
            word.message.contains("stamped +0.19") && word.message.contains("synchronise"),
            "{}",
            word.message
        );
        let (_, _, word) = crept_on(&[("ee_feedback_tau", ParamValue::Double(0.0))], 0.0);
        assert_eq!(word.message, "off (ee_feedback_tau 0)");
        let path = ParamValue::DoubleArray(vec![0.0, 0.8, -0.8, 2.356, 100.0, 0.9, -0.8, 2.356]);
        let (_, _, word) = crept_on(&[("base_paths.base_1", path)], 0.0);
        assert_eq!(word.message, "stopped: a base has a path");
    }

    /// The lengths' change since the start says where the EE went: the
    /// master plans 3 mm the other way within its time constant (1 s: 5 of
    /// them), and the EE is back at its reference by its lengths; with a
    /// base on a path the loop stays off (its odometry's error would pass
    /// for the EE's).
    #[test]
    fn the_plan_moves_until_the_lengths_put_the_ee_at_its_reference() {
        let (shift, error) = crept(&[]);
        assert!((shift + 0.003).abs() < 1e-4, "{shift}");
        assert!(
            error.unwrap()[..3].iter().all(|v| v.abs() < 1e-4),
            "{error:?}"
        );
        let (shift, _) = crept(&[("ee_feedback_tau", ParamValue::Double(0.0))]);
        assert_eq!(shift, 0.0);
        let path = ParamValue::DoubleArray(vec![0.0, 0.8, -0.8, 2.356, 100.0, 0.9, -0.8, 2.356]);
        let (shift, error) = crept(&[("base_paths.base_1", path)]);
        assert_eq!((shift, error), (0.0, None));
    }

    #[test]
    fn pretensioning_ramps_from_the_measured_cables_and_waits_for_the_band() {
        for htlca in [false, true] {
            pretensioning(htlca);
        }
    }

    fn pretensioning(htlca: bool) {
        let robot = robot();
        let p = params(&[
            ("pretension_time", ParamValue::Double(1.0)),
            ("htlca", ParamValue::Bool(htlca)),
        ])
        .unwrap();
        let mut m = MasterCore::new(p, robot.clone()).unwrap();
        let all: Vec<_> = (0..4).map(|b| odometry(b, 0.0, &robot)).collect();
        // Nothing heard yet: no command (the winches hold where they are).
        assert!(step(&mut m, &all, 0.0).commands.is_empty());
        // Every base's cables heard at 0.3 N (under T_min) and 1.0 m long,
        // then 1.2 m: the ramp starts from the first hearing.
        let heard = |t: f64| -> Vec<CableStateIn> {
            (0..4)
                .map(|b| CableStateIn {
                    base: b,
                    stamp: Stamp::from_secs(0.0),
                    tensions: vec![0.3, 0.3],
                    lengths: vec![t, t],
                })
                .collect()
        };
        let mut first = None;
        let mut last = None;
        for k in 1..=30 {
            let t = 0.1 * k as f64;
            let tensions = heard(if k == 1 { 1.0 } else { 1.2 });
            let out = m
                .step(
                    MasterInputs {
                        odometry: &all,
                        cable_states: if k < 25 { &tensions[..] } else { &[] },
                        ..Default::default()
                    },
                    stamp_at(t),
                )
                .unwrap();
            if let Some(c) = out.commands.first() {
                first.get_or_insert((c.lengths.clone(), c.tensions.clone()));
                last = Some((c.lengths.clone(), c.tensions.clone()));
            }
        }
        // The first command starts from the tensions heard before the ramp,
        // and for length-only bases from their lengths; HTLCA bases get the
        // plan's lengths at once.
        let (l0, t0) = first.unwrap();
        let (l1, t1) = last.unwrap();
        assert!((t0[0] - 0.3).abs() < 1e-9, "{t0:?}");
        if htlca {
            assert!((l0[0] - l1[0]).abs() < 1e-9, "{l0:?} {l1:?}");
        } else {
            assert!((l0[0] - 1.0).abs() < 1e-9, "{l0:?}");
        }
        assert!(
            (l1[0] - 1.0).abs() > 0.01 && (t1[0] - 0.3).abs() > 0.1,
            "{l1:?} {t1:?}"
        );
        // 0.3 N is below T_min: the trajectory waits (until the timeout).
        assert_eq!(m.summary().pretensioned_after, None);
    }

    #[test]
    fn a_base_s_tension_is_its_estimate_once_it_sends_one() {
        let robot = robot();
        let p = params(&[("pretension_time", ParamValue::Double(1.0))]).unwrap();
        let mut m = MasterCore::new(p, robot.clone()).unwrap();
        let all: Vec<_> = (0..4).map(|b| odometry(b, 0.0, &robot)).collect();
        let states: Vec<CableStateIn> = (0..4)
            .map(|b| CableStateIn {
                base: b,
                stamp: Stamp::from_secs(0.0),
                tensions: vec![1.5, 1.5],
                lengths: vec![1.0, 1.0],
            })
            .collect();
        let estimate = [EstimateIn {
            base: 1,
            tensions: vec![2.5, 2.6],
        }];
        let groups = m.groups.clone();
        let mut heard = |estimates: &[EstimateIn], t: f64| {
            m.step(
                MasterInputs {
                    odometry: &all,
                    cable_states: &states,
                    estimates,
                    ..Default::default()
                },
                stamp_at(t),
            )
            .unwrap();
            m.tensions.clone()
        };
        // Load cells only: every base's cables at 1.5 N.
        assert!(heard(&[], 0.0).iter().all(|t| *t == Some(1.5)));
        // Base 1's estimate counts for its cables, then and after, even in
        // a period that brings only its load cells.
        for t in [0.1, 0.2] {
            let estimates = if t < 0.15 { &estimate[..] } else { &[] };
            let tensions = heard(estimates, t);
            for (b, g) in groups.iter().enumerate() {
                let want: Vec<_> = if b == 1 {
                    vec![Some(2.5), Some(2.6)]
                } else {
                    vec![Some(1.5); 2]
                };
                let got: Vec<_> = g.iter().map(|&c| tensions[c]).collect();
                assert_eq!(got, want, "base {b} at {t}");
            }
        }
    }

    #[test]
    fn driving_bases_wait_for_the_pretension_and_the_plan_knows() {
        let robot = robot();
        let b0 = robot.bases[0].pose;
        let path = ParamValue::DoubleArray(vec![3.0, b0.x + 0.1, b0.y, b0.yaw]);
        let key = format!("base_paths.base_{}", robot.bases[0].id);
        let p = params(&[
            ("pretension_time", ParamValue::Double(0.5)),
            ("drive_settle_time", ParamValue::Double(0.5)),
            (key.as_str(), path),
        ])
        .unwrap();
        let mut m = MasterCore::new(p, robot.clone()).unwrap();
        let in_band: Vec<CableStateIn> = (0..4)
            .map(|b| CableStateIn {
                base: b,
                stamp: Stamp::from_secs(0.0),
                tensions: vec![2.0, 2.0],
                lengths: vec![1.0, 1.0],
            })
            .collect();
        // Heard at 0.1 s, the 0.5 s ramp ends at 0.6 s in the band: the
        // bases may drive from 1.1 s.
        let mut sent = Vec::new();
        for k in 1..=14 {
            let t = 0.1 * k as f64;
            let all: Vec<_> = (0..4).map(|b| odometry(b, t, &robot)).collect();
            let out = m
                .step(
                    MasterInputs {
                        odometry: &all,
                        cable_states: &in_band,
                        ..Default::default()
                    },
                    stamp_at(t),
                )
                .unwrap();
            let c = &out.commands[0];
            sent.push((t, c.drive_from, c.lengths.clone()));
        }
        for (t, from, _) in &sent {
            let ok = match from {
                None => *t < 0.6 - 1e-9,
                Some(f) => *t >= 0.6 - 1e-9 && (f.secs() - 1.1).abs() < 1e-9,
            };
            assert!(ok, "at {t}: drive_from {from:?}");
        }
        // The plan predicts the driving base parked until then (a command
        // at t is planned for t + 0.1 s), and on its path after.
        let lengths = |t: f64| &sent.iter().find(|s| (s.0 - t).abs() < 1e-9).unwrap().2;
        assert!((lengths(1.0)[0] - lengths(0.3)[0]).abs() < 1e-9);
        assert!(
            (lengths(1.4)[0] - lengths(0.3)[0]).abs() > 1e-4,
            "{:?} {:?}",
            lengths(1.4),
            lengths(0.3)
        );
    }
}
