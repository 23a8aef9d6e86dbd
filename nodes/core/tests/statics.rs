//! Statics of the underactuated IRMA 4U: the inverse and direct
//! geometrico-static problems and the model tensions agree with each other
//! and with full 6-D equilibrium.

mod common;

use nalgebra::{DVector, Vector3};
use taut_core::model::statics::{
    direct_geometrico_static, direct_static, gravity_wrench, inverse_geometrico_static,
    model_tensions,
};
use taut_core::model::{EulerConvention, Geometry, Pose, structure_matrix};

const POSITIONS: [[f64; 3]; 5] = [
    [0.0, 0.0, 0.8],
    [0.3, -0.2, 0.7],
    [-0.4, 0.3, 1.0],
    [0.5, 0.5, 0.9],
    [-0.2, -0.45, 0.6],
];

fn wrench_imbalance(robot: &taut_core::model::Robot, pose: &Pose, tau: &DVector<f64>) -> f64 {
    let cables = Geometry::nominal(robot).inverse_kinematics(pose).unwrap();
    (structure_matrix(&cables) * tau + gravity_wrench(robot, &pose.rotation)).norm()
}

#[test]
fn gravity_wrench_has_the_com_moment() {
    let robot = common::robot("uacdpr_irma4u");
    // Rolled by 90 deg about x, the com (0, 0, 0.173) points along -y: M = s x g.
    let r = Pose::from_euler(
        Vector3::zeros(),
        Vector3::new(std::f64::consts::FRAC_PI_2, 0.0, 0.0),
        EulerConvention::Xyz,
    )
    .rotation;
    let w = gravity_wrench(&robot, &r);
    let mg = 12.992 * 9.81;
    assert!((w.z + mg).abs() < 1e-12);
    assert!(
        (w[3] - 0.173 * mg).abs() < 1e-12 && w[4].abs() < 1e-12 && w[5].abs() < 1e-12,
        "{w}"
    );
}

#[test]
fn inverse_geometrico_static_gives_a_full_equilibrium() {
    let robot = common::robot("uacdpr_irma4u");
    let geometry = Geometry::nominal(&robot);
    for conv in [EulerConvention::Xyz, EulerConvention::Zyx] {
        for p in POSITIONS {
            let sol = inverse_geometrico_static(
                &robot,
                &geometry,
                Vector3::from(p),
                conv,
                Vector3::zeros(),
                None,
            )
            .unwrap();
            let imbalance = wrench_imbalance(&robot, &sol.pose, &sol.tensions);
            assert!(imbalance < 1e-7, "{p:?} {conv:?}: imbalance {imbalance:e}");
            assert!(
                sol.tensions.iter().all(|&t| t > 0.0),
                "{p:?}: {:?}",
                sol.tensions
            );
            // The platform hangs nearly level (com below the anchors).
            assert!(
                sol.euler.x.abs() < 0.35 && sol.euler.y.abs() < 0.35,
                "{p:?}: {:?}",
                sol.euler
            );
        }
    }
}

#[test]
fn centre_of_the_workspace_is_feasible_and_symmetric() {
    let robot = common::robot("uacdpr_irma4u");
    let geometry = Geometry::nominal(&robot);
    let sol = inverse_geometrico_static(
        &robot,
        &geometry,
        Vector3::new(0.0, 0.0, 0.8),
        EulerConvention::Xyz,
        Vector3::zeros(),
        None,
    )
    .unwrap();
    assert!(sol.within_bounds);
    // The weight (12.992 kg x 9.81) carried by the vertical components of
    // four nearly equal tensions (the frame is symmetric to 1 mm).
    let cables = geometry.inverse_kinematics(&sol.pose).unwrap();
    let vertical: f64 = cables
        .iter()
        .zip(sol.tensions.iter())
        .map(|(c, t)| c.unit.z * t)
        .sum();
    assert!((vertical - 12.992 * 9.81).abs() < 1e-6, "{vertical}");
    let spread = sol.tensions.max() - sol.tensions.min();
    assert!(spread < 0.1, "{:?}", sol.tensions);
    assert!(sol.euler.norm() < 0.01, "{:?}", sol.euler);
}

