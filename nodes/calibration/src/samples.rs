//! Samples from sensor messages: the cable joints (position = length
//! increment [m], effort = tension [N]), the swivel joints (position =
//! angle increment [rad]) and the AHRS (orientation; roll and pitch
//! absolute, yaw relative to start-up) with the same header stamp make one
//! sample. Messages with NaN, the wrong joint names or sizes are rejected
//! with a diagnostic, never used.

use std::collections::BTreeMap;

use nalgebra::{Quaternion, UnitQuaternion};
use taut_core::calibration::Sample;
use taut_core::model::{EulerConvention, matrix_to_euler};
use taut_msgs::{Imu, JointState};

#[derive(Debug, Clone, PartialEq)]
pub struct Rejected {
    pub topic: &'static str,
    pub stamp: f64,
    pub why: String,
}

#[derive(Default, Clone)]
struct Partial {
    cables: Option<(Vec<f64>, Vec<f64>)>,
    swivels: Option<Vec<f64>>,
    rpy: Option<[f64; 3]>,
}

/// Collects messages by stamp (ns) into complete samples.
pub struct Assembler {
    cable_names: Vec<String>,
    swivel_names: Vec<String>,
    partial: BTreeMap<i64, Partial>,
    pub rejected: Vec<Rejected>,
}

fn stamp_ns(h: &taut_msgs::Header) -> i64 {
    i64::from(h.stamp.sec) * 1_000_000_000 + i64::from(h.stamp.nanosec)
}

impl Assembler {
    /// `cable_names` / `swivel_names`: the joint names expected, in the
    /// robot's cable order.
    pub fn new(cable_names: Vec<String>, swivel_names: Vec<String>) -> Self {
        Self {
            cable_names,
            swivel_names,
            partial: BTreeMap::new(),
            rejected: Vec::new(),
        }
    }

    fn reject(&mut self, topic: &'static str, stamp: i64, why: String) {
        self.rejected.push(Rejected {
            topic,
            stamp: stamp as f64 * 1e-9,
            why,
        });
    }

    /// Values of `msg.field` in the order of `names`, or why not.
    fn ordered(
        names: &[String],
        msg: &JointState,
        field: &[f64],
        what: &str,
    ) -> Result<Vec<f64>, String> {
        if field.len() != msg.name.len() {
            return Err(format!(
                "{} {what} values for {} joint names",
                field.len(),
                msg.name.len()
            ));
        }
        names
            .iter()
            .map(|n| {
                let at =
                    msg.name.iter().position(|m| m == n).ok_or_else(|| {
                        format!("joint `{n}` missing (message names {:?})", msg.name)
                    })?;
                let v = field[at];
                if v.is_finite() {
                    Ok(v)
                } else {
                    Err(format!("joint `{n}`: {what} is {v}"))
                }
            })
            .collect()
    }

    pub fn cables(&mut self, msg: &JointState) {
        let t = stamp_ns(&msg.header);
        let names = self.cable_names.clone();
        let both = Self::ordered(&names, msg, &msg.position, "position")
            .and_then(|p| Self::ordered(&names, msg, &msg.effort, "effort").map(|e| (p, e)));
        match both {
            Ok(pe) => self.partial.entry(t).or_default().cables = Some(pe),
            Err(why) => self.reject("cables", t, why),
        }
    }

    pub fn swivels(&mut self, msg: &JointState) {
        let t = stamp_ns(&msg.header);
        let names = self.swivel_names.clone();
        match Self::ordered(&names, msg, &msg.position, "position") {
            Ok(p) => self.partial.entry(t).or_default().swivels = Some(p),
            Err(why) => self.reject("swivels", t, why),
        }
    }

    pub fn ahrs(&mut self, msg: &Imu) {
        let t = stamp_ns(&msg.header);
        let o = &msg.orientation;
        let q = [o.w, o.x, o.y, o.z];
        let norm = q.iter().map(|v| v * v).sum::<f64>().sqrt();
        if !q.iter().all(|v| v.is_finite()) || (norm - 1.0).abs() > 1e-3 {
            self.reject(
                "ahrs",
                t,
                format!("orientation {q:?} is not a unit quaternion"),
            );
            return;
        }
        let r = UnitQuaternion::from_quaternion(Quaternion::new(o.w, o.x, o.y, o.z))
            .to_rotation_matrix();
        // An AHRS reports R = Rz Ry Rx: roll, pitch, yaw are its ZYX angles.
        let e = matrix_to_euler(r.matrix(), EulerConvention::Zyx);
        self.partial.entry(t).or_default().rpy = Some([e.x, e.y, e.z]);
    }

    /// Stamps seen so far (complete or not).
    pub fn len(&self) -> usize {
        self.partial.len()
    }

    pub fn is_empty(&self) -> bool {
        self.partial.is_empty()
    }

    /// The complete samples so far, in time order (incomplete stamps stay).
    /// Stamp [s] of the newest sample that has all three parts.
    pub fn newest_complete(&self) -> Option<f64> {
        self.partial
            .iter()
            .rev()
            .find(|(_, p)| p.cables.is_some() && p.swivels.is_some() && p.rpy.is_some())
            .map(|(t, _)| *t as f64 * 1e-9)
    }

