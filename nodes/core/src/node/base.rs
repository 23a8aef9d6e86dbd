//! A mobile base's core [HTLCA Sect. 2.3-2.4]: takes the master's cable
//! commands (checked: sizes, finite, tension and speed limits, stale or out
//! of order are refused and the cables hold), fuses wheel odometry and gyro
//! (EKF), runs the cable loop (length control, with HTLCA [HTLCA Eqs.
//! 12-13] when on) and gives the winch set-points, the cable state, the
//! fused odometry, the drive's twist and diagnostics.
//!
//! Never drives a winch before knowing where it is: until the first winch
//! state the core gives no set-point, then it holds the measured lengths
//! until the first command (a restarted node takes over bumplessly). A
//! reading that is stale, of the wrong size or out of the load cell's
//! range freezes the HTLCA correction (the cables hold), with a diagnostic
//! at most once a second.

use serde::Serialize;

use super::frames::BaseFrames;
use super::ports::{Ports, Qos};
use super::{Diagnostic, Level, Throttle};
use crate::control::cable_loop::{CableLoop, Command, Rejection, paid_out};
use crate::control::friction::{CapstanEstimate, FrictionParams};
use crate::control::htlca::{DEFAULT_DRIVE_MEMORY, DEFAULT_MAX_CORRECTION, HtlcaGains};
use crate::control::path::{Drive, Waypoint, waypoints_from_flat};
use crate::control::planner::{Planner, Refusal};
use crate::control::supervisor::{Stop, StopCause, Supervisor, SupervisorParams};
use crate::error::{Error, ParamsError};
use crate::estimation::ekf::{EkfParams, PlanarEkf};
use crate::estimation::wheel_pose::WheelPoseFusion;
use crate::hw::Hardware;
use crate::model::{EulerConvention, PlanarPose, Robot};
use crate::params::{Parameters, Reader};
use crate::time::{Span, Stamp};

/// The base node's parameters.
#[derive(Debug, Clone, PartialEq)]
pub struct BaseParams {
    pub robot: String,
    /// The base's id in the robot file.
    pub base_id: u32,
    /// Control rate [Hz].
    pub rate: f64,
    /// A command further than this from the base's clock is refused, and
    /// the master counts as lost after this long without one [s].
    pub command_timeout: Span,
    /// Axial stiffness EA of the cables for the stretch compensation [N]
    /// (0 = rigid).
    pub cable_ea: f64,
    /// EE pose at power-on, where the winch lengths are known [x, y, z,
    /// roll, pitch, yaw] (R = Rx Ry Rz).
    pub home_pose: [f64; 6],
    /// The command stream's playback smoothing [s] (`CableLoop::with_smoothing`).
    pub command_smoothing: f64,
    /// The winches' position servo lag [s], which the set-points lead by
    /// (`CableLoop::with_lead`; 0 = none): the time constant of a step
    /// response of the servo.
    pub winch_lag: f64,
    /// HTLCA on (else length only, the paper's "W/O HTLCA").
    pub htlca: bool,
    /// Integral time constant of HTLCA [s].
    pub htlca_tau: f64,
    /// Bound of HTLCA's length correction [m].
    pub htlca_max_correction: f64,
    /// HTLCA's second integral, by the time of its zero [s] (0: the
    /// paper's PID).
    pub htlca_ramp_time: f64,
    /// HTLCA's drive feed-forward, by its memory of driving time [s] (0:
    /// none; `HtlcaGains::drive_memory`).
    pub htlca_drive_memory: f64,
    /// Load cell range [N]: readings above it are refused.
    pub load_cell_range: f64,
    pub max_winch_speed: f64,
    /// Winch states older than this are not used (the loop holds) [s].
    pub reading_timeout: Span,
    pub ekf: EkfParams,
    /// Fuse the drive's integrated pose by its increments between stamps
    /// (`ekf.wheel_pose`; `estimation::wheel_pose`), not its twists alone:
    /// a drive that publishes no pose is found out and left to its twists.
    pub wheel_pose: bool,
    /// The base's planned path (empty: parked) and its drive's limits.
    pub path: Vec<Waypoint>,
    pub drive: Drive,
    /// The friction-aware tension estimate (`control::friction`): HTLCA
    /// regulates the EE side's tension it gives instead of the load cell's
    /// reading (false: the paper's loop).
    pub friction_estimate: bool,
    pub friction: FrictionParams,
    /// The supervisor's trip time out of [T_min, T_max] [s] and tilt limit
    /// [rad].
    pub trip_time: Span,
    pub tilt_limit: f64,
    pub tension_trips: bool,
    /// What drives the winches (the simulator's topics, or a Dynamixel bus
    /// and a load-cell board).
    pub hardware: Hardware,
    /// Its TF frames (`frames.world`, `frames.odom`, `frames.base`).
    pub frames: BaseFrames,
}

impl BaseParams {
    /// What may change while the node runs (set_parameters).
    pub const LIVE: &[&str] = &[
        "htlca_tau",
        "htlca_max_correction",
        "htlca_ramp_time",
        "htlca_drive_memory",
    ];

    fn friction(r: &Reader) -> Result<(bool, FrictionParams), ParamsError> {
        let d = FrictionParams::default();
        let on = r.bool("friction.estimate", true)?;
        let mu_max = r.f64_in("friction.mu_max", d.mu_max, 0.0, 2.0)?;
        let mu_min = r.f64_in("friction.mu_min", d.mu_min, 0.0, mu_max)?;
        let p = FrictionParams {
            mu: r.f64_in("friction.mu", d.mu, mu_min, mu_max)?,
            mu_min,
            mu_max,
            identify: r.bool("friction.identify", d.identify)?,
            deadband: r.f64_in("friction.deadband", d.deadband, 0.0, 0.1)?,
            reversal_travel: r.f64_in("friction.reversal_travel", d.reversal_travel, 1e-5, 1.0)?,
            gain: r.f64_in("friction.gain", d.gain, 0.0, 1.0)?,
            crossing: r.f64_in("friction.crossing", d.crossing, 0.0, 0.1)?,
        };
        Ok((on, p))
    }

