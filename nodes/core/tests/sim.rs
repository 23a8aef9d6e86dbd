//! Validation of the simulator against physics and against the model's
//! statics (which the simulator does not use for its dynamics).

mod common;

use nalgebra::Vector3;
use taut_core::model::statics::gravity_wrench;
use taut_core::model::statics::{direct_static, inverse_geometrico_static};
use taut_core::model::{EulerConvention, Geometry, PlanarPose, structure_matrix};
use taut_core::sim::params::{SimParams, WinchMode};
use taut_core::sim::{Initial, SimError, Simulator, Start, WinchCommand};
use taut_core::tda::{Method, Problem, TdaSolver};

const XYZ: EulerConvention = EulerConvention::Xyz;

fn run(sim: &mut Simulator, seconds: f64) {
    let steps = (seconds / sim.params().time_step).round() as usize;
    for _ in 0..steps {
        sim.step().unwrap();
    }
}

#[test]
fn a_free_body_falls_ballistically() {
    let robot = common::robot("uacdpr_irma4u");
    let init = Initial::at_rest([0.0, 0.0, 1.0, 0.0, 0.0, 0.0], XYZ, Start::Slack(2.0));
    let mut params = SimParams::ideal();
    params.cable.drag_time = 0.0;
    let mut sim = Simulator::new(&robot, params, &init).unwrap();
    let p0 = sim.pose().position;
    run(&mut sim, 0.4);
    let t = sim.time();
    let p = sim.pose().position;
    let expected = p0 - Vector3::new(0.0, 0.0, 0.5 * robot.gravity * t * t);
    assert!(
        (p - expected).norm() < 1e-9,
        "fell to {p} instead of {expected}"
    );
    assert!(sim.tensions().iter().all(|&t| t == 0.0));
    assert!((sim.pose().rotation - nalgebra::Matrix3::identity()).norm() < 1e-12);
}

/// L0 that makes the cables carry `tensions` at `pose`: tau = EA (l - L0) / L0.
fn stretched_lengths(
    geometry: &Geometry,
    pose: &taut_core::model::Pose,
    tensions: &[f64],
    ea: f64,
) -> Vec<f64> {
    geometry
        .inverse_kinematics(pose)
        .unwrap()
        .iter()
        .zip(tensions)
        .map(|(c, t)| ea * c.length / (ea + t))
        .collect()
}

#[test]
fn position_controlled_irma_settles_at_the_inverse_geometrico_static_pose() {
    let robot = common::robot("uacdpr_irma4u");
    let params = SimParams::ideal();
    let ea = params.cable.ea;
    let mut sim = Simulator::new(
        &robot,
        params,
        &Initial::at_rest([0.0, 0.0, 0.8, 0.0, 0.0, 0.0], XYZ, Start::Equilibrium),
    )
    .unwrap();
    let geometry = Geometry::nominal(&robot);
    let target = Vector3::new(0.25, -0.15, 0.75);
    let eq =
        inverse_geometrico_static(&robot, &geometry, target, XYZ, Vector3::zeros(), None).unwrap();
    let l0 = stretched_lengths(&geometry, &eq.pose, eq.tensions.as_slice(), ea);
    for (i, l) in l0.iter().enumerate() {
        sim.command_winch(i, WinchCommand::Length(*l)).unwrap();
    }
    // The slowest swing mode decays with the drag time (1.5 s): 25 s is ~17 of them.
    run(&mut sim, 25.0);
    let pose = sim.pose();
    let dp = (pose.position - eq.pose.position).norm();
    let dr = (pose.rotation.transpose() * eq.pose.rotation - nalgebra::Matrix3::identity()).norm();
    assert!(dp < 1e-5, "settled {dp:e} m from the model's equilibrium");
    assert!(dr < 1e-4, "orientation off by {dr:e}");
    for (t, want) in sim.tensions().iter().zip(eq.tensions.iter()) {
        assert!((t - want).abs() < 0.05, "tension {t} vs model {want}");
    }

    // Without compensating the stretch, the EE sags by what elasticity explains.
    let nominal: Vec<f64> = geometry
        .inverse_kinematics(&eq.pose)
        .unwrap()
        .iter()
        .map(|c| c.length)
        .collect();
    for (i, l) in nominal.iter().enumerate() {
        sim.command_winch(i, WinchCommand::Length(*l)).unwrap();
    }
    run(&mut sim, 25.0);
    let stretch_max = eq
        .tensions
        .iter()
        .zip(&nominal)
        .map(|(t, l)| t * l / ea)
        .fold(0.0, f64::max);
    let sag = (sim.pose().position - eq.pose.position).norm();
    assert!(
        sag > 0.1 * stretch_max && sag < 5.0 * stretch_max,
        "sag {sag:e} m vs cable stretch {stretch_max:e} m"
    );
}

