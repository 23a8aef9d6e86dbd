//! The simulator node's core: the physics simulator ([`crate::sim`])
//! standing in for the hardware, with what the hardware's drivers would do
//! around it. Each step takes the winch set-points (a command older than
//! `command_timeout` by its stamp is refused: after a link cut DDS delivers
//! the queued ones at once, and replaying them would jerk the winches),
//! the drives' twists and the reference, advances the physics one time
//! step and gives the sensor streams and the ground truth:
//! - per base (a fixed-frame robot is one group): the winches' state
//!   (paid-out length since power-on from the encoder counts, load cell),
//!   wheel odometry and gyro;
//! - fixed-frame robots: the self-calibration's streams (length and swivel
//!   increments, load cells, AHRS) at the AHRS rate, one stamp;
//! - truth: true tensions every step, EE pose, bases and tipping margins
//!   at `truth_rate`.

use std::collections::VecDeque;

use serde::Serialize;

use super::frames::frame_name;
use super::ports::{Ports, Qos};
use super::{Diagnostic, Level, PoseQ, Throttle};
use crate::error::ParamsError;
use crate::model::{PlanarPose, Robot};
use crate::params::{Parameters, Reader};
use crate::sim::{Scenario, SimError, Simulator, WinchCommand};
use crate::task::site::Block;
use crate::time::{Span, Stamp};

/// How far behind the wall clock the simulator catches up a stall, step by
/// step, each stamped with the time it stands for; beyond this it gives
/// the time up (the sim node's pacing).
pub const MAX_CATCH_UP: Span = Span::from_millis(500);

/// The sim node's parameters (the world itself is the scenario file).
#[derive(Debug, Clone, PartialEq)]
pub struct SimNodeParams {
    pub scenario: String,
    /// Simulated seconds per wall-clock second.
    pub realtime_factor: f64,
    /// Winch commands older than this (by their stamp) are refused.
    pub command_timeout: Span,
    /// Rate of the EE pose, base poses and tipping truth [Hz].
    pub truth_rate: f64,
    /// TF: the fixed frame and the true EE's (`frames.world`,
    /// `frames.ee_true`).
    pub frame_world: String,
    pub frame_ee_true: String,
}

impl SimNodeParams {
    pub fn from_params(p: &Parameters) -> Result<Self, ParamsError> {
        let r = Reader::new(p);
        let params = Self {
            scenario: r.string("scenario", "params/scenarios/mcdpr_parked_hold.yaml")?,
            realtime_factor: r.f64_in("realtime_factor", 1.0, 1e-3, 1e3)?,
            command_timeout: r.span_in("command_timeout", 0.1, 1e-3, 60.0)?,
            truth_rate: r.f64_in("truth_rate", 100.0, 0.1, 10_000.0)?,
            frame_world: frame_name(&r, "frames.world", "world")?,
            frame_ee_true: frame_name(&r, "frames.ee_true", "ee_true")?,
        };
        r.finish()?;
        Ok(params)
    }
}

/// Winch set-points of one base: paid-out lengths [m], and their rates
/// [m/s] (JointState velocity; empty: none).
#[derive(Debug, Clone, PartialEq)]
pub struct WinchCommandIn {
    /// Group (base) index.
    pub base: usize,
    pub stamp: Stamp,
    pub positions: Vec<f64>,
    pub rates: Vec<f64>,
}

/// A group's latest winch goal, played on at its rates: the winches' goal
/// at `now` is positions + rates x (now - stamp), the age bounded by the
/// command timeout, as a driver interpolates a trajectory between its
/// points. A goal that stood between commands trailed a driving base by
/// its speed x the commands' delivery jitter: at 0.12 m/s, 10 ms late is
/// 1.2 mm, a newton on these cables (docs/TASKS.md).
#[derive(Debug, Clone, PartialEq)]
struct Goal {
    stamp: Stamp,
    /// Absolute paid-out lengths [m].
    lengths: Vec<f64>,
    rates: Vec<f64>,
}

/// Joint-space force control of a fixed-frame robot: a tension per cable.
#[derive(Debug, Clone, PartialEq)]
pub struct TensionCommandIn {
    pub stamp: Stamp,
    pub efforts: Vec<f64>,
}

/// A drive's twist (geometry_msgs/Twist on the base's `cmd_vel`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DriveIn {
    pub base: usize,
    pub v: f64,
    pub w: f64,
}

