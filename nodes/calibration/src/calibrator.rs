//! The calibration node's core, sans-io as the fleet's cores are: the
//! sensor messages, the set-points seen on `tension_command` and the
//! `calibrate` goals in, with the node's `now`; the goals' replies, the
//! set-point to publish, feedback, the estimate and diagnostics out. No
//! DDS, no clock, no thread: [`crate::node`] only moves messages.
//!
//! The samples used are those between the first and the last set-point on
//! `tension_command` (the node's own, or a recorded run's played back), so a
//! replay of a recorded calibration gives the live run's estimate; without
//! set-points (a bag of some other acquisition), every sample.

use nalgebra::{Matrix6, Vector3};
use taut_core::calibration::acquisition::{Acquisition, in_static_workspace, order, plan_grid};
use taut_core::calibration::extract::EquilibriumOptions;
use taut_core::calibration::{Sample, SensorSet};
use taut_core::model::{Geometry, Pose, Robot, euler_rate_matrix};
use taut_core::node::exec::{Inbox, Node, Outbox, StepError};
use taut_core::node::ports::{Ports, Qos};
use taut_core::node::{Diagnostic, Heartbeat, Level};
use taut_core::time::{Span, Stamp};
use taut_msgs::{
    CalibrateFeedback, CalibrateGoal, CalibrationResult, Header, Imu, JointState,
    PoseWithCovarianceStamped,
};

use crate::params::InitialPoseParams;
use crate::pipeline::{Pipeline, PipelineResult};
use crate::samples::{Assembler, joint_names};

/// A finished acquisition waits for its last samples to arrive (up to
/// this): estimating at once used whatever the streams had delivered by
/// then, so on a loaded machine the live estimate lacked the samples a
/// replay of the same bag has (tests/calibration_dds.rs).
const CATCH_UP: Span = Span::from_millis(2000);

/// Rejected messages get a diagnostic each up to this many, then are only
/// counted.
const REPORTED_REJECTIONS: usize = 20;

/// A start-up failure and the parameter it names.
#[derive(Debug, Clone, PartialEq)]
pub struct SetupError {
    pub field: &'static str,
    pub message: String,
}

/// What came since the last step.
#[derive(Debug, Clone, Copy, Default)]
pub struct CalibrationInputs<'a> {
    pub cables: &'a [JointState],
    pub swivels: &'a [JointState],
    pub ahrs: &'a [Imu],
    /// Set-points seen on `tension_command`.
    pub commands: &'a [JointState],
    /// New `calibrate` goals, in the order they came.
    pub goals: &'a [CalibrateGoal],
}

/// An estimate made: what goes out.
#[derive(Debug, Clone)]
pub struct Estimate {
    pub result: CalibrationResult,
    pub pose: PoseWithCovarianceStamped,
    /// For the goal's result: poses, cost, weights and every warning.
    pub message: String,
    pub warnings: Vec<String>,
}

/// An estimate, or why none was made (then nothing is published: the
/// reason goes back with the goal).
#[derive(Debug, Clone)]
pub enum Estimated {
    Done(Box<Estimate>),
    Failed(String),
}

#[derive(Debug, Clone, Default)]
pub struct CalibrationOutputs {
    /// One per goal of the inputs: accepted (true) or rejected.
    pub accepted: Vec<bool>,
    /// The acquisition's set-point for `tension_command`.
    pub setpoint: Option<JointState>,
    pub feedback: Vec<CalibrateFeedback>,
    pub estimated: Option<Estimated>,
    pub diagnostics: Vec<Diagnostic>,
}

/// An acquisition done, its estimate waiting for the streams to catch up.
#[derive(Debug, Clone, Copy)]
struct Finishing {
    set: SensorSet,
    /// The set-points' first and last stamps [s].
    window: Option<(f64, f64)>,
    /// Estimate with what has arrived by then.
    give_up: Stamp,
}