#[test]
fn force_controlled_irma_goes_where_the_tensions_say() {
    // Force control with set-points from the model: the EE must settle at the
    // pose of the direct static problem for those tensions.
    let robot = common::robot("uacdpr_irma4u");
    let mut params = SimParams::ideal();
    params.winch.mode = WinchMode::Force;
    let mut sim = Simulator::new(
        &robot,
        params,
        &Initial::at_rest([0.0, 0.0, 0.8, 0.0, 0.0, 0.0], XYZ, Start::Equilibrium),
    )
    .unwrap();
    let geometry = Geometry::nominal(&robot);
    let eq = inverse_geometrico_static(
        &robot,
        &geometry,
        Vector3::new(-0.2, 0.3, 0.9),
        XYZ,
        Vector3::zeros(),
        None,
    )
    .unwrap();
    for (i, t) in eq.tensions.iter().enumerate() {
        sim.command_winch(i, WinchCommand::Tension(*t)).unwrap();
    }
    run(&mut sim, 25.0);
    let ds = direct_static(
        &robot,
        &geometry,
        eq.tensions.as_slice(),
        XYZ,
        &sim.pose().zeta(XYZ),
    )
    .unwrap();
    let dp = (sim.pose().position - ds.pose.position).norm();
    assert!(dp < 1e-4, "settled {dp:e} m from the direct static pose");
    assert!((sim.pose().position - eq.pose.position).norm() < 1e-4);
    let (v, w) = sim.velocity();
    assert!(v.norm() < 1e-4 && w.norm() < 1e-3, "still moving: {v} {w}");
}

#[test]
fn mobile_robot_holds_the_tda_tensions_under_exact_geometry() {
    let robot = common::robot("mcdpr_4base_8cable");
    let mut params = SimParams::ideal();
    params.cable.ea = 2.0e4;
    params.cable.damping = 50.0;
    let pose = [0.1, 0.05, 0.45, 0.05, 0.0, 0.05];
    let mut sim = Simulator::new(
        &robot,
        params,
        &Initial::at_rest(pose, XYZ, Start::Equilibrium),
    )
    .unwrap();
    let geometry = Geometry::nominal(&robot);
    let p = taut_core::model::Pose::from_zeta(&pose, XYZ);
    let w = structure_matrix(&geometry.inverse_kinematics(&p).unwrap());
    let wrench = gravity_wrench(&robot, &p.rotation);
    let (t_min, t_max) = (robot.tension_min(), robot.tension_max());
    let tda = TdaSolver::new()
        .solve(
            &Problem {
                structure: &w,
                wrench: &wrench,
                t_min: &t_min,
                t_max: &t_max,
            },
            Method::Exact,
        )
        .unwrap();
    assert!(tda.feasible);
    run(&mut sim, 2.0);
    for (t, want) in sim.tensions().iter().zip(&tda.tensions) {
        assert!((t - want).abs() < 1e-3, "tension {t} vs TDA {want}");
    }
    assert!((sim.pose().position - p.position).norm() < 1e-6);
    assert!(
        sim.bases()
            .iter()
            .all(|b| b.tipping_margin > 0.0 && b.normal_force > 0.0),
        "{:?}",
        sim.bases()
    );
}