#[derive(Debug, Clone, Copy, Default)]
pub struct SimInputs<'a> {
    pub winch: &'a [WinchCommandIn],
    pub tension: &'a [TensionCommandIn],
    pub drive: &'a [DriveIn],
    /// The master's reference position and its stamp (for the tracking
    /// error; one already taken is not taken again).
    pub reference: Option<(Stamp, [f64; 3])>,
}

/// One base's winch state: per cable, paid-out length since power-on [m]
/// and load cell [N].
#[derive(Debug, Clone, PartialEq)]
pub struct WinchStateOut {
    pub base: usize,
    pub position: Vec<f64>,
    pub effort: Vec<f64>,
}

/// The self-calibration's streams of a fixed-frame robot, one stamp.
#[derive(Debug, Clone, PartialEq)]
pub struct CalibrationOut {
    /// Length increments [m] and load cells [N], per cable.
    pub lengths: Vec<f64>,
    pub tensions: Vec<f64>,
    /// Swivel increments [rad], per cable.
    pub swivels: Vec<f64>,
    /// AHRS orientation (R = Rz Ry Rx, yaw relative to power-on) as a
    /// quaternion (x, y, z, w).
    pub ahrs: [f64; 4],
}

/// A base's wheel odometry: the pose it integrated and the measured twist.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct OdometryOut {
    pub base: usize,
    pub pose: PlanarPose,
    pub v: f64,
    pub w: f64,
}

/// Ground truth at `truth_rate`.
#[derive(Debug, Clone, PartialEq)]
pub struct TruthOut {
    pub ee: PoseQ,
    pub bases: Vec<PlanarPose>,
    /// Per base [m] (negative: tipping).
    pub tipping_margins: Vec<f64>,
}

#[derive(Debug, Clone, PartialEq)]
pub enum SimEvent {
    StaleCommand {
        base: usize,
        age: f64,
    },
    RejectedWinchCommand {
        base: usize,
        positions: Vec<f64>,
    },
    RejectedTensionCommand {
        efforts: Vec<f64>,
    },
    /// A driving base stopped at the floor's edge or an obstacle.
    BaseBlocked {
        base: usize,
        by: Block,
    },
    /// A cable passes through an obstacle.
    CableThroughObstacle {
        cable: u32,
        obstacle: usize,
    },
}

impl SimEvent {
    pub fn diagnostic(&self, group_name: &str) -> Diagnostic {
        match self {
            Self::StaleCommand { age, .. } => {
                Diagnostic::new(Level::Warn, "refused stale winch command")
                    .with("base", group_name)
                    .with("age_s", format!("{age:.3}"))
            }
            Self::RejectedWinchCommand { positions, .. } => {
                Diagnostic::new(Level::Error, "rejected winch command")
                    .with("base", group_name)
                    .with("positions", format!("{positions:?}"))
            }
            Self::RejectedTensionCommand { efforts } => {
                Diagnostic::new(Level::Error, "rejected tension command")
                    .with("efforts", format!("{efforts:?}"))
            }
            Self::BaseBlocked { by, .. } => Diagnostic::new(Level::Error, "base blocked")
                .with("base", group_name)
                .with("by", by.to_string()),
            Self::CableThroughObstacle { cable, obstacle } => {
                Diagnostic::new(Level::Error, "cable through an obstacle")
                    .with("cable", format!("cable_{cable}"))
                    .with("obstacle", obstacle.to_string())
            }
        }
    }
}

#[derive(Debug, Clone, Default)]
pub struct SimOutputs {
    pub winch_states: Vec<WinchStateOut>,
    pub calibration: Option<CalibrationOut>,
    pub odometry: Vec<OdometryOut>,
    /// Per base gyro z [rad/s], when fresh.
    pub gyro: Vec<(usize, f64)>,
    /// True tension of every cable at the EE [N], every step.
    pub tensions: Vec<f64>,
    pub truth: Option<TruthOut>,
    pub events: Vec<SimEvent>,
}

/// Mean, max and count of a quantity over a run.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize)]
pub struct TrackingStats {
    pub mean: f64,
    pub max: f64,
    pub samples: u64,
}

impl TrackingStats {
    fn add(&mut self, v: f64) {
        self.samples += 1;
        self.mean += (v - self.mean) / self.samples as f64;
        self.max = self.max.max(v);
    }
}

