//! The fleet's TF tree (REP-105's shape), one connected tree:
//!
//! ```text
//! world ─┬─ base_<i>_odom ── base_<i> ── base_<i>_pulley_<c>   (each base)
//!        ├─ ee        (the master's pose of the EE)
//!        └─ ee_true   (the simulator's ground truth)
//! ```
//!
//! `base_<i>_odom` is where base i was parked when it started (its pose in
//! the robot file, fixed, on /tf_static); `base_<i>` moves in it with the
//! base's EKF; the pulleys are fixed on their base. Every name is a node
//! parameter (`frames.*`). Pure: the adapters publish what this returns.

use crate::error::ParamsError;
use crate::model::{PlanarPose, Pulley, Robot};
use crate::params::Reader;

use super::{PoseQ, yaw_quaternion};

/// A transform parent -> child (the child's pose in the parent).
#[derive(Debug, Clone, PartialEq)]
pub struct Frame {
    pub parent: String,
    pub child: String,
    pub pose: PoseQ,
}

/// Reads frame name parameter `name`: non-empty, no leading `/` and no
/// whitespace (tf2 refuses both).
pub fn frame_name(r: &Reader, name: &str, default: &str) -> Result<String, ParamsError> {
    let v = r.string(name, default)?;
    if v.is_empty() || v.starts_with('/') || v.chars().any(char::is_whitespace) {
        return Err(r.error(
            name,
            format!("`{v}` is not a tf2 frame id (non-empty, no leading '/', no spaces)"),
        ));
    }
    Ok(v)
}

/// The frame names of a base.
#[derive(Debug, Clone, PartialEq)]
pub struct BaseFrames {
    pub world: String,
    /// Where the base started (`base_<i>_odom`).
    pub odom: String,
    /// The base itself (`base_<i>`); its pulleys are `<base>_pulley_<c>`.
    pub base: String,
}

impl BaseFrames {
    pub fn read(r: &Reader, base_id: u32) -> Result<Self, ParamsError> {
        Ok(Self {
            world: frame_name(r, "frames.world", "world")?,
            odom: frame_name(r, "frames.odom", &format!("base_{base_id}_odom"))?,
            base: frame_name(r, "frames.base", &format!("base_{base_id}"))?,
        })
    }

    pub fn pulley(&self, cable_id: u32) -> String {
        format!("{}_pulley_{cable_id}", self.base)
    }
}

/// A planar pose as a 3D one (z = 0, yaw about z).
pub fn planar(p: &PlanarPose) -> PoseQ {
    PoseQ {
        position: [p.x, p.y, 0.0],
        orientation: yaw_quaternion(p.yaw),
    }
}

/// `pose` seen from `origin` (both in the same frame): origin⁻¹ ∘ pose.
pub fn relative(origin: &PlanarPose, pose: &PlanarPose) -> PlanarPose {
    let (s, c) = origin.yaw.sin_cos();
    let (dx, dy) = (pose.x - origin.x, pose.y - origin.y);
    let yaw = pose.yaw - origin.yaw;
    PlanarPose::new(
        c * dx + s * dy,
        -s * dx + c * dy,
        yaw.sin().atan2(yaw.cos()),
    )
}

/// A pulley's frame on its base: origin at D, axes i, j, k (the robot
/// file's, HTLCA paper Fig. 3 / UACDPR paper Fig. 2).
pub fn pulley(p: &Pulley) -> PoseQ {
    let m = nalgebra::Matrix3::from_columns(&[p.i, p.j, p.k]);
    let q = nalgebra::UnitQuaternion::from_matrix(&m);
    PoseQ {
        position: [p.d.x, p.d.y, p.d.z],
        orientation: [q.i, q.j, q.k, q.w],
    }
}

/// Base `base_id`'s fixed frames (/tf_static): world -> odom at its parked
/// pose, and base -> each of its pulleys. None if the robot has no such base.
pub fn base_static(robot: &Robot, base_id: u32, frames: &BaseFrames) -> Option<Vec<Frame>> {
    let b = robot.bases.iter().position(|x| x.id == base_id)?;
    let mut out = vec![Frame {
        parent: frames.world.clone(),
        child: frames.odom.clone(),
        pose: planar(&robot.bases[b].pose),
    }];
    out.extend(
        robot
            .cables
            .iter()
            .filter(|c| c.base == Some(b))
            .map(|c| Frame {
                parent: frames.base.clone(),
                child: frames.pulley(c.id),
                pose: pulley(&c.pulley),
            }),
    );
    Some(out)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::node::fixtures::mcdpr;

    fn rotate(q: [f64; 4], v: [f64; 3]) -> [f64; 3] {
        let q = nalgebra::UnitQuaternion::new_normalize(nalgebra::Quaternion::new(
            q[3], q[0], q[1], q[2],
        ));
        let r = q * nalgebra::Vector3::from(v);
        [r.x, r.y, r.z]
    }

    #[test]
    fn relative_undoes_the_origin() {
        let origin = PlanarPose::new(0.8, -0.8, 2.356);
        let pose = PlanarPose::new(0.7, -0.75, 2.5);
        let r = relative(&origin, &pose);
        // origin ∘ r = pose
        let (s, c) = origin.yaw.sin_cos();
        assert!((origin.x + c * r.x - s * r.y - pose.x).abs() < 1e-12);
        assert!((origin.y + s * r.x + c * r.y - pose.y).abs() < 1e-12);
        assert!((origin.yaw + r.yaw - pose.yaw).abs() < 1e-12);
        let zero = relative(&origin, &origin);
        assert!(zero.x.abs() + zero.y.abs() + zero.yaw.abs() < 1e-15);
    }

    #[test]
    fn a_pulley_frame_has_the_robot_files_axes() {
        let robot = mcdpr();
        for c in &robot.cables {
            let f = pulley(&c.pulley);
            for (axis, want) in [
                ([1.0, 0.0, 0.0], c.pulley.i),
                ([0.0, 1.0, 0.0], c.pulley.j),
                ([0.0, 0.0, 1.0], c.pulley.k),
            ] {
                let got = rotate(f.orientation, axis);
                for a in 0..3 {
                    assert!((got[a] - want[a]).abs() < 1e-12, "cable {}", c.id);
                }
            }
        }
    }

    #[test]
    fn each_base_hangs_from_world_with_its_pulleys() {
        let robot = mcdpr();
        let params = crate::params::Parameters::default();
        let frames = BaseFrames::read(&Reader::new(&params), 3).unwrap();
        let fixed = base_static(&robot, 3, &frames).unwrap();
        assert_eq!(fixed.len(), 3);
        assert_eq!(
            (fixed[0].parent.as_str(), fixed[0].child.as_str()),
            ("world", "base_3_odom")
        );
        assert_eq!(fixed[0].pose, planar(&robot.bases[2].pose));
        let children: Vec<_> = fixed[1..]
            .iter()
            .map(|f| (f.parent.as_str(), f.child.as_str()))
            .collect();
        assert_eq!(
            children,
            [("base_3", "base_3_pulley_5"), ("base_3", "base_3_pulley_6")]
        );
        assert!(base_static(&robot, 9, &frames).is_none());
    }

    #[test]
    fn a_frame_name_tf2_would_refuse_is_an_error_naming_its_parameter() {
        use crate::params::ParamValue;
        for bad in ["", "/world", "my world"] {
            let params = crate::node::fixtures::given(
                &[("frames.world", ParamValue::String(bad.into()))],
                "/base",
            );
            let e = BaseFrames::read(&Reader::new(&params), 1).unwrap_err();
            assert!(e.to_string().contains("frames.world"), "{e}");
        }
    }
}
