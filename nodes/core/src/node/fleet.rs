//! The whole fleet in one process, deterministic and faster than real time:
//! the same master, base and sim cores as the DDS nodes, configured from
//! the same parameters ([`fleet_params`], which `taut fleet run` passes to
//! the node processes as `-p`), the network between master and bases as
//! the scenario's link model (delay, jitter, loss, both ways), and the
//! figures from [`crate::metrics`] [HTLCA Tables 1-2].
//!
//! The nodes are the DDS nodes' ([`super::exec`]): the same cores behind
//! the same port tables and codecs, run by the same executor over the
//! in-process transport. Each time step of the simulation, every node
//! whose period is due steps with what arrived since its last (the link's
//! deliveries between the master and the bases; on a base, its sensors'
//! samples, which travel no network), in the order operator, master,
//! bases, simulator.

use super::base::{BaseCore, BaseParams, BaseSummary};
use super::exec::{
    BaseNode, EstopSchedule, Executor, InProcess, MasterNode, Node, Route, Schedule, SimNode,
    StepError,
};
use super::lifecycle::Outcome;
use super::master::{MasterCore, MasterParams, MasterSummary};
use super::sim::{SimCore, SimNodeParams, SimSummary};
use super::task_run::{TaskRefusal, TaskUpdate};
use crate::control::path::flat;
use crate::error::{Error, ParamsError};
use crate::metrics::{Metrics, Recorder, Trace};
use crate::model::Robot;
use crate::params::{ParamValue, Parameters};
use crate::sim::link::Link;
use crate::sim::{Scenario, SimError};
use crate::task::Task;
use crate::time::{Span, Stamp};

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
    /// The master's EE pose feedback time constant (0: off).
    pub ee_feedback_tau: Option<f64>,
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
    /// A base starved of CPU.
    pub starved: Option<Starvation>,
}

/// A base whose process is starved of CPU, as a host's other work or its
/// hypervisor's steal starves one (docs/TASKS.md, "A fleet on a busy
/// host"): it misses its steps for a time drawn from `stall`, every time
/// drawn from `every` [s], then steps with what came meanwhile; the
/// simulator, standing for the hardware, goes on.
#[derive(Debug, Clone, PartialEq)]
pub struct Starvation {
    /// The base's index (robot file order).
    pub base: usize,
    pub every: (f64, f64),
    pub stall: (f64, f64),
    pub seed: u64,
}

impl Starvation {
    /// The stalls up to `end` [s]: (from, to), in order.
    fn stalls(&self, end: f64) -> Vec<(Stamp, Stamp)> {
        use rand::{RngExt, SeedableRng};
        let mut rng = rand_pcg::Pcg64::seed_from_u64(self.seed);
        let mut draw = |(lo, hi): (f64, f64)| lo + (hi - lo) * rng.random::<f64>();
        let (mut t, mut out) = (0.0, Vec::new());
        loop {
            t += draw(self.every);
            if t >= end {
                return out;
            }
            let stall = draw(self.stall);
            out.push((Stamp::from_secs(t), Stamp::from_secs(t + stall)));
            t += stall;
        }
    }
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
    /// The bases and the master as managed (lifecycle) nodes, brought up at
    /// t = 0 as `taut fleet run --managed` does over DDS.
    pub managed: bool,
    /// How long a run on a task goes on after its result [s].
    pub task_settle: f64,
    /// A base starved of CPU (None: every node steps on time).
    pub starved: Option<Starvation>,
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
        ("ee_feedback_tau", opts.ee_feedback_tau),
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
            // What the lab knows of its pulleys: the scenario's friction,
            // unless the run starts the estimate from another value; a lab
            // whose pulleys have none runs without the estimate (nothing to
            // take out, and its identification reads the cables' damping
            // at reversals as friction: mu 0.002-0.011 on the frictionless
            // pulleys of mcdpr_reconfigure.yaml, which over DDS drifted the
            // EE by up to 13 mm; docs/TASKS.md).
            let mu = if p.unmodelled.pulley_friction {
                p.cable.pulley_friction
            } else {
                0.0
            };
            let estimate = opts.friction_estimate.or((mu == 0.0).then_some(false));
            if let Some(on) = estimate {
                v.push(("friction.estimate".to_string(), ParamValue::Bool(on)));
            }
            // What the lab knows of its drive: wheels that neither slip nor
            // read noise (mcdpr_reconfigure.yaml's) are trusted over the
            // gyro, whose samples' timing is then all its error (their
            // integral walked 6 mrad from the wheels' exact yaw over the L
            // over DDS; docs/TASKS.md).
            if p.bases.slip == 0.0 && p.bases.odometry_noise == 0.0 {
                v.push(doubles("ekf.odom_twist_variance", &[1e-8, 1e-8]));
            }
            // The length-only baseline runs as the paper's, without the
            // supervisor's tension trips (its placement errors overload
            // cables: a deployment would stop there).
            if !opts.htlca {
                v.push(("safety.tension_trips".to_string(), ParamValue::Bool(false)));
            }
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
        managed: false,
        task_settle: TASK_SETTLE,
        starved: opts.starved.clone(),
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
    /// A managed node that did not come up.
    Lifecycle(String),
}

