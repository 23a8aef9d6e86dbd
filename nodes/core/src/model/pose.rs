//! EE pose: position + rotation, with Euler conventions made explicit.
//!
//! Angles are always `[phi, theta, chi]` = rotations about x, y, z ("roll,
//! pitch, yaw"); the convention says in which order they compose.

use nalgebra::{Matrix3, Rotation3, UnitQuaternion, Vector3};

/// How three Euler angles `[phi, theta, chi]` compose into a rotation.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum EulerConvention {
    /// R = Rx(phi) Ry(theta) Rz(chi): the calibration paper's authors' code
    /// ("Tait-Bryan" in their MATLAB) and [HTLCA Eq. 2].
    Xyz,
    /// R = Rz(chi) Ry(theta) Rx(phi): what an AHRS reports (roll, pitch, yaw).
    Zyx,
}

impl EulerConvention {
    pub fn name(self) -> &'static str {
        match self {
            Self::Xyz => "xyz",
            Self::Zyx => "zyx",
        }
    }

    pub fn parse(s: &str) -> Option<Self> {
        match s {
            "xyz" => Some(Self::Xyz),
            "zyx" => Some(Self::Zyx),
            _ => None,
        }
    }
}

fn rx(a: f64) -> Matrix3<f64> {
    let (s, c) = a.sin_cos();
    Matrix3::new(1.0, 0.0, 0.0, 0.0, c, -s, 0.0, s, c)
}
fn ry(a: f64) -> Matrix3<f64> {
    let (s, c) = a.sin_cos();
    Matrix3::new(c, 0.0, s, 0.0, 1.0, 0.0, -s, 0.0, c)
}
fn rz(a: f64) -> Matrix3<f64> {
    let (s, c) = a.sin_cos();
    Matrix3::new(c, -s, 0.0, s, c, 0.0, 0.0, 0.0, 1.0)
}

/// Rotation matrix of Euler angles `e = [phi, theta, chi]`.
pub fn euler_to_matrix(e: &Vector3<f64>, conv: EulerConvention) -> Matrix3<f64> {
    match conv {
        EulerConvention::Xyz => rx(e.x) * ry(e.y) * rz(e.z),
        EulerConvention::Zyx => rz(e.z) * ry(e.y) * rx(e.x),
    }
}

/// Euler angles of a rotation matrix (theta in [-pi/2, pi/2]).
pub fn matrix_to_euler(r: &Matrix3<f64>, conv: EulerConvention) -> Vector3<f64> {
    match conv {
        // R = Rx Ry Rz: R[0,2] = sin(theta), R[1,2] = -sin(phi)cos(theta), R[0,1] = -cos(theta)sin(chi)
        EulerConvention::Xyz => Vector3::new(
            (-r[(1, 2)]).atan2(r[(2, 2)]),
            r[(0, 2)].clamp(-1.0, 1.0).asin(),
            (-r[(0, 1)]).atan2(r[(0, 0)]),
        ),
        // R = Rz Ry Rx: R[2,0] = -sin(theta), R[2,1] = cos(theta)sin(phi), R[1,0] = sin(chi)cos(theta)
        EulerConvention::Zyx => Vector3::new(
            r[(2, 1)].atan2(r[(2, 2)]),
            (-r[(2, 0)]).clamp(-1.0, 1.0).asin(),
            r[(1, 0)].atan2(r[(0, 0)]),
        ),
    }
}

/// H(e): maps Euler angle rates to the angular velocity in the fixed frame,
/// omega = H(e) de/dt. The chi column is the axis of the last rotation.
pub fn euler_rate_matrix(e: &Vector3<f64>, conv: EulerConvention) -> Matrix3<f64> {
    let (sp, cp) = e.x.sin_cos();
    let (st, ct) = e.y.sin_cos();
    let (sc, cc) = e.z.sin_cos();
    match conv {
        // omega = phi' ex + theta' Rx ey + chi' Rx Ry ez
        EulerConvention::Xyz => Matrix3::new(1.0, 0.0, st, 0.0, cp, -sp * ct, 0.0, sp, cp * ct),
        // omega = chi' ez + theta' Rz ey + phi' Rz Ry ex
        EulerConvention::Zyx => Matrix3::new(cc * ct, -sc, 0.0, sc * ct, cc, 0.0, -st, 0.0, 1.0),
    }
}