#[test]
fn direct_problems_recover_the_equilibrium() {
    let robot = common::robot("uacdpr_irma4u");
    let geometry = Geometry::nominal(&robot);
    let conv = EulerConvention::Xyz;
    for p in POSITIONS {
        let eq = inverse_geometrico_static(
            &robot,
            &geometry,
            Vector3::from(p),
            conv,
            Vector3::zeros(),
            None,
        )
        .unwrap();
        let zeta = eq.pose.zeta(conv);
        let lengths: Vec<f64> = geometry
            .inverse_kinematics(&eq.pose)
            .unwrap()
            .iter()
            .map(|c| c.length)
            .collect();
        let guess = [
            zeta[0] + 0.05,
            zeta[1] - 0.04,
            zeta[2] + 0.03,
            zeta[3] + 0.05,
            zeta[4] - 0.05,
            zeta[5] + 0.05,
        ];

        let dgs = direct_geometrico_static(&robot, &geometry, &lengths, conv, &guess).unwrap();
        let z = dgs.pose.zeta(conv);
        let err = (0..6).map(|q| (z[q] - zeta[q]).abs()).fold(0.0, f64::max);
        assert!(
            err < 1e-7,
            "{p:?}: direct geometrico-static off by {err:e}: {z:?} vs {zeta:?}"
        );
        assert!(
            (&dgs.tensions - &eq.tensions).amax() < 1e-5,
            "{p:?}: {} vs {}",
            dgs.tensions,
            eq.tensions
        );

        let ds = direct_static(&robot, &geometry, eq.tensions.as_slice(), conv, &guess).unwrap();
        let z = ds.pose.zeta(conv);
        let err = (0..6).map(|q| (z[q] - zeta[q]).abs()).fold(0.0, f64::max);
        assert!(err < 1e-7, "{p:?}: direct static off by {err:e}");
    }
}

#[test]
fn model_tensions_equal_the_equilibrium_tensions_at_an_equilibrium() {
    // At a true equilibrium all six rows hold, so the four rows the model
    // keeps (x, y, z, chi) give the same tensions.
    let robot = common::robot("uacdpr_irma4u");
    let geometry = Geometry::nominal(&robot);
    for conv in [EulerConvention::Xyz, EulerConvention::Zyx] {
        for p in POSITIONS {
            let eq = inverse_geometrico_static(
                &robot,
                &geometry,
                Vector3::from(p),
                conv,
                Vector3::zeros(),
                None,
            )
            .unwrap();
            let cables = geometry.inverse_kinematics(&eq.pose).unwrap();
            let tau = model_tensions(&robot, &cables, &eq.euler, conv).unwrap();
            assert!(
                (&tau - &eq.tensions).amax() < 1e-6,
                "{p:?} {conv:?}: {tau} vs {}",
                eq.tensions
            );
        }
    }
}

#[test]
fn unreachable_lengths_do_not_converge() {
    let robot = common::robot("uacdpr_irma4u");
    let geometry = Geometry::nominal(&robot);
    // Cables far too short to meet: no equilibrium exists.
    let e = direct_geometrico_static(
        &robot,
        &geometry,
        &[0.3, 0.3, 0.3, 0.3],
        EulerConvention::Xyz,
        &[0.0, 0.0, 0.8, 0.0, 0.0, 0.0],
    );
    assert!(
        matches!(e, Err(taut_core::Error::NoConvergence { .. })),
        "{e:?}"
    );
}

#[test]
fn direct_geometrico_static_of_a_redundant_robot() {
    // 8 cables: the lengths fix the pose, the tensions are one of many.
    let robot = common::robot("cdpr_8cable_fixed");
    let geometry = Geometry::nominal(&robot);
    let conv = EulerConvention::Xyz;
    let zeta = [0.1, -0.05, 1.1, 0.05, -0.03, 0.1];
    let lengths: Vec<f64> = geometry
        .inverse_kinematics(&Pose::from_zeta(&zeta, conv))
        .unwrap()
        .iter()
        .map(|c| c.length)
        .collect();
    let sol = direct_geometrico_static(
        &robot,
        &geometry,
        &lengths,
        conv,
        &[0.0, 0.0, 1.0, 0.0, 0.0, 0.0],
    )
    .unwrap();
    let z = sol.pose.zeta(conv);
    let err = (0..6).map(|q| (z[q] - zeta[q]).abs()).fold(0.0, f64::max);
    assert!(err < 1e-7, "pose off by {err:e}");
    assert!(wrench_imbalance(&robot, &sol.pose, &sol.tensions) < 1e-6);
}