impl std::fmt::Display for FleetError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::Params(e) => e.fmt(f),
            Self::Setup { base_id, error } => write!(f, "base {base_id}: {error}"),
            Self::Sim(e) => e.fmt(f),
            Self::Compute(e) => e.fmt(f),
            Self::Lifecycle(e) => write!(f, "bring-up: {e}"),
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
    /// The task's outcome, on a run with one.
    pub task: Option<TaskResult>,
}

/// What became of a run's task.
#[derive(Debug, Clone, PartialEq)]
pub struct TaskResult {
    /// `succeeded`, `refused`, `aborted` (or `running`: the run's time
    /// ended first).
    pub result: &'static str,
    pub refusal: Option<TaskRefusal>,
    /// The checked duration [s], the least tension margin planned [N].
    pub duration: f64,
    pub min_margin: f64,
    /// The simulator's true EE pose at the end, and its distance from the
    /// task's last pose [m].
    pub final_pose: Option<[f64; 6]>,
    pub final_error: Option<f64>,
    /// The simulator's true base poses at the end.
    pub final_bases: Vec<crate::model::PlanarPose>,
    /// The master's own figure: the pose its cables' lengths give.
    pub master_final_error: Option<f64>,
    /// Why the master aborted it.
    pub aborted: Option<String>,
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

/// The fleet's nodes, in the order each tick steps them: the operator's
/// stop first, the master, the bases, the simulator last (with the
/// set-points the bases just sent).
struct Fleet {
    operator: EstopSchedule,
    master: MasterNode,
    bases: Vec<BaseNode>,
    sim: SimNode,
}

impl Fleet {
    fn new(scenario: &Scenario, robot: &Robot, params: &FleetParams) -> Result<Self, FleetError> {
        let loaded = load(&params.master, "/master")?;
        let master_params = MasterParams::from_params(&loaded)?;
        master_params.check_circle(&loaded, robot)?;
        let master = MasterCore::new(master_params, robot.clone())?;
        let bases = (0..params.bases.len())
            .map(|k| {
                let core = params.base_core(k, robot)?;
                Ok(BaseNode::new(core, robot, None))
            })
            .collect::<Result<_, FleetError>>()?;
        let sim_params = SimNodeParams::from_params(&load(&params.sim, "/sim")?)?;
        let sim = SimCore::new(sim_params, scenario, robot)?;
        let dt = Span::from_secs(scenario.params.time_step);
        let stops = params.emergency_stop.iter();
        let stops = stops.map(|&(t, engaged)| (Stamp::from_secs(t), engaged));
        Ok(Self {
            operator: EstopSchedule::new(stops.collect(), dt),
            master: MasterNode::new(master, robot.clone()),
            bases,
            sim: SimNode::new(sim, robot),
        })
    }

    /// The executor's slots: the nodes in step order.
    const OPERATOR: usize = 0;
    const MASTER: usize = 1;

    fn base_slot(b: usize) -> usize {
        2 + b
    }

