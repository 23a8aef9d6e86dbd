//! `taut scenario run FILE [--no-htlca]`: the fleet in one process (planner,
//! cable loops, simulator, links) with the HTLCA paper's metrics.

use std::path::{Path, PathBuf};

use clap::Subcommand;
use serde_json::json;
use taut_core::scenario::{ClosedLoopOptions, run_closed_loop};
use taut_core::sim::parse_scenario;

use crate::Failure;
use crate::model_cmd::load_robot;

#[derive(Subcommand)]
pub enum ScenarioCommand {
    Run {
        file: PathBuf,
        /// Length-only control (the paper's "W/O HTLCA").
        #[arg(long)]
        no_htlca: bool,
        /// EE circle radius [m] (0 = hold the home pose) and period [s].
        #[arg(long, default_value_t = 0.05)]
        radius: f64,
        #[arg(long, default_value_t = 10.0)]
        period: f64,
        /// Integral time constant of HTLCA [s].
        #[arg(long, default_value_t = 0.1)]
        htlca_tau: f64,
        /// Seconds holding home before the path; metrics start after them.
        #[arg(long, default_value_t = 2.0)]
        warmup: f64,
        #[arg(long)]
        json: bool,
    },
}

pub fn run(cmd: ScenarioCommand) -> Result<(), Failure> {
    let ScenarioCommand::Run {
        file,
        no_htlca,
        radius,
        period,
        htlca_tau,
        warmup,
        json,
    } = cmd;
    let text = std::fs::read_to_string(&file)
        .map_err(|e| Failure::Input(format!("{}: {e}", file.display())))?;
    let sc = parse_scenario(&text, &file.display().to_string())
        .map_err(|e| Failure::Input(e.to_string()))?;
    let robot = load_robot(&file.parent().unwrap_or(Path::new(".")).join(&sc.robot))?;
    let mut opts = ClosedLoopOptions::new(!no_htlca, &sc.initial.pose);
    opts.circle.radius = radius;
    opts.circle.period = period;
    opts.warmup = warmup;
    opts.htlca_tau = htlca_tau;
    let m = run_closed_loop(&robot, &sc, &opts).map_err(|e| Failure::Compute(e.to_string()))?;
    let v = json!({
        "scenario": sc.name,
        "htlca": !no_htlca,
        "max_tension": m.max_tension,
        "mean_abs_tension_error": m.mean_abs_error,
        "kde_peak": m.kde_peak,
        "kde_mode": m.kde_mode,
        "kde_bandwidth": m.bandwidth,
        "slack_time": m.slack_time,
        "longest_slack": m.longest_slack,
        "tipping_events": m.tipping_events,
        "ee_tracking_error": {"mean": m.tracking_mean, "max": m.tracking_max},
        "samples": m.samples,
        "commands_lost": m.commands_lost,
        "refused_readings": m.refused_readings,
        "localization_error_max": m.localization_error_max,
    });
    if json {
        println!("{v}");
    } else {
        println!("{}", serde_json::to_string_pretty(&v).unwrap_or_default());
    }
    Ok(())
}
