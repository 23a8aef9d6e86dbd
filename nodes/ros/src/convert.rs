//! Between the cores' plain values and the messages on the wire: poses,
//! diagnostics, commands. Field copies only; the maths is the cores'.

use taut_core::control::cable_loop::Command;
use taut_core::node::{Diagnostic, Level, PoseQ};
use taut_msgs::{
    CableCommand, DiagnosticArray, DiagnosticStatus, Header, KeyValue, Point, Pose, PoseStamped,
    Quaternion, TfMessage, Transform, TransformStamped, Vector3,
};

pub fn pose_q(p: &Pose) -> PoseQ {
    PoseQ {
        position: [p.position.x, p.position.y, p.position.z],
        orientation: [
            p.orientation.x,
            p.orientation.y,
            p.orientation.z,
            p.orientation.w,
        ],
    }
}

pub fn quaternion(q: [f64; 4]) -> Quaternion {
    Quaternion {
        x: q[0],
        y: q[1],
        z: q[2],
        w: q[3],
    }
}

pub fn pose(p: &PoseQ) -> Pose {
    let [x, y, z] = p.position;
    Pose {
        position: Point { x, y, z },
        orientation: quaternion(p.orientation),
    }
}

pub fn pose_stamped(p: &PoseQ, stamp: f64, frame: &str) -> PoseStamped {
    PoseStamped {
        header: Header::new(stamp, frame),
        pose: pose(p),
    }
}

/// One transform parent -> child.
pub fn transform(p: &PoseQ, stamp: f64, parent: &str, child: &str) -> TransformStamped {
    let [x, y, z] = p.position;
    TransformStamped {
        header: Header::new(stamp, parent),
        child_frame_id: child.to_string(),
        transform: Transform {
            translation: Vector3 { x, y, z },
            rotation: quaternion(p.orientation),
        },
    }
}

pub fn tf(transforms: Vec<TransformStamped>) -> TfMessage {
    TfMessage { transforms }
}

fn level(l: Level) -> u8 {
    match l {
        Level::Ok => DiagnosticStatus::OK,
        Level::Warn => DiagnosticStatus::WARN,
        Level::Error => DiagnosticStatus::ERROR,
    }
}

/// The diagnostics of node `name` as one array.
pub fn diagnostics(name: &str, stamp: f64, d: &[Diagnostic]) -> DiagnosticArray {
    DiagnosticArray {
        header: Header::new(stamp, ""),
        status: d
            .iter()
            .map(|d| DiagnosticStatus {
                level: level(d.level),
                name: name.to_string(),
                message: d.message.clone(),
                hardware_id: name.to_string(),
                values: d
                    .values
                    .iter()
                    .map(|(k, v)| KeyValue {
                        key: k.clone(),
                        value: v.clone(),
                    })
                    .collect(),
            })
            .collect(),
    }
}

/// A received cable command as the base core takes it.
pub fn command(m: &CableCommand) -> Command {
    Command {
        stamp: m.header.stamp.seconds(),
        sequence: m.sequence,
        lengths: m.target_lengths.clone(),
        tensions: m.target_tensions.clone(),
        control_time: m.control_time.seconds(),
    }
}

/// A node's JSON summary: `{"node": name, ...fields of summary}`.
pub fn summary(node: &str, summary: &impl serde::Serialize) -> serde_json::Value {
    let mut v = serde_json::to_value(summary).unwrap_or_default();
    if let Some(map) = v.as_object_mut() {
        map.insert("node".into(), serde_json::Value::String(node.into()));
    }
    v
}

/// Reads and parses a robot description file.
pub fn load_robot(path: &str) -> Result<taut_core::model::Robot, crate::RosError> {
    let text = std::fs::read_to_string(path).map_err(|e| crate::RosError::File {
        file: path.to_string(),
        message: e.to_string(),
    })?;
    Ok(taut_core::model::parse_robot(&text, path)?)
}