    /// Calls `f` with every node and its slot, in step order.
    fn each<E>(
        &mut self,
        mut f: impl FnMut(usize, &mut dyn Node) -> Result<(), E>,
    ) -> Result<(), E> {
        let sim = Self::base_slot(self.bases.len());
        f(Self::OPERATOR, &mut self.operator)?;
        f(Self::MASTER, &mut self.master)?;
        for (b, base) in self.bases.iter_mut().enumerate() {
            f(Self::base_slot(b), base)?;
        }
        f(sim, &mut self.sim)
    }
}

/// The bases and the master brought up as a lifecycle manager does, at
/// t = 0 (`taut fleet run --managed`'s order): every base configured, the
/// master configured, every base activated, the master activated.
fn bring_up(fleet: &mut Fleet, exec: &mut Executor<InProcess>) -> Result<(), FleetError> {
    let bases = fleet.bases.len();
    let order: Vec<usize> = (0..bases)
        .map(Fleet::base_slot)
        .chain([Fleet::MASTER])
        .collect();
    for &k in &order {
        exec.manage(k);
    }
    for transition in ["configure", "activate"] {
        for &k in &order {
            let node: &mut dyn Node = if k == Fleet::MASTER {
                &mut fleet.master
            } else {
                &mut fleet.bases[k - 2]
            };
            match exec.change_state(k, node, 0, transition, Stamp::ZERO) {
                Ok((Outcome::Success, _)) => {}
                Ok((Outcome::Failure(why) | Outcome::Error(why), _)) => {
                    let what = format!("{} failed to {transition}: {why}", node.name());
                    return Err(FleetError::Lifecycle(what));
                }
                Err(refused) => return Err(FleetError::Lifecycle(refused.to_string())),
            }
        }
    }
    Ok(())
}

/// The network between the master and the bases, both ways, as the
/// scenario's link: commands down, the bases' news up. The simulator
/// stands in for each base's own hardware (no network), and the latched
/// stop is reliable (no link).
fn transport(scenario: &Scenario) -> InProcess {
    let (link, seed) = (&scenario.params.link, scenario.params.seed);
    let links = vec![
        Link::new(link.clone(), seed ^ 0x5EED),
        Link::new(link.clone(), seed ^ 0xB0A7),
    ];
    let route: Route = Box::new(|from, to| match (from.name.as_str(), to.name.as_str()) {
        ("master", "base") => Some(0),
        ("base", "master") => Some(1),
        _ => None,
    });
    InProcess::new(links, route)
}

/// The figures of a run, from what the nodes' cores gave each tick
/// [HTLCA Tables 1-2].
struct Monitor {
    metrics: Recorder,
    trace: Trace,
    trace_every: usize,
    /// The simulator's true tensions of its last step.
    truth: Vec<f64>,
    reference: Option<[f64; 3]>,
    base_ticks: usize,
}

impl Monitor {
    fn new(robot: &Robot, trace_every: usize) -> Self {
        let t_min: Vec<f64> = robot.cables.iter().map(|c| c.tension_min).collect();
        Self {
            metrics: Recorder::new(t_min, robot.bases.len(), f64::INFINITY),
            trace: Trace::new(robot.cables.len()),
            trace_every,
            truth: Vec::new(),
            reference: None,
            base_ticks: 0,
        }
    }