    pub fn from_params(p: &Parameters) -> Result<Self, ParamsError> {
        let r = Reader::new(p);
        let d = EkfParams::default();
        let robot = r.string("robot", "params/robots/mcdpr_4base_8cable.yaml")?;
        let base_id = r.i64_in("base_id", 1, 0, u32::MAX as i64)? as u32;
        let rate = r.f64_in("rate", 500.0, 1.0, 10_000.0)?;
        let command_timeout = r.span_in("command_timeout", 0.25, 1e-3, 60.0)?;
        // 20 ms: on the MCDPR over seeds 1-4, 11 and 21, with parked
        // bases standing still in the EKF (its zero-velocity update) and
        // the set-points leading by the servo's lag, worst parked 0.024 N
        // and moving 0.044 N; 10 ms gave 0.024 / 0.051 N, 30 ms 0.024 /
        // 0.045 N, 50 ms moving 0.059 N. Before the update the master's
        // plan carried the gyro's noise and needed 50 ms; restarting on
        // every command (before that) was a 0.1 s lag (docs/EXPERIMENTS.md).
        let command_smoothing = r.f64_in("command_smoothing", 0.02, 0.0, 1.0)?;
        let winch_lag = r.f64_in("winch_lag", 0.0, 0.0, 1.0)?;
        let cable_ea = r.non_negative("cable_ea", 0.0)?;
        let home_pose = r.array("home_pose", [0.0, 0.0, 0.5, 0.0, 0.0, 0.0])?;
        let htlca = r.bool("htlca", false)?;
        if htlca && cable_ea <= 0.0 {
            return Err(r.error(
                "htlca",
                "needs cable_ea > 0 (the cable stiffness sets its gains)",
            ));
        }
        let non_negative = |name: &str, v: &[f64]| {
            if v.iter().any(|x| *x < 0.0) {
                Err(r.error(name, format!("must not be negative (got {v:?})")))
            } else {
                Ok(())
            }
        };
        let process_noise = r.array("ekf.process_noise", d.process_noise)?;
        non_negative("ekf.process_noise", &process_noise)?;
        let odom_twist_variance = r.array("ekf.odom_twist_variance", d.odom_twist_variance)?;
        non_negative("ekf.odom_twist_variance", &odom_twist_variance)?;
        let initial_pose_variance =
            r.array("ekf.initial_pose_variance", d.initial_pose_variance)?;
        non_negative("ekf.initial_pose_variance", &initial_pose_variance)?;
        let ekf = EkfParams {
            process_noise,
            odom_twist_variance,
            gyro_variance: r.positive("ekf.gyro_variance", d.gyro_variance)?,
            standstill_variance: r.f64_in(
                "ekf.standstill_variance",
                d.standstill_variance,
                0.0,
                1.0,
            )?,
            initial_pose_variance,
        };
        let flat = r.list("path", &[])?;
        let path = waypoints_from_flat(&flat).ok_or_else(|| {
            r.error(
                "path",
                format!(
                    "expected [t, x, y, yaw, ...] with increasing t ({} numbers)",
                    flat.len()
                ),
            )
        })?;
        let params = Self {
            robot,
            base_id,
            rate,
            command_timeout,
            command_smoothing,
            winch_lag,
            cable_ea,
            home_pose,
            htlca,
            // 0.05 s: stable down to 0.01 s in the sweeps (session 13, with the
            // reel-in bound); 0.1 s left stiff driving cables 0.2-0.5 N
            // behind their ramps (docs/EXPERIMENTS.md).
            htlca_tau: r.f64_in("htlca_tau", 0.05, 1e-3, 100.0)?,
            htlca_max_correction: r.f64_in(
                "htlca_max_correction",
                DEFAULT_MAX_CORRECTION,
                1e-6,
                1.0,
            )?,
            // Off by default: with 2 s (a zero at 0.5 rad/s) it took the
            // moving fleet from 0.18 to 0.11 N, but it winds up over a large
            // start-up correction (EA 4000 N, 20 mm placement error: 4.2 s
            // below T_min; docs/EXPERIMENTS.md).
            htlca_ramp_time: r.f64_in("htlca_ramp_time", 0.0, 0.0, 1e3)?,
            htlca_drive_memory: r.f64_in("htlca_drive_memory", DEFAULT_DRIVE_MEMORY, 0.0, 1e4)?,
            load_cell_range: r.positive("load_cell_range", 49.0)?,
            max_winch_speed: r.positive("max_winch_speed", 0.5)?,
            reading_timeout: r.span_in("reading_timeout", 0.1, 1e-3, 10.0)?,
            ekf,
            wheel_pose: r.bool("ekf.wheel_pose", true)?,
            path,
            drive: super::drive_params(&r)?,
            friction_estimate: false,
            friction: FrictionParams::default(),
            trip_time: Span::ZERO,
            tilt_limit: 0.0,
            tension_trips: true,
            hardware: Hardware::Sim,
            frames: BaseFrames {
                world: String::new(),
                odom: String::new(),
                base: String::new(),
            },
        };
        let (friction_estimate, friction) = Self::friction(&r)?;
        let params = Self {
            friction_estimate,
            friction,
            trip_time: r.span_in("safety.trip_time", 0.2, 0.0, 60.0)?,
            tilt_limit: r.f64_in("safety.tilt_limit", 0.26, 0.0, 1.6)?,
            tension_trips: r.bool("safety.tension_trips", true)?,
            hardware: Hardware::read(&r)?,
            frames: BaseFrames::read(&r, params.base_id)?,
            ..params
        };
        // One control step at least per drive tick: a skipped tick ramps
        // the speed a step less than the master's prediction does.
        if params.drive.rate > rate {
            return Err(r.error(
                "drive.rate",
                format!(
                    "must not exceed the base's rate ({rate} Hz; got {} Hz)",
                    params.drive.rate
                ),
            ));
        }
        r.finish()?;
        Ok(params)
    }
}

/// Why a base cannot start with its parameters and robot.
#[derive(Debug, Clone, PartialEq)]
pub enum SetupError {
    UnknownBase {
        base_id: u32,
        robot: String,
    },
    /// The home pose cannot be held (IK or TDA refused it).
    HomePose(Refusal),
    /// `dynamixel.ids` does not give one servo per cable of the base.
    WinchCount {
        cables: usize,
        ids: usize,
    },
    /// The hardware needs the robot file's `winch` (drum and encoder).
    NoWinch {
        robot: String,
    },
    Compute(Error),
}

impl SetupError {
    /// The parameter the error is about.
    pub fn field(&self) -> &'static str {
        match self {
            Self::UnknownBase { .. } => "base_id",
            Self::HomePose(_) => "home_pose",
            Self::WinchCount { .. } => "dynamixel.ids",
            Self::NoWinch { .. } => "hardware",
            Self::Compute(_) => "",
        }
    }
}

impl std::fmt::Display for SetupError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::UnknownBase { base_id, robot } => write!(f, "{robot} has no base {base_id}"),
            Self::HomePose(r) => r.fmt(f),
            Self::WinchCount { cables, ids } => write!(
                f,
                "one id per winch: this base has {cables} cables, got {ids} ids"
            ),
            Self::NoWinch { robot } => write!(
                f,
                "{robot} has no `winch: {{drum_radius, counts_per_rev}}`: the hardware needs it to turn counts into metres"
            ),
            Self::Compute(e) => e.fmt(f),
        }
    }
}

/// The winches' state (sensor_msgs/JointState from the winch drivers):
/// paid-out length since power-on [m] and load cell [N] per cable.
#[derive(Debug, Clone, PartialEq)]
pub struct WinchState {
    pub stamp: Stamp,
    pub position: Vec<f64>,
    pub effort: Vec<f64>,
}

/// The drive's wheel odometry: the pose it integrated (in its own frame)
/// and its twist.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct WheelOdometry {
    pub stamp: Stamp,
    pub pose: PlanarPose,
    pub v: f64,
    pub w: f64,
}

/// The base's IMU: gyro z [rad/s] and, where it gives one, its
/// orientation (quaternion x, y, z, w) for the tilt.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ImuIn {
    pub stamp: Stamp,
    pub gyro_z: f64,
    pub orientation: Option<[f64; 4]>,
}

#[derive(Debug, Clone, Copy, Default)]
pub struct BaseInputs<'a> {
    pub commands: &'a [Command],
    pub winch: &'a [WinchState],
    pub wheel: &'a [WheelOdometry],
    pub imu: &'a [ImuIn],
    /// The fleet's emergency stop, when it changed (`/emergency_stop`).
    pub emergency_stop: Option<bool>,
    /// The hardware backend lost its bus this step (why).
    pub bus_lost: Option<&'a str>,
    /// A plan from the master (`plan`: nav_msgs/Path), decoded or refused.
    pub plan: Option<&'a Result<Vec<crate::control::path::Waypoint>, String>>,
}

/// The cables as the base sees them: geometric length (paid-out length
/// stretched by the tension) [m], load cell [N], the tension at the EE the
/// loop regulates (the friction-aware estimate, or the load cell without
/// it) [N], the identified friction coefficient, and the TDA tension the
/// loop follows [N] (0 before the first command).
#[derive(Debug, Clone, PartialEq, Default)]
pub struct CableStateOut {
    pub lengths: Vec<f64>,
    pub tensions: Vec<f64>,
    pub estimates: Vec<f64>,
    pub mu: Vec<f64>,
    pub targets: Vec<f64>,
    /// A command has been accepted (the targets are the master's).
    pub commanded: bool,
    /// When the lengths and tensions were measured.
    pub stamp: Stamp,
}

/// The fused estimate (nav_msgs/Odometry on `odom`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct OdometryOut {
    pub x: f64,
    pub y: f64,
    pub yaw: f64,
    pub v: f64,
    pub w: f64,
    /// Pose covariance, ROS layout (6 x 6 row-major, x y z rx ry rz).
    pub covariance: [f64; 36],
}

/// Something the base reports on /diagnostics.
#[derive(Debug, Clone, PartialEq)]
pub enum BaseEvent {
    CommandRejected {
        sequence: u64,
        reason: Rejection,
    },
    WinchStateWrongSize {
        positions: usize,
        efforts: usize,
        expected: usize,
    },
    ReadingRefused {
        cable: u32,
        value: f64,
    },
    NoWinchState {
        age: f64,
    },
    /// A step came `gap` s after the last, more than five periods: the
    /// process was starved of CPU (at most once a second; `count` so far).
    Stalled {
        gap: f64,
        count: u64,
    },
    MasterLost {
        timeout: f64,
    },
    Stopped(StopCause),
    Released,
    /// Commands that came while stopped (the winches hold).
    CommandsIgnored {
        count: u64,
    },
    /// A plan from the master replaced the path (its waypoints), or was
    /// refused (why: the path stays).
    PlanTaken {
        waypoints: usize,
    },
    PlanRefused {
        why: String,
    },
    /// Once a second.
    Heartbeat {
        master_lost: bool,
        received: u64,
        rejected: u64,
        wheel_drift: Option<[f64; 2]>,
    },
}

