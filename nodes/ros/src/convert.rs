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
        // Zero (unset): not yet.
        drive_from: Some(m.drive_from.seconds()).filter(|&t| t > 0.0),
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

/// The scene as RViz/Foxglove markers in frame `world`: cables as one line
/// list coloured by tension (`scene::tension_colour`), pulleys as spheres,
/// the EE as a box, base footprints, and each cable's tension as a label.
/// Each namespace replaces its markers every time (fixed ids).
pub fn markers(
    scene: &taut_core::node::scene::Scene,
    stamp: f64,
    world: &str,
) -> taut_msgs::MarkerArray {
    use taut_core::node::scene::tension_colour;
    use taut_msgs::{ColorRGBA, Marker, MarkerArray};
    let colour = |c: [f32; 4]| ColorRGBA {
        r: c[0],
        g: c[1],
        b: c[2],
        a: c[3],
    };
    let point = |p: [f64; 3]| Point {
        x: p[0],
        y: p[1],
        z: p[2],
    };
    let marker = |ns: &str, id: i32, ty: i32| Marker {
        header: Header::new(stamp, world),
        ns: ns.to_string(),
        id,
        r#type: ty,
        action: Marker::ADD,
        pose: pose(&PoseQ {
            position: [0.0; 3],
            orientation: [0.0, 0.0, 0.0, 1.0],
        }),
        scale: Vector3 {
            x: 1.0,
            y: 1.0,
            z: 1.0,
        },
        color: colour([1.0, 1.0, 1.0, 1.0]),
        ..Default::default()
    };
    let mut out = Vec::new();
    let mut cables = marker("cables", 0, Marker::LINE_LIST);
    cables.scale.x = 0.004;
    let mut pulleys = marker("pulleys", 0, Marker::SPHERE_LIST);
    pulleys.scale = Vector3 {
        x: 0.03,
        y: 0.03,
        z: 0.03,
    };
    pulleys.color = colour([0.8, 0.8, 0.8, 1.0]);
    for c in &scene.cables {
        let rgba = colour(tension_colour(c.tension, c.t_min, c.t_max));
        cables.points.extend([point(c.pulley), point(c.anchor)]);
        cables.colors.extend([rgba, rgba]);
        pulleys.points.push(point(c.pulley));
        let mut label = marker("tensions", c.id as i32, Marker::TEXT_VIEW_FACING);
        let mid: [f64; 3] = std::array::from_fn(|k| 0.5 * (c.pulley[k] + c.anchor[k]));
        label.pose.position = point(mid);
        label.scale.z = 0.03;
        label.color = rgba;
        label.text = match c.tension {
            Some(t) => format!("cable {}: {t:.2} N", c.id),
            None => format!("cable {}: -", c.id),
        };
        out.push(label);
    }
    out.push(cables);
    out.push(pulleys);
    let mut ee = marker("ee", 0, Marker::CUBE);
    ee.pose = pose(&scene.ee);
    let [x, y, z] = scene.ee_size;
    ee.scale = Vector3 { x, y, z };
    ee.color = colour([0.9, 0.5, 0.1, 0.9]);
    out.push(ee);
    for b in &scene.bases {
        let mut m = marker("bases", b.id as i32, Marker::CUBE);
        m.pose = pose(&taut_core::node::frames::planar(&b.pose));
        m.pose.position.z = 0.025;
        m.scale = Vector3 {
            x: 2.0 * b.footprint[0],
            y: 2.0 * b.footprint[1],
            z: 0.05,
        };
        m.color = colour([0.3, 0.3, 0.35, 0.8]);
        out.push(m);
    }
    MarkerArray { markers: out }
}
