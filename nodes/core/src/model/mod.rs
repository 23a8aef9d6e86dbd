//! Robot description, pulley-aware kinematics and statics
//! [UACDPR Sect. 2, Appendix A].

pub mod description;
pub mod kinematics;
pub mod pose;
pub mod robot;
pub mod statics;

use nalgebra::Vector3;

pub use description::parse_robot;
pub use kinematics::{
    CableState, cable_state, jacobians_into, structure_matrix, structure_matrix_into,
};
pub use pose::{
    EulerConvention, PlanarPose, Pose, euler_rate_matrix, euler_rate_matrix_derivatives,
    euler_to_matrix, matrix_to_euler, wrap_angle,
};
pub use robot::{Base, Cable, Coordinate, Platform, Pulley, Robot, Winch, WinchLimits};

use crate::error::Error;

/// The cable geometry of a robot at given base poses: exit pulleys in the
/// inertial frame and anchors in the platform frame. Rebuilt when the bases
/// move; the IK itself then allocates nothing.
#[derive(Debug, Clone, PartialEq)]
pub struct Geometry {
    pub pulleys: Vec<Pulley>,
    pub anchors: Vec<Vector3<f64>>,
    pub ids: Vec<u32>,
}

impl Geometry {
    pub fn new(robot: &Robot, base_poses: &[PlanarPose]) -> Result<Self, Error> {
        if base_poses.len() != robot.bases.len() {
            return Err(Error::WrongSize {
                what: "base poses",
                expected: robot.bases.len(),
                got: base_poses.len(),
            });
        }
        Ok(Self {
            pulleys: robot.world_pulleys(base_poses),
            anchors: robot.cables.iter().map(|c| c.anchor).collect(),
            ids: robot.cables.iter().map(|c| c.id).collect(),
        })
    }

    /// With every base at its nominal pose.
    pub fn nominal(robot: &Robot) -> Self {
        Self::new(robot, &robot.nominal_base_poses()).expect("nominal poses match the bases")
    }

    pub fn len(&self) -> usize {
        self.pulleys.len()
    }

    pub fn is_empty(&self) -> bool {
        self.pulleys.is_empty()
    }

    pub fn inverse_kinematics_into(
        &self,
        pose: &Pose,
        out: &mut Vec<CableState>,
    ) -> Result<(), Error> {
        kinematics::inverse_kinematics_into(
            &self.pulleys,
            &self.anchors,
            |i| self.ids[i],
            pose,
            out,
        )
    }

    pub fn inverse_kinematics(&self, pose: &Pose) -> Result<Vec<CableState>, Error> {
        let mut out = Vec::with_capacity(self.len());
        self.inverse_kinematics_into(pose, &mut out)?;
        Ok(out)
    }
}