impl BaseEvent {
    pub fn diagnostic(&self) -> Diagnostic {
        match self {
            Self::CommandRejected { sequence, reason } => {
                Diagnostic::new(Level::Error, format!("rejected command: {reason}"))
                    .with("sequence", sequence)
            }
            Self::WinchStateWrongSize {
                positions,
                efforts,
                expected,
            } => Diagnostic::new(
                Level::Error,
                format!(
                    "winch state with {positions} positions and {efforts} efforts for {expected} cables"
                ),
            ),
            Self::ReadingRefused { cable, value } => Diagnostic::new(
                Level::Error,
                format!("refused tension reading {value} N of cable_{cable}: holding"),
            ),
            Self::NoWinchState { age } => Diagnostic::new(
                Level::Error,
                format!("no winch state for {age:.3} s: holding"),
            ),
            Self::Stalled { gap, count } => Diagnostic::new(
                Level::Warn,
                format!(
                    "step {:.0} ms after the last: the process is starved of CPU, \
                     or its clock jumps (stalls so far: {count})",
                    gap * 1e3
                ),
            ),
            Self::MasterLost { timeout } => {
                Diagnostic::new(Level::Warn, "master lost: holding cables")
                    .with("timeout_s", timeout)
            }
            Self::Stopped(cause) => Diagnostic::new(
                Level::Error,
                format!("stopped: {cause}: winches hold, drive stopped, until released"),
            ),
            Self::Released => Diagnostic::new(Level::Ok, "released: the stop is lifted"),
            Self::PlanTaken { waypoints } => Diagnostic::new(
                Level::Ok,
                format!("plan of {waypoints} waypoints taken: driven from the master's drive_from"),
            ),
            Self::PlanRefused { why } => Diagnostic::new(
                Level::Error,
                format!("plan refused: {why}; the path stays as it was"),
            ),
            Self::CommandsIgnored { count } => Diagnostic::new(
                Level::Warn,
                format!("{count} commands ignored while stopped"),
            ),
            Self::Heartbeat {
                master_lost,
                received,
                rejected,
                wheel_drift,
            } => {
                let (level, message) = if *master_lost {
                    (Level::Warn, "no command from the master: holding cables")
                } else {
                    (Level::Ok, "tracking")
                };
                let d = Diagnostic::new(level, message)
                    .with("received", received)
                    .with("rejected", rejected);
                match wheel_drift {
                    Some([distance, turn]) => d
                        .with("wheel_drift_m", format!("{distance:.4}"))
                        .with("wheel_drift_rad", format!("{turn:.4}")),
                    None => d,
                }
            }
        }
    }
}

/// Winch goals at the step's time and their rates: a late or stalled
/// loop's winches go on with the drive, which goes on at its twist,
/// instead of standing.
#[derive(Debug, Clone, PartialEq)]
pub struct WinchGoal {
    /// Paid-out lengths since power-on [m]. The set-points lead by the
    /// step a holding winch waits for the next one; a goal played on at
    /// its rate does not wait, so it is the set-point one step back (one
    /// step more lead made the turn's mean true tension error 0.116 N in
    /// process against 0.069 N: docs/TASKS.md).
    pub positions: Vec<f64>,
    /// [m/s] (`CableLoop::setpoint_rates`; zero while stopped).
    pub rates: Vec<f64>,
}

#[derive(Debug, Clone, Default)]
pub struct BaseOutputs {
    /// Winch set-points: paid-out lengths since power-on, as the winch
    /// state counts them [m] (none before the winches' state is known).
    pub winch: Option<Vec<f64>>,
    /// With them, for a driver that plays its goal on between commands
    /// (the simulator's): the goal at this step and its rate.
    pub winch_goal: Option<WinchGoal>,
    pub cable_state: Option<CableStateOut>,
    /// After each step with new wheel odometry.
    pub odometry: Option<OdometryOut>,
    /// The drive's twist (v [m/s], w [rad/s]) at `drive.rate`.
    pub drive: Option<(f64, f64)>,
    /// This base holds the fleet's emergency stop raised: it tripped on its
    /// own (tension, tilt, bus) and the stop has not been released since,
    /// so the master and the other bases stop with it (one base holding
    /// while the others move would strain its cables). A level, every
    /// step: its writer on the latched `/emergency_stop` publishes each
    /// change (true at the trip, false at the release, so that a late
    /// joiner hears this writer's last word right) and retries one that
    /// failed.
    pub raised_stop: bool,
    pub events: Vec<BaseEvent>,
}

/// Per-cable running statistics of |T_TDA - T_load_cell| [N].
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize)]
pub struct ErrorStats {
    pub count: u64,
    pub sum: f64,
    pub max: f64,
}

impl ErrorStats {
    fn add(&mut self, v: f64) {
        self.count += 1;
        self.sum += v;
        self.max = self.max.max(v);
    }

    pub fn mean(&self) -> f64 {
        self.sum / self.count.max(1) as f64
    }
}

/// What the base did (its JSON summary).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct BaseSummary {
    pub htlca: bool,
    pub cables: Vec<String>,
    pub refused_readings: u64,
    pub bad_readings: u64,
    pub tension_error_mean: Vec<f64>,
    pub tension_error_max: Vec<f64>,
    /// Time each load cell read below T_min once commanded [s].
    pub slack_time: Vec<f64>,
    pub commands_received: u64,
    pub commands_rejected: u64,
    pub commands_lost: u64,
    pub last_rejection: String,
    pub master_lost_at_end: bool,
    pub started_at: Option<f64>,
    pub first_command_at: Option<f64>,
    pub master_lost_intervals: Vec<[f64; 2]>,
    /// The friction coefficient each cable's estimate ended with, and the
    /// reversals it was identified from (empty without the estimate).
    pub friction_mu: Vec<f64>,
    pub friction_reversals: Vec<u64>,
    /// Every stop of the supervisor, and whether one is in force at the end.
    pub stops: Vec<Stop>,
    pub stopped_at_end: bool,
    pub commands_ignored: u64,
    /// Of those received, the ones that came before the first winch state
    /// (not taken: the first one taken starts from the measured lengths).
    pub commands_before_winch_state: u64,
    /// A parked base (no path, zero twist sent): how far its wheel odometry
    /// says it moved [m] and turned [rad] since the start.
    pub wheel_drift: Option<[f64; 2]>,
    /// Steps that came more than five periods after the last (the process
    /// starved of CPU), and the longest such gap [s].
    pub stalls: u64,
    pub longest_stall: f64,
}

pub struct BaseCore {
    params: BaseParams,
    /// k of [`HtlcaGains::for_stiffness`] [N/m].
    htlca_stiffness: f64,
    cable_ids: Vec<u32>,
    names: Vec<String>,
    /// The winches' drum radius [m], where the robot file gives it: the
    /// drums are then joints on `/joint_states`.
    drum_radius: Option<f64>,
    t_min: Vec<f64>,
    t_max: Vec<f64>,
    /// Paid-out lengths at power-on (the home pose's) [m].
    home_paid_out: Vec<f64>,
    cable_loop: CableLoop,
    /// Per cable, with `friction_estimate`.
    friction: Option<Vec<CapstanEstimate>>,
    supervisor: Supervisor,
    /// See [`BaseOutputs::raised_stop`].
    raised_stop: bool,
    /// Commands ignored while stopped since the last one taken.
    ignored_since: u64,
    /// A parked base's wheel dead reckoning: (stamp, x, y, yaw).
    wheel_track: Option<(Stamp, f64, f64, f64)>,
    /// The latest wheel speed [m/s] and when it came.
    wheel_speed: Option<(f64, Stamp)>,
    ekf: PlanarEkf,
    wheel_pose: Option<WheelPoseFusion>,
    /// The latest winch state: paid-out lengths [m], tensions [N], and when
    /// it arrived.
    measured: Option<(Vec<f64>, Vec<f64>, Stamp)>,
    /// When the latest winch state was measured, by its stamp (the
    /// simulator's: the time its step stands for; the driver's clock, which
    /// must be the base's), never after it arrived nor before the reading
    /// timeout: the cable state's stamp. The master compares its lengths
    /// with its plans at that time; stamped on arrival instead, a state
    /// the network held 25 ms had the EE pose feedback lead the path by
    /// as much (1 mm at 4 cm/s).
    measured_stamp: Stamp,
    /// The changes of the twist given to the EKF over the last second
    /// (when, dv, dw).
    drive_changes: Vec<(Stamp, f64, f64)>,
    /// A winch state has come: the loop holds the measured lengths.
    winches_known: bool,
    last_now: Option<Stamp>,
    /// The master's `drive_from` (latest accepted command): a path is
    /// driven from then on, while the master commands.
    drive_from: Option<Stamp>,
    next_drive: Stamp,
    /// The drive's last commanded speed [m/s] (its ramp's start).
    last_speed: f64,
    /// The last tick's (now, path time): the pace of the path's time
    /// (the master's clock slows it to hold the fleet).
    path_clock: Option<(Stamp, Span)>,
    next_heartbeat: Stamp,
    bad_reading: Throttle,
    stale: Throttle,
    stalled: Throttle,
    master_lost_reported: bool,
    lost_since: Option<Stamp>,
    errors: Vec<ErrorStats>,
    slack: Vec<f64>,
    out: BaseOutputs,
    summary: BaseSummary,
}

