use super::*;
use nalgebra::DVector;

/// Joint angles [rad] of pose `x` of a smooth trajectory through the workspace.
fn trajectory(x: f64) -> [f64; 3] {
    [
        0.2 + 0.3 * (x * 0.37).sin(),
        0.4 + 0.35 * (x * 0.23).cos(),
        0.2 * (x * 0.51).sin(),
    ]
}

fn robot() -> Cdsm {
    parse_cdsm(
        include_str!("../../../../params/robots/cdsm_3dof_6cable.yaml"),
        "cdsm_3dof_6cable.yaml",
    )
    .unwrap()
}

#[test]
fn the_papers_robot_has_138_parameters() {
    let r = robot();
    assert_eq!(r.cables(), 6);
    assert_eq!(r.joints(), 3);
    assert_eq!(r.parameter_names().len(), 138);
    assert_eq!(r.nominal.len(), 138);
    assert!(r.reference.is_some());
    let v = r.nominal.to_vec();
    assert_eq!(r.nominal.with_vec(&v), r.nominal);
}

#[test]
fn the_jacobian_matches_central_differences() {
    let r = robot();
    let params = r.reference.clone().unwrap();
    let mut params = params;
    params.joint_offsets = vec![0.01, -0.02, 0.005];
    let zeta = params.to_vec();
    for q in [[0.2, 0.5, 0.1], [-0.1, 0.2, -0.3]] {
        let (_, y) = motor_positions(&r, &params, &q, true);
        let y = y.unwrap();
        for j in 0..zeta.len() {
            let h = 1e-7 * (1.0 + zeta[j].abs());
            let (mut zp, mut zm) = (zeta.clone(), zeta.clone());
            zp[j] += h;
            zm[j] -= h;
            let (p, _) = motor_positions(&r, &params.with_vec(&zp), &q, false);
            let (m, _) = motor_positions(&r, &params.with_vec(&zm), &q, false);
            let fd = (p - m) / (2.0 * h);
            for c in 0..6 {
                let a = y[(c, j)];
                assert!(
                    (fd[c] - a).abs() <= 1e-5 * (1.0 + a.abs()),
                    "{}: cable {c}: fd {} analytic {a}",
                    r.parameter_names()[j],
                    fd[c]
                );
            }
        }
    }
}

#[test]
fn a_length_is_the_sum_of_its_segments() {
    // Cable 1 at zero joints: points 1-3 on the base, point 4 on link 1.
    let r = robot();
    let p = &r.nominal;
    let (l, _) = cable_lengths(&r, p, &[0.0, 0.0, 0.0], false);
    let a = &p.points[0];
    let (t, _) = link_transform(0.0, &p.links[0]);
    let b = t * Vector4::new(a[3].x, a[3].y, a[3].z, 1.0);
    let expected =
        (a[1] - a[0]).norm() + (a[2] - a[1]).norm() + (Vector3::new(b.x, b.y, b.z) - a[2]).norm();
    assert!((l[0] - expected).abs() < 1e-15);
}

#[test]
fn bad_descriptions_name_the_line() {
    let text = include_str!("../../../../params/robots/cdsm_3dof_6cable.yaml");
    let bad = text.replacen("- {link: 1,", "- {link: 7,", 1);
    let e = parse_cdsm(&bad, "c.yaml").unwrap_err().to_string();
    assert!(
        e.contains("c.yaml:") && e.contains("link 7 does not exist"),
        "{e}"
    );
    let bad = text.replacen(
        "- {link: 0, nominal: [-0.135, 0.0, -0.075]",
        "- {link: 1, nominal: [-0.135, 0.0, -0.075]",
        1,
    );
    let bad = bad.replacen(
        "- {link: 1, nominal: [0.0894932",
        "- {link: 0, nominal: [0.0894932",
        1,
    );
    let e = parse_cdsm(&bad, "c.yaml").unwrap_err().to_string();
    assert!(e.contains("points run from the base outward"), "{e}");
}

