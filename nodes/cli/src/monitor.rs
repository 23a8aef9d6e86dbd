//! A fleet run's metrics from its messages, as the topics carry them: the
//! TDA targets the master sent (`/base_<i>/cable_command`), the load cells
//! the bases report (`/base_<i>/cable_state` effort) or, where a base
//! regulates its friction-aware estimate, that (`/base_<i>/tension_estimate`),
//! the bases' pose estimates (`/base_<i>/odom`) and the simulator's truth (`/sim/tensions`,
//! `/sim/tipping_margins`, `/sim/ee_pose`, `/sim/base_poses`) against the
//! master's `/ee_reference`. Live (`taut fleet run` subscribes to them) or
//! from a bag (the report); the figures are [`taut_core::metrics`]'s, as
//! `taut scenario run` computes them in-process.

use std::collections::{HashMap, VecDeque};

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
    /// The references (stamp, position) not yet compared with the EE, and
    /// the EE's truth of the last second: each reference is compared with
    /// the EE where it was at its stamp (against the last truth on arrival
    /// the carry counted 4.36 mm where the simulator's own stamped figure
    /// was 2.70 mm).
    references: VecDeque<(f64, [f64; 3])>,
    ee_truth: History<3>,
    /// Per base, the estimates (stamp, x, y) not yet compared with the
    /// truth, and the truth of the last second (stamp, per base x, y): an
    /// estimate is compared with the truth at its stamp, interpolated
    /// between the simulator's steps. Against the latest truth on arrival
    /// a driving base's error took in the two streams' delivery jitter (3.95
    /// mm in a carry whose estimates were within 1.4 mm another time).
    estimates: Vec<VecDeque<(f64, f64, f64)>>,
    truth: History<2>,
}

/// Stamped truth samples, each one value per body (base or EE).
type History<const K: usize> = VecDeque<(f64, Vec<[f64; K]>)>;

/// How long estimates wait for their truth, and truth is kept [s].
const TRUTH_KEPT: f64 = 1.0;
/// Estimates or references kept waiting at most (a second at a base's
/// 500 Hz).
const ESTIMATES_KEPT: usize = 500;

fn stamp(h: &taut_msgs::Header) -> f64 {
    h.stamp.seconds()
}

/// Body `b`'s truth at `t`, between the two samples around it (None: `t`
/// outside them).
fn truth_at<const K: usize>(truth: &History<K>, b: usize, t: f64) -> Option<[f64; K]> {
    let i = truth.partition_point(|(s, _)| *s < t);
    let (t1, p1) = truth.get(i)?;
    let v1 = *p1.get(b)?;
    if *t1 == t {
        return Some(v1);
    }
    let (t0, p0) = truth.get(i.checked_sub(1)?)?;
    let v0 = *p0.get(b)?;
    let w = (t - t0) / (t1 - t0);
    Some(std::array::from_fn(|k| v0[k] + (v1[k] - v0[k]) * w))
}