fn htlca_gains(stiffness: f64, p: &BaseParams) -> HtlcaGains {
    HtlcaGains::for_stiffness(stiffness, p.htlca_tau, p.htlca_max_correction)
        .with_ramp(p.htlca_ramp_time)
        .with_drive_memory(p.htlca_drive_memory)
}

impl BaseCore {
    pub fn new(params: BaseParams, robot: &Robot) -> Result<Self, SetupError> {
        let b = robot
            .bases
            .iter()
            .position(|x| x.id == params.base_id)
            .ok_or_else(|| SetupError::UnknownBase {
                base_id: params.base_id,
                robot: params.robot.clone(),
            })?;
        let mut planner = Planner::new(robot.clone(), EulerConvention::Xyz);
        let mine = planner.cables_of_base(b);
        if let Hardware::Dynamixel { bus, .. } = &params.hardware {
            if bus.ids.len() != mine.len() {
                return Err(SetupError::WinchCount {
                    cables: mine.len(),
                    ids: bus.ids.len(),
                });
            }
            if robot.winch.is_none() {
                return Err(SetupError::NoWinch {
                    robot: params.robot.clone(),
                });
            }
        }
        let plan = planner
            .plan(&params.home_pose, &robot.nominal_base_poses())
            .map_err(SetupError::Compute)?
            .map_err(SetupError::HomePose)?;
        let ea = params.cable_ea;
        let home_paid_out: Vec<f64> = mine
            .iter()
            .map(|&c| paid_out(ea, plan.lengths[c], plan.tensions[c]))
            .collect();
        let max_tension = mine
            .iter()
            .map(|&c| robot.cables[c].tension_max)
            .fold(0.0, f64::max);
        let mut cable_loop = CableLoop::new(home_paid_out.clone(), ea, params.command_timeout)
            .with_limits(max_tension, params.max_winch_speed)
            .with_smoothing(params.command_smoothing)
            .with_lead(params.winch_lag);
        // Stiffness at the EE of this base's first cable at home (EA / L).
        let htlca_stiffness = ea / plan.lengths[mine[0]].max(0.1);
        if params.htlca {
            cable_loop = cable_loop.with_htlca(
                htlca_gains(htlca_stiffness, &params),
                params.load_cell_range,
            );
        }
        let parked = robot.bases[b].pose;
        let ekf = PlanarEkf::new(params.ekf, parked.x, parked.y, parked.yaw);
        // Each exit pulley's wrap angle at home (the cable comes up from the
        // drum along -k and leaves at the tangency angle; mu is identified
        // online, which takes the angle's change over the workspace too).
        let friction = if params.friction_estimate {
            let home = crate::model::Geometry::new(robot, &robot.nominal_base_poses())
                .and_then(|g| {
                    g.inverse_kinematics(&crate::model::Pose::from_zeta(
                        &params.home_pose,
                        EulerConvention::Xyz,
                    ))
                })
                .map_err(SetupError::Compute)?;
            Some(
                mine.iter()
                    .map(|&c| {
                        let wrap = std::f64::consts::PI - home[c].psi + std::f64::consts::FRAC_PI_2;
                        CapstanEstimate::new(wrap, params.friction)
                    })
                    .collect(),
            )
        } else {
            None
        };
        let cable_ids: Vec<u32> = mine.iter().map(|&c| robot.cables[c].id).collect();
        let names: Vec<String> = cable_ids.iter().map(|id| format!("cable_{id}")).collect();
        let n = mine.len();
        let summary = BaseSummary {
            htlca: params.htlca,
            cables: names.clone(),
            refused_readings: 0,
            bad_readings: 0,
            tension_error_mean: vec![0.0; n],
            tension_error_max: vec![0.0; n],
            slack_time: vec![0.0; n],
            commands_received: 0,
            commands_rejected: 0,
            commands_lost: 0,
            last_rejection: String::new(),
            master_lost_at_end: true,
            started_at: None,
            first_command_at: None,
            master_lost_intervals: Vec::new(),
            friction_mu: Vec::new(),
            friction_reversals: Vec::new(),
            stops: Vec::new(),
            stopped_at_end: false,
            commands_ignored: 0,
            commands_before_winch_state: 0,
            wheel_drift: None,
            stalls: 0,
            longest_stall: 0.0,
        };
        let t_min: Vec<f64> = mine.iter().map(|&c| robot.cables[c].tension_min).collect();
        let supervisor = Supervisor::new(SupervisorParams {
            trip_time: params.trip_time,
            tilt_limit: params.tilt_limit,
            tension_trips: params.tension_trips,
            cable_ids: cable_ids.clone(),
            t_min: t_min.clone(),
            t_max: mine.iter().map(|&c| robot.cables[c].tension_max).collect(),
        });
        let wheel_pose = (params.wheel_pose).then(|| {
            let e = &params.ekf;
            WheelPoseFusion::new(e.odom_twist_variance[1], e.gyro_variance)
        });
        Ok(Self {
            t_max: mine.iter().map(|&c| robot.cables[c].tension_max).collect(),
            t_min,
            params,
            htlca_stiffness,
            cable_ids,
            names,
            drum_radius: robot.winch.as_ref().map(|w| w.drum_radius),
            home_paid_out,
            cable_loop,
            friction,
            supervisor,
            raised_stop: false,
            wheel_track: None,
            wheel_speed: None,
            ignored_since: 0,
            wheel_pose,
            ekf,
            measured: None,
            measured_stamp: Stamp::ZERO,
            drive_changes: Vec::new(),
            winches_known: false,
            last_now: None,
            drive_from: None,
            next_drive: Stamp::MIN,
            last_speed: 0.0,
            path_clock: None,
            next_heartbeat: Stamp::MIN,
            bad_reading: Throttle::default(),
            stale: Throttle::default(),
            stalled: Throttle::default(),
            master_lost_reported: false,
            lost_since: None,
            errors: vec![ErrorStats::default(); n],
            slack: vec![0.0; n],
            out: BaseOutputs::default(),
            summary,
        })
    }

    /// Takes the [`BaseParams::LIVE`] values of `p` while running: HTLCA's
    /// time constant, bound and ramp, retuned bumplessly. The rest of `p`
    /// is not looked at.
    pub fn set_live(&mut self, p: &BaseParams) {
        self.params.htlca_tau = p.htlca_tau;
        self.params.htlca_max_correction = p.htlca_max_correction;
        self.params.htlca_ramp_time = p.htlca_ramp_time;
        self.params.htlca_drive_memory = p.htlca_drive_memory;
        self.cable_loop
            .retune_htlca(htlca_gains(self.htlca_stiffness, &self.params));
    }

