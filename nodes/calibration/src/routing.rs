//! Routing calibration of a cable-driven serial manipulator from messages:
//! motor encoders (JointState `motor_<cable id>`, position in counts) and
//! joint encoders (JointState `joint_<k>`, position in rad) with the same
//! header stamp make one measurement; a message with missing names or
//! non-finite values is rejected with the reason.

use std::collections::BTreeMap;

use taut_core::cdsm::{Cdsm, Measurement};
use taut_core::node::exec::{Inbox, Node, Outbox, StepError};
use taut_core::node::ports::{Ports, Qos};
use taut_core::node::{Diagnostic, Heartbeat, Level};
use taut_core::time::Span;
use taut_msgs::JointState;

use crate::samples::Rejected;

type Stamp = (i32, u32);

pub struct RoutingAssembler {
    motor_names: Vec<String>,
    joint_names: Vec<String>,
    motors: BTreeMap<Stamp, Vec<f64>>,
    joints: BTreeMap<Stamp, Vec<f64>>,
    pub rejected: Vec<Rejected>,
}

fn ordered(msg: &JointState, names: &[String]) -> Result<Vec<f64>, String> {
    names
        .iter()
        .map(|n| {
            let at = msg
                .name
                .iter()
                .position(|m| m == n)
                .ok_or_else(|| format!("joint `{n}` missing (message names {:?})", msg.name))?;
            msg.position
                .get(at)
                .copied()
                .filter(|v| v.is_finite())
                .ok_or_else(|| format!("`{n}` has no finite position"))
        })
        .collect()
}

impl RoutingAssembler {
    pub fn new(cdsm: &Cdsm) -> Self {
        Self {
            motor_names: cdsm
                .cable_ids
                .iter()
                .map(|id| format!("motor_{id}"))
                .collect(),
            joint_names: (1..=cdsm.joints()).map(|k| format!("joint_{k}")).collect(),
            motors: BTreeMap::new(),
            joints: BTreeMap::new(),
            rejected: Vec::new(),
        }
    }

    fn take(&mut self, msg: &JointState, motors: bool) {
        let stamp = (msg.header.stamp.sec, msg.header.stamp.nanosec);
        let names = if motors {
            &self.motor_names
        } else {
            &self.joint_names
        };
        match ordered(msg, names) {
            Ok(v) if motors => {
                self.motors.insert(stamp, v);
            }
            Ok(v) => {
                self.joints.insert(stamp, v);
            }
            Err(why) => self.rejected.push(Rejected {
                topic: if motors { "motors" } else { "joints" },
                stamp: msg.header.stamp.seconds(),
                why,
            }),
        }
    }

    pub fn motors(&mut self, msg: &JointState) {
        self.take(msg, true);
    }

    pub fn joints(&mut self, msg: &JointState) {
        self.take(msg, false);
    }

    /// Measurements with both readings, in stamp order.
    pub fn measurements(&self) -> Vec<Measurement> {
        self.motors
            .iter()
            .filter_map(|(t, m)| {
                Some(Measurement {
                    motors: m.clone(),
                    joints: self.joints.get(t)?.clone(),
                    tensions: None,
                })
            })
            .collect()
    }
}

/// Nominal and estimated values in the order of `r.names` (the backlash,
/// when estimated, last: nominal 0).
pub fn values(cdsm: &Cdsm, r: &taut_core::cdsm::RoutingResult) -> (Vec<f64>, Vec<f64>) {
    let (mut nominal, mut estimate) = (cdsm.nominal.to_vec(), r.estimate.to_vec());
    if let Some(b) = &r.backlash {
        nominal.extend(std::iter::repeat_n(0.0, b.len()));
        estimate.extend(b);
    }
    (nominal, estimate)
}

/// The result as JSON: every parameter's nominal value, estimate, standard
/// deviation (null where not seen alone), whether it is identifiable.
pub fn report(
    cdsm: &Cdsm,
    r: &taut_core::cdsm::RoutingResult,
    poses: usize,
    solve_time_s: f64,
) -> serde_json::Value {
    let (nominal, estimate) = values(cdsm, r);
    let parameters: Vec<serde_json::Value> = (0..r.names.len())
        .map(|j| {
            serde_json::json!({
                "name": r.names[j],
                "nominal": nominal[j],
                "estimate": estimate[j],
                "std_dev": if r.std_dev[j].is_finite() { serde_json::json!(r.std_dev[j]) } else { serde_json::Value::Null },
                "identifiable": r.identifiable[j],
                "observability": r.observability[j],
            })
        })
        .collect();
    serde_json::json!({
        "robot": cdsm.name,
        "poses": poses,
        "parameters": parameters,
        "rank": r.rank,
        "condition": r.condition,
        "unidentifiable_directions": r.unidentifiable_directions,
        "motor_rms_counts": {"nominal": r.rms_before, "calibrated": r.rms_after},
        "iterations": r.iterations,
        "solve_time_s": solve_time_s,
    })
}

