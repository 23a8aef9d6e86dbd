//! Statics: gravity wrench [UACDPR Eq. 6], model tensions of underactuated
//! robots [UACDPR Eqs. 11-12], and the geometrico-static problems
//! [UACDPR Appendix A].

use nalgebra::{DMatrix, DVector, Matrix3, Matrix6, Vector3, Vector6};

use super::Geometry;
use super::kinematics::{CableState, structure_matrix};
use super::pose::{EulerConvention, Pose, euler_rate_matrix, euler_to_matrix};
use super::robot::Robot;
use crate::error::Error;
use crate::solve::{LmOptions, levenberg_marquardt};

/// Gravity wrench on the EE about P [UACDPR Eq. 6]: [m g; (R s') x m g],
/// g = -g e_z.
pub fn gravity_wrench(robot: &Robot, rotation: &Matrix3<f64>) -> Vector6<f64> {
    let force = Vector3::new(0.0, 0.0, -robot.platform.mass * robot.gravity);
    let moment = (rotation * robot.platform.com).cross(&force);
    Vector6::new(force.x, force.y, force.z, moment.x, moment.y, moment.z)
}

/// A mobile base's tipping margin [m] and the floor's normal force on it
/// [N]: the centre of pressure under its weight (at `com_height`) and its
/// cables' pull (each cable's state and tension: it pulls the base at its
/// exit toward the anchor), from its footprint's nearest edge (negative:
/// outside, the base tips; -1 when the cables lift it).
pub fn tipping_margin<'a>(
    base: &super::Base,
    pose: &super::PlanarPose,
    gravity: f64,
    com_height: f64,
    cables: impl Iterator<Item = (&'a CableState, f64)>,
) -> (f64, f64) {
    let rot_t = pose.rotation().transpose();
    let origin = Vector3::new(pose.x, pose.y, 0.0);
    let mut force = Vector3::new(0.0, 0.0, -base.mass * gravity);
    let mut moment = Vector3::new(0.0, 0.0, com_height).cross(&force);
    for (c, t) in cables {
        let f = rot_t * (-c.unit * t);
        force += f;
        moment += (rot_t * (c.exit - origin)).cross(&f);
    }
    let normal = -force.z;
    if normal <= 0.0 {
        return (-1.0, normal);
    }
    let (xc, yc) = (moment.y / normal, -moment.x / normal);
    let margin = (base.footprint[0] - xc.abs()).min(base.footprint[1] - yc.abs());
    (margin, normal)
}

/// D = blkdiag(I, H(euler)): maps zeta rates to the EE twist [v; omega].
fn twist_map(euler: &Vector3<f64>, conv: EulerConvention) -> Matrix6<f64> {
    let mut d = Matrix6::identity();
    d.fixed_view_mut::<3, 3>(3, 3)
        .copy_from(&euler_rate_matrix(euler, conv));
    d
}

/// Model tensions of an underactuated robot at a pose [UACDPR Eqs. 11-12], in the
/// form the authors' code uses (see ../shared/data/uacdpr-irma4u/README.md):
/// the statics in pose coordinates, D^T W tau = -D^T w_g, keeping only the
/// rows of `robot.controlled` (for IRMA 4U x, y, z, chi; the chi row of D^T
/// is the moment about the last Euler axis). Roll/pitch equilibrium is not
/// imposed, so this is defined at any pose, not only at equilibria.
pub fn model_tensions(
    robot: &Robot,
    cables: &[CableState],
    euler: &Vector3<f64>,
    conv: EulerConvention,
) -> Result<DVector<f64>, Error> {
    let n = cables.len();
    if robot.controlled.len() != n {
        return Err(Error::WrongSize {
            what: "controlled coordinates (one per cable)",
            expected: n,
            got: robot.controlled.len(),
        });
    }
    let dt = twist_map(euler, conv).transpose();
    let rotation = euler_to_matrix(euler, conv);
    let lhs_full = dt * structure_matrix(cables);
    let rhs_full = -(dt * gravity_wrench(robot, &rotation));
    let mut a = DMatrix::zeros(n, n);
    let mut b = DVector::zeros(n);
    for (row, c) in robot.controlled.iter().enumerate() {
        a.set_row(row, &lhs_full.row(c.index()));
        b[row] = rhs_full[c.index()];
    }
    let lu = a.full_piv_lu();
    let diag = lu.u().diagonal();
    let (lo, hi) = diag.iter().fold((f64::INFINITY, 0.0f64), |(lo, hi), v| {
        (lo.min(v.abs()), hi.max(v.abs()))
    });
    if lo.is_nan() || lo <= 1e-12 * hi {
        return Err(Error::Singular { rcond: lo / hi });
    }
    Ok(lu.solve(&b).expect("checked non-singular"))
}