/// What the simulator saw (its JSON summary).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SimSummary {
    pub simulated_seconds: f64,
    pub ee_tracking_error: TrackingStats,
    pub slack_time: Vec<f64>,
    /// When each cable was below T_min ([from, to] by the node's clock, the
    /// first 20): to tie a dip to what caused it.
    pub slack_intervals: Vec<Vec<[f64; 2]>>,
    pub tension_min: Vec<f64>,
    pub tension_max: Vec<f64>,
    pub tipping_margin_min: f64,
    pub rejected_commands: u64,
    pub stale_commands: u64,
    /// Winch goals by how long after their stamp they arrived [s]: over
    /// DDS, the delivery between the base and sim processes.
    pub winch_command_age: TrackingStats,
    /// The EE's true pose at the last truth [x, y, z, roll, pitch, yaw].
    pub final_ee_pose: Option<[f64; 6]>,
    /// When a driving base ran into the site (the first 20 times).
    pub bases_blocked: Vec<SiteEvent>,
    /// When a cable went through an obstacle (the first 20 times).
    pub cables_through_obstacles: Vec<SiteEvent>,
}

/// A base or a cable running into the site: whose (`base_<id>`,
/// `cable_<id>`), when by the node's clock [s], and what (`obstacle <k>`,
/// `the floor's edge`).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SiteEvent {
    pub who: String,
    pub at: f64,
    pub what: String,
}

const SLACK_INTERVALS_KEPT: usize = 20;

fn push_kept(events: &mut Vec<SiteEvent>, e: SiteEvent) {
    if events.len() < SLACK_INTERVALS_KEPT {
        events.push(e);
    }
}

pub struct SimCore {
    params: SimNodeParams,
    sim: Simulator,
    t_min: Vec<f64>,
    groups: Vec<Vec<usize>>,
    /// Per group, the goal its winches play (None: none yet, or force
    /// control).
    goals: Vec<Option<Goal>>,
    counts_per_metre: f64,
    zero: Vec<i64>,
    truth_every: u64,
    step: u64,
    stale: Throttle,
    was_slack: Vec<bool>,
    /// The bases' and the cables' ids, and whether each was blocked or
    /// through an obstacle at the last step (events on the change).
    ids: (Vec<u32>, Vec<u32>),
    was_blocked: Vec<bool>,
    was_through: Vec<bool>,
    /// The EE's true position at the last second's truth ticks, and the
    /// references not yet compared: the tracking error takes the EE where
    /// it was at each reference's stamp, not when the reference arrived
    /// (over DDS a best-effort /ee_reference 0.1 s late counted 3 mm at
    /// the circle's 31 mm/s).
    ee_history: VecDeque<(Stamp, [f64; 3])>,
    references: VecDeque<(Stamp, [f64; 3])>,
    last_reference: Stamp,
    out: SimOutputs,
    summary: SimSummary,
}

impl SimCore {
    pub fn new(
        params: SimNodeParams,
        scenario: &Scenario,
        robot: &Robot,
    ) -> Result<Self, SimError> {
        let sim = Simulator::new(robot, scenario.params.clone(), &scenario.initial)?;
        let n = robot.cables.len();
        // Per base: the cable indices it carries (a fixed-frame robot is one
        // group).
        let groups: Vec<Vec<usize>> = if robot.bases.is_empty() {
            vec![(0..n).collect()]
        } else {
            (0..robot.bases.len())
                .map(|b| {
                    (0..n)
                        .filter(|&c| robot.cables[c].base == Some(b))
                        .collect()
                })
                .collect()
        };
        let dt = scenario.params.time_step;
        let truth_every = ((1.0 / (params.truth_rate * dt)).round() as u64).max(1);
        Ok(Self {
            // The counts at the encoders' zero (power-on, or the nominal
            // home the winches were homed at).
            zero: {
                let cpm = sim.params().winch.counts_per_metre;
                let counts = sim.readings().encoder_counts.value.clone();
                let paid = sim.paid_out();
                counts
                    .iter()
                    .enumerate()
                    .map(|(c, &n)| n - ((paid[c] - sim.power_on_length(c)) * cpm).round() as i64)
                    .collect()
            },
            counts_per_metre: scenario.params.winch.counts_per_metre,
            t_min: robot.cables.iter().map(|c| c.tension_min).collect(),
            params,
            sim,
            goals: vec![None; groups.len()],
            groups,
            truth_every,
            step: 0,
            stale: Throttle::default(),
            was_slack: vec![false; n],
            ids: (
                robot.bases.iter().map(|b| b.id).collect(),
                robot.cables.iter().map(|c| c.id).collect(),
            ),
            was_blocked: vec![false; robot.bases.len()],
            was_through: vec![false; n],
            ee_history: VecDeque::new(),
            references: VecDeque::new(),
            last_reference: Stamp::MIN,
            out: SimOutputs::default(),
            summary: SimSummary {
                simulated_seconds: 0.0,
                ee_tracking_error: TrackingStats::default(),
                slack_time: vec![0.0; n],
                slack_intervals: vec![Vec::new(); n],
                tension_min: vec![f64::INFINITY; n],
                tension_max: vec![0.0; n],
                tipping_margin_min: f64::INFINITY,
                rejected_commands: 0,
                stale_commands: 0,
                winch_command_age: TrackingStats::default(),
                final_ee_pose: None,
                bases_blocked: Vec::new(),
                cables_through_obstacles: Vec::new(),
            },
        })
    }