#[test]
fn energy_does_not_grow_in_a_free_undamped_run() {
    let robot = common::robot("uacdpr_irma4u");
    let mut params = SimParams::ideal();
    params.cable.damping = 0.0;
    params.cable.drag_time = 0.0;
    let init = Initial {
        pose: [0.1, 0.1, 0.8, 0.0, 0.0, 0.0],
        euler: XYZ,
        start: Start::Equilibrium,
        twist: [0.05, -0.03, 0.02, 0.1, 0.05, -0.1],
        winch_zero: Default::default(),
    };
    let mut sim = Simulator::new(&robot, params, &init).unwrap();
    let e0 = sim.energy();
    let mut max_dev: f64 = 0.0;
    let mut late = Vec::new();
    let mut early = Vec::new();
    for k in 0..20_000 {
        sim.step().unwrap();
        let de = sim.energy() - e0;
        max_dev = max_dev.max(de.abs());
        if k >= 18_000 {
            late.push(de);
        }
        if k < 2_000 {
            early.push(de);
        }
    }
    let kinetic0 =
        0.5 * robot.platform.mass * (0.05f64.powi(2) + 0.03f64.powi(2) + 0.02f64.powi(2));
    eprintln!("energy: e0 {e0:.6} J, max |dE| {max_dev:.3e} J (initial kinetic ~{kinetic0:.3e} J)");
    assert!(
        max_dev < 1e-2 * kinetic0.max(1e-3),
        "energy deviates by {max_dev:e} J"
    );
    let mean_late = late.iter().sum::<f64>() / late.len() as f64;
    let mean_early = early.iter().sum::<f64>() / early.len() as f64;
    eprintln!("mean dE: first 2 s {mean_early:.3e} J, last 2 s {mean_late:.3e} J");
    // Growth, not the integrator's constant shadow-energy offset (leapfrog
    // keeps a bounded offset of the order of dt^2 omega^2).
    assert!(
        mean_late - mean_early < 1e-3 * kinetic0.max(1e-3),
        "energy grows: {mean_early:e} J in the first 2 s, {mean_late:e} J after 18 s"
    );
}

#[test]
fn encoders_quantize_and_start_from_a_random_zero() {
    let robot = common::robot("uacdpr_irma4u");
    let init = Initial::at_rest([0.0, 0.0, 0.8, 0.0, 0.0, 0.0], XYZ, Start::Equilibrium);
    let params = SimParams::ideal();
    let cpm = params.winch.counts_per_metre;
    let mut sim = Simulator::new(&robot, params.clone(), &init).unwrap();
    let zero = sim.readings().encoder_counts.value.clone();
    let l0 = sim.paid_out();
    sim.command_winch(0, WinchCommand::Length(l0[0] + 0.01))
        .unwrap();
    run(&mut sim, 2.0);
    let counts = sim.readings().encoder_counts.value.clone();
    let moved = sim.paid_out()[0] - l0[0];
    assert!((moved - 0.01).abs() < 1e-6, "{moved}");
    assert_eq!(counts[0] - zero[0], (moved * cpm).round() as i64);
    for i in 1..4 {
        assert_eq!(
            counts[i] - zero[i],
            ((sim.paid_out()[i] - l0[i]) * cpm).round() as i64
        );
    }
    // The power-on zero is arbitrary and depends on the seed.
    let mut other = params;
    other.seed = 2;
    let sim2 = Simulator::new(&robot, other, &init).unwrap();
    assert_ne!(sim2.readings().encoder_counts.value, zero);
    assert!(zero.iter().any(|z| z.abs() > 1000));
    // Swivel increments start at zero and are multiples of 2 pi / 2^16.
    let q = std::f64::consts::TAU / 65536.0;
    for s in &sim.readings().swivel.value {
        assert!(((s / q) - (s / q).round()).abs() < 1e-9);
    }
}

#[test]
fn same_seed_same_run_bit_for_bit() {
    let robot = common::robot("mcdpr_4base_8cable");
    let mut params = SimParams::default();
    params.cable.ea = 2.0e4;
    params.cable.damping = 50.0;
    let init = Initial::at_rest([0.0, 0.0, 0.5, 0.0, 0.0, 0.0], XYZ, Start::Equilibrium);
    let record = |params: SimParams| {
        let mut sim = Simulator::new(&robot, params, &init).unwrap();
        sim.command_base(0, 0.1, 0.05).unwrap();
        let mut trace = Vec::new();
        for _ in 0..500 {
            let r = sim.step().unwrap();
            trace.extend(r.load_cells.value.iter().map(|v| v.to_bits()));
            trace.extend(r.encoder_counts.value.iter().map(|v| *v as u64));
            trace.extend(r.ahrs.value.iter().map(|v| v.to_bits()));
            trace.extend(sim.pose().position.iter().map(|v| v.to_bits()));
        }
        trace
    };
    let a = record(params.clone());
    let b = record(params.clone());
    assert_eq!(a, b);
    let mut other = params;
    other.seed += 1;
    assert_ne!(a, record(other));
}

