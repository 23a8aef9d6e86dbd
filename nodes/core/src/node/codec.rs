//! The codecs: between the cores' plain values and the messages on the
//! wire (poses, diagnostics, commands, sensor streams), the same for the
//! DDS nodes and the in-process fleet. Field copies only; the maths is the
//! cores'.

use taut_msgs::{
    CableCommand, DiagnosticArray, DiagnosticStatus, Header, Imu, JointState, KeyValue, Odometry,
    Point, Pose, PoseStamped, Quaternion, TfMessage, Transform, TransformStamped, Vector3,
};

use super::base::{ImuIn, WheelOdometry, WinchState};
use super::master::{BaseCommand, OdometryIn};
use super::{Diagnostic, Level, PoseQ};
use crate::control::assumed_pose::Assumed;
use crate::control::cable_loop::Command;
use crate::time::Stamp;

/// A message's time as the cores count it (integer ns, exactly).
pub fn stamp(t: &taut_msgs::Time) -> Stamp {
    Stamp::from_nanos(t.nanos())
}

pub fn time(t: Stamp) -> taut_msgs::Time {
    taut_msgs::Time::from_nanos(t.nanos())
}

pub fn header(t: Stamp, frame: &str) -> Header {
    Header::at_nanos(t.nanos(), frame)
}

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

pub fn pose_stamped(p: &PoseQ, t: Stamp, frame: &str) -> PoseStamped {
    PoseStamped {
        header: header(t, frame),
        pose: pose(p),
    }
}

/// A path of poses (nav_msgs/Path), every pose stamped `t` (a plan, not
/// a recording).
pub fn path(poses: &[[f64; 6]], t: Stamp, frame: &str) -> taut_msgs::NavPath {
    taut_msgs::NavPath {
        header: header(t, frame),
        poses: (poses.iter())
            .map(|z| pose_stamped(&PoseQ::from_zeta(z), t, frame))
            .collect(),
    }
}

/// A base's plan (nav_msgs/Path on `/base_<i>/plan`): its waypoints on the
/// ground, each pose stamped with its time [s from the commands'
/// `drive_from`].
pub fn base_plan(path: &[crate::control::path::Waypoint], frame: &str) -> taut_msgs::NavPath {
    taut_msgs::NavPath {
        header: header(Stamp::ZERO, frame),
        poses: (path.iter())
            .map(|w| {
                let p = PoseQ {
                    position: [w.x, w.y, 0.0],
                    orientation: super::yaw_quaternion(w.yaw),
                };
                pose_stamped(&p, Stamp::from_secs(w.t), frame)
            })
            .collect(),
    }
}

/// The waypoints of a base's plan; the reason it is refused (not finite,
/// times not increasing).
pub fn plan_waypoints(
    m: &taut_msgs::NavPath,
) -> Result<Vec<crate::control::path::Waypoint>, String> {
    let path: Vec<crate::control::path::Waypoint> = (m.poses.iter())
        .map(|p| {
            let q = &p.pose.orientation;
            crate::control::path::Waypoint {
                t: stamp(&p.header.stamp).secs(),
                x: p.pose.position.x,
                y: p.pose.position.y,
                yaw: super::yaw_of([q.x, q.y, q.z, q.w]),
            }
        })
        .collect();
    if !path
        .iter()
        .all(|w| [w.t, w.x, w.y, w.yaw].iter().all(|v| v.is_finite()))
    {
        return Err("a pose is not finite".into());
    }
    if !path.windows(2).all(|w| w[1].t > w[0].t) {
        return Err("its times do not increase".into());
    }
    Ok(path)
}