#[test]
fn exact_data_fits_to_the_quantization() {
    let r = robot();
    let mut truth = r.reference.clone().unwrap();
    truth.joint_offsets = vec![0.005, -0.003, 0.002];
    let mut data = Vec::new();
    for i in 0..90 {
        let x = i as f64;
        let q = trajectory(x);
        let (m, _) = motor_positions(&r, &truth, &q, false);
        data.push(Measurement {
            joints: q.to_vec(),
            motors: m.iter().copied().collect(),
            tensions: None,
        });
    }
    let res = calibrate_routing(&r, &data, RoutingOptions::default()).unwrap();
    eprintln!(
        "exact: rank {}, {} iterations, rms {} -> {}",
        res.rank, res.iterations, res.rms_before, res.rms_after
    );
    // The directions below the rank tolerance are left at nominal: a misfit
    // of a few counts (a fraction of a micrometre) remains.
    assert!(res.rms_after < 10.0, "{}", res.rms_after);
    assert!(res.rms_before > 1e5);
}

#[test]
fn too_few_poses_and_slack_cables_are_named() {
    let r = robot();
    let truth = r.reference.clone().unwrap();
    let mut data = Vec::new();
    for i in 0..3 {
        let q = [0.1 * i as f64, 0.2, -0.1];
        let (m, _) = motor_positions(&r, &truth, &q, false);
        data.push(Measurement {
            joints: q.to_vec(),
            motors: m.iter().copied().collect(),
            tensions: None,
        });
    }
    let e = calibrate_routing(&r, &data, RoutingOptions::default())
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("18 motor measurements (3 poses)")
            && e.contains("identifiable parameter combinations"),
        "{e}"
    );
    data[1].tensions = Some(vec![5.0, 5.0, 0.0, 5.0, 5.0, 5.0]);
    let e = calibrate_routing(&r, &data, RoutingOptions::default())
        .unwrap_err()
        .to_string();
    assert!(e.contains("measurement 2: cable 3 is slack"), "{e}");
    data[1].tensions = None;
    data[2].motors.pop();
    let e = calibrate_routing(&r, &data, RoutingOptions::default())
        .unwrap_err()
        .to_string();
    assert!(e.contains("measurement 3: 3 joints and 5 motors"), "{e}");
}

#[test]
fn backlash_is_recovered_from_the_motion_directions() {
    let r = robot();
    let mut truth = r.reference.clone().unwrap();
    truth.joint_offsets = vec![0.005, -0.003, 0.002];
    let b = 20e-6;
    let mut data: Vec<Measurement> = Vec::new();
    let mut prev: Option<DVector<f64>> = None;
    let mut dir = [1.0f64; 6];
    for i in 0..90 {
        let x = i as f64;
        let q = trajectory(x);
        let (m, _) = motor_positions(&r, &truth, &q, false);
        if let Some(p) = &prev {
            for c in 0..6 {
                if (m[c] - p[c]).abs() >= 1.0 {
                    dir[c] = (m[c] - p[c]).signum();
                }
            }
        }
        let motors = (0..6)
            .map(|c| m[c] - dir[c] * truth.h[c] * b / 2.0)
            .collect();
        prev = Some(m);
        data.push(Measurement {
            joints: q.to_vec(),
            motors,
            tensions: None,
        });
    }
    let opts = RoutingOptions {
        estimate_backlash: true,
        ..RoutingOptions::default()
    };
    let res = calibrate_routing(&r, &data, opts).unwrap();
    let est = res.backlash.unwrap();
    assert_eq!(res.names.len(), 144);
    assert!(est.iter().all(|e| (e - b).abs() < 0.05 * b), "{est:?}");
    // The unseen directions stay nominal: a misfit of a few um remains.
    assert!(res.rms_after < 50.0, "{}", res.rms_after);
    // Residuals taken as independent: the classical sd along each
    // direction, noise / singular value.
    for (a, sd) in res.direction_sd.iter().enumerate() {
        let classical = res.noise / res.singular_values[a];
        assert!(
            (sd / classical - 1.0).abs() < 1e-9,
            "{a}: {sd} vs {classical}"
        );
    }
    // With joint encoder noise declared, part of the residual is theirs:
    // directions the joints move get a larger sd, the others a smaller one,
    // and the fit itself is unchanged.
    let noisy = calibrate_routing(
        &r,
        &data,
        RoutingOptions {
            joint_sd: 0.01f64.to_radians(),
            ..opts
        },
    )
    .unwrap();
    assert_eq!(noisy.estimate, res.estimate);
    let ratios: Vec<f64> = (0..res.rank)
        .map(|a| noisy.direction_sd[a] / res.direction_sd[a])
        .collect();
    assert!(ratios.iter().any(|&q| q > 1.05), "{ratios:?}");
    assert!(ratios.iter().any(|&q| q < 0.95), "{ratios:?}");
}
