//! What the calibration needs of the robot model at one pose: cable lengths
//! [UACDPR Eq. 5], swivel angles [UACDPR Eq. 2], model tensions
//! [UACDPR Eqs. 11-12] and their analytic derivatives with respect to
//! zeta = [p; euler].
//!
//! The tension derivative: tau = A^-1 b with A = S D^T W and b = -S D^T w_g
//! (S keeps the controlled rows), so dtau/dzeta_j = A^-1 (db_j - dA_j tau).
//! dA_j needs the derivative of each cable's unit vector: with the pulley
//! constraint c cos(psi) + s sin(psi) = r (c = varrho.u_s - r, s = varrho.k)
//! one gets dpsi/da = -n / (s cos psi - c sin psi), and from [UACDPR Eq. 1]
//! dt = n dpsi + sin(psi) w dsigma (t = -unit).

use nalgebra::{DMatrix, DVector, Matrix3, Matrix3x6, MatrixXx6, Vector3};

use crate::error::Error;
use crate::model::statics::gravity_wrench;
use crate::model::{
    CableState, EulerConvention, Geometry, Pose, Robot, euler_rate_matrix,
    euler_rate_matrix_derivatives, jacobians_into,
};

/// The model at one pose.
#[derive(Debug, Clone)]
pub struct PoseModel {
    pub lengths: DVector<f64>,
    pub sigma: DVector<f64>,
    pub dl: MatrixXx6<f64>,
    pub dsigma: MatrixXx6<f64>,
    /// Model tensions and their Jacobian, when asked for.
    pub tensions: Option<(DVector<f64>, DMatrix<f64>)>,
}

fn skew(v: &Vector3<f64>) -> Matrix3<f64> {
    Matrix3::new(0.0, -v.z, v.y, v.z, 0.0, -v.x, -v.y, v.x, 0.0)
}

/// Evaluates lengths, swivels (and with `with_tensions` the model tensions)
/// and their derivatives at `zeta`.
pub fn evaluate(
    robot: &Robot,
    geometry: &Geometry,
    conv: EulerConvention,
    zeta: &[f64; 6],
    with_tensions: bool,
    cables: &mut Vec<CableState>,
) -> Result<PoseModel, Error> {
    let pose = Pose::from_zeta(zeta, conv);
    geometry.inverse_kinematics_into(&pose, cables)?;
    let euler = Vector3::new(zeta[3], zeta[4], zeta[5]);
    let h = euler_rate_matrix(&euler, conv);
    let n = cables.len();
    let mut dl = MatrixXx6::zeros(n);
    let mut dsigma = MatrixXx6::zeros(n);
    jacobians_into(cables, &h, &mut dl, &mut dsigma);
    let lengths = DVector::from_iterator(n, cables.iter().map(|c| c.length));
    let sigma = DVector::from_iterator(n, cables.iter().map(|c| c.sigma));
    let tensions = if with_tensions {
        Some(tensions_and_jacobian(
            robot, geometry, cables, &pose, &euler, &h, conv,
        )?)
    } else {
        None
    };
    Ok(PoseModel {
        lengths,
        sigma,
        dl,
        dsigma,
        tensions,
    })
}

