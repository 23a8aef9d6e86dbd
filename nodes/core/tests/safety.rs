//! The fleet's safety: pretensioning at start-up (nothing trips), the
//! emergency stop (every winch holds, the drive stops, latched until
//! released), a base's own trips raising the fleet's stop; through the
//! base core and the in-process fleet of the nodes' cores.

mod common;

use taut_core::control::cable_loop::Command;
use taut_core::control::supervisor::StopCause;
use taut_core::node::base::{BaseCore, BaseEvent, BaseInputs, BaseSummary, ImuIn, WinchState};
use taut_core::node::fleet::{FleetOptions, FleetRun, fleet_params, run};
use taut_core::sim::params::LoadCellFault;
use taut_core::sim::{Scenario, parse_scenario};
use taut_core::time::Stamp;

fn stamp_at(s: f64) -> Stamp {
    Stamp::from_secs(s)
}

fn scenario(name: &str, duration: f64) -> Scenario {
    let path = common::repo_root().join(format!("params/scenarios/{name}.yaml"));
    let mut sc = parse_scenario(
        &std::fs::read_to_string(&path).unwrap(),
        &path.display().to_string(),
    )
    .unwrap();
    sc.duration = duration;
    sc
}

fn fleet(sc: &Scenario, emergency_stop: Vec<(f64, bool)>) -> FleetRun {
    let robot = common::robot("mcdpr_4base_8cable");
    let opts = FleetOptions {
        htlca: true,
        paths: true,
        emergency_stop,
        ..Default::default()
    };
    let params = fleet_params("scenario.yaml", "robot.yaml", sc, &robot, &opts);
    run(sc, &robot, &params, 0).unwrap()
}

#[test]
fn a_fleet_starts_by_pretensioning_inside_the_bounds() {
    // The simulator starts from the bases' real placement (cables held at
    // their equilibrium there, not stretched to the nominal geometry); the
    // master ramps from the measured tensions to the TDA's.
    for name in ["mcdpr_parked_hold", "mcdpr_moving"] {
        let r = fleet(&scenario(name, 6.0), vec![]);
        let t_max = r.sim.tension_max.iter().fold(0.0, |a: f64, &b| a.max(b));
        let t_min = r
            .sim
            .tension_min
            .iter()
            .fold(f64::MAX, |a: f64, &b| a.min(b));
        eprintln!(
            "{name}: whole run {t_min:.3}..{t_max:.3} N, pretensioned after {:?}",
            r.master.pretensioned_after
        );
        // The robot's bounds: [0.5, 5] N, from t = 0.
        assert!(t_max <= 5.0 && t_min >= 0.5, "{name}: {t_min}..{t_max}");
        let after = r.master.pretensioned_after.expect("pretensioned");
        assert!((1.0..3.0).contains(&after), "{name}: {after}");
        assert!(r.bases.iter().all(|b| b.stops.is_empty()), "{name}");
    }
}

#[test]
fn the_emergency_stop_holds_the_fleet_until_released() {
    let r = fleet(
        &scenario("mcdpr_parked_hold", 10.0),
        vec![(4.0, true), (6.0, false)],
    );
    assert_eq!(r.master.emergency_stops, vec![(4.0, Some(6.0))]);
    for b in &r.bases {
        assert_eq!(b.stops.len(), 1, "{b:?}");
        assert_eq!(b.stops[0].cause, StopCause::EmergencyStop);
        assert_eq!(
            (b.stops[0].at.secs(), b.stops[0].released.map(Stamp::secs)),
            (4.0, Some(6.0))
        );
        assert!(!b.stopped_at_end);
        // The master's commands of those 2 s came and were ignored (at 10
        // Hz minus the link's losses), and none counts as lost.
        assert!(b.commands_ignored > 15, "{}", b.commands_ignored);
        assert_eq!(b.commands_lost, 0);
    }
    assert_held_in_bounds_and_resumed(&r);
}