    /// What the last step gave.
    pub fn outputs(&self) -> &SimOutputs {
        &self.out
    }

    pub fn params(&self) -> &SimNodeParams {
        &self.params
    }

    /// The simulation's time step [s].
    pub fn time_step(&self) -> f64 {
        self.sim.params().time_step
    }

    pub fn simulator(&self) -> &Simulator {
        &self.sim
    }

    /// Cable indices of each group (base).
    pub fn groups(&self) -> &[Vec<usize>] {
        &self.groups
    }

    /// The node's topics: each group's hardware (a base's in `/base_<i>`,
    /// a fixed-frame robot's in `/winches` with its self-calibration's
    /// sensors and force control) and the ground truth.
    pub fn ports(&self, robot: &Robot) -> Ports {
        use super::ports::types::*;
        let fixed = robot.bases.is_empty();
        let mut ports = Ports::default();
        for n in &group_namespaces(robot) {
            ports = ports
                .output(format!("{n}/winch/joint_states"), JOINT_STATE, Qos::Sensor)
                .output(format!("{n}/wheel_odom"), ODOMETRY, Qos::Sensor)
                .output(format!("{n}/imu"), IMU, Qos::Sensor)
                .input(format!("{n}/winch/command"), JOINT_STATE, Qos::Sensor)
                .input(format!("{n}/cmd_vel"), TWIST, Qos::Command);
        }
        if fixed {
            ports = ports
                .output("/winches/cable_joints", JOINT_STATE, Qos::Stream)
                .output("/winches/swivel_joints", JOINT_STATE, Qos::Stream)
                .output("/winches/ahrs", IMU, Qos::Stream)
                .input("/winches/tension_command", JOINT_STATE, Qos::Command);
        }
        ports
            .output("/sim/ee_pose", POSE_STAMPED, Qos::Sensor)
            .output("/tf", TF, Qos::Tf)
            .output("/sim/tensions", JOINT_STATE, Qos::Sensor)
            .output("/sim/base_poses", POSE_ARRAY, Qos::Sensor)
            .output("/sim/tipping_margins", JOINT_STATE, Qos::Sensor)
            .output("/diagnostics", DIAGNOSTICS, Qos::Command)
            .input("/ee_reference", POSE_STAMPED, Qos::Sensor)
    }

    pub fn summary(&self) -> SimSummary {
        let mut s = self.summary.clone();
        s.simulated_seconds = self.sim.time();
        s
    }

    /// One time step; `now` is the node's clock (stamps and command ages).
    pub fn step(&mut self, inputs: SimInputs, now: Stamp) -> Result<&SimOutputs, SimError> {
        self.out = SimOutputs::default();
        for cmd in inputs.winch {
            self.take_winch_command(cmd, now)?;
        }
        for cmd in inputs.tension {
            let n = self.t_min.len();
            if cmd.efforts.len() != n || cmd.efforts.iter().any(|v| !v.is_finite() || *v < 0.0) {
                self.summary.rejected_commands += 1;
                self.out.events.push(SimEvent::RejectedTensionCommand {
                    efforts: cmd.efforts.clone(),
                });
                continue;
            }
            for (c, &t) in cmd.efforts.iter().enumerate() {
                self.sim.command_winch(c, WinchCommand::Tension(t))?;
            }
            self.goals.iter_mut().for_each(|g| *g = None);
        }
        self.play_goals(now)?;
        for d in inputs.drive {
            if d.base < self.sim.bases().len() {
                self.sim.command_base(d.base, d.v, d.w)?;
            }
        }
        self.sim.step()?;
        self.step += 1;
        self.sensors();
        self.truth(now, inputs.reference);
        Ok(&self.out)
    }

