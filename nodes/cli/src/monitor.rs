//! A fleet run's metrics from its messages, as the topics carry them: the
//! TDA targets the master sent (`/base_<i>/cable_command`), the load cells
//! the bases report (`/base_<i>/cable_state` effort) or, where a base
//! regulates its friction-aware estimate, that (`/base_<i>/tension_estimate`),
//! the bases' pose estimates (`/base_<i>/odom`) and the simulator's truth (`/sim/tensions`,
//! `/sim/tipping_margins`, `/sim/ee_pose`, `/sim/base_poses`) against the
//! master's `/ee_reference`. Live (`taut fleet run` subscribes to them) or
//! from a bag (the report); the figures are [`taut_core::metrics`]'s, as
//! `taut scenario run` computes them in-process.

use std::collections::HashMap;

use taut_core::metrics::{Metrics, Recorder, Trace};
use taut_core::model::Robot;
use taut_msgs::{CableCommand, JointState, Odometry, PoseArray, PoseStamped};

pub struct Monitor {
    cable: HashMap<String, usize>,
    target: Vec<Option<f64>>,
    latest: Vec<f64>,
    estimated: Vec<f64>,
    /// Bases whose loop regulates a friction-aware estimate (heard on
    /// `tension_estimate`): their load cells are not the metric's tension.
    estimating: Vec<bool>,
    base_of: HashMap<String, usize>,
    hold_time: f64,
    started: bool,
    recorder: Recorder,
    trace: Trace,
    every: usize,
    first_base_states: usize,
    first_base: String,
    reference: Option<[f64; 3]>,
    estimates: Vec<Option<(f64, f64)>>,
}

fn stamp(h: &taut_msgs::Header) -> f64 {
    h.stamp.seconds()
}

impl Monitor {
    /// `hold_time`: the master's hold of the start pose after its first
    /// command (the metrics start after it); `every`: one chart row per
    /// `every` cable states of the first base (0 = no chart).
    pub fn new(robot: &Robot, hold_time: f64, every: usize) -> Self {
        let n = robot.cables.len();
        Self {
            cable: robot
                .cables
                .iter()
                .enumerate()
                .map(|(k, c)| (format!("cable_{}", c.id), k))
                .collect(),
            target: vec![None; n],
            latest: vec![f64::NAN; n],
            estimated: vec![f64::NAN; n],
            estimating: vec![false; robot.bases.len()],
            base_of: robot
                .cables
                .iter()
                .filter_map(|c| c.base.map(|b| (format!("cable_{}", c.id), b)))
                .collect(),
            hold_time,
            started: false,
            recorder: Recorder::new(
                robot.cables.iter().map(|c| c.tension_min).collect(),
                robot.bases.len(),
                f64::INFINITY,
            ),
            trace: Trace::new(n),
            every,
            first_base_states: 0,
            first_base: robot
                .bases
                .first()
                .map_or(String::new(), |b| format!("/base_{}/cable_state", b.id)),
            reference: None,
            estimates: vec![None; robot.bases.len()],
        }
    }

    pub fn cable_command(&mut self, m: &CableCommand) {
        if !self.started {
            self.started = true;
            self.recorder.set_start(stamp(&m.header) + self.hold_time);
        }
        for (name, t) in m.names.iter().zip(&m.target_tensions) {
            if let Some(&k) = self.cable.get(name) {
                self.target[k] = Some(*t);
            }
        }
    }

    pub fn cable_state(&mut self, topic: &str, m: &JointState) {
        let t = stamp(&m.header);
        for (name, tau) in m.name.iter().zip(&m.effort) {
            let Some(&k) = self.cable.get(name) else {
                continue;
            };
            self.latest[k] = *tau;
            let estimating = self.base_of.get(name).is_some_and(|&b| self.estimating[b]);
            if let (Some(target), false) = (self.target[k], estimating) {
                self.recorder.tension(t, target, *tau);
            }
        }
        if topic != self.first_base || self.every == 0 {
            return;
        }
        self.first_base_states += 1;
        let start = self.recorder.start();
        if t >= start
            && self.first_base_states.is_multiple_of(self.every)
            && self.target.iter().all(Option::is_some)
            && self.latest.iter().all(|v| v.is_finite())
        {
            self.trace.time.push(t - start);
            for k in 0..self.latest.len() {
                self.trace.target[k].push(self.target[k].unwrap_or_default());
                self.trace.measured[k].push(self.latest[k]);
                let e = self.estimated[k];
                self.trace.estimated[k].push(if e.is_finite() { e } else { self.latest[k] });
            }
        }
    }