/// A truth sample joins its history, which keeps the last second.
fn remember<const K: usize>(truth: &mut History<K>, t: f64, values: Vec<[f64; K]>) {
    truth.push_back((t, values));
    while truth.front().is_some_and(|(s, _)| *s < t - TRUTH_KEPT) {
        truth.pop_front();
    }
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
            estimates: vec![VecDeque::new(); robot.bases.len()],
            truth: VecDeque::new(),
            references: VecDeque::new(),
            ee_truth: VecDeque::new(),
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
        self.references
            .push_back((stamp(&m.header), [p.x, p.y, p.z]));
        if self.references.len() > ESTIMATES_KEPT {
            self.references.pop_front();
        }
    }

    pub fn ee_pose(&mut self, m: &PoseStamped) {
        let t = stamp(&m.header);
        let p = m.pose.position;
        remember(&mut self.ee_truth, t, vec![[p.x, p.y, p.z]]);
        while let Some(&(s, r)) = self.references.front() {
            if s > t {
                break;
            }
            self.references.pop_front();
            if let Some(at) = truth_at(&self.ee_truth, 0, s) {
                self.recorder.tracking(s, at, r);
            }
        }
    }

    /// Base `b`'s estimate (its `odom`).
    pub fn odometry(&mut self, b: usize, m: &Odometry) {
        if let Some(e) = self.estimates.get_mut(b) {
            let p = m.pose.pose.position;
            e.push_back((stamp(&m.header), p.x, p.y));
            // No truth coming (no simulator): keep a second's worth.
            if e.len() > ESTIMATES_KEPT {
                e.pop_front();
            }
        }
    }

    pub fn base_poses(&mut self, m: &PoseArray) {
        let t = stamp(&m.header);
        let poses = m.poses.iter().map(|p| [p.position.x, p.position.y]);
        remember(&mut self.truth, t, poses.collect());
        for b in 0..self.estimates.len() {
            while let Some(&(s, x, y)) = self.estimates[b].front() {
                if s > t {
                    break;
                }
                self.estimates[b].pop_front();
                if let Some([tx, ty]) = truth_at(&self.truth, b, s) {
                    self.recorder.localization((tx - x).hypot(ty - y));
                }
            }
            // Estimates from beyond the truth (a clock apart) wait a while.
            let last = t + TRUTH_KEPT;
            while self.estimates[b].back().is_some_and(|e| e.0 > last) {
                self.estimates[b].pop_back();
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

#[cfg(test)]
mod tests {
    use super::*;

    /// A monitor of the 4-base MCDPR, its metrics from the start.
    fn monitor() -> Monitor {
        let robot = taut_ros::convert::load_robot(concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/../../params/robots/mcdpr_4base_8cable.yaml"
        ))
        .unwrap();
        Monitor::new(&robot, 0.0, 0)
    }

    fn pose_array(t: f64, x: f64) -> PoseArray {
        let mut m = PoseArray::default();
        m.header.stamp = taut_msgs::Time::from_seconds(t);
        let mut p = taut_msgs::Pose::default();
        p.position.x = x;
        m.poses = vec![p; 4];
        m
    }

    fn odom(t: f64, x: f64) -> Odometry {
        let mut m = Odometry::default();
        m.header.stamp = taut_msgs::Time::from_seconds(t);
        m.pose.pose.position.x = x;
        m
    }

    /// A base driving at 0.1 m/s: its estimate, exact at its stamp, is
    /// compared with the truth interpolated there (0 m), not with the
    /// truth that came last (1 mm on); one 2 mm off counts 2 mm, one
    /// before the truth kept counts nothing.
    #[test]
    fn estimates_are_compared_with_the_truth_at_their_stamps() {
        let mut m = monitor();
        m.base_poses(&pose_array(10.0, 1.0));
        m.odometry(0, &odom(10.005, 1.0005));
        m.odometry(1, &odom(8.0, 0.0));
        m.base_poses(&pose_array(10.01, 1.001));
        assert!(m.metrics().localization_error_max < 1e-12);
        m.odometry(0, &odom(10.015, 1.0035));
        m.base_poses(&pose_array(10.02, 1.002));
        let e = m.metrics().localization_error_max;
        assert!((e - 0.002).abs() < 1e-9, "{e}");
    }

    fn ee(t: f64, x: f64) -> PoseStamped {
        let mut m = PoseStamped::default();
        m.header.stamp = taut_msgs::Time::from_seconds(t);
        m.pose.position.x = x;
        m
    }

    /// The EE at 0.1 m/s against the master's references: each one is
    /// compared with the EE where it was at its stamp (0 m, then 2 mm), not
    /// with the EE that came last.
    #[test]
    fn references_are_compared_with_the_ee_at_their_stamps() {
        let mut m = monitor();
        let mut start = CableCommand::default();
        start.header.stamp = taut_msgs::Time::from_seconds(9.0);
        m.cable_command(&start);
        m.ee_pose(&ee(10.0, 1.0));
        m.reference(&ee(10.005, 1.0005));
        m.ee_pose(&ee(10.01, 1.001));
        assert!(m.metrics().ee_tracking_error.max < 1e-12);
        m.reference(&ee(10.015, 1.0035));
        m.ee_pose(&ee(10.02, 1.002));
        let e = m.metrics().ee_tracking_error;
        assert!(
            (e.max - 0.002).abs() < 1e-9 && (e.mean - 0.001).abs() < 1e-9,
            "{e:?}"
        );
    }
}