    /// A base newly blocked or a cable newly through an obstacle: an
    /// event, and the first 20 of each in the summary.
    fn site_events(&mut self, now: Stamp) {
        for (b, truth) in self.sim.bases().iter().enumerate() {
            let blocked = truth.blocked.is_some();
            if let Some(by) = truth.blocked.filter(|_| !self.was_blocked[b]) {
                self.out.events.push(SimEvent::BaseBlocked { base: b, by });
                push_kept(
                    &mut self.summary.bases_blocked,
                    SiteEvent {
                        who: format!("base_{}", self.ids.0[b]),
                        at: now.secs(),
                        what: by.to_string(),
                    },
                );
            }
            self.was_blocked[b] = blocked;
        }
        for (c, hit) in self.sim.cable_obstacles().iter().enumerate() {
            if let Some(k) = hit.filter(|_| !self.was_through[c]) {
                let cable = self.ids.1[c];
                self.out
                    .events
                    .push(SimEvent::CableThroughObstacle { cable, obstacle: k });
                push_kept(
                    &mut self.summary.cables_through_obstacles,
                    SiteEvent {
                        who: format!("cable_{cable}"),
                        at: now.secs(),
                        what: Block::Obstacle(k).to_string(),
                    },
                );
            }
            self.was_through[c] = hit.is_some();
        }
    }

    fn take_winch_command(&mut self, cmd: &WinchCommandIn, now: Stamp) -> Result<(), SimError> {
        // Stale: older than the timeout. A command stamped after the step
        // is fresh (the simulator catching up a stall), unless beyond
        // what it catches up (a wrong clock).
        let age = now - cmd.stamp;
        let timeout = self.params.command_timeout;
        if age > timeout || age < Span::ZERO - timeout - MAX_CATCH_UP {
            self.summary.stale_commands += 1;
            // One diagnostic a second at most: a burst is one event.
            if self.stale.hit(now) {
                self.out.events.push(SimEvent::StaleCommand {
                    base: cmd.base,
                    age: age.secs(),
                });
            }
            return Ok(());
        }
        let Some(group) = self.groups.get(cmd.base) else {
            return Ok(());
        };
        // Positions count from power-on, as the winch state's do (and as a
        // servo's goal counts from its start).
        let rates_ok = cmd.rates.is_empty()
            || (cmd.rates.len() == group.len() && cmd.rates.iter().all(|r| r.is_finite()));
        if cmd.positions.len() != group.len()
            || !rates_ok
            || group
                .iter()
                .zip(&cmd.positions)
                .any(|(&c, v)| !v.is_finite() || self.sim.power_on_length(c) + v <= 0.0)
        {
            self.summary.rejected_commands += 1;
            self.out.events.push(SimEvent::RejectedWinchCommand {
                base: cmd.base,
                positions: cmd.positions.clone(),
            });
            return Ok(());
        }
        self.summary.winch_command_age.add(age.secs());
        let lengths = (group.iter().zip(&cmd.positions))
            .map(|(&c, v)| self.sim.power_on_length(c) + v)
            .collect();
        let rates = if cmd.rates.is_empty() {
            vec![0.0; group.len()]
        } else {
            cmd.rates.clone()
        };
        self.goals[cmd.base] = Some(Goal {
            stamp: cmd.stamp,
            lengths,
            rates,
        });
        Ok(())
    }

    /// Each group's goal at `now` to its winches (`Goal`).
    fn play_goals(&mut self, now: Stamp) -> Result<(), SimError> {
        // Ahead of the goal by the timeout at most (then it holds), behind
        // it (catching up) by as much as is caught up.
        let ahead = self.params.command_timeout.secs();
        let behind = ahead + MAX_CATCH_UP.secs();
        for (group, goal) in self.groups.iter().zip(&self.goals) {
            let Some(g) = goal else { continue };
            let age = (now - g.stamp).secs().clamp(-behind, ahead);
            for (k, &c) in group.iter().enumerate() {
                let length = (g.lengths[k] + g.rates[k] * age).max(1e-3);
                self.sim.command_winch(c, WinchCommand::Length(length))?;
            }
        }
        Ok(())
    }