    pub fn samples(&self) -> Vec<Sample> {
        self.partial
            .iter()
            .filter_map(|(t, p)| {
                let (lengths, tensions) = p.cables.clone()?;
                let swivels = p.swivels.clone()?;
                let [roll, pitch, yaw] = p.rpy?;
                Some(Sample {
                    t: *t as f64 * 1e-9,
                    lengths,
                    swivels,
                    roll,
                    pitch,
                    yaw,
                    tensions,
                    equilibrium: false,
                    length_rates: Vec::new(),
                    swivel_rates: Vec::new(),
                })
            })
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use taut_msgs::{Header, Time};

    fn header(sec: i32) -> Header {
        Header {
            stamp: Time { sec, nanosec: 0 },
            frame_id: String::new(),
        }
    }

    fn js(sec: i32, names: &[&str], pos: &[f64], eff: &[f64]) -> JointState {
        JointState {
            header: header(sec),
            name: names.iter().map(|s| s.to_string()).collect(),
            position: pos.to_vec(),
            velocity: vec![],
            effort: eff.to_vec(),
        }
    }

    fn imu(sec: i32) -> Imu {
        let mut m = Imu {
            header: header(sec),
            ..Imu::default()
        };
        m.orientation.w = 1.0;
        m
    }

    #[test]
    fn messages_with_one_stamp_make_a_sample_in_the_robots_order() {
        let mut a = Assembler::new(
            vec!["c1".into(), "c2".into()],
            vec!["s1".into(), "s2".into()],
        );
        a.cables(&js(1, &["c2", "c1"], &[0.2, 0.1], &[20.0, 10.0]));
        a.swivels(&js(1, &["s1", "s2"], &[0.01, 0.02], &[]));
        assert!(a.samples().is_empty(), "no AHRS yet");
        a.ahrs(&imu(1));
        let s = a.samples();
        assert_eq!(s.len(), 1);
        assert_eq!(s[0].lengths, vec![0.1, 0.2]);
        assert_eq!(s[0].tensions, vec![10.0, 20.0]);
        assert_eq!(s[0].swivels, vec![0.01, 0.02]);
        assert_eq!((s[0].t, s[0].roll, s[0].yaw), (1.0, 0.0, 0.0));
    }

    #[test]
    fn the_newest_complete_sample_ignores_partial_ones() {
        let mut a = Assembler::new(vec!["c1".into()], vec!["s1".into()]);
        assert_eq!(a.newest_complete(), None);
        for sec in [1, 2] {
            a.cables(&js(sec, &["c1"], &[0.1], &[1.0]));
            a.swivels(&js(sec, &["s1"], &[0.0], &[]));
            a.ahrs(&imu(sec));
        }
        // Stamp 3 has its cables only: still in transit, not yet a sample.
        a.cables(&js(3, &["c1"], &[0.1], &[1.0]));
        assert_eq!(a.newest_complete(), Some(2.0));
    }

    #[test]
    fn nan_missing_names_and_bad_quaternions_are_rejected() {
        let mut a = Assembler::new(vec!["c1".into()], vec!["s1".into()]);
        a.cables(&js(1, &["c1"], &[f64::NAN], &[1.0]));
        a.cables(&js(2, &["cX"], &[0.1], &[1.0]));
        a.cables(&js(3, &["c1"], &[0.1], &[]));
        let mut q = imu(4);
        q.orientation.w = 2.0;
        a.ahrs(&q);
        let why: Vec<&str> = a.rejected.iter().map(|r| r.why.as_str()).collect();
        assert_eq!(a.rejected.len(), 4, "{why:?}");
        assert!(
            why[0].contains("NaN")
                && why[1].contains("`c1` missing")
                && why[2].contains("0 effort values")
        );
        assert!(why[3].contains("not a unit quaternion"));
        assert!(a.samples().is_empty());
    }
}

/// Where the sensors publish (defaults: what `params/import/irma4u_csv.yaml`
/// writes).
#[derive(Debug, Clone)]
pub struct Topics {
    pub cables: String,
    pub swivels: String,
    pub ahrs: String,
}

impl Default for Topics {
    fn default() -> Self {
        Self {
            cables: "/irma4u/cable_joints".into(),
            swivels: "/irma4u/swivel_joints".into(),
            ahrs: "/irma4u/ahrs".into(),
        }
    }
}

/// Joint names of a robot's cables and swivels: `cable_<id>`, `swivel_<id>`.
pub fn joint_names(robot: &taut_core::model::Robot) -> (Vec<String>, Vec<String>) {
    (
        robot
            .cables
            .iter()
            .map(|c| format!("cable_{}", c.id))
            .collect(),
        robot
            .cables
            .iter()
            .map(|c| format!("swivel_{}", c.id))
            .collect(),
    )
}

/// Every sample of a bag, and what was rejected (undecodable messages too).
pub fn from_bag(
    bag: &taut_bag::Bag,
    topics: &Topics,
    robot: &taut_core::model::Robot,
) -> Result<(Vec<Sample>, Vec<Rejected>), taut_bag::BagError> {
    let (cables, swivels) = joint_names(robot);
    let mut a = Assembler::new(cables, swivels);
    for m in bag.stream_topics(&[&topics.cables, &topics.swivels, &topics.ahrs])? {
        let m = m?;
        let topic = m.channel.topic.as_str();
        let undecodable = |e: String| Rejected {
            topic: "bag",
            stamp: m.log_time_ns as f64 * 1e-9,
            why: format!("{topic}: {e}"),
        };
        if topic == topics.cables || topic == topics.swivels {
            match taut_bag::cdr::decode::<JointState>(&m.data) {
                Ok(js) if topic == topics.cables => a.cables(&js),
                Ok(js) => a.swivels(&js),
                Err(e) => a.rejected.push(undecodable(e)),
            }
        } else if topic == topics.ahrs {
            match taut_bag::cdr::decode::<Imu>(&m.data) {
                Ok(imu) => a.ahrs(&imu),
                Err(e) => a.rejected.push(undecodable(e)),
            }
        }
    }
    let samples = a.samples();
    Ok((samples, a.rejected))
}