    /// The node's topics (relative to its namespace, `/base_<i>`).
    pub fn ports(&self) -> Ports {
        use super::ports::types::*;
        let mut ports = Ports::default().input("cable_command", CABLE_COMMAND, Qos::Command);
        // The simulator's winches are topics; a hardware base shows what it
        // read where the simulator's state would be.
        ports = match self.params.hardware {
            Hardware::Sim => ports
                .input("winch/joint_states", JOINT_STATE, Qos::Sensor)
                .output("winch/command", JOINT_STATE, Qos::Sensor),
            Hardware::Dynamixel { .. } => {
                ports.output("winch/joint_states", JOINT_STATE, Qos::Sensor)
            }
        };
        ports = ports
            .input("wheel_odom", ODOMETRY, Qos::Sensor)
            .input("imu", IMU, Qos::Sensor)
            .input("/emergency_stop", BOOL, Qos::Latched)
            .input("plan", PATH, Qos::Latched)
            .output("/emergency_stop", BOOL, Qos::Latched)
            .output("cable_state", JOINT_STATE, Qos::Sensor);
        if self.params.friction_estimate {
            ports = ports.output("tension_estimate", JOINT_STATE, Qos::Sensor);
        }
        if self.drum_radius.is_some() {
            // The drums as the URDF's joints, for robot_state_publisher.
            ports = ports.output("/joint_states", JOINT_STATE, Qos::Command);
        }
        ports
            .output("odom", ODOMETRY, Qos::Sensor)
            .output("cmd_vel", TWIST, Qos::Command)
            .output("/tf", TF, Qos::Tf)
            .output("/tf_static", TF, Qos::TfStatic)
            .output("/diagnostics", DIAGNOSTICS, Qos::Command)
    }

    /// What the last step gave.
    pub fn outputs(&self) -> &BaseOutputs {
        &self.out
    }

    pub fn params(&self) -> &BaseParams {
        &self.params
    }

    /// Cable names (`cable_<id>`) in the base's order.
    pub fn names(&self) -> &[String] {
        &self.names
    }

    /// The base's status, its heartbeat on /diagnostics: the supervisor
    /// (running or stopped, and why), the master's commands (coming or
    /// lost: holding), and each winch (its length and tension, WARN out of
    /// [T_min, T_max], ERROR before any winch state).
    pub fn status(&self, now: Stamp) -> Vec<Diagnostic> {
        let mut out = Vec::with_capacity(2 + self.names.len());
        out.push(
            match self.stopped() {
                Some(cause) => Diagnostic::new(Level::Error, format!("stopped: {cause}")),
                None => Diagnostic::new(Level::Ok, "running"),
            }
            .of("supervisor"),
        );
        out.push(
            if self.cable_loop.master_lost(now) {
                Diagnostic::new(Level::Warn, "no command from the master: holding")
            } else {
                Diagnostic::new(Level::Ok, "commanded")
            }
            .of("master"),
        );
        let state = self.out.cable_state.as_ref();
        for (c, name) in self.names.iter().enumerate() {
            let d = match state {
                None => Diagnostic::new(Level::Error, "no winch state"),
                Some(s) => {
                    let (t, l) = (s.tensions[c], s.lengths[c]);
                    let band = (self.t_min[c], self.t_max[c]);
                    let (level, side) = if t >= band.0 && t <= band.1 {
                        (Level::Ok, "in")
                    } else {
                        (Level::Warn, "outside")
                    };
                    let text = format!("tension {t:.2} N {side} [{:.2}, {:.2}]", band.0, band.1);
                    Diagnostic::new(level, text)
                        .with("length_m", format!("{l:.4}"))
                        .with("tension_n", format!("{t:.3}"))
                }
            };
            out.push(d.of(format!("winches/{name}")));
        }
        out
    }

    /// Cable ids in the base's order.
    pub fn cable_ids(&self) -> &[u32] {
        &self.cable_ids
    }

    /// The winches' drum radius [m], if the robot file gives it.
    pub fn drum_radius(&self) -> Option<f64> {
        self.drum_radius
    }

    /// The EKF's pose estimate.
    pub fn estimate(&self) -> crate::model::PlanarPose {
        let (x, y, yaw) = self.ekf.pose();
        crate::model::PlanarPose::new(x, y, yaw)
    }

    pub fn cable_loop(&self) -> &CableLoop {
        &self.cable_loop
    }

    pub fn summary(&self, now: Stamp) -> BaseSummary {
        let mut s = self.summary.clone();
        s.tension_error_mean = self.errors.iter().map(|e| e.mean()).collect();
        s.tension_error_max = self.errors.iter().map(|e| e.max).collect();
        s.slack_time.clone_from(&self.slack);
        s.refused_readings = self.cable_loop.refused_readings;
        s.master_lost_at_end = self.cable_loop.master_lost(now);
        if let Some(f) = &self.friction {
            s.friction_mu = f.iter().map(CapstanEstimate::mu).collect();
            s.friction_reversals = f.iter().map(|e| e.reversals).collect();
        }
        s.stops.clone_from(&self.supervisor.stops);
        s.stopped_at_end = self.supervisor.stopped().is_some();
        s
    }

    /// The paid-out lengths the winch state's positions count from (the
    /// winches' zero at power-on) [m].
    pub fn winch_origin(&self) -> &[f64] {
        &self.home_paid_out
    }

    /// Set-points as the winches count them: paid out since power-on.
    fn since_power_on(&self, setpoints: &[f64]) -> Vec<f64> {
        setpoints
            .iter()
            .zip(&self.home_paid_out)
            .map(|(s, o)| s - o)
            .collect()
    }

    /// Why the base is stopped, if it is.
    pub fn stopped(&self) -> Option<&StopCause> {
        self.supervisor.stopped()
    }

    /// A throttled diagnostic of a bad reading (counted always).
    fn bad(&mut self, event: BaseEvent, now: Stamp) {
        self.summary.bad_readings += 1;
        if self.bad_reading.hit(now) {
            self.out.events.push(event);
        }
    }

    /// A managed base's activation: the supervisor watches afresh (a time
    /// out of band before the pause is not one now), the loop's first
    /// period is a nominal one, and it controls from the next winch state,
    /// not from one read before the pause.
    pub fn arm(&mut self) {
        self.supervisor.rearm();
        self.last_now = None;
        self.measured = None;
    }

    /// One control period at `now`.
    pub fn step(&mut self, inputs: BaseInputs, now: Stamp) -> &BaseOutputs {
        self.out = BaseOutputs::default();
        let nominal = 1.0 / self.params.rate;
        // The time since the last step, as the loop actually ran (bounded:
        // a long stall is not integrated at once).
        let elapsed = self.last_now.map_or(nominal, |t| (now - t).secs().max(0.0));
        let dt = elapsed.min(5.0 * nominal);
        if elapsed > dt {
            self.stall(elapsed, now);
        }
        self.last_now = Some(now);
        self.summary.started_at.get_or_insert(now.secs());
        self.take_winch_states(inputs.winch, now);
        match inputs.plan {
            Some(Ok(path)) => {
                self.params.path.clone_from(path);
                let waypoints = path.len();
                self.out.events.push(BaseEvent::PlanTaken { waypoints });
            }
            Some(Err(why)) => {
                let why = why.clone();
                self.out.events.push(BaseEvent::PlanRefused { why });
            }
            None => {}
        }
        self.supervise(&inputs, now);
        if self.supervisor.stopped().is_some() {
            self.summary.commands_ignored += inputs.commands.len() as u64;
            self.ignored_since += inputs.commands.len() as u64;
        } else if !self.winches_known {
            // A restarted node whose first command comes before the first
            // winch state would take over from its power-on lengths, not
            // from the winches' (their last process's correction lost:
            // 9 mm of slack in the LAN test). The next command will do.
            let n = inputs.commands.len() as u64;
            self.summary.commands_received += n;
            self.summary.commands_before_winch_state += n;
            self.ignored_since += n;
        } else {
            self.take_commands(inputs.commands, now);
        }
        self.localize(&inputs, elapsed, now);
        let ((x, y, yaw), (v, w)) = (self.ekf.pose(), self.ekf.twist());
        (self.cable_loop).set_base(PlanarPose::new(x, y, yaw), v, w);
        // HTLCA's drive feed-forward takes the wheels' speed while it is
        // fresh; without odometry the base counts as parked.
        let speed = self
            .wheel_speed
            .filter(|&(_, at)| now - at <= self.params.reading_timeout)
            .map_or(0.0, |(v, _)| v);
        self.cable_loop.set_drive_speed(speed);
        if !inputs.wheel.is_empty() {
            let (x, y, yaw) = self.ekf.pose();
            let (v, w) = self.ekf.twist();
            self.out.odometry = Some(OdometryOut {
                x,
                y,
                yaw,
                v,
                w,
                covariance: self.ekf.pose_covariance_6x6(),
            });
        }
        if self.supervisor.stopped().is_some() {
            // The winches hold the loop's set-points (not stepped while
            // stopped), the drive stops at once (a ramp is for driving).
            if self.measured.is_some() {
                self.hold_winches();
            }
            self.out.drive = Some((0.0, 0.0));
            self.last_speed = 0.0;
            self.command_drive((0.0, 0.0), now);
            self.report_state();
        } else {
            self.control(dt, now);
            self.drive(now);
        }
        self.watch_master(now);
        &self.out
    }