pub struct CalibrationCore {
    robot: Robot,
    template: Pipeline,
    equilibrium: EquilibriumOptions,
    frame_id: String,
    cable_names: Vec<String>,
    /// The home pose's tensions, then the grid's in the order driven.
    setpoints: Vec<Vec<f64>>,
    transition: f64,
    dwell: f64,
    assembler: Assembler,
    latest_tensions: Option<Vec<f64>>,
    /// The first and last set-point stamps seen [s].
    window: (Option<f64>, Option<f64>),
    acquisition: Option<(Acquisition, SensorSet)>,
    finishing: Option<Finishing>,
    reported_rejections: usize,
    /// Every estimate's JSON, for the node's summary.
    pub estimates: Vec<serde_json::Value>,
    out: CalibrationOutputs,
}

impl CalibrationCore {
    /// Plans the acquisition once: a home or a grid outside the workspace
    /// is refused here, naming the parameter.
    pub fn new(params: &InitialPoseParams, robot: Robot) -> Result<Self, SetupError> {
        let conv = params.euler;
        let geometry = Geometry::nominal(&robot);
        let v = |a: [f64; 3]| Vector3::new(a[0], a[1], a[2]);
        let home = params.home;
        let home_pose =
            in_static_workspace(&robot, &geometry, conv, v(home)).map_err(|why| SetupError {
                field: "home",
                message: format!("{home:?} is outside the static workspace: {why:?}"),
            })?;
        let grid = plan_grid(
            &robot,
            &geometry,
            conv,
            v(params.grid_lb),
            v(params.grid_ub),
            params.grid_n,
        )
        .map_err(|e| SetupError {
            field: "grid_lb",
            message: e.to_string(),
        })?;
        let mut setpoints = vec![home_pose.tensions.clone()];
        setpoints.extend(
            order(&grid, &home_pose.tensions)
                .into_iter()
                .map(|i| grid[i].tensions.clone()),
        );
        let (cable_names, swivel_names) = joint_names(&robot);
        Ok(Self {
            template: Pipeline {
                set: params.sensors,
                conv,
                weights: Default::default(),
                equilibrium: params.equilibrium,
                kinematic_samples: params.kinematic_samples,
                estimate_yaw_drift: params.estimate_yaw_drift,
                estimate_creep: params.estimate_creep,
                estimate_stretch: params.estimate_stretch,
                estimate_drum_scale: params.estimate_drum_scale,
                estimate_ahrs_bias: params.estimate_ahrs_bias,
                estimate_latency: params.estimate_latency,
                agreement: true,
                on_disagreement: params.on_disagreement,
                weighting: params.weighting,
            },
            robot,
            equilibrium: params.equilibrium,
            frame_id: params.frame_id.clone(),
            assembler: Assembler::new(cable_names.clone(), swivel_names),
            cable_names,
            setpoints,
            transition: params.transition,
            dwell: params.dwell,
            latest_tensions: None,
            window: (None, None),
            acquisition: None,
            finishing: None,
            reported_rejections: 0,
            estimates: Vec::new(),
            out: CalibrationOutputs::default(),
        })
    }

    /// The node's topics (relative: remap them).
    pub fn ports(&self) -> Ports {
        use taut_core::node::ports::types::*;
        Ports::default()
            .input("cable_joints", JOINT_STATE, Qos::Lossless)
            .input("swivel_joints", JOINT_STATE, Qos::Lossless)
            .input("ahrs", IMU, Qos::Lossless)
            // Set-points seen on the topic (this node's own, or a bag's
            // played back): the acquisition's window.
            .input("tension_command", JOINT_STATE, Qos::Lossless)
            .output("tension_command", JOINT_STATE, Qos::Command)
            .output("initial_pose", POSE_WITH_COVARIANCE, Qos::Command)
            .output("calibration_result", CALIBRATION_RESULT, Qos::Command)
            .output("/diagnostics", DIAGNOSTICS, Qos::Command)
    }

    /// What the last step gave.
    /// Its status, the heartbeat on /diagnostics: acquiring, estimating
    /// or idle, with the samples assembled and the estimates made.
    pub fn status(&self) -> Diagnostic {
        let doing = if self.acquisition.is_some() {
            "acquiring"
        } else if self.finishing.is_some() {
            "estimating"
        } else {
            "idle"
        };
        Diagnostic::new(Level::Ok, doing)
            .with("samples", self.assembler.len())
            .with("estimates", self.estimates.len())
            .of("estimate")
    }

    pub fn outputs(&self) -> &CalibrationOutputs {
        &self.out
    }