/// Held, the cables stay inside their bounds ([0.5, 5] N), and the circle
/// resumes.
fn assert_held_in_bounds_and_resumed(r: &FleetRun) {
    let t_max = r.sim.tension_max.iter().fold(0.0, |a: f64, &b| a.max(b));
    let t_min = r
        .sim
        .tension_min
        .iter()
        .fold(f64::MAX, |a: f64, &b| a.min(b));
    assert!(t_max <= 5.0 && t_min >= 0.5, "{t_min}..{t_max}");
    assert!(r.metrics.ee_tracking_error.max < 0.02, "{:?}", r.metrics);
}

#[test]
fn a_base_s_own_trip_stops_the_fleet_until_released_then_every_base_resumes() {
    // Cable 3's load cell reads 6 N high for 0.5 s (T_max 5 N, trip after
    // 0.2 s out of band); `taut estop --release` at 7 s.
    let mut sc = scenario("mcdpr_parked_hold", 10.0);
    sc.params.sensors.load_cell_faults.push(LoadCellFault {
        cable: 3,
        from: 5.0,
        until: 5.5,
        add: 6.0,
    });
    let r = fleet(&sc, vec![(7.0, false)]);
    let own = |b: &&BaseSummary| {
        b.stops
            .iter()
            .any(|s| matches!(s.cause, StopCause::TensionHigh { cable: 3, .. }))
    };
    assert_eq!(r.bases.iter().filter(own).count(), 1, "{:?}", r.bases);
    let tripped = r.bases.iter().find(own).unwrap().stops[0].at.secs();
    assert!((5.2..5.25).contains(&tripped), "{tripped}");
    // The master stopped with the base's raise, within the link's delay.
    let [(at, released)] = r.master.emergency_stops[..] else {
        panic!("{:?}", r.master.emergency_stops)
    };
    assert!((tripped..tripped + 0.2).contains(&at), "{at}");
    assert_eq!(released, Some(7.0));
    for b in &r.bases {
        assert!(
            !b.stops.is_empty() && b.stops[0].at.secs() < tripped + 0.01,
            "{b:?}"
        );
        assert!(
            b.stops
                .iter()
                .all(|s| s.released.map(Stamp::secs) == Some(7.0)),
            "{b:?}"
        );
        assert!(!b.stopped_at_end);
        assert!(b.commands_ignored > 10, "{}", b.commands_ignored);
    }
    // Held on the faulty reading, the true tensions stayed in bounds.
    assert_held_in_bounds_and_resumed(&r);
}

/// Base 1 of the parked scenario, its params as `taut fleet run` gives.
fn base_core() -> BaseCore {
    let robot = common::robot("mcdpr_4base_8cable");
    let sc = scenario("mcdpr_parked_hold", 6.0);
    let opts = FleetOptions {
        htlca: true,
        ..Default::default()
    };
    let fp = fleet_params("scenario.yaml", "robot.yaml", &sc, &robot, &opts);
    fp.base_core(0, &robot).unwrap()
}

fn state(t: f64, tensions: [f64; 2]) -> WinchState {
    WinchState {
        stamp: stamp_at(t),
        position: vec![0.0, 0.0],
        effort: tensions.to_vec(),
    }
}

fn command(core: &BaseCore, t: f64, sequence: u64, offset: f64) -> Command {
    Command {
        stamp: stamp_at(t),
        sequence,
        lengths: core.winch_origin().iter().map(|l| l + offset).collect(),
        tensions: vec![2.0, 2.0],
        control_time: 0.1,
        drive_from: None,
        assumed: None,
    }
}