    /// A base's friction-aware estimates (`tension_estimate`): from now on
    /// the metric's tension for its cables.
    pub fn tension_estimate(&mut self, b: usize, m: &JointState) {
        let t = stamp(&m.header);
        if let Some(e) = self.estimating.get_mut(b) {
            *e = true;
        }
        for (name, tau) in m.name.iter().zip(&m.effort) {
            let Some(&k) = self.cable.get(name) else {
                continue;
            };
            self.estimated[k] = *tau;
            if let Some(target) = self.target[k] {
                self.recorder.tension(t, target, *tau);
            }
        }
    }

    pub fn true_tensions(&mut self, m: &JointState) {
        let t = stamp(&m.header);
        let mut tensions = vec![f64::INFINITY; self.latest.len()];
        for (name, tau) in m.name.iter().zip(&m.effort) {
            if let Some(&k) = self.cable.get(name) {
                tensions[k] = *tau;
                if let Some(target) = self.target[k] {
                    self.recorder.true_tension(t, target, *tau);
                }
            }
        }
        self.recorder.true_tensions(t, &tensions);
    }

    pub fn tipping(&mut self, m: &JointState) {
        self.recorder.tipping(stamp(&m.header), &m.position);
    }

    pub fn reference(&mut self, m: &PoseStamped) {
        let p = m.pose.position;
        self.reference = Some([p.x, p.y, p.z]);
    }

    pub fn ee_pose(&mut self, m: &PoseStamped) {
        if let Some(r) = self.reference {
            let p = m.pose.position;
            self.recorder.tracking(stamp(&m.header), [p.x, p.y, p.z], r);
        }
    }

    /// Base `b`'s estimate (its `odom`).
    pub fn odometry(&mut self, b: usize, m: &Odometry) {
        if let Some(e) = self.estimates.get_mut(b) {
            let p = m.pose.pose.position;
            *e = Some((p.x, p.y));
        }
    }

    pub fn base_poses(&mut self, m: &PoseArray) {
        for (truth, estimate) in m.poses.iter().zip(&self.estimates) {
            if let Some((x, y)) = estimate {
                self.recorder
                    .localization((truth.position.x - x).hypot(truth.position.y - y));
            }
        }
    }

    /// A recorded message of `topic` (CDR bytes); other topics are ignored.
    pub fn feed(&mut self, topic: &str, data: &[u8], bases: &[u32]) -> Result<(), String> {
        let d = |e: String| format!("{topic}: {e}");
        let base = |suffix: &str| {
            bases
                .iter()
                .position(|id| topic == format!("/base_{id}/{suffix}"))
        };
        if base("cable_command").is_some() {
            self.cable_command(&taut_bag::cdr::decode(data).map_err(d)?);
        } else if base("cable_state").is_some() {
            self.cable_state(topic, &taut_bag::cdr::decode(data).map_err(d)?);
        } else if let Some(b) = base("odom") {
            self.odometry(b, &taut_bag::cdr::decode(data).map_err(d)?);
        } else if let Some(b) = base("tension_estimate") {
            self.tension_estimate(b, &taut_bag::cdr::decode(data).map_err(d)?);
        } else {
            match topic {
                "/sim/tensions" => self.true_tensions(&taut_bag::cdr::decode(data).map_err(d)?),
                "/sim/tipping_margins" => self.tipping(&taut_bag::cdr::decode(data).map_err(d)?),
                "/sim/ee_pose" => self.ee_pose(&taut_bag::cdr::decode(data).map_err(d)?),
                "/sim/base_poses" => self.base_poses(&taut_bag::cdr::decode(data).map_err(d)?),
                "/ee_reference" => self.reference(&taut_bag::cdr::decode(data).map_err(d)?),
                _ => {}
            }
        }
        Ok(())
    }

    pub fn metrics(&self) -> Metrics {
        self.recorder.finish()
    }

    /// The metrics, the chart trace and every T_TDA - T sample.
    pub fn finish(self) -> (Metrics, Trace, Vec<f64>) {
        let m = self.recorder.finish();
        let errors = self.recorder.errors().to_vec();
        (m, self.trace, errors)
    }
}