    pub fn assembler(&self) -> &Assembler {
        &self.assembler
    }

    /// One period at `now`. The samples' stamps and the acquisition's
    /// schedule are in seconds (the data's edge: bags and JSON count so).
    pub fn step(&mut self, inputs: CalibrationInputs, now: Stamp) -> &CalibrationOutputs {
        self.out = CalibrationOutputs::default();
        self.take_samples(&inputs);
        for goal in inputs.goals {
            let accepted = self.take_goal(goal);
            self.out.accepted.push(accepted);
        }
        self.acquire(now);
        self.finish(now);
        &self.out
    }

    fn take_samples(&mut self, inputs: &CalibrationInputs) {
        let n = self.cable_names.len();
        for m in inputs.cables {
            if m.effort.len() == n && m.effort.iter().all(|v| v.is_finite()) {
                self.latest_tensions = Some(m.effort.clone());
            }
            self.assembler.cables(m);
        }
        inputs
            .swivels
            .iter()
            .for_each(|m| self.assembler.swivels(m));
        inputs.ahrs.iter().for_each(|m| self.assembler.ahrs(m));
        for m in inputs.commands {
            self.seen_setpoint(m.header.stamp.seconds());
        }
        while self.reported_rejections < self.assembler.rejected.len() {
            let r = &self.assembler.rejected[self.reported_rejections];
            self.reported_rejections += 1;
            if self.reported_rejections <= REPORTED_REJECTIONS {
                self.out.diagnostics.push(
                    Diagnostic::new(
                        Level::Warn,
                        format!("dropped a {} message: {}", r.topic, r.why),
                    )
                    .with("stamp", format!("{:.3}", r.stamp)),
                );
            }
        }
    }

    fn seen_setpoint(&mut self, t: f64) {
        let (start, end) = &mut self.window;
        if start.is_none_or(|s| t < s) {
            *start = Some(t);
        }
        if end.is_none_or(|e| t > e) {
            *end = Some(t);
        }
    }

    /// Accepts or rejects a goal: a set of sensors it does not know, or an
    /// acquisition before any tension was heard, is rejected.
    fn take_goal(&mut self, goal: &CalibrateGoal) -> bool {
        let set = if goal.sensors.is_empty() {
            Some(self.template.set)
        } else {
            SensorSet::parse(&goal.sensors)
        };
        match (set, goal.acquire, &self.latest_tensions) {
            (None, _, _) | (Some(_), true, None) => false,
            (Some(set), true, Some(start)) => {
                self.window = (None, None);
                let acquisition = Acquisition::new(
                    start.clone(),
                    self.setpoints.clone(),
                    self.transition,
                    self.dwell,
                )
                .with_detection(self.equilibrium.window, self.equilibrium.ripple);
                self.acquisition = Some((acquisition, set));
                true
            }
            (Some(set), false, _) => {
                self.acquisition = None;
                self.estimate(set, self.window());
                true
            }
        }
    }

    fn window(&self) -> Option<(f64, f64)> {
        self.window.0.zip(self.window.1)
    }

    /// The acquisition's set-point for this period.
    fn acquire(&mut self, now: Stamp) {
        let Some((acq, set)) = &mut self.acquisition else {
            return;
        };
        let set = *set;
        if let Some(measured) = &self.latest_tensions {
            let sp = acq.step(now.secs(), measured);
            let reached = acq.reached.len() as u32;
            self.out.setpoint = Some(JointState {
                header: taut_core::node::codec::header(now, &self.frame_id),
                name: self.cable_names.clone(),
                effort: sp,
                ..Default::default()
            });
            self.seen_setpoint(now.secs());
            self.out.feedback.push(CalibrateFeedback {
                phase: "acquiring".into(),
                samples: self.assembler.len() as u32,
                setpoints_reached: reached,
            });
        }
        if self.acquisition.as_ref().is_some_and(|(a, _)| a.done()) {
            self.finishing = Some(Finishing {
                set,
                window: self.window(),
                give_up: now + CATCH_UP,
            });
            self.acquisition = None;
        }
    }

