//! `taut scenario run FILE [--no-htlca]`: the fleet in one process (planner,
//! cable loops, simulator, links) with the HTLCA paper's metrics;
//! `taut scenario sweep FILE`: HTLCA vs length-only over localization error,
//! delay and cable stiffness, as a markdown table.

use std::path::{Path, PathBuf};

use clap::{Args, Subcommand};
use serde_json::json;
use taut_core::model::Robot;
use taut_core::scenario::{ClosedLoopOptions, Metrics, run_closed_loop};
use taut_core::sim::{Scenario, parse_scenario};

use crate::Failure;
use crate::model_cmd::load_robot;

#[derive(Args, Clone)]
pub struct Overrides {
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
    /// Override the scenario's link delay [s], jitter [s], loss rate.
    #[arg(long)]
    delay: Option<f64>,
    #[arg(long)]
    jitter: Option<f64>,
    #[arg(long)]
    loss: Option<f64>,
    /// Override the bases' placement error (sigma per axis) [m].
    #[arg(long)]
    placement_error: Option<f64>,
    /// Control time of each command [s].
    #[arg(long, default_value_t = 0.02)]
    control_time: f64,
    /// Override the cable stiffness EA [N].
    #[arg(long)]
    ea: Option<f64>,
}

#[derive(Subcommand)]
pub enum ScenarioCommand {
    Run {
        file: PathBuf,
        /// Length-only control (the paper's "W/O HTLCA").
        #[arg(long)]
        no_htlca: bool,
        #[command(flatten)]
        overrides: Overrides,
        #[arg(long)]
        json: bool,
    },
    /// HTLCA vs length-only over placement error 0-100 mm, delay 0-50 ms and
    /// two cable stiffnesses; prints a markdown table.
    Sweep {
        file: PathBuf,
        #[command(flatten)]
        overrides: Overrides,
    },
}

fn load(file: &Path) -> Result<(Robot, Scenario), Failure> {
    let text = std::fs::read_to_string(file)
        .map_err(|e| Failure::Input(format!("{}: {e}", file.display())))?;
    let sc = parse_scenario(&text, &file.display().to_string())
        .map_err(|e| Failure::Input(e.to_string()))?;
    let robot = load_robot(&file.parent().unwrap_or(Path::new(".")).join(&sc.robot))?;
    Ok((robot, sc))
}

fn check(name: &str, v: Option<f64>, max: f64) -> Result<(), Failure> {
    match v {
        Some(x) if !(x.is_finite() && (0.0..max).contains(&x)) => Err(Failure::Input(format!(
            "--{name}: {x} is outside [0, {max})"
        ))),
        _ => Ok(()),
    }
}

fn simulate(robot: &Robot, sc: &Scenario, o: &Overrides, htlca: bool) -> Result<Metrics, Failure> {
    check("delay", o.delay, 10.0)?;
    check("jitter", o.jitter, 10.0)?;
    check("loss", o.loss, 1.0)?;
    check("placement-error", o.placement_error, 1.0)?;
    let mut sc = sc.clone();
    let link = &mut sc.params.link;
    link.delay = o.delay.unwrap_or(link.delay);
    link.jitter = o.jitter.unwrap_or(link.jitter);
    link.loss = o.loss.unwrap_or(link.loss);
    sc.params.bases.placement_error = o.placement_error.unwrap_or(sc.params.bases.placement_error);
    if let Some(ea) = o.ea {
        if !(ea.is_finite() && ea > 0.0) {
            return Err(Failure::Input(format!("--ea: {ea} is not positive")));
        }
        sc.params.cable.ea = ea;
    }
    let mut opts = ClosedLoopOptions::new(htlca, &sc.initial.pose);
    opts.circle.radius = o.radius;
    opts.circle.period = o.period;
    opts.warmup = o.warmup;
    opts.htlca_tau = o.htlca_tau;
    opts.control_time = o.control_time;
    run_closed_loop(robot, &sc, &opts).map_err(|e| Failure::Compute(e.to_string()))
}

pub fn run(cmd: ScenarioCommand) -> Result<(), Failure> {
    match cmd {
        ScenarioCommand::Run {
            file,
            no_htlca,
            overrides,
            json,
        } => {
            let (robot, sc) = load(&file)?;
            let m = simulate(&robot, &sc, &overrides, !no_htlca)?;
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
        ScenarioCommand::Sweep { file, overrides } => {
            let (robot, sc) = load(&file)?;
            println!(
                "| EA [N] | placement sigma [mm] | delay [ms] | mean err HTLCA / length-only [N] | change | max T HTLCA / length-only [N] | change | longest slack HTLCA [ms] | tipping HTLCA / length-only |"
            );
            println!("|---|---|---|---|---|---|---|---|---|");
            let base_ea = sc.params.cable.ea;
            for ea in [base_ea, 4.0 * base_ea] {
                for placement in [0.0, 0.005, 0.02, 0.05, 0.1] {
                    for delay in [0.0, 0.01, 0.05] {
                        let o = Overrides {
                            ea: Some(ea),
                            placement_error: Some(placement),
                            delay: Some(delay),
                            jitter: Some(if delay > 0.0 { 0.2 * delay } else { 0.0 }),
                            ..overrides.clone()
                        };
                        let row = |r: Result<Metrics, Failure>| r.ok();
                        let (h, l) = (
                            row(simulate(&robot, &sc, &o, true)),
                            row(simulate(&robot, &sc, &o, false)),
                        );
                        let cell = |m: &Option<Metrics>, f: fn(&Metrics) -> f64| {
                            m.as_ref()
                                .map_or("fails".to_string(), |m| format!("{:.3}", f(m)))
                        };
                        let change = |f: fn(&Metrics) -> f64| match (&h, &l) {
                            (Some(a), Some(b)) if f(b) > 0.0 => {
                                format!("{:+.0} %", 100.0 * (f(a) / f(b) - 1.0))
                            }
                            _ => "-".into(),
                        };
                        println!(
                            "| {ea:.0} | {:.0} | {:.0} | {} / {} | {} | {} / {} | {} | {} | {} / {} |",
                            placement * 1e3,
                            delay * 1e3,
                            cell(&h, |m| m.mean_abs_error),
                            cell(&l, |m| m.mean_abs_error),
                            change(|m| m.mean_abs_error),
                            cell(&h, |m| m.max_tension),
                            cell(&l, |m| m.max_tension),
                            change(|m| m.max_tension),
                            h.as_ref()
                                .map_or("-".into(), |m| format!("{:.0}", m.longest_slack * 1e3)),
                            h.as_ref()
                                .map_or("-".into(), |m| m.tipping_events.to_string()),
                            l.as_ref()
                                .map_or("-".into(), |m| m.tipping_events.to_string()),
                        );
                    }
                }
            }
            Ok(())
        }
    }
}