#[test]
fn unstable_time_steps_are_refused_with_the_limit() {
    let robot = common::robot("mcdpr_4base_8cable");
    let mut params = SimParams::ideal();
    params.cable.ea = 3.0e5;
    params.substeps = Some(1);
    let init = Initial::at_rest([0.0, 0.0, 0.5, 0.0, 0.0, 0.0], XYZ, Start::Equilibrium);
    let err = Simulator::new(&robot, params.clone(), &init)
        .err()
        .expect("refused");
    let SimError::Unstable {
        step,
        limit,
        needed,
        ..
    } = err.clone()
    else {
        panic!("{err}")
    };
    assert!(step > limit && needed > 1, "{err}");
    assert!(err.to_string().contains("substeps"), "{err}");
    params.substeps = Some(needed);
    assert!(Simulator::new(&robot, params.clone(), &init).is_ok());
    params.substeps = None;
    let sim = Simulator::new(&robot, params, &init).unwrap();
    assert!(sim.substeps() >= needed);
}

#[test]
fn bases_drift_while_driving_and_light_bases_tip() {
    let robot = common::robot("mcdpr_4base_8cable");
    let mut params = SimParams::default();
    params.cable.ea = 2.0e4;
    params.cable.damping = 50.0;
    let init = Initial::at_rest([0.0, 0.0, 0.5, 0.0, 0.0, 0.0], XYZ, Start::Equilibrium);
    let mut sim = Simulator::new(&robot, params.clone(), &init).unwrap();
    // Parked with placement errors of ~5 mm: the bases are not where the nominal file says.
    let placement: Vec<f64> = sim
        .bases()
        .iter()
        .zip(&robot.bases)
        .map(|(b, n)| (b.pose.x - n.pose.x).hypot(b.pose.y - n.pose.y))
        .collect();
    assert!(
        placement.iter().all(|&e| e < 0.03) && placement.iter().any(|&e| e > 5e-4),
        "{placement:?}"
    );
    // Drive base 0 backwards (away from the EE) by 5 cm.
    sim.command_base(0, -0.05, 0.0).unwrap();
    run(&mut sim, 1.0);
    sim.command_base(0, 0.0, 0.0).unwrap();
    run(&mut sim, 0.5);
    let b = sim.bases()[0];
    let loc_err = (b.pose.x - b.odometry.x).hypot(b.pose.y - b.odometry.y);
    let driven = (b.pose.x - robot.bases[0].pose.x).hypot(b.pose.y - robot.bases[0].pose.y);
    assert!(driven > 0.03 && driven < 0.07, "{driven}");
    assert!(loc_err > 1e-4, "odometry must not be perfect: {loc_err}");

    // A 50 g base cannot hold its cables.
    let mut light = robot.clone();
    light.bases[0].mass = 0.05;
    let sim = Simulator::new(&light, params, &init).unwrap();
    assert!(
        sim.bases()[0].tipping_margin < 0.0 || sim.bases()[0].normal_force <= 0.0,
        "{:?}",
        sim.bases()[0]
    );
}