    fn sensors(&mut self) {
        let r = self.sim.readings();
        let paid =
            |c: usize| (r.encoder_counts.value[c] - self.zero[c]) as f64 / self.counts_per_metre;
        if r.encoder_counts.fresh || r.load_cells.fresh {
            for (b, cables) in self.groups.iter().enumerate() {
                self.out.winch_states.push(WinchStateOut {
                    base: b,
                    position: cables.iter().map(|&c| paid(c)).collect(),
                    effort: cables.iter().map(|&c| r.load_cells.value[c]).collect(),
                });
            }
        }
        let fixed = self.sim.bases().is_empty();
        if fixed && r.ahrs.fresh {
            let n = self.t_min.len();
            let [roll, pitch, yaw] = r.ahrs.value;
            let q = nalgebra::UnitQuaternion::from_euler_angles(roll, pitch, yaw);
            self.out.calibration = Some(CalibrationOut {
                lengths: (0..n).map(paid).collect(),
                tensions: r.load_cells.value.clone(),
                swivels: r.swivel.value.clone(),
                ahrs: [q.i, q.j, q.k, q.w],
            });
        }
        if r.odometry.fresh {
            for (b, &(pose, v, w)) in r.odometry.value.iter().enumerate() {
                self.out.odometry.push(OdometryOut {
                    base: b,
                    pose,
                    v,
                    w,
                });
            }
        }
        if r.gyro_z.fresh {
            self.out
                .gyro
                .extend(r.gyro_z.value.iter().copied().enumerate());
        }
    }

    fn truth(&mut self, now: Stamp, reference: Option<(Stamp, [f64; 3])>) {
        if let Some((stamp, r)) = reference.filter(|(t, _)| *t > self.last_reference) {
            self.last_reference = stamp;
            self.references.push_back((stamp, r));
        }
        self.site_events(now);
        let s = &mut self.summary;
        for (c, &t) in self.sim.tensions().iter().enumerate() {
            let slack = t < self.t_min[c];
            if slack {
                let spans = &mut s.slack_intervals[c];
                if !self.was_slack[c] && spans.len() < SLACK_INTERVALS_KEPT {
                    spans.push([now.secs(), now.secs()]);
                } else if self.was_slack[c]
                    && let Some(span) = spans.last_mut()
                {
                    span[1] = now.secs();
                }
                s.slack_time[c] += self.sim.params().time_step;
            }
            self.was_slack[c] = slack;
            s.tension_min[c] = s.tension_min[c].min(t);
            s.tension_max[c] = s.tension_max[c].max(t);
        }
        for b in self.sim.bases() {
            s.tipping_margin_min = s.tipping_margin_min.min(b.tipping_margin);
        }
        self.out.tensions = self.sim.tensions().to_vec();
        if !self.step.is_multiple_of(self.truth_every) {
            return;
        }
        let pose = self.sim.pose();
        let p = pose.position;
        let h = &mut self.ee_history;
        h.push_back((now, [p.x, p.y, p.z]));
        while h
            .front()
            .is_some_and(|(t, _)| now - *t > Span::from_secs(1.0))
        {
            h.pop_front();
        }
        while let Some(&(stamp, r)) = self.references.front().filter(|(t, _)| *t <= now) {
            self.references.pop_front();
            // Between the ticks around the stamp (one older than the
            // history is dropped).
            let k = h.partition_point(|(t, _)| *t < stamp);
            let at = match (k.checked_sub(1).and_then(|i| h.get(i)), h.get(k)) {
                (Some(&(t0, a)), Some(&(t1, b))) if t1 > t0 => {
                    let u = (stamp - t0).secs() / (t1 - t0).secs();
                    std::array::from_fn(|i| a[i] + (b[i] - a[i]) * u)
                }
                (_, Some(&(t1, b))) if t1 == stamp => b,
                _ => continue,
            };
            let e = (0..3).map(|i| (at[i] - r[i]).powi(2)).sum::<f64>().sqrt();
            s.ee_tracking_error.add(e);
        }
        let q = pose.quaternion();
        s.final_ee_pose = Some(pose.zeta(crate::model::EulerConvention::Xyz));
        self.out.truth = Some(TruthOut {
            ee: PoseQ {
                position: [p.x, p.y, p.z],
                orientation: [q.i, q.j, q.k, q.w],
            },
            bases: self.sim.bases().iter().map(|b| b.pose).collect(),
            tipping_margins: self.sim.bases().iter().map(|b| b.tipping_margin).collect(),
        });
    }
}

