//! The nodes' cores: each node of the fleet as a plain struct stepped as
//! `step(inputs, now) -> outputs`, with typed inputs and outputs and no I/O
//! (the shape of copper-rs' tasks and mcap's sans-io reader). The DDS nodes
//! (nodes/master, base, sim) only turn messages into these inputs and these
//! outputs into messages; the in-process fleet ([`fleet`]) wires the same
//! cores through the link model, so its figures are the shipped nodes'.
//!
//! - [`master`]: trajectory and moves, IK + TDA, base-pose prediction,
//!   lost-base handling, one command per base;
//! - [`base`]: command intake and checks, EKF, cable loop with HTLCA, hold
//!   and lost-master states, winch set-points, the drive, diagnostics;
//! - [`sim`]: the simulator as the hardware's stand-in (command intake,
//!   sensor streams, ground truth);
//! - [`fleet`]: all of them in one process, with [`crate::metrics`];
//! - [`ports`]: each node's port table (topic, type, QoS);
//! - [`frames`]: the TF tree they publish;
//! - [`scene`]: the robot as a picture (markers, the report).
//!
//! Each core has one typed parameter struct, read from the node's ROS 2
//! parameters with located errors ([`crate::params::Reader`]); `now` is the
//! node's clock (a [`Stamp`]: wall or simulated), the only time a core
//! knows.

pub mod base;
pub mod codec;
pub mod exec;
pub mod fleet;
pub mod follow_path;
pub mod frames;
pub mod lifecycle;
pub mod master;
pub mod ports;
pub mod scene;
pub mod sim;
pub mod task_run;

use serde::Serialize;

use crate::control::path::Drive;
use crate::error::ParamsError;
use crate::params::Reader;
use crate::time::{Span, Stamp};

/// `drive.*`: the follower's limits and rate, read alike by the base that
/// drives and the master that predicts it.
fn drive_params(r: &Reader) -> Result<Drive, ParamsError> {
    Ok(Drive {
        max_speed: r.positive("drive.max_speed", 0.1)?,
        max_turn_rate: r.positive("drive.max_turn_rate", 1.0)?,
        max_accel: r.positive("drive.max_accel", 0.5)?,
        rate: r.f64_in("drive.rate", 50.0, 1.0, 1000.0)?,
    })
}

/// Severity of a diagnostic (diagnostic_msgs/DiagnosticStatus levels).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
pub enum Level {
    Ok,
    Warn,
    Error,
}

/// A diagnostic a core reports; the adapter publishes it on /diagnostics
/// as status `taut/<node>/<component>` (`codec::diagnostics`).
#[derive(Debug, Clone, PartialEq)]
pub struct Diagnostic {
    pub level: Level,
    pub message: String,
    pub values: Vec<(String, String)>,
    /// What it is about, the last part of its status name: a heartbeat's
    /// component (`supervisor`, `winches/cable_3`, `tda`) or `events`.
    pub component: String,
}

impl Diagnostic {
    pub fn new(level: Level, message: impl Into<String>) -> Self {
        Self {
            level,
            message: message.into(),
            values: Vec::new(),
            component: "events".into(),
        }
    }

    /// The same, about `component`.
    pub fn of(mut self, component: impl Into<String>) -> Self {
        self.component = component.into();
        self
    }

    pub fn with(mut self, key: &str, value: impl ToString) -> Self {
        self.values.push((key.to_string(), value.to_string()));
        self
    }
}

/// Every node's status goes out once a second, whatever happens (the
/// diagnostic aggregator marks a name stale without it).
pub const HEARTBEAT: Span = Span::from_millis(1000);

/// When the next heartbeat is due, on the node's own clock: every
/// [`HEARTBEAT`] from the first step, without drift.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Heartbeat {
    next: Option<Stamp>,
}

impl Heartbeat {
    pub fn due(&mut self, now: Stamp) -> bool {
        match self.next {
            Some(next) if now < next => false,
            Some(next) => {
                // Late by more than a beat (a stalled host): start again.
                let after = next + HEARTBEAT;
                self.next = Some(if after <= now { now + HEARTBEAT } else { after });
                true
            }
            None => {
                self.next = Some(now + HEARTBEAT);
                true
            }
        }
    }
}

/// A pose as messages carry it: position and unit quaternion (x, y, z, w).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PoseQ {
    pub position: [f64; 3],
    pub orientation: [f64; 4],
}

