//! Pulley-aware inverse kinematics [UACDPR Eqs. 1-5] and its
//! analytic Jacobians.
//!
//! Sign convention: `unit` is the unit vector from the EE anchor A toward the
//! pulley exit point B, i.e. the direction the cable pulls the EE (u_i of
//! [HTLCA Eq. 4]). The t_i of [UACDPR Eq. 1] is `-unit`. The
//! structure matrix W has columns [u_i; (R a'_i) x u_i], so the cable wrench
//! on the EE is W tau and equilibrium reads W tau + w_ext = 0.

use std::f64::consts::PI;

use nalgebra::{Matrix3, Matrix6xX, MatrixXx6, Vector3};

use super::pose::Pose;
use super::robot::Pulley;
use crate::error::Error;

/// Kinematic state of one cable at one EE pose.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct CableState {
    /// l_i = |rho_i| + r_i (pi - psi_i) [UACDPR Eq. 5].
    pub length: f64,
    /// Swivel angle sigma_i [UACDPR Eq. 2].
    pub sigma: f64,
    /// Tangency angle psi_i [UACDPR Eq. 4].
    pub psi: f64,
    /// Unit vector from A toward B (= -t_i).
    pub unit: Vector3<f64>,
    /// R a'_i: the anchor relative to P, in the inertial frame.
    pub arm: Vector3<f64>,
    /// Exit point B_i in the inertial frame.
    pub exit: Vector3<f64>,
    /// d sigma_i / d a_i: gradient of the swivel angle w.r.t. the anchor.
    pub dsigma_da: Vector3<f64>,
}

/// Inverse kinematics of one cable whose anchor is at `a` (inertial frame).
/// `arm` = a - p is stored for the statics.
pub fn cable_state(
    id: u32,
    pulley: &Pulley,
    a: Vector3<f64>,
    arm: Vector3<f64>,
) -> Result<CableState, Error> {
    let Pulley {
        d,
        i,
        j,
        k,
        radius: r,
    } = *pulley;
    let varrho = a - d; // D_i -> A_i
    let (vi, vj) = (i.dot(&varrho), j.dot(&varrho));
    let sigma = vj.atan2(vi); // [UACDPR Eq. 2]
    let (ss, cs) = sigma.sin_cos();
    let u = i * cs + j * ss; // [UACDPR Eq. 1]
    let (rho_u, rho_k) = (varrho.dot(&u), varrho.dot(&k));
    // Tangency [UACDPR Eq. 4] in the robust form psi = beta + acos(r / |C A|):
    // with n . rho = 0 one gets (rho_u - r) cos psi + rho_k sin psi = r. It
    // equals [UACDPR Eq. 4] wherever that is defined and needs no division by
    // rho_u.
    let cu = rho_u - r;
    let dist_c = cu.hypot(rho_k);
    if dist_c <= r {
        return Err(Error::InsidePulley {
            cable: id,
            distance: dist_c,
            radius: r,
        });
    }
    let psi = rho_k.atan2(cu) + (r / dist_c).acos();
    let (sp, cp) = psi.sin_cos();
    let n = u * cp + k * sp;
    let t = u * sp - k * cp; // [UACDPR Eq. 1]: along the cable, B -> A
    let exit = d + (u + n) * r; // b_i
    let straight = (dist_c * dist_c - r * r).sqrt(); // |rho_i|, rho = a - b [UACDPR Eq. 3]
    let length = straight + r * (PI - psi); // [UACDPR Eq. 5]
    let q = vi * vi + vj * vj;
    let dsigma_da = if q > 0.0 {
        (j * vi - i * vj) / q
    } else {
        Vector3::zeros()
    };
    Ok(CableState {
        length,
        sigma,
        psi,
        unit: -t,
        arm,
        exit,
        dsigma_da,
    })
}

/// Inverse kinematics of every cable, reusing `out` (no allocation once it
/// has the right length).
pub fn inverse_kinematics_into(
    pulleys: &[Pulley],
    anchors: &[Vector3<f64>],
    ids: impl Fn(usize) -> u32,
    pose: &Pose,
    out: &mut Vec<CableState>,
) -> Result<(), Error> {
    out.resize(pulleys.len(), CableState::default());
    for (idx, ((p, a_local), state)) in pulleys.iter().zip(anchors).zip(out.iter_mut()).enumerate()
    {
        let arm = pose.rotation * a_local;
        *state = cable_state(ids(idx), p, pose.position + arm, arm)?;
    }
    Ok(())
}

/// W: 6 x n, column i = [u_i; arm_i x u_i].
pub fn structure_matrix_into(cables: &[CableState], w: &mut Matrix6xX<f64>) {
    if w.ncols() != cables.len() {
        *w = Matrix6xX::zeros(cables.len());
    }
    for (c, s) in cables.iter().enumerate() {
        let m = s.arm.cross(&s.unit);
        w.fixed_view_mut::<3, 1>(0, c).copy_from(&s.unit);
        w.fixed_view_mut::<3, 1>(3, c).copy_from(&m);
    }
}

pub fn structure_matrix(cables: &[CableState]) -> Matrix6xX<f64> {
    let mut w = Matrix6xX::zeros(cables.len());
    structure_matrix_into(cables, &mut w);
    w
}

/// Jacobians dl/dzeta and dsigma/dzeta (n x 6) with zeta = [p; euler], where
/// `h` = H(euler) maps Euler rates to angular velocity (`euler_rate_matrix`).
///
/// dl_i = t_i . da_i (the wrapped arc changes cancel the motion of B_i), and
/// da_i = dp + omega x arm_i, so dl/dzeta = [t^T, (arm x t)^T H]; likewise
/// for sigma with its gradient g_i = d sigma / d a_i.
pub fn jacobians_into(
    cables: &[CableState],
    h: &Matrix3<f64>,
    dl: &mut MatrixXx6<f64>,
    dsigma: &mut MatrixXx6<f64>,
) {
    let n = cables.len();
    if dl.nrows() != n {
        *dl = MatrixXx6::zeros(n);
    }
    if dsigma.nrows() != n {
        *dsigma = MatrixXx6::zeros(n);
    }
    let ht = h.transpose();
    for (c, s) in cables.iter().enumerate() {
        let t = -s.unit;
        let rot_l = ht * s.arm.cross(&t);
        let rot_s = ht * s.arm.cross(&s.dsigma_da);
        for q in 0..3 {
            dl[(c, q)] = t[q];
            dl[(c, q + 3)] = rot_l[q];
            dsigma[(c, q)] = s.dsigma_da[q];
            dsigma[(c, q + 3)] = rot_s[q];
        }
    }
}