    /// An acquisition done estimates once its samples have caught up.
    fn finish(&mut self, now: Stamp) {
        let Some(f) = self.finishing else {
            return;
        };
        let caught_up = self
            .assembler
            .newest_complete()
            .zip(f.window)
            .is_some_and(|(newest, (_, end))| newest >= end);
        if caught_up || now > f.give_up {
            self.finishing = None;
            self.estimate(f.set, f.window);
        }
    }

    fn estimate(&mut self, set: SensorSet, window: Option<(f64, f64)>) {
        let samples: Vec<Sample> = self
            .assembler
            .samples()
            .into_iter()
            .filter(|s| window.is_none_or(|(a, b)| s.t >= a && s.t <= b))
            .collect();
        self.out.feedback.push(CalibrateFeedback {
            phase: "estimating".into(),
            samples: samples.len() as u32,
            setpoints_reached: 0,
        });
        let pipeline = Pipeline {
            set,
            ..self.template.clone()
        };
        self.out.estimated = Some(match pipeline.run(&self.robot, &samples) {
            Ok(r) => {
                let (result, pose) = messages(&r, &self.frame_id);
                self.estimates.push(r.to_json());
                let e = &r.estimate;
                let mut message = format!(
                    "{} poses, cost {:.4}, {} weights",
                    r.k(),
                    e.cost,
                    e.weighting.name()
                );
                for w in &e.warnings {
                    message += &format!("; warning: {w}");
                }
                Estimated::Done(Box::new(Estimate {
                    result,
                    pose,
                    message,
                    warnings: e.warnings.clone(),
                }))
            }
            Err(e) => Estimated::Failed(e.to_string()),
        });
    }
}

/// `taut` + the namespace + the node: the root of its diagnostics' names
/// (`taut/calibration`, `taut/irma4u/calibration`).
pub fn diagnostics_prefix(namespace: &str, node: &str) -> String {
    let ns = namespace.trim_matches('/');
    if ns.is_empty() {
        format!("taut/{node}")
    } else {
        format!("taut/{ns}/{node}")
    }
}

/// The calibration as a node ([`taut_core::node::exec`]): its core
/// behind its port table. The goals are the process's (its action server
/// sets [`CalibrationNode::goals`] before each period and answers them
/// from [`CalibrationCore::outputs`] after).
pub struct CalibrationNode {
    pub core: CalibrationCore,
    table: Ports,
    namespace: String,
    /// `taut/<namespace>/calibration`: its diagnostics' names start so.
    prefix: String,
    heartbeat: Heartbeat,
    pub goals: Vec<CalibrateGoal>,
}

impl CalibrationNode {
    /// Port indices, in the order of [`CalibrationCore::ports`].
    const CABLES: usize = 0;
    const SWIVELS: usize = 1;
    const AHRS: usize = 2;
    const COMMANDS_SEEN: usize = 3;
    const COMMAND: usize = 4;
    const POSE: usize = 5;
    const RESULT: usize = 6;
    const DIAGNOSTICS: usize = 7;

    /// `namespace`: where its relative topics live (the node's namespace
    /// over DDS, where remaps may move them further).
    pub fn new(core: CalibrationCore, namespace: &str) -> Self {
        use taut_core::node::ports::Direction::{In, Out};
        let table = core.ports();
        for (topic, d, k) in [
            ("cable_joints", In, Self::CABLES),
            ("swivel_joints", In, Self::SWIVELS),
            ("ahrs", In, Self::AHRS),
            ("tension_command", In, Self::COMMANDS_SEEN),
            ("tension_command", Out, Self::COMMAND),
            ("initial_pose", Out, Self::POSE),
            ("calibration_result", Out, Self::RESULT),
            ("/diagnostics", Out, Self::DIAGNOSTICS),
        ] {
            assert_eq!(table.index(topic, d), Some(k), "{topic}");
        }
        Self {
            table,
            namespace: namespace.to_string(),
            prefix: diagnostics_prefix(namespace, "calibration"),
            heartbeat: Heartbeat::default(),
            core,
            goals: Vec::new(),
        }
    }
}

impl Node for CalibrationNode {
    fn name(&self) -> &str {
        "calibration"
    }

    fn namespace(&self) -> &str {
        &self.namespace
    }

    fn ports(&self) -> &Ports {
        &self.table
    }

    fn period(&self) -> Span {
        Span::from_millis(10)
    }