/// Tensions that balance the force rows exactly and are nearest to `t_ref`:
/// tau = t_ref + W_F^T (W_F W_F^T)^-1 (-f_g - W_F t_ref): [UACDPR Eq. A2]
/// with the "closest to a reference" choice of lambda.
fn force_balanced_tensions(
    cables: &[CableState],
    f_grav: &Vector3<f64>,
    t_ref: &DVector<f64>,
) -> Option<DVector<f64>> {
    let n = cables.len();
    let mut wf = DMatrix::zeros(3, n);
    for (c, s) in cables.iter().enumerate() {
        wf.set_column(c, &s.unit);
    }
    let gram = &wf * wf.transpose();
    let rhs = -f_grav - &wf * t_ref;
    let y = gram.cholesky()?.solve(&rhs);
    Some(t_ref + wf.transpose() * y)
}

/// Result of the inverse geometrico-static problem.
#[derive(Debug, Clone)]
pub struct StaticPose {
    pub pose: Pose,
    pub euler: Vector3<f64>,
    pub tensions: DVector<f64>,
    /// Norm of the remaining wrench imbalance [N, N m].
    pub residual: f64,
    /// Every tension within its cable's bounds [UACDPR Eq. A3].
    pub within_bounds: bool,
}

/// Inverse geometrico-static problem [UACDPR Eq. A1]: given a position,
/// find the orientation and tensions of static equilibrium. The redundancy of
/// the force rows (n - 3) is resolved by the tensions nearest to `t_ref`
/// (default: the middle of each cable's bounds).
pub fn inverse_geometrico_static(
    robot: &Robot,
    geometry: &Geometry,
    position: Vector3<f64>,
    conv: EulerConvention,
    euler_guess: Vector3<f64>,
    t_ref: Option<&DVector<f64>>,
) -> Result<StaticPose, Error> {
    let n = geometry.len();
    if n < 3 {
        return Err(Error::WrongSize {
            what: "cables for the inverse geometrico-static problem (at least)",
            expected: 3,
            got: n,
        });
    }
    let mid = DVector::from_iterator(
        n,
        robot
            .cables
            .iter()
            .map(|c| 0.5 * (c.tension_min + c.tension_max)),
    );
    let t_ref = t_ref.cloned().unwrap_or(mid);
    let f_grav = Vector3::new(0.0, 0.0, -robot.platform.mass * robot.gravity);
    let mut cables = Vec::with_capacity(n);
    let mut evaluate = |e: &DVector<f64>| -> Option<(DVector<f64>, DVector<f64>)> {
        let euler = Vector3::new(e[0], e[1], e[2]);
        let pose = Pose::from_euler(position, euler, conv);
        geometry.inverse_kinematics_into(&pose, &mut cables).ok()?;
        let tau = force_balanced_tensions(&cables, &f_grav, &t_ref)?;
        let wrench = structure_matrix(&cables) * &tau + gravity_wrench(robot, &pose.rotation);
        Some((
            DVector::from_iterator(3, wrench.iter().skip(3).copied()),
            tau,
        ))
    };
    let x0 = DVector::from_vec(vec![euler_guess.x, euler_guess.y, euler_guess.z]);
    let sol = levenberg_marquardt(
        "inverse geometrico-static",
        |e| evaluate(e).map(|r| r.0),
        x0,
        LmOptions::default(),
    )?;
    let (moment, tensions) = evaluate(&sol.x).expect("evaluated at the solution before");
    // Relative to the weight times the platform's size (~ the moments at play).
    let moment_scale = robot.platform.mass
        * robot.gravity
        * robot
            .cables
            .iter()
            .map(|c| c.anchor.norm())
            .fold(1e-3, f64::max);
    if moment.norm() > 1e-9 * moment_scale {
        return Err(Error::NoConvergence {
            problem: "inverse geometrico-static",
            iterations: sol.iterations,
            residual: moment.norm(),
        });
    }
    let euler = Vector3::new(sol.x[0], sol.x[1], sol.x[2]);
    let within_bounds = robot
        .cables
        .iter()
        .zip(tensions.iter())
        .all(|(c, &t)| t >= c.tension_min && t <= c.tension_max);
    Ok(StaticPose {
        pose: Pose::from_euler(position, euler, conv),
        euler,
        tensions,
        residual: moment.norm(),
        within_bounds,
    })
}

/// Minimum-norm least-squares tensions for a pose, -W^+ w_g (unique for
/// n <= 6; for redundant robots one of many).
fn equilibrium_tensions(robot: &Robot, cables: &[CableState], pose: &Pose) -> Option<DVector<f64>> {
    let w = structure_matrix(cables);
    let wg = gravity_wrench(robot, &pose.rotation);
    let pinv = w.pseudo_inverse(1e-12).ok()?;
    Some(-(pinv * wg))
}