    /// After tick `tick` at `t`; `due(k)`: node `k` stepped.
    fn observe(&mut self, fleet: &Fleet, t: Stamp, due: impl Fn(usize) -> bool) {
        // The figures are an edge: in seconds.
        let t = t.secs();
        let m = &mut self.metrics;
        if due(Fleet::MASTER) {
            if let Some(r) = fleet.master.core().outputs().reference {
                self.reference = Some([r[0], r[1], r[2]]);
            }
            if let (Some(start), true) = (
                fleet.master.core().summary().trajectory_start,
                m.start().is_infinite(),
            ) {
                m.set_start(start);
            }
        }
        let record = self.trace_every > 0 && t >= m.start();
        let keep = record && self.base_ticks.is_multiple_of(self.trace_every.max(1));
        let groups = fleet.sim.core().groups();
        let mut ticked = false;
        for (b, base) in fleet.bases.iter().enumerate() {
            if !due(Fleet::base_slot(b)) {
                continue;
            }
            ticked = true;
            let out = base.core().outputs();
            let Some(cs) = out.cable_state.as_ref().filter(|cs| cs.commanded) else {
                continue;
            };
            for (k, &c) in groups[b].iter().enumerate() {
                m.tension(t, cs.targets[k], cs.estimates[k]);
                if let Some(&truth) = self.truth.get(c) {
                    m.true_tension(t, cs.targets[k], truth);
                }
                if keep {
                    self.trace.target[c].push(cs.targets[k]);
                    self.trace.measured[c].push(cs.tensions[k]);
                    self.trace.estimated[c].push(cs.estimates[k]);
                }
            }
        }
        if ticked {
            if keep {
                self.trace.time.push(t - m.start());
            }
            self.base_ticks += 1;
        }
        let out = fleet.sim.core().outputs();
        m.true_tensions(t, &out.tensions);
        self.truth.clone_from(&out.tensions);
        if let Some(truth) = &out.truth {
            m.tipping(t, &truth.tipping_margins);
            if let Some(r) = self.reference {
                m.tracking(t, truth.ee.position, r);
            }
            for (b, pose) in truth.bases.iter().enumerate() {
                let e = fleet.bases[b].core().estimate();
                m.localization((pose.x - e.x).hypot(pose.y - e.y));
            }
        }
    }
}

impl From<StepError> for FleetError {
    fn from(e: StepError) -> Self {
        match e {
            StepError::Compute(e) => Self::Compute(e),
            StepError::Sim(e) => Self::Sim(e),
        }
    }
}

/// Runs the fleet for the scenario's duration; `trace_every` = keep every
/// n-th base period in the trace (0 = none).
pub fn run(
    scenario: &Scenario,
    robot: &Robot,
    params: &FleetParams,
    trace_every: usize,
) -> Result<FleetRun, FleetError> {
    run_with(scenario, robot, params, trace_every, None)
}

/// A starved base's stalls, walked through in time.
struct Stalls {
    slot: Option<usize>,
    stalls: Vec<(Stamp, Stamp)>,
    next: usize,
}

impl Stalls {
    fn new(starved: Option<&Starvation>, end: f64) -> Self {
        Self {
            slot: starved.map(|s| Fleet::base_slot(s.base)),
            stalls: starved.map_or(Vec::new(), |s| s.stalls(end)),
            next: 0,
        }
    }