    fn step(&mut self, now: Stamp, inbox: &mut Inbox, out: &mut Outbox) -> Result<(), StepError> {
        let cables: Vec<JointState> = inbox.take(Self::CABLES).collect();
        let swivels: Vec<JointState> = inbox.take(Self::SWIVELS).collect();
        let ahrs: Vec<Imu> = inbox.take(Self::AHRS).collect();
        let commands: Vec<JointState> = inbox.take(Self::COMMANDS_SEEN).collect();
        let inputs = CalibrationInputs {
            cables: &cables,
            swivels: &swivels,
            ahrs: &ahrs,
            commands: &commands,
            goals: &std::mem::take(&mut self.goals),
        };
        let o = self.core.step(inputs, now);
        if let Some(sp) = &o.setpoint {
            out.publish(Self::COMMAND, sp.clone());
        }
        if let Some(Estimated::Done(e)) = &o.estimated {
            out.publish(Self::POSE, e.pose.clone());
            out.publish(Self::RESULT, e.result.clone());
        }
        let mut d = o.diagnostics.clone();
        d.append(&mut inbox.diagnostics);
        if self.heartbeat.due(now) {
            d.push(self.core.status());
        }
        if !d.is_empty() {
            let msg = taut_core::node::codec::diagnostics(&self.prefix, now, &d);
            out.publish(Self::DIAGNOSTICS, msg);
        }
        Ok(())
    }
}

/// The result message and the pose with covariance (Euler covariance mapped
/// to rotation-vector covariance about the fixed axes: omega = H de).
pub fn messages(r: &PipelineResult, frame: &str) -> (CalibrationResult, PoseWithCovarianceStamped) {
    let e = &r.estimate;
    let header = Header::new(r.t0, frame);
    let result = CalibrationResult {
        header: header.clone(),
        method: r.set.name().into(),
        euler: r.conv.name().into(),
        zeta0: e.zeta0,
        l0: e.l0.clone(),
        sigma0: e.sigma0.clone(),
        chi0: e.chi0,
        samples_used: r.k() as u32,
        residual_rms_tension: e.rms.tension.unwrap_or(f64::NAN),
        residual_rms_length: e.rms.length,
        residual_rms_swivel: e.rms.swivel,
        residual_rms_euler: e.rms.euler,
        cost: e.cost,
        solve_time: r.solve_time_s,
    };
    let z = e.zeta0;
    let pose = Pose::from_zeta(&z, r.conv);
    let q = pose.quaternion();
    let mut j = Matrix6::identity();
    j.fixed_view_mut::<3, 3>(3, 3)
        .copy_from(&euler_rate_matrix(&Vector3::new(z[3], z[4], z[5]), r.conv));
    let cov = Matrix6::from_fn(|a, b| e.covariance[a][b]);
    let rot = j * cov * j.transpose();
    let mut covariance = [0.0; 36];
    for a in 0..6 {
        for b in 0..6 {
            covariance[6 * a + b] = rot[(a, b)];
        }
    }
    let msg = PoseWithCovarianceStamped {
        header,
        pose: taut_msgs::PoseWithCovariance {
            pose: taut_msgs::Pose {
                position: taut_msgs::Point {
                    x: z[0],
                    y: z[1],
                    z: z[2],
                },
                orientation: taut_msgs::Quaternion {
                    x: q.i,
                    y: q.j,
                    z: q.k,
                    w: q.w,
                },
            },
            covariance,
        },
    };
    (result, msg)
}

#[cfg(test)]
mod tests {
    use super::*;
    use taut_core::node::exec::{Executor, InProcess, Schedule, SimNode};
    use taut_core::node::sim::{SimCore, SimNodeParams};
    use taut_core::params::{ParamValue, Parameters};

    fn repo(path: &str) -> String {
        format!("{}/../../{path}", env!("CARGO_MANIFEST_DIR"))
    }

    fn params(given: &[(&str, ParamValue)], fqn: &str) -> Parameters {
        let given: Vec<(String, ParamValue)> = given
            .iter()
            .map(|(k, v)| (k.to_string(), v.clone()))
            .collect();
        Parameters::load(&[], &given, fqn).unwrap()
    }