/// Each group's namespace, in the order of [`SimCore::groups`]: a base's
/// `/base_<id>`, a fixed-frame robot's `/winches`.
pub fn group_namespaces(robot: &Robot) -> Vec<String> {
    if robot.bases.is_empty() {
        vec!["/winches".to_string()]
    } else {
        robot
            .bases
            .iter()
            .map(|b| format!("/base_{}", b.id))
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn stamp_at(s: f64) -> Stamp {
        Stamp::from_secs(s)
    }

    fn parked() -> (Scenario, Robot) {
        let dir = concat!(env!("CARGO_MANIFEST_DIR"), "/../../params/scenarios/");
        let file = format!("{dir}mcdpr_parked_hold.yaml");
        let sc =
            crate::sim::parse_scenario(&std::fs::read_to_string(&file).unwrap(), &file).unwrap();
        let rfile = format!("{dir}{}", sc.robot);
        let robot =
            crate::model::parse_robot(&std::fs::read_to_string(&rfile).unwrap(), &rfile).unwrap();
        (sc, robot)
    }

    fn core() -> SimCore {
        let (sc, robot) = parked();
        let p = SimNodeParams::from_params(&Parameters::default()).unwrap();
        SimCore::new(p, &sc, &robot).unwrap()
    }

    #[test]
    fn the_tracking_error_takes_the_ee_where_it_was_at_the_references_stamp() {
        let mut c = core();
        let dt = c.sim.params().time_step;
        let p = c.sim.pose().position;
        // 5 mm off the resting EE, stamped at 0.3 s, arriving from 0.5 s
        // on and repeated every step: one sample, of 5 mm.
        let off = [p.x + 0.005, p.y, p.z];
        let steps = (0.6 / dt).round() as usize;
        for k in 0..steps {
            let now = k as f64 * dt;
            let reference = (now >= 0.5).then_some((stamp_at(0.3), off));
            c.step(
                SimInputs {
                    reference,
                    ..Default::default()
                },
                stamp_at(now),
            )
            .unwrap();
        }
        let e = c.summary().ee_tracking_error;
        assert_eq!(e.samples, 1, "{e:?}");
        assert!((e.max - 0.005).abs() < 5e-4, "{e:?}");
        // One stamped before the history (a second) is not counted.
        let mut late = core();
        for k in 0..steps {
            let now = 1.0 + k as f64 * dt;
            let reference = (k == steps - 1).then_some((stamp_at(now - 1.5), off));
            late.step(
                SimInputs {
                    reference,
                    ..Default::default()
                },
                stamp_at(now),
            )
            .unwrap();
        }
        assert_eq!(late.summary().ee_tracking_error.samples, 0);
    }

    #[test]
    fn streams_every_base_and_refuses_stale_and_bad_commands() {
        let mut s = core();
        let out = s.step(SimInputs::default(), stamp_at(0.001)).unwrap();
        assert_eq!(out.winch_states.len(), 4);
        assert!(out.winch_states.iter().all(|w| w.position.len() == 2));
        assert_eq!(out.tensions.len(), 8);
        let stale = WinchCommandIn {
            base: 0,
            stamp: stamp_at(0.0),
            positions: vec![1.0, 1.0],
            rates: vec![],
        };
        let out = s
            .step(
                SimInputs {
                    winch: std::slice::from_ref(&stale),
                    ..Default::default()
                },
                stamp_at(0.5),
            )
            .unwrap();
        assert!(matches!(
            out.events[..],
            [SimEvent::StaleCommand { base: 0, .. }]
        ));
        let nan = WinchCommandIn {
            base: 1,
            stamp: stamp_at(0.5),
            positions: vec![f64::NAN, 1.0],
            rates: vec![],
        };
        let out = s
            .step(
                SimInputs {
                    winch: std::slice::from_ref(&nan),
                    ..Default::default()
                },
                stamp_at(0.5),
            )
            .unwrap();
        assert!(matches!(
            out.events[..],
            [SimEvent::RejectedWinchCommand { base: 1, .. }]
        ));
        // Two goals taken, 1 ms and 3 ms after their stamps: the summary
        // has their delivery ages (refused ones do not count).
        for (stamp, now) in [(0.5, 0.501), (0.6, 0.603)] {
            let ok = WinchCommandIn {
                base: 2,
                stamp: stamp_at(stamp),
                positions: vec![0.0, 0.0],
                rates: vec![],
            };
            let winch = std::slice::from_ref(&ok);
            let out = s.step(
                SimInputs {
                    winch,
                    ..Default::default()
                },
                stamp_at(now),
            );
            assert!(out.unwrap().events.is_empty());
        }
        let sum = s.summary();
        assert_eq!((sum.stale_commands, sum.rejected_commands), (1, 1));
        let age = sum.winch_command_age;
        assert_eq!(age.samples, 2);
        assert!(
            (age.mean - 0.002).abs() < 1e-9 && (age.max - 0.003).abs() < 1e-9,
            "{age:?}"
        );
    }

    /// A goal with rates is played on at them from its stamp for the
    /// command timeout (0.1 s) at most, backwards too (a step the
    /// simulator catches up, stamped before the newest command) for as
    /// long as it catches up; bad rates and commands stamped beyond that
    /// are refused.
    #[test]
    fn winch_goals_play_on_at_their_rates_within_the_command_timeout() {
        let mut s = core();
        let goal = |s: &SimCore, k: usize| match s.sim.winch_command(s.groups[2][k]) {
            Some(WinchCommand::Length(l)) => l - s.sim.power_on_length(s.groups[2][k]),
            other => panic!("{other:?}"),
        };
        let cmd = |stamp: f64, rates: Vec<f64>| WinchCommandIn {
            base: 2,
            stamp: stamp_at(stamp),
            positions: vec![0.01, 0.02],
            rates,
        };
        let ramp = cmd(0.5, vec![0.01, -0.02]);
        let step = |s: &mut SimCore, winch: &[WinchCommandIn], now: f64| {
            let inputs = SimInputs {
                winch,
                ..Default::default()
            };
            assert!(s.step(inputs, stamp_at(now)).unwrap().events.is_empty());
        };
        for (now, by) in [(0.5, 0.0), (0.55, 0.05), (0.2, -0.3), (0.9, 0.1)] {
            let winch = if now == 0.5 {
                std::slice::from_ref(&ramp)
            } else {
                &[]
            };
            step(&mut s, winch, now);
            assert!((goal(&s, 0) - (0.01 + 0.01 * by)).abs() < 1e-12, "{now}");
            assert!((goal(&s, 1) - (0.02 - 0.02 * by)).abs() < 1e-12, "{now}");
        }
        // Without rates a goal stands where it is.
        step(&mut s, &[cmd(0.9, vec![])], 0.9);
        step(&mut s, &[], 0.95);
        assert!((goal(&s, 0) - 0.01).abs() < 1e-12 && (goal(&s, 1) - 0.02).abs() < 1e-12);
        for bad in [vec![f64::NAN, 0.0], vec![0.01]] {
            let out = s.step(
                SimInputs {
                    winch: &[cmd(0.95, bad)],
                    ..Default::default()
                },
                stamp_at(0.95),
            );
            assert!(matches!(
                out.unwrap().events[..],
                [SimEvent::RejectedWinchCommand { base: 2, .. }]
            ));
        }
        assert_eq!(s.summary().rejected_commands, 2);
        let out = s.step(
            SimInputs {
                winch: &[cmd(1.66, vec![])],
                ..Default::default()
            },
            stamp_at(0.95),
        );
        assert!(matches!(
            out.unwrap().events[..],
            [SimEvent::StaleCommand { base: 2, .. }]
        ));
    }

    #[test]
    fn truth_comes_at_its_rate() {
        let mut s = core();
        let truths = (0..100)
            .filter(|k| {
                s.step(SimInputs::default(), stamp_at(*k as f64 * 0.001))
                    .unwrap()
                    .truth
                    .is_some()
            })
            .count();
        // 1 kHz steps, 100 Hz truth.
        assert_eq!(truths, 10);
    }
}