#[test]
fn a_stopped_base_holds_its_winches_and_ignores_commands() {
    let mut core = base_core();
    let dt = 0.002;
    let mut set_points = Vec::new();
    for k in 0..2000u64 {
        let t = k as f64 * dt;
        // A new command every 50 ms, each 1 mm longer.
        let cmds = if k % 25 == 0 {
            vec![command(&core, t, k / 25 + 1, 1e-3 * (k / 25) as f64)]
        } else {
            vec![]
        };
        let out = core.step(
            BaseInputs {
                commands: &cmds,
                winch: &[state(t, [2.0, 2.0])],
                emergency_stop: match k {
                    500 => Some(true),
                    1500 => Some(false),
                    _ => None,
                },
                ..Default::default()
            },
            stamp_at(t),
        );
        if k == 500 {
            assert!(
                out.events
                    .contains(&BaseEvent::Stopped(StopCause::EmergencyStop))
            );
            // Its own e-stop is not raised again.
            assert!(!out.raised_stop);
        }
        if (500..1500).contains(&k) {
            assert_eq!(out.drive, Some((0.0, 0.0)), "step {k}");
        }
        set_points.push(out.winch.clone().unwrap());
    }
    // Frozen from the stop to the release, moving before and after.
    assert!(set_points[500..1500].iter().all(|s| s == &set_points[500]));
    assert!(set_points[400] != set_points[499]);
    assert!(set_points[1999] != set_points[1500]);
    let s = core.summary(stamp_at(4.0));
    assert_eq!(s.stops.len(), 1);
    assert!(s.commands_ignored >= 39, "{}", s.commands_ignored);
}

#[test]
fn a_base_trips_on_its_tensions_and_tilt_and_raises_the_fleet_stop() {
    // T_max 5 N for longer than 0.2 s.
    let mut core = base_core();
    let dt = 0.002;
    let mut tripped = None;
    for k in 0..400u64 {
        let t = k as f64 * dt;
        let tension = if t < 0.3 { 2.0 } else { 6.0 };
        let cmds = if k == 0 {
            vec![command(&core, t, 1, 0.0)]
        } else {
            vec![]
        };
        let out = core.step(
            BaseInputs {
                commands: &cmds,
                winch: &[state(t, [tension, 2.0])],
                ..Default::default()
            },
            stamp_at(t),
        );
        if out.raised_stop {
            tripped = Some((t, out.events.clone()));
            break;
        }
    }
    let (at, events) = tripped.expect("a trip");
    assert!((0.5..0.52).contains(&at), "{at}");
    assert!(events.iter().any(|e| matches!(
        e,
        BaseEvent::Stopped(StopCause::TensionHigh { cable: 1, .. })
    )));

    // A base rolled 0.3 rad (limit 0.26).
    let mut core = base_core();
    let roll: f64 = 0.3;
    let q = [(roll / 2.0).sin(), 0.0, 0.0, (roll / 2.0).cos()];
    let out = core.step(
        BaseInputs {
            winch: &[state(0.0, [2.0, 2.0])],
            imu: &[ImuIn {
                stamp: stamp_at(0.0),
                gyro_z: 0.0,
                orientation: Some(q),
            }],
            ..Default::default()
        },
        stamp_at(0.0),
    );
    assert!(out.raised_stop);
    assert!(
        out.events
            .iter()
            .any(|e| matches!(e, BaseEvent::Stopped(StopCause::Tilt { .. })))
    );
    // Latched: a level base stays stopped until the release.
    let level = ImuIn {
        stamp: stamp_at(0.1),
        gyro_z: 0.0,
        orientation: Some([0.0, 0.0, 0.0, 1.0]),
    };
    core.step(
        BaseInputs {
            imu: &[level],
            ..Default::default()
        },
        stamp_at(0.1),
    );
    assert!(core.stopped().is_some());
    // The base holds the fleet's stop raised until the release lowers it.
    let out = core.step(
        BaseInputs {
            imu: &[level],
            ..Default::default()
        },
        stamp_at(0.15),
    );
    assert!(out.raised_stop);
    let out = core.step(
        BaseInputs {
            emergency_stop: Some(false),
            ..Default::default()
        },
        stamp_at(0.2),
    );
    assert!(!out.raised_stop);
    assert!(out.events.contains(&BaseEvent::Released));
    assert!(core.stopped().is_none());
}
