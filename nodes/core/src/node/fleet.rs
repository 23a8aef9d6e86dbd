//! The whole fleet in one process, deterministic and faster than real time:
//! the same master, base and sim cores as the DDS nodes, configured from
//! the same parameters ([`fleet_params`], which `taut fleet run` passes to
//! the node processes as `-p`), the network between master and bases as
//! the scenario's link model (delay, jitter, loss, both ways), and the
//! figures from [`crate::metrics`] [HTLCA Tables 1-2].
//!
//! Each time step of the simulation: the master steps when its period is
//! due (with the odometry the link delivered), its commands go into the
//! link; every base whose period is due steps with what arrived (commands,
//! and its sensors' samples since its last step, which on a base travel
//! no network); the simulator steps with the bases' set-points and drives.

use super::base::{
    BaseCore, BaseInputs, BaseParams, BaseSummary, ImuIn, WheelOdometry, WinchState,
};
use super::master::{
    CableStateIn, EstimateIn, MasterCore, MasterInputs, MasterParams, MasterSummary, OdometryIn,
};
use super::sim::{DriveIn, SimCore, SimInputs, SimNodeParams, SimSummary, WinchCommandIn};
use crate::control::cable_loop::Command;
use crate::control::path::flat;
use crate::error::{Error, ParamsError};
use crate::metrics::{Metrics, Recorder, Trace};
use crate::model::Robot;
use crate::params::{ParamValue, Parameters};
use crate::sim::link::Link;
use crate::sim::{Scenario, SimError};

/// How a fleet run is set up beyond its scenario (the CLI's flags); None
/// leaves a node's default.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct FleetOptions {
    /// HTLCA on the bases (else length only).
    pub htlca: bool,
    pub radius: Option<f64>,
    pub period: Option<f64>,
    pub hold_time: Option<f64>,
    pub control_time: Option<f64>,
    pub htlca_tau: Option<f64>,
    pub htlca_max_correction: Option<f64>,
    pub htlca_ramp_time: Option<f64>,
    pub htlca_drive_memory: Option<f64>,
    pub command_smoothing: Option<f64>,
    /// Give the bases their scenario paths (and the master their
    /// prediction): needs every node on the simulation's clock.
    pub paths: bool,
    /// The bases' friction-aware tension estimate on or off, and the
    /// friction coefficient it starts from (None: the base's defaults).
    pub friction_estimate: Option<bool>,
    pub friction_mu: Option<f64>,
    /// The fleet's emergency stop: (time [s], engaged), as `taut estop
    /// [--release]` would publish it.
    pub emergency_stop: Vec<(f64, bool)>,
}

/// Every node's parameters for a scenario.
#[derive(Debug, Clone, PartialEq)]
pub struct FleetParams {
    pub master: Vec<(String, ParamValue)>,
    /// Per base (robot file order): its id and parameters.
    pub bases: Vec<(u32, Vec<(String, ParamValue)>)>,
    pub sim: Vec<(String, ParamValue)>,
    /// `/emergency_stop` during the run: (time [s], engaged).
    pub emergency_stop: Vec<(f64, bool)>,
}

fn double(name: &str, v: f64) -> (String, ParamValue) {
    (name.to_string(), ParamValue::Double(v))
}

fn doubles(name: &str, v: &[f64]) -> (String, ParamValue) {
    (name.to_string(), ParamValue::DoubleArray(v.to_vec()))
}

fn string(name: &str, v: &str) -> (String, ParamValue) {
    (name.to_string(), ParamValue::String(v.to_string()))
}

