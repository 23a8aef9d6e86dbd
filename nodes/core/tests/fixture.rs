//! Kinematics and model tensions against the independent reference values of
//! shared/data/uacdpr-irma4u/model_fixture.json (54 poses, both conventions).

mod common;

use nalgebra::Vector3;
use serde_json::Value;
use taut_core::model::statics::model_tensions;
use taut_core::model::{EulerConvention, Geometry, Pose, euler_rate_matrix, jacobians_into};

fn fixture() -> Option<Value> {
    let dir = common::irma_data()?;
    let text = std::fs::read_to_string(dir.join("model_fixture.json")).expect("readable fixture");
    Some(serde_json::from_str(&text).expect("valid JSON"))
}

fn rows(v: &Value) -> Vec<Vec<f64>> {
    v.as_array()
        .unwrap()
        .iter()
        .map(|r| {
            r.as_array()
                .unwrap()
                .iter()
                .map(|x| x.as_f64().unwrap())
                .collect()
        })
        .collect()
}

#[test]
fn kinematics_and_model_tensions_match_the_fixture() {
    let Some(fx) = fixture() else { return };
    let robot = common::robot("uacdpr_irma4u");
    let geometry = Geometry::nominal(&robot);
    let poses = rows(&fx["poses"]);
    assert_eq!(poses.len(), 54);
    let (mut dl, mut ds) = Default::default();
    let mut worst = [0.0f64; 5];
    for conv in [EulerConvention::Xyz, EulerConvention::Zyx] {
        let reference = &fx[conv.name()];
        let (lengths, sigmas, psis, taus) = (
            rows(&reference["length"]),
            rows(&reference["sigma"]),
            rows(&reference["psi"]),
            rows(&reference["tau_model"]),
        );
        let jac: Vec<Vec<Vec<f64>>> = reference["dl_dzeta"]
            .as_array()
            .unwrap()
            .iter()
            .map(rows)
            .collect();
        for (k, z) in poses.iter().enumerate() {
            let zeta = [z[0], z[1], z[2], z[3], z[4], z[5]];
            let euler = Vector3::new(z[3], z[4], z[5]);
            let cables = geometry
                .inverse_kinematics(&Pose::from_zeta(&zeta, conv))
                .unwrap();
            jacobians_into(&cables, &euler_rate_matrix(&euler, conv), &mut dl, &mut ds);
            let tau = model_tensions(&robot, &cables, &euler, conv).unwrap();
            for (i, c) in cables.iter().enumerate() {
                let errs = [
                    (c.length - lengths[k][i]).abs(),
                    (c.sigma - sigmas[k][i]).abs(),
                    (c.psi - psis[k][i]).abs(),
                    (tau[i] - taus[k][i]).abs(),
                    (0..6)
                        .map(|q| (dl[(i, q)] - jac[k][i][q]).abs())
                        .fold(0.0, f64::max),
                ];
                for (w, e) in worst.iter_mut().zip(errs) {
                    *w = w.max(e);
                }
            }
        }
    }
    eprintln!(
        "worst |error|: length {:.2e} m, sigma {:.2e} rad, psi {:.2e} rad, tau {:.2e} N, dl/dzeta {:.2e}",
        worst[0], worst[1], worst[2], worst[3], worst[4]
    );
    assert!(worst[0] < 1e-9, "length error {:e} m", worst[0]);
    assert!(worst[1] < 1e-9, "sigma error {:e} rad", worst[1]);
    assert!(worst[2] < 1e-9, "psi error {:e} rad", worst[2]);
    assert!(worst[3] < 1e-6, "model tension error {:e} N", worst[3]);
    assert!(worst[4] < 1e-8, "dl/dzeta error {:e}", worst[4]);
}
