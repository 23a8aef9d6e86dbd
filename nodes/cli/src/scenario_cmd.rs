//! `taut scenario run FILE [--no-htlca]`: the fleet in one process (planner,
//! cable loops, simulator, links) with the HTLCA paper's metrics;
//! `taut scenario sweep FILE`: HTLCA vs length-only over localization error,
//! delay and cable stiffness, as a markdown table.

use std::path::{Path, PathBuf};

use clap::{Args, Subcommand};
use serde_json::json;
use taut_core::model::Robot;
use taut_core::scenario::{ClosedLoopOptions, Metrics, Trace, kde_curve, run_closed_loop_traced};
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
    /// Bound of HTLCA's length correction [m].
    #[arg(long, default_value_t = taut_core::control::htlca::DEFAULT_MAX_CORRECTION)]
    htlca_max_correction: f64,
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
    #[arg(long, default_value_t = taut_core::scenario::DEFAULT_CONTROL_TIME)]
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
    /// Runs the scenario with HTLCA and length-only and writes an HTML report
    /// with SVG charts (target vs measured tension per cable, tension error
    /// over time, KDE of the error), like the HTLCA paper's Figs. 8-13.
    Report {
        file: PathBuf,
        #[arg(long)]
        out: PathBuf,
        #[command(flatten)]
        overrides: Overrides,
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
    simulate_traced(robot, sc, o, htlca, 0).map(|(m, _)| m)
}

fn simulate_traced(
    robot: &Robot,
    sc: &Scenario,
    o: &Overrides,
    htlca: bool,
    every: usize,
) -> Result<(Metrics, Trace), Failure> {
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
    if !(o.htlca_max_correction.is_finite() && o.htlca_max_correction > 0.0) {
        return Err(Failure::Input(format!(
            "--htlca-max-correction: {} is not positive",
            o.htlca_max_correction
        )));
    }
    opts.htlca_max_correction = o.htlca_max_correction;
    opts.control_time = o.control_time;
    run_closed_loop_traced(robot, &sc, &opts, every).map_err(|e| Failure::Compute(e.to_string()))
}

fn report(robot: &Robot, sc: &Scenario, o: &Overrides, out: &Path) -> Result<(), Failure> {
    // Base loop at 500 Hz: every 10th sample = 50 Hz in the charts.
    let (mh, th) = simulate_traced(robot, sc, o, true, 10)?;
    let (ml, tl) = simulate_traced(robot, sc, o, false, 10)?;
    let rows = vec![
        ("max tension [N]", mh.max_tension, ml.max_tension),
        ("mean |T_TDA - T| [N]", mh.mean_abs_error, ml.mean_abs_error),
        ("KDE peak [1/N]", mh.kde_peak, ml.kde_peak),
        (
            "longest time below T_min [s]",
            mh.longest_slack,
            ml.longest_slack,
        ),
        (
            "tipping events",
            mh.tipping_events as f64,
            ml.tipping_events as f64,
        ),
        (
            "EE tracking error, max [m]",
            mh.tracking_max,
            ml.tracking_max,
        ),
    ];
    let intro = format!(
        "In-process fleet (taut_core::scenario), seed {seed}, {dur} s (metrics after a {warm} s warm-up).",
        seed = sc.params.seed,
        dur = sc.duration,
        warm = o.warmup
    );
    let cables: Vec<u32> = robot.cables.iter().map(|c| c.id).collect();
    write_report(
        out,
        &sc.name,
        &intro,
        &rows,
        &cables,
        [(&th, &mh.errors), (&tl, &ml.errors)],
    )?;
    println!(
        "{}",
        json!({"report": out.display().to_string(), "htlca_mean_error": mh.mean_abs_error, "length_only_mean_error": ml.mean_abs_error})
    );
    Ok(())
}