/// Model tensions ([UACDPR Eqs. 11-12], the README's convention: D^T W tau = -D^T w_g
/// on the controlled rows) and d tau / d zeta (n x 6).
fn tensions_and_jacobian(
    robot: &Robot,
    geometry: &Geometry,
    cables: &[CableState],
    pose: &Pose,
    euler: &Vector3<f64>,
    h: &Matrix3<f64>,
    conv: EulerConvention,
) -> Result<(DVector<f64>, DMatrix<f64>), Error> {
    let n = cables.len();
    if robot.controlled.len() != n {
        return Err(Error::WrongSize {
            what: "controlled coordinates (one per cable)",
            expected: n,
            got: robot.controlled.len(),
        });
    }
    let rows: Vec<usize> = robot.controlled.iter().map(|c| c.index()).collect();
    let ht = h.transpose();
    let dh = euler_rate_matrix_derivatives(euler, conv);
    // da/dzeta = [I, -[arm]x H] (da = dp + omega x arm, omega = H de).
    let mut a = DMatrix::zeros(n, n);
    let mut du: Vec<Matrix3x6<f64>> = Vec::with_capacity(n);
    let mut dm: Vec<Matrix3x6<f64>> = Vec::with_capacity(n);
    let mut moments: Vec<Vector3<f64>> = Vec::with_capacity(n);
    for (c, s) in cables.iter().enumerate() {
        let pulley = &geometry.pulleys[c];
        let (ss, cs) = s.sigma.sin_cos();
        let (sp, cp) = s.psi.sin_cos();
        let us = pulley.i * cs + pulley.j * ss;
        let w = pulley.j * cs - pulley.i * ss;
        let nn = us * cp + pulley.k * sp;
        let varrho = pose.position + s.arm - pulley.d;
        let cc = varrho.dot(&us) - pulley.radius;
        let sk = varrho.dot(&pulley.k);
        let denom = sk * cp - cc * sp;
        let dpsi_da = -nn / denom;
        // dt/da = n dpsi/da^T + sin(psi) w dsigma/da^T; unit = -t.
        let du_da = -(nn * dpsi_da.transpose() + w * (sp * s.dsigma_da.transpose()));
        let arm_h = -skew(&s.arm) * h;
        let mut da = Matrix3x6::zeros();
        da.fixed_view_mut::<3, 3>(0, 0)
            .copy_from(&Matrix3::identity());
        da.fixed_view_mut::<3, 3>(0, 3).copy_from(&arm_h);
        let mut darm = Matrix3x6::zeros();
        darm.fixed_view_mut::<3, 3>(0, 3).copy_from(&arm_h);
        let du_c = du_da * da;
        // m = arm x u: dm = -[u]x darm + [arm]x du.
        let dm_c = -skew(&s.unit) * darm + skew(&s.arm) * du_c;
        let m = s.arm.cross(&s.unit);
        let top = ht * m;
        for (row, &q) in rows.iter().enumerate() {
            a[(row, c)] = if q < 3 { s.unit[q] } else { top[q - 3] };
        }
        du.push(du_c);
        dm.push(dm_c);
        moments.push(m);
    }
    let wg = gravity_wrench(robot, &pose.rotation);
    let f = Vector3::new(wg[0], wg[1], wg[2]);
    let mg = Vector3::new(wg[3], wg[4], wg[5]);
    let mut b = DVector::zeros(n);
    let mg_top = ht * mg;
    for (row, &q) in rows.iter().enumerate() {
        b[row] = -if q < 3 { f[q] } else { mg_top[q - 3] };
    }
    let lu = a.clone().full_piv_lu();
    let diag = lu.u().diagonal();
    let (lo, hi) = diag.iter().fold((f64::INFINITY, 0.0f64), |(lo, hi), v| {
        (lo.min(v.abs()), hi.max(v.abs()))
    });
    if lo.is_nan() || lo <= 1e-12 * hi {
        return Err(Error::Singular { rcond: lo / hi });
    }
    let tau = lu.solve(&b).expect("checked non-singular");
    // Gravity moment: m_g = (R s') x f, d(R s') = -[R s']x H de.
    let rs = pose.rotation * robot.platform.com;
    let drs_de = -skew(&rs) * h;
    let dmg_de = -skew(&f) * drs_de;
    let mut jac = DMatrix::zeros(n, 6);
    for j in 0..6 {
        let mut rhs = DVector::zeros(n);
        // db_j - dA_j tau, row by row.
        let dht = if j >= 3 {
            dh[j - 3].transpose()
        } else {
            Matrix3::zeros()
        };
        let dmg = if j >= 3 {
            dmg_de.column(j - 3).into_owned()
        } else {
            Vector3::zeros()
        };
        let db_top = dht * mg + ht * dmg;
        let mut da_tau = Vector3::zeros();
        let mut dmoment_tau = Vector3::zeros();
        for c in 0..n {
            da_tau += du[c].column(j) * tau[c];
            dmoment_tau += (dht * moments[c] + ht * dm[c].column(j)) * tau[c];
        }
        for (row, &q) in rows.iter().enumerate() {
            let db = if q < 3 { 0.0 } else { -db_top[q - 3] };
            let da_t = if q < 3 { da_tau[q] } else { dmoment_tau[q - 3] };
            rhs[row] = db - da_t;
        }
        jac.set_column(j, &lu.solve(&rhs).expect("checked non-singular"));
    }
    Ok((tau, jac))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::parse_robot;
    use crate::model::statics::model_tensions;

    fn irma() -> Robot {
        let text = include_str!("../../../../params/robots/uacdpr_irma4u.yaml");
        parse_robot(text, "uacdpr_irma4u.yaml").unwrap()
    }

    #[test]
    fn derivatives_match_central_differences() {
        let robot = irma();
        let g = Geometry::nominal(&robot);
        let mut cables = Vec::new();
        for conv in [EulerConvention::Xyz, EulerConvention::Zyx] {
            for zeta in [
                [0.0, 0.0, 0.9, 0.0, 0.0, 0.0],
                [0.31, -0.22, 1.1, 0.12, -0.08, 0.2],
                [-0.35, 0.38, 0.65, -0.15, 0.14, -0.3],
            ] {
                let m = evaluate(&robot, &g, conv, &zeta, true, &mut cables).unwrap();
                let (tau, dtau) = m.tensions.clone().unwrap();
                // The same tensions as the statics module.
                let e = Vector3::new(zeta[3], zeta[4], zeta[5]);
                let reference = model_tensions(
                    &robot,
                    &g.inverse_kinematics(&Pose::from_zeta(&zeta, conv)).unwrap(),
                    &e,
                    conv,
                )
                .unwrap();
                assert!((&tau - reference).norm() < 1e-9);
                for j in 0..6 {
                    let h = 1e-6;
                    let (mut zp, mut zm) = (zeta, zeta);
                    zp[j] += h;
                    zm[j] -= h;
                    let p = evaluate(&robot, &g, conv, &zp, true, &mut cables).unwrap();
                    let q = evaluate(&robot, &g, conv, &zm, true, &mut cables).unwrap();
                    let fd_tau = (p.tensions.unwrap().0 - q.tensions.unwrap().0) / (2.0 * h);
                    let fd_l = (&p.lengths - &q.lengths) / (2.0 * h);
                    let fd_s = (&p.sigma - &q.sigma) / (2.0 * h);
                    for c in 0..4 {
                        let scale = 1.0 + dtau[(c, j)].abs();
                        assert!(
                            (fd_tau[c] - dtau[(c, j)]).abs() < 1e-5 * scale,
                            "{conv:?} {zeta:?} dtau[{c}]/dz{j}: fd {} analytic {}",
                            fd_tau[c],
                            dtau[(c, j)]
                        );
                        assert!((fd_l[c] - m.dl[(c, j)]).abs() < 1e-7);
                        assert!((fd_s[c] - m.dsigma[(c, j)]).abs() < 1e-7);
                    }
                }
            }
        }
    }
}