impl PoseQ {
    /// The pose of `zeta` = [x, y, z, roll, pitch, yaw] (R = Rx Ry Rz).
    pub fn from_zeta(zeta: &[f64; 6]) -> Self {
        let pose = crate::model::Pose::from_zeta(zeta, crate::model::EulerConvention::Xyz);
        let q = pose.quaternion();
        Self {
            position: [pose.position.x, pose.position.y, pose.position.z],
            orientation: [q.i, q.j, q.k, q.w],
        }
    }

    /// [x, y, z, roll, pitch, yaw] (R = Rx Ry Rz); None if not finite or the
    /// quaternion is zero.
    pub fn zeta(&self) -> Option<[f64; 6]> {
        let [x, y, z] = self.position;
        let [qx, qy, qz, qw] = self.orientation;
        let all = [x, y, z, qx, qy, qz, qw];
        if !all.iter().all(|v| v.is_finite()) || qx * qx + qy * qy + qz * qz + qw * qw < 1e-12 {
            return None;
        }
        let q = nalgebra::UnitQuaternion::new_normalize(nalgebra::Quaternion::new(qw, qx, qy, qz));
        let e = crate::model::Pose::from_quaternion(nalgebra::Vector3::new(x, y, z), &q)
            .euler(crate::model::EulerConvention::Xyz);
        Some([x, y, z, e.x, e.y, e.z])
    }
}

/// Yaw of a quaternion (x, y, z, w) about z.
pub fn yaw_of(q: [f64; 4]) -> f64 {
    let [x, y, z, w] = q;
    (2.0 * (w * z + x * y)).atan2(1.0 - 2.0 * (y * y + z * z))
}

/// The quaternion (x, y, z, w) of a rotation by `yaw` about z.
pub fn yaw_quaternion(yaw: f64) -> [f64; 4] {
    [0.0, 0.0, (0.5 * yaw).sin(), (0.5 * yaw).cos()]
}

/// Counts events and lets a diagnostic through at most once a second: a
/// broken sensor must not flood /diagnostics from a 500 Hz loop.
#[derive(Debug, Clone, Copy, Default)]
pub struct Throttle {
    last: Option<Stamp>,
    pub count: u64,
}

impl Throttle {
    /// Counts one event at `now`; true when it should be reported.
    pub fn hit(&mut self, now: Stamp) -> bool {
        self.count += 1;
        if self.last.is_none_or(|t| now - t >= Span::from_secs(1.0)) {
            self.last = Some(now);
            true
        } else {
            false
        }
    }
}

/// Shared by the cores' tests: the MCDPR and parameters given as `-p`.
#[cfg(test)]
pub(crate) mod fixtures {
    use crate::model::Robot;
    use crate::params::{ParamValue, Parameters};

    pub fn mcdpr() -> Robot {
        let path = concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/../../params/robots/mcdpr_4base_8cable.yaml"
        );
        crate::model::parse_robot(&std::fs::read_to_string(path).unwrap(), path).unwrap()
    }

    /// Parameters of node `fqn` as if given with `-p name:=value`.
    pub fn given(given: &[(&str, ParamValue)], fqn: &str) -> Parameters {
        let overrides: Vec<(String, ParamValue)> = given
            .iter()
            .map(|(k, v)| (k.to_string(), v.clone()))
            .collect();
        Parameters::load(&[], &overrides, fqn).unwrap()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn poses_go_through_quaternions_and_back() {
        let zeta = [0.1, -0.2, 0.5, 0.05, -0.03, 0.4];
        let back = PoseQ::from_zeta(&zeta).zeta().unwrap();
        for k in 0..6 {
            assert!((back[k] - zeta[k]).abs() < 1e-12, "{back:?}");
        }
        let zero = PoseQ {
            position: [0.0; 3],
            orientation: [0.0; 4],
        };
        assert_eq!(zero.zeta(), None);
        assert!((yaw_of(yaw_quaternion(2.5)) - 2.5).abs() < 1e-12);
    }

    #[test]
    fn a_throttle_reports_once_a_second_and_counts_all() {
        let mut t = Throttle::default();
        let reported: Vec<bool> = [0.0, 0.5, 0.99, 1.0, 1.5, 2.1]
            .iter()
            .map(|&now| t.hit(Stamp::from_secs(now)))
            .collect();
        assert_eq!(reported, [true, false, false, true, false, true]);
        assert_eq!(t.count, 6);
    }
}