/// Direct geometrico-static problem: given the cable lengths, find the pose
/// (and tensions) where the EE hangs in equilibrium, starting from `guess`.
/// For a redundant robot (n > 6) the tensions are not unique (rigid cables);
/// the solver returns the ones nearest its start.
pub fn direct_geometrico_static(
    robot: &Robot,
    geometry: &Geometry,
    lengths: &[f64],
    conv: EulerConvention,
    guess: &[f64; 6],
) -> Result<StaticPose, Error> {
    let n = geometry.len();
    if lengths.len() != n {
        return Err(Error::WrongSize {
            what: "cable lengths",
            expected: n,
            got: lengths.len(),
        });
    }
    // Unknowns [zeta; tau] (6 + n) and as many equations: l(zeta) = l* and
    // W tau + w_g = 0 (scaled by the weight). The square system has a wider
    // basin of convergence than eliminating tau by least squares.
    let scale = 1.0 / (robot.platform.mass * robot.gravity);
    let mut cables = Vec::with_capacity(n);
    let mut residual = |x: &DVector<f64>| -> Option<DVector<f64>> {
        let pose = Pose::from_zeta(&[x[0], x[1], x[2], x[3], x[4], x[5]], conv);
        geometry.inverse_kinematics_into(&pose, &mut cables).ok()?;
        let tau = x.rows(6, n);
        let wrench = structure_matrix(&cables) * tau + gravity_wrench(robot, &pose.rotation);
        let mut r = DVector::zeros(n + 6);
        for (c, s) in cables.iter().enumerate() {
            r[c] = s.length - lengths[c];
        }
        for q in 0..6 {
            r[n + q] = wrench[q] * scale;
        }
        Some(r)
    };
    // Start the tensions at the least-squares equilibrium of the guess.
    let guess_pose = Pose::from_zeta(guess, conv);
    let guess_cables = geometry.inverse_kinematics(&guess_pose)?;
    let tau0 = equilibrium_tensions(robot, &guess_cables, &guess_pose)
        .ok_or(Error::Singular { rcond: 0.0 })?;
    let x0 = DVector::from_iterator(6 + n, guess.iter().copied().chain(tau0.iter().copied()));
    let sol = levenberg_marquardt(
        "direct geometrico-static",
        &mut residual,
        x0,
        LmOptions::default(),
    )?;
    if sol.residual_norm > 1e-8 {
        return Err(Error::NoConvergence {
            problem: "direct geometrico-static",
            iterations: sol.iterations,
            residual: sol.residual_norm,
        });
    }
    let z = sol.x.rows(0, 6);
    let pose = Pose::from_zeta(&[z[0], z[1], z[2], z[3], z[4], z[5]], conv);
    let tensions = sol.x.rows(6, n).into_owned();
    let within_bounds = robot
        .cables
        .iter()
        .zip(tensions.iter())
        .all(|(c, &t)| t >= c.tension_min && t <= c.tension_max);
    Ok(StaticPose {
        pose,
        euler: Vector3::new(z[3], z[4], z[5]),
        tensions,
        residual: sol.residual_norm,
        within_bounds,
    })
}

/// Direct static problem [UACDPR Sect. 3.3]: the pose at which given cable
/// tensions hold the EE in equilibrium, W(zeta) tau + w_g(zeta) = 0.
pub fn direct_static(
    robot: &Robot,
    geometry: &Geometry,
    tensions: &[f64],
    conv: EulerConvention,
    guess: &[f64; 6],
) -> Result<StaticPose, Error> {
    let n = geometry.len();
    if tensions.len() != n {
        return Err(Error::WrongSize {
            what: "tensions",
            expected: n,
            got: tensions.len(),
        });
    }
    let tau = DVector::from_column_slice(tensions);
    let mut cables = Vec::with_capacity(n);
    let scale = 1.0 / (robot.platform.mass * robot.gravity);
    let mut residual = |z: &DVector<f64>| -> Option<DVector<f64>> {
        let pose = Pose::from_zeta(&[z[0], z[1], z[2], z[3], z[4], z[5]], conv);
        geometry.inverse_kinematics_into(&pose, &mut cables).ok()?;
        let wrench = structure_matrix(&cables) * &tau + gravity_wrench(robot, &pose.rotation);
        Some(DVector::from_iterator(6, wrench.iter().map(|v| v * scale)))
    };
    let sol = levenberg_marquardt(
        "direct static",
        &mut residual,
        DVector::from_column_slice(guess),
        LmOptions::default(),
    )?;
    if sol.residual_norm > 1e-8 {
        return Err(Error::NoConvergence {
            problem: "direct static",
            iterations: sol.iterations,
            residual: sol.residual_norm,
        });
    }
    let pose = Pose::from_zeta(
        &[sol.x[0], sol.x[1], sol.x[2], sol.x[3], sol.x[4], sol.x[5]],
        conv,
    );
    let euler = Vector3::new(sol.x[3], sol.x[4], sol.x[5]);
    let within_bounds = robot
        .cables
        .iter()
        .zip(tensions)
        .all(|(c, &t)| t >= c.tension_min && t <= c.tension_max);
    Ok(StaticPose {
        pose,
        euler,
        tensions: tau,
        residual: sol.residual_norm,
        within_bounds,
    })
}