/// The nodes' parameters for `scenario` (file `scenario_path`, robot file
/// `robot_path`): the master circles the scenario's home, the bases know
/// the scenario's cables, load cells and winches.
pub fn fleet_params(
    scenario_path: &str,
    robot_path: &str,
    scenario: &Scenario,
    robot: &Robot,
    opts: &FleetOptions,
) -> FleetParams {
    let home = scenario.initial.pose;
    let mut master = vec![
        string("robot", robot_path),
        doubles("circle.centre", &home[..3]),
        ("htlca".to_string(), ParamValue::Bool(opts.htlca)),
        double("drive.max_speed", scenario.params.bases.max_speed),
        double("drive.max_turn_rate", scenario.params.bases.max_turn_rate),
        double("drive.max_accel", scenario.params.bases.max_accel),
    ];
    let optional = [
        ("circle.radius", opts.radius),
        ("circle.period", opts.period),
        ("hold_time", opts.hold_time),
        ("control_time", opts.control_time),
    ];
    master.extend(optional.iter().filter_map(|(k, v)| v.map(|v| double(k, v))));
    let p = &scenario.params;
    let bases = robot
        .bases
        .iter()
        .enumerate()
        .map(|(b, base)| {
            let path = scenario.base_paths.get(b).filter(|_| opts.paths);
            if let Some(path) = path.filter(|p| !p.is_empty()) {
                master.push(doubles(
                    &format!("base_paths.base_{}", base.id),
                    &flat(path),
                ));
            }
            let mut v = vec![
                string("robot", robot_path),
                ("base_id".to_string(), ParamValue::Integer(base.id as i64)),
                double("cable_ea", p.cable.ea),
                doubles("home_pose", &home),
                ("htlca".to_string(), ParamValue::Bool(opts.htlca)),
                double("load_cell_range", p.sensors.load_cell_full_scale),
                double("max_winch_speed", p.winch.max_speed),
                // The simulated servo's lag, as a lab would measure it from
                // a step response.
                double("winch_lag", p.winch.lag),
                double("drive.max_speed", p.bases.max_speed),
                double("drive.max_turn_rate", p.bases.max_turn_rate),
                double("drive.max_accel", p.bases.max_accel),
            ];
            if let Some(path) = path.filter(|p| !p.is_empty()) {
                v.push(doubles("path", &flat(path)));
            }
            if let Some(on) = opts.friction_estimate {
                v.push(("friction.estimate".to_string(), ParamValue::Bool(on)));
            }
            // The length-only baseline runs as the paper's, without the
            // supervisor's tension trips (its placement errors overload
            // cables: a deployment would stop there).
            if !opts.htlca {
                v.push(("safety.tension_trips".to_string(), ParamValue::Bool(false)));
            }
            // What the lab knows of its pulleys: the scenario's friction,
            // unless the run starts the estimate from another value.
            let mu = if p.unmodelled.pulley_friction {
                p.cable.pulley_friction
            } else {
                0.0
            };
            let optional = [
                ("htlca_tau", opts.htlca_tau),
                ("htlca_max_correction", opts.htlca_max_correction),
                ("htlca_ramp_time", opts.htlca_ramp_time),
                ("htlca_drive_memory", opts.htlca_drive_memory),
                ("command_smoothing", opts.command_smoothing),
                ("friction.mu", Some(opts.friction_mu.unwrap_or(mu))),
            ];
            v.extend(optional.iter().filter_map(|(k, x)| x.map(|x| double(k, x))));
            (base.id, v)
        })
        .collect();
    FleetParams {
        master,
        bases,
        sim: vec![string("scenario", scenario_path)],
        emergency_stop: opts.emergency_stop.clone(),
    }
}

/// Why an in-process fleet could not run.
#[derive(Debug, Clone, PartialEq)]
pub enum FleetError {
    Params(ParamsError),
    Setup {
        base_id: u32,
        error: super::base::SetupError,
    },
    Sim(SimError),
    Compute(Error),
}

impl std::fmt::Display for FleetError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::Params(e) => e.fmt(f),
            Self::Setup { base_id, error } => write!(f, "base {base_id}: {error}"),
            Self::Sim(e) => e.fmt(f),
            Self::Compute(e) => e.fmt(f),
        }
    }
}

impl From<SimError> for FleetError {
    fn from(e: SimError) -> Self {
        Self::Sim(e)
    }
}

impl From<Error> for FleetError {
    fn from(e: Error) -> Self {
        Self::Compute(e)
    }
}

impl From<ParamsError> for FleetError {
    fn from(e: ParamsError) -> Self {
        Self::Params(e)
    }
}

/// What a run gives: the metrics, the charts' trace, every T_TDA - T
/// sample (for the KDE plot), and each node's summary.
#[derive(Debug, Clone)]
pub struct FleetRun {
    pub metrics: Metrics,
    pub trace: Trace,
    pub errors: Vec<f64>,
    pub master: MasterSummary,
    pub bases: Vec<BaseSummary>,
    pub sim: SimSummary,
}

/// What goes from a base to the master.
enum Up {
    Odometry(OdometryIn),
    CableState(CableStateIn),
    Estimate(EstimateIn),
}

impl FleetParams {
    /// The core of the `k`-th base (robot file order), as `run` and the
    /// base node built from these parameters set it up.
    pub fn base_core(&self, k: usize, robot: &Robot) -> Result<BaseCore, FleetError> {
        let (id, given) = &self.bases[k];
        let p = BaseParams::from_params(&load(given, &format!("/base_{id}/base"))?)?;
        BaseCore::new(p, robot).map_err(|error| FleetError::Setup {
            base_id: *id,
            error,
        })
    }
}

fn load(given: &[(String, ParamValue)], node: &str) -> Result<Parameters, ParamsError> {
    Parameters::load(&[], given, node)
}