/// One transform parent -> child.
pub fn transform(p: &PoseQ, t: Stamp, parent: &str, child: &str) -> TransformStamped {
    let [x, y, z] = p.position;
    TransformStamped {
        header: header(t, parent),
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

/// The diagnostics of a node as one array: each named `prefix/component`
/// (`taut/base_1/supervisor`), the hierarchy diagnostic_aggregator groups
/// by (params/diagnostics/analyzers.yaml); hardware_id the node's part of
/// the prefix (`base_1`).
pub fn diagnostics(prefix: &str, t: Stamp, d: &[Diagnostic]) -> DiagnosticArray {
    let hardware = prefix.strip_prefix("taut/").unwrap_or(prefix);
    DiagnosticArray {
        header: header(t, ""),
        status: d
            .iter()
            .map(|d| DiagnosticStatus {
                level: level(d.level),
                name: format!("{prefix}/{}", d.component),
                message: d.message.clone(),
                hardware_id: hardware.to_string(),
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
        stamp: stamp(&m.header.stamp),
        sequence: m.sequence,
        lengths: m.target_lengths.clone(),
        tensions: m.target_tensions.clone(),
        control_time: m.control_time.seconds(),
        // Zero (unset): not yet.
        drive_from: Some(stamp(&m.drive_from)).filter(|&t| t > Stamp::ZERO),
        assumed: assumed_pose(&m.base_pose, &m.length_gradient),
    }
}

/// `base_pose` and `length_gradient`: none when both are empty; a shape
/// other than 3 and 3 per cable comes as a pose that is not finite, which
/// the cable loop refuses.
fn assumed_pose(pose: &[f64], gradient: &[f64]) -> Option<Assumed> {
    if pose.is_empty() && gradient.is_empty() {
        return None;
    }
    let shaped = pose.len() == 3 && gradient.len().is_multiple_of(3);
    Some(Assumed {
        pose: match shaped {
            true => [pose[0], pose[1], pose[2]],
            false => [f64::NAN; 3],
        },
        gradient: (gradient.chunks_exact(3))
            .map(|g| [g[0], g[1], g[2]])
            .collect(),
    })
}

/// The master's command to one base -> taut_msgs/CableCommand.
pub fn cable_command(c: &BaseCommand, world: &str) -> CableCommand {
    CableCommand {
        header: header(c.stamp, world),
        sequence: c.sequence,
        names: c.names.clone(),
        target_lengths: c.lengths.clone(),
        target_tensions: c.tensions.clone(),
        control_time: taut_msgs::Duration::from_seconds(c.control_time),
        drive_from: c.drive_from.map(time).unwrap_or_default(),
        base_pose: c
            .assumed
            .as_ref()
            .map_or_else(Vec::new, |a| a.pose.to_vec()),
        length_gradient: (c.assumed.iter())
            .flat_map(|a| a.gradient.iter().flatten().copied())
            .collect(),
    }
}

/// nav_msgs/Odometry of base `b` -> the master's odometry.
pub fn odometry(b: usize, o: &Odometry) -> OdometryIn {
    let q = &o.pose.pose.orientation;
    OdometryIn {
        base: b,
        stamp: stamp(&o.header.stamp),
        x: o.pose.pose.position.x,
        y: o.pose.pose.position.y,
        orientation: [q.x, q.y, q.z, q.w],
        v: o.twist.twist.linear.x,
        w: o.twist.twist.angular.z,
    }
}

/// sensor_msgs/JointState -> the base's winch state.
pub fn winch_state(m: JointState) -> WinchState {
    WinchState {
        stamp: stamp(&m.header.stamp),
        position: m.position,
        effort: m.effort,
    }
}

/// nav_msgs/Odometry (the drive's) -> the base's wheel odometry.
pub fn wheel_odometry(m: &Odometry) -> WheelOdometry {
    let (p, q) = (&m.pose.pose.position, &m.pose.pose.orientation);
    WheelOdometry {
        stamp: stamp(&m.header.stamp),
        pose: crate::model::PlanarPose::new(p.x, p.y, super::yaw_of([q.x, q.y, q.z, q.w])),
        v: m.twist.twist.linear.x,
        w: m.twist.twist.angular.z,
    }
}

/// sensor_msgs/Imu -> the base's gyro and (REP-145: a covariance of -1
/// says there is none) orientation.
pub fn imu(m: &Imu) -> ImuIn {
    ImuIn {
        stamp: stamp(&m.header.stamp),
        gyro_z: m.angular_velocity.z,
        orientation: (m.orientation_covariance[0] >= 0.0).then_some([
            m.orientation.x,
            m.orientation.y,
            m.orientation.z,
            m.orientation.w,
        ]),
    }
}

/// A JointState of `names` (stamped `t`, no frame).
pub fn joints(t: Stamp, names: &[String], position: &[f64], effort: &[f64]) -> JointState {
    JointState {
        header: header(t, ""),
        name: names.to_vec(),
        position: position.to_vec(),
        velocity: vec![],
        effort: effort.to_vec(),
    }
}

/// The scene as RViz/Foxglove markers in frame `world`: cables as one line
/// list coloured by tension (`scene::tension_colour`), pulleys as spheres,
/// the EE as a box, base footprints, and each cable's tension as a label.
/// Each namespace replaces its markers every time (fixed ids).
pub fn markers(scene: &super::scene::Scene, t: Stamp, world: &str) -> taut_msgs::MarkerArray {
    use super::scene::tension_colour;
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
        header: header(t, world),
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
        m.pose = pose(&super::frames::planar(&b.pose));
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

#[cfg(test)]
mod tests {
    use super::*;

    /// The master's command as the base's codec reads it back: what one
    /// core sends is what the other takes (stamps to the ns).
    #[test]
    fn a_cable_command_goes_through_its_message_and_back() {
        let at = Stamp::from_nanos;
        let assumed = Assumed {
            pose: [0.8, -0.8, 2.4],
            gradient: vec![[0.5, -0.5, 0.1], [0.25, 0.75, -0.2]],
        };
        for (drive_from, assumed) in [
            (None, None),
            (Some(at(1_798_000_000_250_000_001)), Some(assumed)),
        ] {
            let sent = BaseCommand {
                base: 2,
                stamp: at(1_798_000_000_123_456_789),
                sequence: 42,
                names: vec!["cable_5".into(), "cable_6".into()],
                lengths: vec![1.25, 1.5],
                tensions: vec![2.5, 2.75],
                control_time: 0.1,
                drive_from,
                assumed: assumed.clone(),
            };
            let msg = cable_command(&sent, "world");
            assert_eq!(msg.header.frame_id, "world");
            let got = command(&msg);
            assert_eq!(got.stamp, sent.stamp);
            assert_eq!(got.sequence, 42);
            assert_eq!((got.lengths, got.tensions), (sent.lengths, sent.tensions));
            assert!((got.control_time - 0.1).abs() < 1e-9);
            assert_eq!(got.drive_from, drive_from);
            assert_eq!(got.assumed, assumed);
        }
        // A pose of 2 values is taken as one the loop refuses.
        let odd = assumed_pose(&[1.0, 2.0], &[0.0; 3]).unwrap();
        assert!(odd.pose.iter().all(|v| v.is_nan()));
    }

    #[test]
    fn odometry_reads_the_pose_quaternion_and_twist() {
        let mut m = Odometry {
            header: Header::new(12.5, "world"),
            ..Default::default()
        };
        m.pose.pose.position.x = 1.0;
        m.pose.pose.position.y = -0.5;
        m.pose.pose.orientation.z = 0.6;
        m.pose.pose.orientation.w = 0.8;
        m.twist.twist.linear.x = 0.05;
        m.twist.twist.angular.z = -0.1;
        let o = odometry(3, &m);
        assert_eq!(
            (o.base, o.stamp, o.x, o.y),
            (3, Stamp::from_secs(12.5), 1.0, -0.5)
        );
        assert_eq!(o.orientation, [0.0, 0.0, 0.6, 0.8]);
        assert_eq!((o.v, o.w), (0.05, -0.1));
    }

    #[test]
    fn the_imu_codec_takes_an_orientation_only_where_rep_145_says_one_is_there() {
        let mut m = Imu {
            header: Header::new(3.25, "base_1"),
            ..Default::default()
        };
        m.angular_velocity.z = 0.02;
        m.orientation.w = 1.0;
        m.orientation_covariance[0] = -1.0;
        let i = imu(&m);
        assert_eq!(
            (i.stamp, i.gyro_z, i.orientation),
            (Stamp::from_secs(3.25), 0.02, None)
        );
        m.orientation_covariance[0] = 0.01;
        assert_eq!(imu(&m).orientation, Some([0.0, 0.0, 0.0, 1.0]));
    }

    #[test]
    fn the_winch_and_wheel_codecs_keep_stamps_and_values() {
        let s = winch_state(JointState {
            header: Header::new(7.5, ""),
            name: vec!["cable_1".into()],
            position: vec![0.01],
            velocity: vec![],
            effort: vec![2.5],
        });
        assert_eq!(
            (s.stamp, s.position, s.effort),
            (Stamp::from_secs(7.5), vec![0.01], vec![2.5])
        );
        let mut o = Odometry {
            header: Header::new(8.0, "world"),
            ..Default::default()
        };
        o.twist.twist.linear.x = 0.1;
        o.twist.twist.angular.z = 0.2;
        let w = wheel_odometry(&o);
        assert_eq!((w.stamp, w.v, w.w), (Stamp::from_secs(8.0), 0.1, 0.2));
    }
}