    /// The supervisor's inputs: the e-stop, the load cells, the tilt, the
    /// bus.
    fn supervise(&mut self, inputs: &BaseInputs, now: Stamp) {
        let was = self.supervisor.stopped().is_some();
        if let Some(engaged) = inputs.emergency_stop
            && self.supervisor.emergency_stop(engaged, now) == Some(false)
        {
            self.out.events.push(BaseEvent::Released);
            self.raised_stop = false;
        }
        if let Some((_, tension, _)) = &self.measured {
            self.supervisor.tensions(tension, now);
        }
        for imu in inputs.imu {
            if let Some(q) = imu.orientation {
                self.supervisor.orientation(q, now);
            }
        }
        if let Some(why) = inputs.bus_lost {
            self.supervisor.bus_lost(why, now);
        }
        if let (false, Some(cause)) = (was, self.supervisor.stopped()) {
            self.raised_stop |= *cause != StopCause::EmergencyStop;
            self.out.events.push(BaseEvent::Stopped(cause.clone()));
        }
        self.out.raised_stop = self.raised_stop;
    }

    /// The winches held at the loop's set-points, their goal standing.
    fn hold_winches(&mut self) {
        let held = self.since_power_on(self.cable_loop.setpoints());
        self.out.winch_goal = Some(WinchGoal {
            positions: held.clone(),
            rates: vec![0.0; held.len()],
        });
        self.out.winch = Some(held);
    }

    /// While stopped: the cable state still goes out (no control).
    fn report_state(&mut self) {
        if let Some((paid, tension, _)) = &self.measured {
            self.out.cable_state = Some(self.cable_state(paid, tension, tension.clone(), false));
        }
    }

    /// The cable state: the geometric length (paid-out length stretched by
    /// the tension), the readings, the loop's tensions and targets.
    fn cable_state(
        &self,
        paid: &[f64],
        tension: &[f64],
        estimates: Vec<f64>,
        commanded: bool,
    ) -> CableStateOut {
        let ea = self.params.cable_ea;
        CableStateOut {
            lengths: paid
                .iter()
                .zip(tension)
                .map(|(p, t)| if ea > 0.0 { p * (1.0 + t / ea) } else { *p })
                .collect(),
            tensions: tension.to_vec(),
            estimates,
            mu: match &self.friction {
                Some(f) => f.iter().map(CapstanEstimate::mu).collect(),
                None => vec![0.0; tension.len()],
            },
            targets: self.cable_loop.target_tensions.clone(),
            commanded,
            stamp: self.measured_stamp,
        }
    }

    fn take_commands(&mut self, commands: &[Command], now: Stamp) {
        for cmd in commands {
            self.summary.commands_received += 1;
            let previous = self.cable_loop.last_sequence();
            match self.cable_loop.command(cmd, now) {
                Ok(()) => {
                    if let Some(p) = previous {
                        // Those ignored while stopped came; they are not lost.
                        let gap = cmd.sequence.saturating_sub(p + 1);
                        self.summary.commands_lost += gap.saturating_sub(self.ignored_since);
                    }
                    self.ignored_since = 0;
                    self.drive_from = cmd.drive_from;
                    self.master_lost_reported = false;
                    self.summary.first_command_at.get_or_insert(now.secs());
                    if let Some(since) = self.lost_since.take() {
                        self.summary
                            .master_lost_intervals
                            .push([since.secs(), now.secs()]);
                    }
                }
                Err(reason) => {
                    self.summary.commands_rejected += 1;
                    self.summary.last_rejection = reason.to_string();
                    self.out.events.push(BaseEvent::CommandRejected {
                        sequence: cmd.sequence,
                        reason,
                    });
                }
            }
        }
    }

    /// A step `gap` s after the last, beyond the bounded dt: the rest of
    /// the stall still passes for the stream's due times, and is said.
    fn stall(&mut self, gap: f64, now: Stamp) {
        self.cable_loop.pass_time(gap - 5.0 / self.params.rate);
        self.summary.stalls += 1;
        self.summary.longest_stall = self.summary.longest_stall.max(gap);
        if self.stalled.hit(now) {
            let count = self.summary.stalls;
            self.out.events.push(BaseEvent::Stalled { gap, count });
        }
    }

    fn take_winch_states(&mut self, states: &[WinchState], now: Stamp) {
        let n = self.names.len();
        for s in states {
            if s.position.len() != n || s.effort.len() != n {
                self.bad(
                    BaseEvent::WinchStateWrongSize {
                        positions: s.position.len(),
                        efforts: s.effort.len(),
                        expected: n,
                    },
                    now,
                );
                continue;
            }
            let lengths: Vec<f64> = (0..n)
                .map(|k| self.home_paid_out[k] + s.position[k])
                .collect();
            if !self.winches_known {
                // Start from where the winches are (after a restart they
                // are not at their power-on lengths).
                self.cable_loop.hold_at(&lengths);
                self.winches_known = true;
            }
            self.measured = Some((lengths, s.effort.clone(), now));
            // A stamp later than now, older than the reading timeout, or
            // none (zero: a driver that does not stamp) is not the
            // measurement's: the arrival stands for it.
            let fresh = now - s.stamp <= self.params.reading_timeout;
            self.measured_stamp = match s.stamp > Stamp::ZERO && s.stamp < now && fresh {
                true => s.stamp,
                false => now,
            };
        }
    }

    /// The cable loop: set-points from the latest fresh winch state.
    fn control(&mut self, dt: f64, now: Stamp) {
        let Some((paid, tension, at)) = self.measured.take() else {
            // Never drive a winch before knowing where it is.
            return;
        };
        let fresh = now - at <= self.params.reading_timeout;
        let estimates = if fresh {
            self.ee_tensions(&paid, &tension)
        } else {
            tension.clone()
        };
        let setpoints = if fresh {
            match self.cable_loop.step_with_tensions(dt, &estimates) {
                Ok(sp) => sp.to_vec(),
                Err(bad) => {
                    let event = BaseEvent::ReadingRefused {
                        cable: self.cable_ids[bad.cable],
                        value: bad.value,
                    };
                    self.bad(event, now);
                    self.cable_loop.setpoints().to_vec()
                }
            }
        } else {
            // Not a bad reading: none came (counted by the throttle).
            if self.stale.hit(now) {
                self.out.events.push(BaseEvent::NoWinchState {
                    age: (now - at).secs(),
                });
            }
            self.cable_loop.step_holding(dt).to_vec()
        };
        let winch = self.since_power_on(&setpoints);
        let rates = self.cable_loop.setpoint_rates().to_vec();
        self.out.winch_goal = Some(WinchGoal {
            positions: winch.iter().zip(&rates).map(|(p, r)| p - r * dt).collect(),
            rates,
        });
        self.out.winch = Some(winch);
        if fresh {
            let commanded = self.cable_loop.last_sequence().is_some();
            if commanded {
                for (k, &t) in estimates.iter().enumerate() {
                    self.errors[k].add((self.cable_loop.target_tensions[k] - t).abs());
                    if t < self.t_min[k] {
                        self.slack[k] += dt;
                    }
                }
            }
            self.out.cable_state = Some(self.cable_state(&paid, &tension, estimates, commanded));
        }
        self.measured = Some((paid, tension, at));
    }

    /// The tensions HTLCA regulates: the friction-aware estimate of each
    /// cable's EE side from its load cell and winch position, or the
    /// readings as they are (without the estimate, or when one is not a
    /// reading: the loop then refuses them and holds).
    fn ee_tensions(&mut self, paid: &[f64], tension: &[f64]) -> Vec<f64> {
        let Some(f) = self.friction.as_mut() else {
            return tension.to_vec();
        };
        let range = self.params.load_cell_range;
        if tension
            .iter()
            .any(|t| !t.is_finite() || *t < -0.01 * range || *t > range)
        {
            f.iter_mut().for_each(CapstanEstimate::bad_reading);
            return tension.to_vec();
        }
        f.iter_mut()
            .zip(tension.iter().zip(paid))
            .map(|(e, (&t, &p))| e.update(t, p))
            .collect()
    }

