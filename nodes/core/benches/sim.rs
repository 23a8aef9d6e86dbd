//! Real-time factor of the simulator: one simulated second (1000 steps at
//! 1 kHz, sensors on, every unmodelled effect on) of the shipped scenarios.
//! RTF = 1 s / median time per simulated second.
//!
//! `cargo bench -p taut_core --bench sim`

use std::hint::black_box;

use criterion::Criterion;
use taut_core::model::parse_robot;
use taut_core::sim::{Simulator, parse_scenario};

fn load(name: &str) -> (taut_core::model::Robot, taut_core::sim::Scenario) {
    let dir = concat!(env!("CARGO_MANIFEST_DIR"), "/../../params/scenarios/");
    let path = format!("{dir}{name}");
    let sc = parse_scenario(&std::fs::read_to_string(&path).unwrap(), &path).unwrap();
    let robot_path = format!("{dir}{}", sc.robot);
    let robot = parse_robot(&std::fs::read_to_string(&robot_path).unwrap(), &robot_path).unwrap();
    (robot, sc)
}

fn main() {
    let mut c = Criterion::default().configure_from_args().sample_size(30);
    for name in [
        "mcdpr_parked_hold.yaml",
        "mcdpr_bases_drive.yaml",
        "irma4u_hold.yaml",
    ] {
        let (robot, sc) = load(name);
        let mut sim = Simulator::new(&robot, sc.params.clone(), &sc.initial).unwrap();
        println!("{name}: {} substeps per 1 ms step", sim.substeps());
        if name == "mcdpr_bases_drive.yaml" {
            sim.command_base(0, 0.02, 0.0).unwrap();
        }
        let label = format!("sim_one_second/{}", name.trim_end_matches(".yaml"));
        c.bench_function(&label, |b| {
            b.iter(|| {
                for _ in 0..1000 {
                    black_box(sim.step().unwrap());
                }
            })
        });
    }
    c.final_summary();
}