/// dH/dphi, dH/dtheta, dH/dchi of `euler_rate_matrix` (for the analytic
/// Jacobians of the statics).
pub fn euler_rate_matrix_derivatives(e: &Vector3<f64>, conv: EulerConvention) -> [Matrix3<f64>; 3] {
    let (sp, cp) = e.x.sin_cos();
    let (st, ct) = e.y.sin_cos();
    let (sc, cc) = e.z.sin_cos();
    match conv {
        EulerConvention::Xyz => [
            Matrix3::new(0.0, 0.0, 0.0, 0.0, -sp, -cp * ct, 0.0, cp, -sp * ct),
            Matrix3::new(0.0, 0.0, ct, 0.0, 0.0, sp * st, 0.0, 0.0, -cp * st),
            Matrix3::zeros(),
        ],
        EulerConvention::Zyx => [
            Matrix3::zeros(),
            Matrix3::new(-cc * st, 0.0, 0.0, -sc * st, 0.0, 0.0, -ct, 0.0, 0.0),
            Matrix3::new(-sc * ct, -cc, 0.0, cc * ct, -sc, 0.0, 0.0, 0.0, 0.0),
        ],
    }
}

/// Pose of the end-effector frame P in the inertial frame O.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Pose {
    pub position: Vector3<f64>,
    pub rotation: Matrix3<f64>,
}

impl Pose {
    pub fn identity() -> Self {
        Self {
            position: Vector3::zeros(),
            rotation: Matrix3::identity(),
        }
    }

    pub fn from_euler(position: Vector3<f64>, angles: Vector3<f64>, conv: EulerConvention) -> Self {
        Self {
            position,
            rotation: euler_to_matrix(&angles, conv),
        }
    }

    /// From generalized coordinates zeta = [x, y, z, phi, theta, chi].
    pub fn from_zeta(zeta: &[f64; 6], conv: EulerConvention) -> Self {
        Self::from_euler(
            Vector3::new(zeta[0], zeta[1], zeta[2]),
            Vector3::new(zeta[3], zeta[4], zeta[5]),
            conv,
        )
    }

    pub fn from_quaternion(position: Vector3<f64>, q: &UnitQuaternion<f64>) -> Self {
        Self {
            position,
            rotation: q.to_rotation_matrix().into_inner(),
        }
    }

    pub fn quaternion(&self) -> UnitQuaternion<f64> {
        UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(self.rotation))
    }

    pub fn euler(&self, conv: EulerConvention) -> Vector3<f64> {
        matrix_to_euler(&self.rotation, conv)
    }

    pub fn zeta(&self, conv: EulerConvention) -> [f64; 6] {
        let e = self.euler(conv);
        [
            self.position.x,
            self.position.y,
            self.position.z,
            e.x,
            e.y,
            e.z,
        ]
    }

    /// Applies the pose to a point given in the EE frame.
    pub fn transform_point(&self, local: &Vector3<f64>) -> Vector3<f64> {
        self.position + self.rotation * local
    }
}

/// An angle [rad] brought into [-pi, pi).
pub fn wrap_angle(a: f64) -> f64 {
    (a + std::f64::consts::PI).rem_euclid(std::f64::consts::TAU) - std::f64::consts::PI
}

/// Planar pose of a mobile base on the floor: x, y [m], yaw [rad] about z.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct PlanarPose {
    pub x: f64,
    pub y: f64,
    pub yaw: f64,
}

impl PlanarPose {
    pub fn new(x: f64, y: f64, yaw: f64) -> Self {
        Self { x, y, yaw }
    }

    pub fn rotation(&self) -> Matrix3<f64> {
        rz(self.yaw)
    }

    /// Where a base driving at speed `v` [m/s] (along its x axis) and turn
    /// rate `w` [rad/s] will be after `dt` [s] (unicycle, midpoint heading).
    pub fn advanced(&self, v: f64, w: f64, dt: f64) -> Self {
        let mid = self.yaw + 0.5 * w * dt;
        Self::new(
            self.x + v * mid.cos() * dt,
            self.y + v * mid.sin() * dt,
            self.yaw + w * dt,
        )
    }