#[test]
fn wheel_odometry_misses_the_slip_toward_the_pull() {
    let robot = common::robot("mcdpr_4base_8cable");
    let mut params = SimParams::default();
    params.cable.ea = 2.0e4;
    params.cable.damping = 50.0;
    params.bases.slip = 0.05;
    params.bases.odometry_noise = 0.0;
    let init = Initial::at_rest([0.0, 0.0, 0.5, 0.0, 0.0, 0.0], XYZ, Start::Equilibrium);
    let mut sim = Simulator::new(&robot, params, &init).unwrap();
    let start: Vec<(PlanarPose, PlanarPose)> =
        sim.bases().iter().map(|b| (b.pose, b.odometry)).collect();
    let drive = |sim: &mut Simulator, v: f64| {
        for b in 0..4 {
            sim.command_base(b, v, 0.0).unwrap();
        }
    };
    // Out (backwards, against the cables' pull toward the EE) and back.
    drive(&mut sim, -0.05);
    run(&mut sim, 1.0);
    // The wheels report the commanded speed; the bases do not do it.
    for b in 0..4 {
        assert_eq!(sim.readings().odometry.value[b].1, -0.05);
        assert!(sim.bases()[b].speed != -0.05);
    }
    drive(&mut sim, 0.05);
    run(&mut sim, 1.0);
    drive(&mut sim, 0.0);
    run(&mut sim, 0.2);
    // Odometry is back where it started; every base crept toward the pull
    // (it lost distance going out and gained it coming back).
    let r = |p: PlanarPose| p.x.hypot(p.y);
    let mut crept = Vec::new();
    for (b, (pose, odo)) in sim.bases().iter().zip(&start) {
        assert!((b.odometry.x - odo.x).hypot(b.odometry.y - odo.y) < 1e-9);
        crept.push(r(*pose) - r(b.pose));
    }
    assert!(crept.iter().all(|&c| c > 0.0), "{crept:?}");
    assert!(crept.iter().any(|&c| c > 1e-3), "{crept:?}");
}

/// The site (`site: {floor, obstacles}`): a base driving into an obstacle
/// stops at it, wheels and all, and says what blocked it; a cable through
/// an obstacle is reported, cable by cable.
#[test]
fn a_base_stops_at_an_obstacle_and_a_cable_through_one_is_reported() {
    use taut_core::task::site::{Block, Obstacle, Site};
    let robot = common::robot("mcdpr_4base_8cable");
    let mut params = SimParams::default();
    params.cable.ea = 2.0e4;
    params.cable.damping = 50.0;
    (
        params.bases.placement_error,
        params.bases.placement_yaw_error,
    ) = (0.0, 0.0);
    (params.bases.slip, params.bases.odometry_noise) = (0.0, 0.0);
    let square = |x0: f64, y0: f64, side: f64, height: f64| Obstacle {
        polygon: vec![
            [x0, y0],
            [x0 + side, y0],
            [x0 + side, y0 + side],
            [x0, y0 + side],
        ],
        height,
    };
    // Behind base 1 (at (0.8, -0.8), facing the centre): its footprint's
    // back edge is 0.15 m from its centre along the diagonal, the box's
    // corner 0.283 m: 0.133 m to go.
    params.site = Site {
        floor: None,
        obstacles: vec![square(1.0, -1.2, 0.2, 0.5)],
    };
    let init = Initial::at_rest([0.0, 0.0, 0.5, 0.0, 0.0, 0.0], XYZ, Start::Equilibrium);
    let mut sim = Simulator::new(&robot, params.clone(), &init).unwrap();
    sim.command_base(0, -0.05, 0.0).unwrap();
    run(&mut sim, 4.0);
    let b = sim.bases()[0];
    let start = robot.bases[0].pose;
    let driven = (b.pose.x - start.x).hypot(b.pose.y - start.y);
    assert!((driven - 0.133).abs() < 0.003, "{driven}");
    assert_eq!(b.blocked, Some(Block::Obstacle(0)), "{b:?}");
    assert_eq!((b.speed, b.wheel_speed), (0.0, 0.0));
    let counted = (b.odometry.x - start.x).hypot(b.odometry.y - start.y);
    assert!(
        (counted - driven).abs() < 1e-3,
        "{counted} against {driven}"
    );
    // Driving away again is free.
    sim.command_base(0, 0.05, 0.0).unwrap();
    run(&mut sim, 0.5);
    assert_eq!(sim.bases()[0].blocked, None);
    // A tall box between base 1 and the EE: base 1's two cables run
    // through it, the others not.
    params.site.obstacles = vec![square(0.3, -0.6, 0.3, 1.5)];
    let mut sim = Simulator::new(&robot, params, &init).unwrap();
    assert!(sim.cable_obstacles().iter().all(|c| c.is_none()));
    sim.step().unwrap();
    let through: Vec<usize> = (sim.cable_obstacles().iter().enumerate())
        .filter_map(|(c, o)| o.map(|k| (c, k)))
        .map(|(c, k)| {
            assert_eq!(k, 0);
            c
        })
        .collect();
    assert_eq!(through, vec![0, 1]);
}