    /// The EKF over the time since the last step, with the gyro, the wheels'
    /// twists and their integrated pose (`estimation::wheel_pose`).
    fn localize(&mut self, inputs: &BaseInputs, elapsed: f64, now: Stamp) {
        // The pose moves on through a stall of the loop (bounded at 1 s):
        // over the clamped dt the estimate would lose a driving base's
        // travel beyond five periods.
        self.ekf.predict(elapsed.min(1.0));
        if let Some(f) = &mut self.wheel_pose {
            let (x, y, yaw) = self.ekf.pose();
            f.record(now, PlanarPose::new(x, y, yaw));
        }
        for imu in inputs.imu {
            let unseen = self.unseen_commands(imu.stamp);
            self.ekf.update_gyro_late(imu.gyro_z, unseen.1);
            if let Some(f) = &mut self.wheel_pose {
                f.gyro(imu.stamp, imu.gyro_z);
            }
        }
        for wheel in inputs.wheel {
            let unseen = self.unseen_commands(wheel.stamp);
            self.ekf.update_odometry_late(wheel.v, wheel.w, unseen);
            if let Some(f) = &mut self.wheel_pose {
                f.wheel(wheel.stamp, wheel.pose, (wheel.v, wheel.w));
            }
            self.dead_reckon(wheel);
            if wheel.v.is_finite() {
                self.wheel_speed = Some((wheel.v.abs(), now));
            }
        }
        if let Some(c) = self.wheel_pose.as_mut().and_then(|f| f.correction(now)) {
            self.ekf.shift(c);
        }
    }

    /// A parked base integrates its wheel odometry alone (x, y, yaw from
    /// the start): what the drive's encoders say of a base that was told
    /// not to move.
    fn dead_reckon(&mut self, wheel: &WheelOdometry) {
        if !(self.params.path.is_empty() && wheel.v.is_finite() && wheel.w.is_finite()) {
            return;
        }
        let (last, mut x, mut y, mut yaw) =
            self.wheel_track.unwrap_or((wheel.stamp, 0.0, 0.0, 0.0));
        let dt = (wheel.stamp - last).secs().clamp(0.0, 1.0);
        x += wheel.v * dt * (yaw + 0.5 * wheel.w * dt).cos();
        y += wheel.v * dt * (yaw + 0.5 * wheel.w * dt).sin();
        yaw += wheel.w * dt;
        self.wheel_track = Some((wheel.stamp, x, y, yaw));
        self.summary.wheel_drift = Some([x.hypot(y), yaw]);
    }

    /// The drive's twist: along the path (its times count from the
    /// master's `drive_from`) by the base's own estimate, zero when parked,
    /// before `drive_from`, and once
    /// the master is lost (its winches hold: driving on would strain the
    /// cables the master no longer plans for).
    fn drive(&mut self, now: Stamp) {
        if now < self.next_drive {
            return;
        }
        let (x, y, yaw) = self.ekf.pose();
        let p = &self.params;
        let from = self
            .drive_from
            .filter(|&t| now >= t && !self.cable_loop.master_lost(now));
        let (twist, next) = match from {
            // On the drive's ticks from drive_from (the master's plan steps
            // on the same ones: `Drive::tick`).
            Some(from) if !p.path.is_empty() => {
                let tick = p.drive.tick(now - from);
                let pose = crate::model::PlanarPose::new(x, y, yaw);
                let rate = match self.path_clock.replace((now, now - from)) {
                    Some((then, t)) if now > then => {
                        ((now - from) - t).secs() / (now - then).secs()
                    }
                    _ => 1.0,
                };
                (
                    p.drive
                        .follow(&p.path, tick.secs(), rate, &pose, self.last_speed),
                    from + tick + p.drive.period(),
                )
            }
            // Parked: the next tick, or drive_from's if it comes first.
            _ => {
                self.path_clock = None;
                let next = now + p.drive.period();
                let first = self.drive_from.filter(|&t| t > now).unwrap_or(next);
                ((0.0, 0.0), next.min(first))
            }
        };
        self.next_drive = next;
        self.last_speed = twist.0;
        self.command_drive(twist, now);
        self.out.drive = Some(twist);
    }

    /// The drive's twist into the EKF, the change remembered with its time
    /// (for the measurements taken before it: [`Self::unseen_commands`]).
    fn command_drive(&mut self, twist: (f64, f64), now: Stamp) {
        let (v0, w0) = self.ekf.commanded();
        let change = (twist.0 - v0, twist.1 - w0);
        if self.ekf.command(twist.0, twist.1) && change != (0.0, 0.0) {
            let old = self
                .drive_changes
                .partition_point(|c| now - c.0 > Span::from_secs(1.0));
            self.drive_changes.drain(..old);
            self.drive_changes.push((now, change.0, change.1));
        }
    }

    /// The sum of the twist changes commanded after `stamp`: what a
    /// measurement stamped then had not seen.
    fn unseen_commands(&self, stamp: Stamp) -> (f64, f64) {
        (self.drive_changes.iter())
            .filter(|c| c.0 > stamp)
            .fold((0.0, 0.0), |(v, w), c| (v + c.1, w + c.2))
    }