    /// The node drives the simulated IRMA 4U through 3 set-points (as the
    /// DDS test does), in process with the simulator's node: goals
    /// answered, set-points published, the estimate within 15 mm of the
    /// truth.
    #[test]
    fn the_core_acquires_on_the_simulator_and_estimates_the_initial_pose() {
        let robot_path = repo("params/robots/uacdpr_irma4u.yaml");
        let robot = taut_core::model::parse_robot(
            &std::fs::read_to_string(&robot_path).unwrap(),
            &robot_path,
        )
        .unwrap();
        let p = InitialPoseParams::from_params(&params(
            &[
                ("grid_n", ParamValue::IntegerArray(vec![2, 1, 1])),
                ("transition", ParamValue::Double(2.0)),
                ("dwell", ParamValue::Double(2.0)),
            ],
            "/calibration",
        ))
        .unwrap();
        let core = CalibrationCore::new(&p, robot.clone()).unwrap();
        let scenario_path = repo("params/scenarios/irma4u_hold.yaml");
        let scenario = taut_core::sim::parse_scenario(
            &std::fs::read_to_string(&scenario_path).unwrap(),
            &scenario_path,
        )
        .unwrap();
        let sim_params = SimNodeParams::from_params(&params(
            &[("scenario", ParamValue::String(scenario_path.clone()))],
            "/sim",
        ))
        .unwrap();
        // The simulator's and the calibration's nodes, wired by topic as
        // over DDS (the calibration's relative names in /winches).
        let mut sim = SimNode::new(SimCore::new(sim_params, &scenario, &robot).unwrap(), &robot);
        let mut cal = CalibrationNode::new(core, "/winches");
        let mut exec = Executor::new(InProcess::local());
        let mut schedule = Schedule::new(sim.period());
        let (Ok(s), Ok(c)) = (exec.add(&mut sim), exec.add(&mut cal));
        schedule.add(sim.period());
        schedule.add(cal.period());
        let goal = |acquire, sensors: &str| CalibrateGoal {
            acquire,
            sensors: sensors.into(),
        };
        // Before any tension is heard an acquisition is refused; an unknown
        // sensor set always.
        cal.goals = vec![goal(true, ""), goal(false, "bogus")];
        exec.step(c, &mut cal, Stamp::ZERO).unwrap();
        assert_eq!(cal.core.outputs().accepted, [false, false]);
        let (mut setpoints, mut estimated, mut truth) = (0, None, Vec::new());
        for tick in 1..(40.0 / schedule.dt.secs()) as u64 {
            let t = schedule.time(tick);
            exec.step(s, &mut sim, t).unwrap();
            if let Some(tr) = &sim.core().outputs().truth {
                truth.push((t.secs(), tr.ee.position));
            }
            if !schedule.due(c, tick) {
                continue;
            }
            let first = setpoints == 0 && cal.core.outputs().accepted.is_empty();
            if first {
                cal.goals = vec![goal(true, "")];
            }
            exec.step(c, &mut cal, t).unwrap();
            let out = cal.core.outputs();
            if first {
                assert_eq!(out.accepted, [true]);
            }
            setpoints += usize::from(out.setpoint.is_some());
            if let Some(e) = &out.estimated {
                estimated = Some(e.clone());
                break;
            }
        }
        assert!(setpoints > 500, "{setpoints} set-points");
        let Some(Estimated::Done(done)) = estimated else {
            panic!("no estimate: {estimated:?}");
        };
        let result = &done.result;
        assert_eq!(result.method, "tlse");
        assert!(result.samples_used >= 3, "{result:?}");
        let t0 = result.header.stamp.seconds();
        let (_, p) = truth
            .iter()
            .min_by(|a, b| (a.0 - t0).abs().total_cmp(&(b.0 - t0).abs()))
            .unwrap();
        let z = result.zeta0;
        let err = ((z[0] - p[0]).powi(2) + (z[1] - p[1]).powi(2) + (z[2] - p[2]).powi(2)).sqrt();
        eprintln!(
            "{setpoints} set-points, t0 {t0:.2} s, k {}, {:.2} mm",
            result.samples_used,
            err * 1e3
        );
        assert!(err < 0.015, "{:.1} mm from the truth", err * 1e3);
        assert_eq!(cal.core.estimates.len(), 1);
    }
}