/// Runs the fleet for the scenario's duration; `trace_every` = keep every
/// n-th base period in the trace (0 = none).
pub fn run(
    scenario: &Scenario,
    robot: &Robot,
    params: &FleetParams,
    trace_every: usize,
) -> Result<FleetRun, FleetError> {
    let master_params = MasterParams::from_params(&load(&params.master, "/master")?)?;
    let mut master = MasterCore::new(master_params.clone(), robot.clone())?;
    let mut bases: Vec<BaseCore> = (0..params.bases.len())
        .map(|k| params.base_core(k, robot))
        .collect::<Result<_, _>>()?;
    let sim_params = SimNodeParams::from_params(&load(&params.sim, "/sim")?)?;
    let mut sim = SimCore::new(sim_params, scenario, robot)?;
    let nb = bases.len();
    let dt = scenario.params.time_step;
    let every = |rate: f64| ((1.0 / (rate * dt)).round() as u64).max(1);
    let master_every = every(master_params.rate);
    let base_every: Vec<u64> = bases.iter().map(|b| every(b.params().rate)).collect();
    let estimating: Vec<bool> = bases.iter().map(|b| b.params().friction_estimate).collect();
    let groups: Vec<Vec<usize>> = sim.groups().to_vec();
    let seed = scenario.params.seed;
    let mut down: Link<(usize, Command)> = Link::new(scenario.params.link.clone(), seed ^ 0x5EED);
    let mut up: Link<Up> = Link::new(scenario.params.link.clone(), seed ^ 0xB0A7);
    // What waits for each base's next period.
    let mut commands: Vec<Vec<Command>> = vec![Vec::new(); nb];
    let mut winch: Vec<Vec<WinchState>> = vec![Vec::new(); nb];
    let mut wheel: Vec<Vec<WheelOdometry>> = vec![Vec::new(); nb];
    let mut imu: Vec<Vec<ImuIn>> = vec![Vec::new(); nb];
    let mut set_points: Vec<WinchCommandIn> = Vec::new();
    let mut drives: Vec<DriveIn> = Vec::new();
    let mut odometry: Vec<OdometryIn> = Vec::new();
    let mut cable_states: Vec<CableStateIn> = Vec::new();
    let mut estimates: Vec<EstimateIn> = Vec::new();
    let mut heard: Vec<Up> = Vec::new();
    let mut arrived: Vec<(usize, Command)> = Vec::new();
    let mut reference: Option<(f64, [f64; 3])> = None;
    // The simulator's true tensions of its last step.
    let mut truth: Vec<f64> = Vec::new();
    let t_min: Vec<f64> = robot.cables.iter().map(|c| c.tension_min).collect();
    let mut metrics = Recorder::new(t_min, nb, f64::INFINITY);
    let mut trace = Trace::new(robot.cables.len());
    let mut base_ticks = 0usize;
    // `/emergency_stop` (reliable, latched: no link losses): each node gets
    // the latest change at its next period.
    let mut estop_schedule = params.emergency_stop.clone();
    estop_schedule.sort_by(|a, b| a.0.total_cmp(&b.0));
    let mut estop_schedule = estop_schedule.into_iter().peekable();
    let mut estop_to_master: Option<bool> = None;
    let mut estop_to_bases: Vec<Option<bool>> = vec![None; nb];
    let mut raised = vec![false; nb];
    let steps = (scenario.duration / dt).round() as u64;
    for step in 0..steps {
        let t = step as f64 * dt;
        while let Some((_, engaged)) = estop_schedule.next_if(|(at, _)| *at <= t) {
            estop_to_master = Some(engaged);
            estop_to_bases.iter_mut().for_each(|e| *e = Some(engaged));
        }
        if step.is_multiple_of(master_every) {
            heard.clear();
            up.receive(t, &mut heard);
            odometry.clear();
            cable_states.clear();
            estimates.clear();
            for h in heard.drain(..) {
                match h {
                    Up::Odometry(o) => odometry.push(o),
                    Up::CableState(m) => cable_states.push(m),
                    Up::Estimate(m) => estimates.push(m),
                }
            }
            let out = master.step(
                MasterInputs {
                    odometry: &odometry,
                    targets: &[],
                    cable_states: &cable_states,
                    estimates: &estimates,
                    emergency_stop: estop_to_master.take(),
                },
                t,
            )?;
            for c in &out.commands {
                let cmd = Command {
                    stamp: c.stamp,
                    sequence: c.sequence,
                    lengths: c.lengths.clone(),
                    tensions: c.tensions.clone(),
                    control_time: c.control_time,
                    drive_from: c.drive_from,
                };
                down.send(t, (c.base, cmd));
            }
            if let Some(r) = out.reference {
                reference = Some((t, [r[0], r[1], r[2]]));
            }
            if let (Some(start), true) = (
                master.summary().trajectory_start,
                metrics.start().is_infinite(),
            ) {
                metrics.set_start(start);
            }
        }
        arrived.clear();
        down.receive(t, &mut arrived);
        for (b, c) in arrived.drain(..) {
            commands[b].push(c);
        }
        let record = trace_every > 0 && t >= metrics.start();
        let mut ticked = false;
        for b in 0..nb {
            if !step.is_multiple_of(base_every[b]) {
                continue;
            }
            ticked = true;
            let out = bases[b].step(
                BaseInputs {
                    commands: &commands[b],
                    winch: &winch[b],
                    wheel: &wheel[b],
                    imu: &imu[b],
                    emergency_stop: estop_to_bases[b].take(),
                    bus_lost: None,
                },
                t,
            );
            // A base's own trip raises the fleet's stop, its release lowers
            // this base's word on it again (as its latched DDS writer does).
            if out.raised_stop != raised[b] {
                raised[b] = out.raised_stop;
                estop_to_master = Some(out.raised_stop);
                estop_to_bases
                    .iter_mut()
                    .for_each(|e| *e = Some(out.raised_stop));
            }
            commands[b].clear();
            winch[b].clear();
            wheel[b].clear();
            imu[b].clear();
            if let Some(sp) = &out.winch {
                set_points.push(WinchCommandIn {
                    base: b,
                    stamp: t,
                    positions: sp.clone(),
                });
            }
            if let Some(&(v, w)) = out.drive.as_ref() {
                drives.push(DriveIn { base: b, v, w });
            }
            // As the base node publishes them: its cable state, and its
            // estimate where it makes one (the master samples the newest).
            if let Some(cs) = &out.cable_state
                && step.is_multiple_of(master_every)
            {
                up.send(
                    t,
                    Up::CableState(CableStateIn {
                        base: b,
                        tensions: cs.tensions.clone(),
                        lengths: cs.lengths.clone(),
                    }),
                );
                if estimating[b] {
                    let tensions = cs.estimates.clone();
                    up.send(t, Up::Estimate(EstimateIn { base: b, tensions }));
                }
            }
            if let Some(o) = &out.odometry {
                up.send(
                    t,
                    Up::Odometry(OdometryIn {
                        base: b,
                        stamp: t,
                        x: o.x,
                        y: o.y,
                        orientation: super::yaw_quaternion(o.yaw),
                        v: o.v,
                        w: o.w,
                    }),
                );
            }
            if let Some(cs) = out.cable_state.as_ref().filter(|cs| cs.commanded) {
                for (k, &c) in groups[b].iter().enumerate() {
                    metrics.tension(t, cs.targets[k], cs.estimates[k]);
                    if let Some(&truth) = truth.get(c) {
                        metrics.true_tension(t, cs.targets[k], truth);
                    }
                    if record && base_ticks.is_multiple_of(trace_every) {
                        trace.target[c].push(cs.targets[k]);
                        trace.measured[c].push(cs.tensions[k]);
                        trace.estimated[c].push(cs.estimates[k]);
                    }
                }
            }
        }
        if ticked {
            if record && base_ticks.is_multiple_of(trace_every) {
                trace.time.push(t - metrics.start());
            }
            base_ticks += 1;
        }
        let out = sim.step(
            SimInputs {
                winch: &set_points,
                tension: &[],
                drive: &drives,
                reference,
            },
            t,
        )?;
        set_points.clear();
        drives.clear();
        for w in &out.winch_states {
            winch[w.base].push(WinchState {
                stamp: t,
                position: w.position.clone(),
                effort: w.effort.clone(),
            });
        }
        for o in &out.odometry {
            wheel[o.base].push(WheelOdometry {
                stamp: t,
                v: o.v,
                w: o.w,
            });
        }
        for &(b, g) in &out.gyro {
            imu[b].push(ImuIn {
                stamp: t,
                gyro_z: g,
                orientation: None,
            });
        }
        metrics.true_tensions(t, &out.tensions);
        truth.clone_from(&out.tensions);
        if let Some(truth) = &out.truth {
            metrics.tipping(t, &truth.tipping_margins);
            if let Some((_, r)) = reference {
                metrics.tracking(t, truth.ee.position, r);
            }
            for (b, pose) in truth.bases.iter().enumerate() {
                let e = bases[b].estimate();
                metrics.localization((pose.x - e.x).hypot(pose.y - e.y));
            }
        }
    }
    let end = steps as f64 * dt;
    let base_summaries: Vec<BaseSummary> = bases.iter().map(|b| b.summary(end)).collect();
    let mut m = metrics.finish();
    m.commands_lost = base_summaries.iter().map(|s| s.commands_lost).sum();
    m.refused_readings = base_summaries.iter().map(|s| s.refused_readings).sum();
    Ok(FleetRun {
        metrics: m,
        trace,
        errors: metrics.errors().to_vec(),
        master: master.summary(),
        bases: base_summaries,
        sim: sim.summary(),
    })
}