    fn watch_master(&mut self, now: Stamp) {
        let lost = self.cable_loop.master_lost(now);
        if lost && self.cable_loop.last_sequence().is_some() && !self.master_lost_reported {
            self.master_lost_reported = true;
            self.lost_since = Some(now);
            self.out.events.push(BaseEvent::MasterLost {
                timeout: self.params.command_timeout.secs(),
            });
        }
        if now >= self.next_heartbeat {
            self.next_heartbeat = now + Span::from_secs(1.0);
            self.out.events.push(BaseEvent::Heartbeat {
                master_lost: lost,
                received: self.summary.commands_received,
                rejected: self.summary.commands_rejected,
                wheel_drift: self.summary.wheel_drift,
            });
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::params::ParamValue;

    use super::super::fixtures::{given, mcdpr as robot};

    fn params(g: &[(&str, ParamValue)]) -> Result<BaseParams, ParamsError> {
        BaseParams::from_params(&given(g, "/base_1/base"))
    }

    fn at(s: f64) -> Stamp {
        Stamp::from_secs(s)
    }

    fn state(stamp: f64, position: Vec<f64>, effort: Vec<f64>) -> WinchState {
        WinchState {
            stamp: at(stamp),
            position,
            effort,
        }
    }

    #[test]
    fn parameters_refuse_what_cannot_work_and_name_the_field() {
        let e = params(&[("htlca", ParamValue::Bool(true))]).unwrap_err();
        assert_eq!(e.field, "htlca");
        let e =
            params(&[("ekf.process_noise", ParamValue::DoubleArray(vec![1.0; 4]))]).unwrap_err();
        assert_eq!(e.field, "ekf.process_noise");
        assert!(e.message.contains("expected 5 numbers, got 4"), "{e}");
        let e = params(&[("home_pose", ParamValue::DoubleArray(vec![0.0; 5]))]).unwrap_err();
        assert_eq!(e.field, "home_pose");
        // A drive tick without a control step would be skipped.
        let e = params(&[("rate", ParamValue::Double(30.0))]).unwrap_err();
        assert_eq!(e.field, "drive.rate");
        assert!(e.message.contains("base's rate (30 Hz; got 50 Hz)"), "{e}");
        assert!(params(&[("rate", ParamValue::Double(50.0))]).is_ok());
        let p = params(&[("base_id", ParamValue::Integer(9))]).unwrap();
        let e = BaseCore::new(p, &robot()).err().unwrap();
        assert!(matches!(e, SetupError::UnknownBase { base_id: 9, .. }));
        assert_eq!(e.field(), "base_id");
        let far = ParamValue::DoubleArray(vec![0.0, 0.0, 3.0, 0.0, 0.0, 0.0]);
        let p = params(&[("home_pose", far)]).unwrap();
        assert!(matches!(
            BaseCore::new(p, &robot()).err().unwrap(),
            SetupError::HomePose(Refusal::Infeasible { .. })
        ));
    }

    #[test]
    fn no_setpoint_before_the_winch_state_then_hold_and_refuse_bad_commands() {
        let mut b = BaseCore::new(params(&[]).unwrap(), &robot()).unwrap();
        assert_eq!(b.step(BaseInputs::default(), at(0.0)).winch, None);
        let s = [state(0.002, vec![0.01, -0.02], vec![2.0, 2.0])];
        let held = b
            .step(
                BaseInputs {
                    winch: &s,
                    ..Default::default()
                },
                at(0.002),
            )
            .winch
            .clone()
            .unwrap();
        // Held where they are, counted as the winches count (from power-on).
        assert!((held[0] - 0.01).abs() < 1e-12);
        assert!((held[1] + 0.02).abs() < 1e-12);
        // A NaN command is refused with its variant; the winches hold.
        let bad = Command {
            stamp: at(0.004),
            sequence: 1,
            lengths: vec![f64::NAN, 1.0],
            tensions: vec![2.0, 2.0],
            control_time: 0.02,
            drive_from: None,
            assumed: None,
        };
        let s = [state(0.004, vec![0.01, -0.02], vec![2.0, 2.0])];
        let out = b.step(
            BaseInputs {
                commands: std::slice::from_ref(&bad),
                winch: &s,
                ..Default::default()
            },
            at(0.004),
        );
        assert!(out.events.iter().any(|e| matches!(
            e,
            BaseEvent::CommandRejected {
                reason: Rejection::NotFinite { cable: 0 },
                ..
            }
        )));
        assert_eq!(out.winch.as_ref().unwrap(), &held);
        // Winch states stop: after the reading timeout the base says so.
        let out = b.step(BaseInputs::default(), at(0.2));
        assert!(
            out.events
                .iter()
                .any(|e| matches!(e, BaseEvent::NoWinchState { .. }))
        );
        assert_eq!(out.winch.as_ref().unwrap(), &held);
        // A state of the wrong size is refused.
        let s = [state(0.3, vec![0.0], vec![2.0, 2.0])];
        let out = b.step(
            BaseInputs {
                winch: &s,
                ..Default::default()
            },
            at(1.3),
        );
        assert!(out.events.iter().any(|e| matches!(
            e,
            BaseEvent::WinchStateWrongSize {
                positions: 1,
                efforts: 2,
                expected: 2
            }
        )));
        assert_eq!(b.summary(at(1.3)).bad_readings, 1);
    }

    /// The cable state is stamped when its winch state was measured (the
    /// master compares its lengths with its plans then), never after the
    /// base's step: a state that arrived 20 ms late keeps its stamp, one
    /// stamped ahead of the base's clock takes the step's.
    #[test]
    fn the_cable_state_is_stamped_when_measured() {
        let mut b = BaseCore::new(params(&[]).unwrap(), &robot()).unwrap();
        let mut stamped = |measured: f64, now: f64| {
            let s = [state(measured, vec![0.01, -0.02], vec![2.0, 2.0])];
            let inputs = BaseInputs {
                winch: &s,
                ..Default::default()
            };
            b.step(inputs, at(now)).cable_state.as_ref().unwrap().stamp
        };
        assert_eq!(stamped(0.98, 1.0), at(0.98));
        assert_eq!(stamped(1.05, 1.002), at(1.002));
        // Not stamped, or on another clock: the arrival's.
        assert_eq!(stamped(0.0, 1.004), at(1.004));
        assert_eq!(stamped(0.5, 1.006), at(1.006));
    }

    /// A step 48 ms after the last (more than five 2 ms periods: the
    /// process starved of CPU) is said at WARN and counted; a step on time
    /// is not.
    #[test]
    fn a_stalled_step_is_said_and_counted() {
        let mut b = BaseCore::new(params(&[]).unwrap(), &robot()).unwrap();
        let stalled = |out: &BaseOutputs| {
            (out.events.iter()).find_map(|e| match e {
                BaseEvent::Stalled { gap, count } => Some((*gap, *count)),
                _ => None,
            })
        };
        b.step(BaseInputs::default(), at(0.0));
        assert_eq!(stalled(b.step(BaseInputs::default(), at(0.002))), None);
        let (gap, count) = stalled(b.step(BaseInputs::default(), at(0.05))).unwrap();
        assert!((gap - 0.048).abs() < 1e-9 && count == 1, "{gap} {count}");
        let d = BaseEvent::Stalled { gap, count }.diagnostic();
        assert_eq!(d.level, Level::Warn);
        assert!(
            d.message.starts_with("step 48 ms after the last"),
            "{}",
            d.message
        );
        let s = b.summary(at(0.05));
        assert_eq!((s.stalls, s.longest_stall), (1, gap));
    }

    #[test]
    fn a_restarted_base_commanded_before_its_first_winch_state_takes_over_bumplessly() {
        // The winches stand where the last process's HTLCA left them, 9 mm
        // in; the first command arrives before the first winch state.
        let p = params(&[
            ("htlca", ParamValue::Bool(true)),
            ("cable_ea", ParamValue::Double(1000.0)),
        ]);
        let mut b = BaseCore::new(p.unwrap(), &robot()).unwrap();
        let home = b.winch_origin().to_vec();
        let cmd = |seq: u64, stamp: f64| Command {
            stamp: at(stamp),
            sequence: seq,
            lengths: home.clone(),
            tensions: vec![2.0, 2.0],
            control_time: 0.1,
            drive_from: None,
            assumed: None,
        };
        let early = [cmd(40, 0.0)];
        let out = b.step(
            BaseInputs {
                commands: &early,
                ..Default::default()
            },
            at(0.0),
        );
        assert_eq!(out.winch, None);
        let s = [state(0.002, vec![-0.009, -0.004], vec![2.0, 2.0])];
        let next = [cmd(41, 0.002)];
        let out = b.step(
            BaseInputs {
                commands: &next,
                winch: &s,
                ..Default::default()
            },
            at(0.002),
        );
        // Where the winches are, not the power-on lengths the master's
        // target (plus stretch) would give.
        let w = out.winch.clone().unwrap();
        assert!((w[0] + 0.009).abs() < 1e-4, "{w:?}");
        assert!((w[1] + 0.004).abs() < 1e-4, "{w:?}");
        let summary = b.summary(at(0.002));
        assert_eq!(summary.commands_before_winch_state, 1);
        assert_eq!(summary.commands_received, 2);
        assert_eq!(summary.commands_lost, 0);
    }

    #[test]
    fn a_parked_base_drives_nothing_and_a_path_drives_it() {
        let mut b = BaseCore::new(params(&[]).unwrap(), &robot()).unwrap();
        assert_eq!(
            b.step(BaseInputs::default(), at(0.0)).drive,
            Some((0.0, 0.0))
        );
        // 50 Hz: not again within 20 ms.
        assert_eq!(b.step(BaseInputs::default(), at(0.01)).drive, None);
        let start = robot().bases[0].pose;
        let path = ParamValue::DoubleArray(vec![1.0, start.x + 0.1, start.y, start.yaw]);
        let mut b = BaseCore::new(params(&[("path", path)]).unwrap(), &robot()).unwrap();
        // A path is driven from the master's drive_from on (it comes once
        // the cables are pretensioned), while the master commands.
        assert_eq!(
            b.step(BaseInputs::default(), at(0.0)).drive,
            Some((0.0, 0.0))
        );
        let home = b.winch_origin().to_vec();
        let cmd = |sequence: u64, stamp: f64, drive_from: Option<f64>| Command {
            stamp: at(stamp),
            sequence,
            lengths: home.clone(),
            tensions: vec![2.0, 2.0],
            control_time: 0.1,
            drive_from: drive_from.map(at),
            assumed: None,
        };
        let mut speed = |c: &Command, now: f64| {
            let winch = [state(now, vec![0.0, 0.0], vec![2.0, 2.0])];
            let inputs = BaseInputs {
                commands: std::slice::from_ref(c),
                winch: &winch,
                ..Default::default()
            };
            b.step(inputs, at(now)).drive.unwrap().0
        };
        assert_eq!(speed(&cmd(1, 0.1, None), 0.1), 0.0);
        assert_eq!(speed(&cmd(2, 0.2, Some(0.3)), 0.2), 0.0);
        // From rest its speed ramps: one tick's drive.max_accel.
        let v = speed(&cmd(3, 0.3, Some(0.3)), 0.3);
        assert!((v.abs() - 0.5 / 50.0).abs() < 1e-12, "{v}");
        // The master lost (nothing within the command timeout): it stops.
        let lost = 0.3 + b.params().command_timeout.secs() + 0.05;
        assert_eq!(
            b.step(BaseInputs::default(), at(lost)).drive,
            Some((0.0, 0.0))
        );
    }
}