    /// The slot of the node that misses its step at `t` (times increasing).
    fn at(&mut self, t: Stamp) -> Option<usize> {
        while self.stalls.get(self.next).is_some_and(|w| w.1 <= t) {
            self.next += 1;
        }
        let stalled = self.stalls.get(self.next).is_some_and(|w| w.0 <= t);
        self.slot.filter(|_| stalled)
    }
}

/// How long a run on a task goes on after the task's result, by default [s].
pub const TASK_SETTLE: f64 = 1.0;

/// A task given to the master as its first goal (as `/follow_path`).
struct TaskWatch {
    result: TaskResult,
    last: [f64; 6],
    /// The tick the master said the task was over.
    over: Option<u64>,
}

impl TaskWatch {
    /// The master's word on the task after a tick.
    fn observe(&mut self, update: Option<&TaskUpdate>, tick: u64) {
        if self.over.is_some() {
            return;
        }
        match update {
            Some(TaskUpdate::Finished {
                canceled,
                final_error,
                min_margin,
                ..
            }) => {
                self.result.result = if *canceled { "canceled" } else { "succeeded" };
                self.result.master_final_error = Some(*final_error);
                self.result.min_margin = *min_margin;
                self.over = Some(tick);
            }
            Some(TaskUpdate::Aborted(why)) => {
                self.result.result = "aborted";
                self.result.aborted = Some(why.clone());
                self.over = Some(tick);
            }
            _ => {}
        }
    }
}

/// [`run`], with `task` as the master's first goal: the run goes on until
/// `params.task_settle` after its result (at most its duration, the hold
/// and the pretension timeout, and 10 s); a refused task's fleet holds for
/// as long.
pub fn run_with(
    scenario: &Scenario,
    robot: &Robot,
    params: &FleetParams,
    trace_every: usize,
    task: Option<&Task>,
) -> Result<FleetRun, FleetError> {
    let mut fleet = Fleet::new(scenario, robot, params)?;
    let mut exec = Executor::new(transport(scenario));
    let mut schedule = Schedule::new(Span::from_secs(scenario.params.time_step));
    let opened: Result<(), std::convert::Infallible> = fleet.each(|k, node| {
        let Ok(slot) = exec.add(node);
        debug_assert_eq!(slot, k);
        schedule.add(node.period());
        Ok(())
    });
    let Ok(()) = opened;
    if params.managed {
        bring_up(&mut fleet, &mut exec)?;
    }
    // Once every reader is open: in process a latched state reaches the
    // readers open when it is sent.
    let Ok(()) = fleet.each(|k, node| -> Result<(), std::convert::Infallible> {
        exec.start(k, node, Stamp::ZERO);
        Ok(())
    });
    let mut monitor = Monitor::new(robot, trace_every);
    let dt = schedule.dt.secs();
    let mut steps = (scenario.duration / dt).round() as u64;
    let mut watch = task.map(|task| watch(&mut fleet, task));
    if let Some(w) = &watch {
        let p = fleet.master.core().params();
        let most = w.result.duration + p.hold_time + p.pretension_timeout.secs() + 10.0;
        steps = if w.result.result == "refused" {
            (params.task_settle / dt).round() as u64
        } else {
            (most / dt).round() as u64
        };
    }
    let settle = (params.task_settle / dt).round() as u64;
    let mut stalls = Stalls::new(params.starved.as_ref(), steps as f64 * dt);
    let mut tick = 0;
    while tick < steps {
        let t = schedule.time(tick);
        let stalled = stalls.at(t);
        let steps_now = |k: usize| schedule.due(k, tick) && Some(k) != stalled;
        fleet.each(|k, node| match steps_now(k) {
            true => exec.step(k, node, t),
            false => Ok(()),
        })?;
        monitor.observe(&fleet, t, steps_now);
        if let Some(w) = watch.as_mut() {
            w.observe(fleet.master.core().outputs().task_update.as_ref(), tick);
            steps = w.over.map_or(steps, |o| steps.min(o + settle));
        }
        tick += 1;
    }
    let end = schedule.time(steps);
    let task = watch.map(|mut w| {
        let truth = fleet.sim.core().outputs().truth.as_ref();
        if let Some(ee) = truth.and_then(|t| t.ee.zeta()) {
            w.result.final_error = Some(crate::task::position_distance(&ee, &w.last));
            w.result.final_pose = Some(ee);
        }
        w.result.final_bases = truth.map_or(Vec::new(), |t| t.bases.clone());
        w.result
    });
    let base_summaries: Vec<BaseSummary> =
        fleet.bases.iter().map(|b| b.core().summary(end)).collect();
    let mut m = monitor.metrics.finish();
    m.commands_lost = base_summaries.iter().map(|s| s.commands_lost).sum();
    m.refused_readings = base_summaries.iter().map(|s| s.refused_readings).sum();
    Ok(FleetRun {
        metrics: m,
        trace: monitor.trace,
        errors: monitor.metrics.errors().to_vec(),
        master: fleet.master.core().summary(),
        bases: base_summaries,
        sim: fleet.sim.core().summary(),
        task,
    })
}

/// `task` asked of the master before the first tick.
fn watch(fleet: &mut Fleet, task: &Task) -> TaskWatch {
    let last = task.poses.last().copied();
    let mut result = TaskResult {
        result: "running",
        refusal: None,
        duration: 0.0,
        min_margin: f64::NAN,
        final_pose: None,
        final_error: None,
        final_bases: Vec::new(),
        master_final_error: None,
        aborted: None,
    };
    match fleet.master.core_mut().request_task(task, Stamp::ZERO) {
        Ok(outcome) => result.duration = outcome.duration,
        Err(refusal) => {
            result.result = "refused";
            result.refusal = Some(refusal);
        }
    }
    TaskWatch {
        result,
        last: last.unwrap_or([f64::NAN; 6]),
        over: None,
    }
}