    pub fn transform_point(&self, local: &Vector3<f64>) -> Vector3<f64> {
        Vector3::new(self.x, self.y, 0.0) + self.rotation() * local
    }

    pub fn transform_vector(&self, local: &Vector3<f64>) -> Vector3<f64> {
        self.rotation() * local
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_base_advances_along_its_arc() {
        let p = PlanarPose::new(1.0, -0.5, 0.3);
        let straight = p.advanced(0.1, 0.0, 0.5);
        assert!((straight.x - (1.0 + 0.05 * 0.3f64.cos())).abs() < 1e-15);
        assert!((straight.y - (-0.5 + 0.05 * 0.3f64.sin())).abs() < 1e-15);
        // Turning: against 10^5 small unicycle steps.
        let (v, w, dt) = (0.2, 0.8, 0.05);
        let mut fine = p;
        for _ in 0..100_000 {
            fine = PlanarPose::new(
                fine.x + v * fine.yaw.cos() * dt / 1e5,
                fine.y + v * fine.yaw.sin() * dt / 1e5,
                fine.yaw + w * dt / 1e5,
            );
        }
        let a = p.advanced(v, w, dt);
        // The midpoint heading is off the arc by v dt (w dt)^2 / 24.
        let bound = v * dt * (w * dt).powi(2) / 24.0;
        let off = (a.x - fine.x).hypot(a.y - fine.y);
        assert!(off < 1.1 * bound && off > 0.5 * bound, "{off} vs {bound}");
        assert!((a.yaw - fine.yaw).abs() < 1e-10);
    }

    #[test]
    fn euler_round_trip_both_conventions() {
        let e = Vector3::new(0.3, -0.4, 1.2);
        for conv in [EulerConvention::Xyz, EulerConvention::Zyx] {
            let r = euler_to_matrix(&e, conv);
            assert!((matrix_to_euler(&r, conv) - e).norm() < 1e-12, "{conv:?}");
        }
    }

    #[test]
    fn conventions_differ_and_match_nalgebra_for_zyx() {
        let e = Vector3::new(0.3, -0.4, 1.2);
        let zyx = euler_to_matrix(&e, EulerConvention::Zyx);
        // nalgebra's from_euler_angles(roll, pitch, yaw) is Rz * Ry * Rx.
        let na = Rotation3::from_euler_angles(e.x, e.y, e.z).into_inner();
        assert!((zyx - na).norm() < 1e-12);
        let xyz = euler_to_matrix(&e, EulerConvention::Xyz);
        assert!((zyx - xyz).norm() > 0.1);
    }

    #[test]
    fn euler_rate_matrix_matches_finite_differences() {
        // omega^ = dR/dt R^T for a motion e(t) = e + t de.
        let e = Vector3::new(0.2, 0.5, -0.7);
        let de = Vector3::new(0.3, -0.1, 0.8);
        let h = 1e-6;
        for conv in [EulerConvention::Xyz, EulerConvention::Zyx] {
            let r0 = euler_to_matrix(&(e - de * h), conv);
            let r1 = euler_to_matrix(&(e + de * h), conv);
            let rdot = (r1 - r0) / (2.0 * h);
            let w = rdot * euler_to_matrix(&e, conv).transpose();
            let omega = Vector3::new(w[(2, 1)], w[(0, 2)], w[(1, 0)]);
            let analytic = euler_rate_matrix(&e, conv) * de;
            assert!(
                (omega - analytic).norm() < 1e-8,
                "{conv:?}: {omega} vs {analytic}"
            );
        }
    }

    #[test]
    fn quaternion_round_trip() {
        let p = Pose::from_euler(
            Vector3::new(1.0, 2.0, 3.0),
            Vector3::new(0.1, 0.2, 0.3),
            EulerConvention::Xyz,
        );
        let q = p.quaternion();
        let back = Pose::from_quaternion(p.position, &q);
        assert!((back.rotation - p.rotation).norm() < 1e-12);
    }
}
