//! Analytic Jacobians dl/dzeta and dsigma/dzeta against central finite
//! differences, on random poses of every robot in params/robots (with and
//! without pulleys, with mobile bases displaced), both Euler conventions.

mod common;

use nalgebra::{MatrixXx6, Vector3};
use proptest::prelude::*;
use taut_core::model::{
    EulerConvention, Geometry, PlanarPose, Pose, euler_rate_matrix, jacobians_into,
};

fn check(
    robot_name: &str,
    zeta: [f64; 6],
    conv: EulerConvention,
    base_shift: [f64; 3],
) -> Result<(), TestCaseError> {
    let robot = common::robot(robot_name);
    let bases: Vec<PlanarPose> = robot
        .bases
        .iter()
        .map(|b| {
            PlanarPose::new(
                b.pose.x + base_shift[0],
                b.pose.y + base_shift[1],
                b.pose.yaw + base_shift[2],
            )
        })
        .collect();
    let geometry = Geometry::new(&robot, &bases).unwrap();
    let cables = geometry
        .inverse_kinematics(&Pose::from_zeta(&zeta, conv))
        .unwrap();
    let euler = Vector3::new(zeta[3], zeta[4], zeta[5]);
    let (mut dl, mut ds) = (MatrixXx6::zeros(0), MatrixXx6::zeros(0));
    jacobians_into(&cables, &euler_rate_matrix(&euler, conv), &mut dl, &mut ds);
    let h = 1e-6;
    for q in 0..6 {
        let (mut zp, mut zm) = (zeta, zeta);
        zp[q] += h;
        zm[q] -= h;
        let cp = geometry
            .inverse_kinematics(&Pose::from_zeta(&zp, conv))
            .unwrap();
        let cm = geometry
            .inverse_kinematics(&Pose::from_zeta(&zm, conv))
            .unwrap();
        for i in 0..cables.len() {
            let fd_l = (cp[i].length - cm[i].length) / (2.0 * h);
            let fd_s = (cp[i].sigma - cm[i].sigma) / (2.0 * h);
            prop_assert!(
                (fd_l - dl[(i, q)]).abs() < 1e-6,
                "{robot_name} {conv:?} dl{i}/dz{q}: fd {fd_l} analytic {}",
                dl[(i, q)]
            );
            prop_assert!(
                (fd_s - ds[(i, q)]).abs() < 1e-5,
                "{robot_name} {conv:?} dsigma{i}/dz{q}: fd {fd_s} analytic {}",
                ds[(i, q)]
            );
        }
    }
    Ok(())
}

fn conv() -> impl Strategy<Value = EulerConvention> {
    prop_oneof![Just(EulerConvention::Xyz), Just(EulerConvention::Zyx)]
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(200))]

    #[test]
    fn irma4u(x in -0.6..0.6f64, y in -0.6..0.6f64, z in 0.4..1.2f64,
              r in -0.3..0.3f64, p in -0.3..0.3f64, w in -0.5..0.5f64, c in conv()) {
        check("uacdpr_irma4u", [x, y, z, r, p, w], c, [0.0; 3])?;
    }

    #[test]
    fn mcdpr_with_displaced_bases(x in -0.3..0.3f64, y in -0.3..0.3f64, z in 0.3..0.7f64,
              r in -0.3..0.3f64, p in -0.3..0.3f64, w in -0.5..0.5f64, c in conv(),
              bx in -0.05..0.05f64, by in -0.05..0.05f64, byaw in -0.1..0.1f64) {
        check("mcdpr_4base_8cable", [x, y, z, r, p, w], c, [bx, by, byaw])?;
    }

    #[test]
    fn fixed_frame_point_model(x in -0.5..0.5f64, y in -0.5..0.5f64, z in 0.5..1.5f64,
              r in -0.3..0.3f64, p in -0.3..0.3f64, w in -0.5..0.5f64, c in conv()) {
        check("cdpr_8cable_fixed", [x, y, z, r, p, w], c, [0.0; 3])?;
    }
}

#[test]
fn point_model_is_the_zero_radius_limit() {
    // With r = 0 the length is |A - D| and the unit vector points from A to D.
    let robot = common::robot("cdpr_8cable_fixed");
    let geometry = Geometry::nominal(&robot);
    let pose = Pose::from_euler(
        Vector3::new(0.1, -0.2, 0.9),
        Vector3::new(0.1, 0.05, -0.2),
        EulerConvention::Xyz,
    );
    for (i, c) in geometry
        .inverse_kinematics(&pose)
        .unwrap()
        .iter()
        .enumerate()
    {
        let a = pose.transform_point(&robot.cables[i].anchor);
        let d = robot.cables[i].pulley.d;
        assert!((c.length - (a - d).norm()).abs() < 1e-14);
        assert!((c.unit - (d - a).normalize()).norm() < 1e-14);
        assert_eq!(c.exit, d);
    }
}

#[test]
fn pulley_radius_shortens_the_path_consistently() {
    // B lies on the pulley circle, the straight part is tangent there, and the
    // length is the straight part plus the wrapped arc [UACDPR Eq. 5].
    let robot = common::robot("uacdpr_irma4u");
    let geometry = Geometry::nominal(&robot);
    let pose = Pose::from_euler(
        Vector3::new(0.2, 0.1, 0.8),
        Vector3::zeros(),
        EulerConvention::Xyz,
    );
    for (i, c) in geometry
        .inverse_kinematics(&pose)
        .unwrap()
        .iter()
        .enumerate()
    {
        let pl = &robot.cables[i].pulley;
        let u = pl.i * c.sigma.cos() + pl.j * c.sigma.sin();
        let centre = pl.d + u * pl.radius;
        assert!(
            ((c.exit - centre).norm() - pl.radius).abs() < 1e-12,
            "B on the circle"
        );
        let a = pose.transform_point(&robot.cables[i].anchor);
        assert!(
            (c.exit - centre).dot(&(a - c.exit)).abs() < 1e-12,
            "tangent at B"
        );
        let arc = pl.radius * (std::f64::consts::PI - c.psi);
        assert!((c.length - ((a - c.exit).norm() + arc)).abs() < 1e-12);
        assert!(
            ((a - c.exit).normalize() + c.unit).norm() < 1e-12,
            "unit points from A to B"
        );
    }
}