/// The routing calibration's node ([`taut_core::node::exec`]): the encoder
/// streams in, the rejected messages on /diagnostics (the first
/// [`RoutingNode::REPORTED`]); the process's action server solves on
/// [`RoutingNode::assembler`]'s measurements.
pub struct RoutingNode {
    pub assembler: RoutingAssembler,
    table: Ports,
    namespace: String,
    /// `taut/<namespace>/calibration`: its diagnostics' names start so.
    prefix: String,
    heartbeat: Heartbeat,
    reported: usize,
}

impl RoutingNode {
    const MOTORS: usize = 0;
    const JOINTS: usize = 1;
    const DIAGNOSTICS: usize = 2;
    /// Rejected messages reported one by one; the others only counted.
    pub const REPORTED: usize = 20;

    /// `namespace`: where its relative topics live.
    pub fn new(cdsm: &Cdsm, namespace: &str) -> Self {
        use taut_core::node::ports::types::{DIAGNOSTICS, JOINT_STATE};
        let table = Ports::default()
            .input("motor_positions", JOINT_STATE, Qos::Lossless)
            .input("joint_states", JOINT_STATE, Qos::Lossless)
            .output("/diagnostics", DIAGNOSTICS, Qos::Command);
        Self {
            assembler: RoutingAssembler::new(cdsm),
            table,
            namespace: namespace.to_string(),
            prefix: crate::calibrator::diagnostics_prefix(namespace, "calibration"),
            heartbeat: Heartbeat::default(),
            reported: 0,
        }
    }
}

impl Node for RoutingNode {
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

    fn step(
        &mut self,
        now: taut_core::time::Stamp,
        inbox: &mut Inbox,
        out: &mut Outbox,
    ) -> Result<(), StepError> {
        for m in inbox.take::<JointState>(Self::MOTORS) {
            self.assembler.motors(&m);
        }
        for m in inbox.take::<JointState>(Self::JOINTS) {
            self.assembler.joints(&m);
        }
        let mut d = std::mem::take(&mut inbox.diagnostics);
        let new = &self.assembler.rejected[self.reported..];
        let room = Self::REPORTED.saturating_sub(self.reported);
        d.extend(new.iter().take(room).map(|r| {
            Diagnostic::new(
                Level::Warn,
                format!("dropped a {} message: {}", r.topic, r.why),
            )
            .with("stamp", format!("{:.3}", r.stamp))
        }));
        self.reported = self.assembler.rejected.len();
        if self.heartbeat.due(now) {
            d.push(
                Diagnostic::new(Level::Ok, "collecting encoder readings")
                    .with("rejected", self.assembler.rejected.len())
                    .of("estimate"),
            );
        }
        if !d.is_empty() {
            let msg = taut_core::node::codec::diagnostics(&self.prefix, now, &d);
            out.publish(Self::DIAGNOSTICS, msg);
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use taut_msgs::{Header, Time};

    #[test]
    fn readings_pair_by_stamp_and_bad_ones_are_named() {
        let text = include_str!("../../../params/robots/cdsm_3dof_6cable.yaml");
        let cdsm = taut_core::cdsm::parse_cdsm(text, "cdsm").unwrap();
        let mut a = RoutingAssembler::new(&cdsm);
        let js = |sec: i32, names: Vec<String>, position: Vec<f64>| JointState {
            header: Header {
                stamp: Time { sec, nanosec: 0 },
                frame_id: String::new(),
            },
            name: names,
            position,
            ..Default::default()
        };
        let motors: Vec<String> = (1..=6).map(|c| format!("motor_{c}")).collect();
        let joints: Vec<String> = (1..=3).map(|k| format!("joint_{k}")).collect();
        a.motors(&js(1, motors.clone(), vec![1.0; 6]));
        a.joints(&js(1, joints.clone(), vec![0.1, 0.2, 0.3]));
        a.motors(&js(2, motors.clone(), vec![2.0; 6]));
        a.joints(&js(3, joints.clone(), vec![f64::NAN, 0.2, 0.3]));
        a.joints(&js(4, vec!["joint_1".into()], vec![0.1]));
        let m = a.measurements();
        assert_eq!(m.len(), 1);
        assert_eq!(m[0].joints, vec![0.1, 0.2, 0.3]);
        assert_eq!(a.rejected.len(), 2);
        assert!(
            a.rejected[0]
                .why
                .contains("`joint_1` has no finite position")
        );
        assert!(a.rejected[1].why.contains("`joint_2` missing"));
    }
}
