//! `taut sim run`: a scenario in-process with the hold controller.

use std::path::PathBuf;
use std::time::Instant;

use clap::Subcommand;
use serde_json::json;
use taut_core::sim::parse_scenario;
use taut_core::sim::run::run_scenario;

use crate::Failure;
use crate::model_cmd::load_robot;

#[derive(Subcommand)]
pub enum SimCommand {
    /// Run a scenario file (params/scenarios/*.yaml) and print the summary.
    Run {
        #[arg(long)]
        scenario: PathBuf,
        /// Print JSON instead of text.
        #[arg(long)]
        json: bool,
    },
}

pub fn run(cmd: SimCommand) -> Result<(), Failure> {
    let SimCommand::Run { scenario, json } = cmd;
    let text = std::fs::read_to_string(&scenario)
        .map_err(|e| Failure::Input(format!("{}: {e}", scenario.display())))?;
    let sc = parse_scenario(&text, &scenario.display().to_string())
        .map_err(|e| Failure::Input(e.to_string()))?;
    let robot_path = scenario
        .parent()
        .unwrap_or(std::path::Path::new("."))
        .join(&sc.robot);
    let robot = load_robot(&robot_path)?;
    let started = Instant::now();
    let s = run_scenario(&robot, &sc).map_err(|e| match e {
        taut_core::sim::SimError::Unstable { .. } | taut_core::sim::SimError::Initial(_) => {
            Failure::Input(format!("{}: {e}", scenario.display()))
        }
        _ => Failure::Compute(e.to_string()),
    })?;
    let wall = started.elapsed().as_secs_f64();
    let value = json!({
        "scenario": s.scenario,
        "simulated_seconds": s.simulated_seconds,
        "steps": s.steps,
        "substeps": s.substeps,
        "wall_seconds": wall,
        "real_time_factor": s.simulated_seconds / wall.max(1e-9),
        "final_pose": s.final_pose,
        "max_displacement": s.max_displacement,
        "cables": s.cables.iter().map(|c| json!({
            "id": c.id, "min": c.min, "max": c.max, "mean": c.mean, "final": c.final_tension, "slack_time": c.slack_time,
        })).collect::<Vec<_>>(),
        "bases": s.bases.iter().map(|b| json!({
            "id": b.id,
            "final_pose": [b.final_pose.x, b.final_pose.y, b.final_pose.yaw],
            "localization_error": b.localization_error,
            "min_tipping_margin": b.min_tipping_margin,
            "tipping_events": b.tipping_events,
        })).collect::<Vec<_>>(),
    });
    if json {
        println!("{value}");
    } else {
        println!(
            "{}: {:.1} s simulated in {:.3} s (x{:.0}), {} substeps",
            s.scenario,
            s.simulated_seconds,
            wall,
            s.simulated_seconds / wall.max(1e-9),
            s.substeps
        );
        println!(
            "final pose {:.5?} (xyz), max displacement {:.4} m",
            s.final_pose, s.max_displacement
        );
        for c in &s.cables {
            println!(
                "cable {:>2}: tension min {:8.3} max {:8.3} mean {:8.3} final {:8.3} N, slack {:.3} s",
                c.id, c.min, c.max, c.mean, c.final_tension, c.slack_time
            );
        }
        for b in &s.bases {
            println!(
                "base {}: localization error {:.4} m, min tipping margin {:.4} m, tipping events {}",
                b.id, b.localization_error, b.min_tipping_margin, b.tipping_events
            );
        }
    }
    Ok(())
}