/// The HTML report of an HTLCA run against a length-only one, like the
/// HTLCA paper's Figs. 8-13: a table of `rows` (metric, HTLCA, length-only),
/// target vs measured tension per cable, the error over time, the KDE of
/// the error. `runs` = (trace, every error sample) of HTLCA, length-only.
pub fn write_report(
    out: &Path,
    name: &str,
    intro: &str,
    rows: &[(&str, f64, f64)],
    cables: &[u32],
    runs: [(&Trace, &Vec<f64>); 2],
) -> Result<(), Failure> {
    use crate::report::{Series, line_chart};
    let [(th, errors_h), (tl, errors_l)] = runs;
    let mut html = format!(
        "<!doctype html><html><head><meta charset=\"utf-8\"><title>taut report: {name}</title>\
         <style>body{{font-family:sans-serif;max-width:1000px;margin:auto}}table{{border-collapse:collapse}}td,th{{border:1px solid #ccc;padding:4px 8px}}</style></head><body>\
         <h1>Scenario {name}: HTLCA vs length-only</h1><p>{intro} \
         T_measured = load cell, T_TDA = the command's tension. KDE: Gaussian, Silverman bandwidth.</p>"
    );
    let row = |label: &str, a: f64, b: f64| {
        let change = if b != 0.0 {
            format!("{:+.1} %", 100.0 * (a / b - 1.0))
        } else {
            "-".into()
        };
        format!("<tr><td>{label}</td><td>{a:.4}</td><td>{b:.4}</td><td>{change}</td></tr>")
    };
    html += "<table><tr><th>metric</th><th>HTLCA</th><th>length-only</th><th>change</th></tr>";
    for (label, a, b) in rows {
        html += &row(label, *a, *b);
    }
    html += "</table>";
    html += "<h2>Target vs measured tension</h2>";
    for (c, id) in cables.iter().enumerate() {
        html += &line_chart(
            &format!("cable {id}"),
            "time [s]",
            "tension [N]",
            &[
                Series {
                    label: "T_TDA (HTLCA run)",
                    color: "#444",
                    dashed: true,
                    x: &th.time,
                    y: &th.target[c],
                },
                Series {
                    label: "HTLCA",
                    color: "#1f77b4",
                    dashed: false,
                    x: &th.time,
                    y: &th.measured[c],
                },
                Series {
                    label: "length-only",
                    color: "#d62728",
                    dashed: false,
                    x: &tl.time,
                    y: &tl.measured[c],
                },
            ],
        );
    }
    let mean_err = |t: &Trace| -> Vec<f64> {
        (0..t.time.len())
            .map(|k| {
                t.target
                    .iter()
                    .zip(&t.measured)
                    .map(|(a, b)| (a[k] - b[k]).abs())
                    .sum::<f64>()
                    / t.target.len() as f64
            })
            .collect()
    };
    let (eh, el) = (mean_err(th), mean_err(tl));
    html += "<h2>Tension error over time</h2>";
    html += &line_chart(
        "mean over cables of |T_TDA - T|",
        "time [s]",
        "error [N]",
        &[
            Series {
                label: "HTLCA",
                color: "#1f77b4",
                dashed: false,
                x: &th.time,
                y: &eh,
            },
            Series {
                label: "length-only",
                color: "#d62728",
                dashed: false,
                x: &tl.time,
                y: &el,
            },
        ],
    );
    let (lo, hi) = errors_h
        .iter()
        .chain(errors_l.iter())
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), &v| {
            (a.min(v), b.max(v))
        });
    let grid: Vec<f64> = (0..=300)
        .map(|k| lo + (hi - lo) * k as f64 / 300.0)
        .collect();
    let (kh, kl) = (kde_curve(errors_h, &grid), kde_curve(errors_l, &grid));
    html += "<h2>KDE of the tension error</h2>";
    html += &line_chart(
        "density of T_TDA - T",
        "error [N]",
        "density [1/N]",
        &[
            Series {
                label: "HTLCA",
                color: "#1f77b4",
                dashed: false,
                x: &grid,
                y: &kh,
            },
            Series {
                label: "length-only",
                color: "#d62728",
                dashed: false,
                x: &grid,
                y: &kl,
            },
        ],
    );
    html += "</body></html>\n";
    if let Some(dir) = out.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir)
            .map_err(|e| Failure::Input(format!("{}: {e}", dir.display())))?;
    }
    std::fs::write(out, html).map_err(|e| Failure::Input(format!("{}: {e}", out.display())))?;
    Ok(())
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
        ScenarioCommand::Report {
            file,
            out,
            overrides,
        } => {
            let (robot, sc) = load(&file)?;
            report(&robot, &sc, &overrides, &out)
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
