//! `taut scenario run FILE [--no-htlca]`: the fleet in one process (planner,
//! cable loops, simulator, links) with the HTLCA paper's metrics;
//! `taut scenario sweep FILE`: HTLCA vs length-only over localization error,
//! delay and cable stiffness, as a markdown table.

use std::path::{Path, PathBuf};

use clap::{Args, Subcommand};
use serde_json::json;
use taut_core::metrics::{Metrics, Trace, kde_curve};
use taut_core::model::Robot;
use taut_core::node::fleet::{
    self, FleetError, FleetOptions, FleetRun, Starvation, TaskResult, fleet_params,
};
use taut_core::node::task_run::TaskRefusal;
use taut_core::sim::{PulleyModel, Scenario, parse_scenario};
use taut_core::task::Task;

use crate::Failure;
use crate::model_cmd::load_robot;
use crate::plan_cmd::read_task;

#[derive(Args, Clone)]
pub struct Overrides {
    /// EE circle radius [m] (0 = hold the home pose) and period [s]
    /// (default: the master's, 0.05 m and 10 s).
    #[arg(long)]
    radius: Option<f64>,
    #[arg(long)]
    period: Option<f64>,
    /// Integral time constant of HTLCA [s] (the base's default: 0.05).
    #[arg(long)]
    htlca_tau: Option<f64>,
    /// Time constant of the master's EE pose feedback from the cables'
    /// lengths [s] (0: off; the master's default).
    #[arg(long)]
    ee_feedback_tau: Option<f64>,
    /// Bound of HTLCA's length correction [m].
    #[arg(long)]
    htlca_max_correction: Option<f64>,
    /// HTLCA's second integral, by the time of its zero [s] (0: none).
    #[arg(long)]
    htlca_ramp_time: Option<f64>,
    /// HTLCA's drive feed-forward, by its memory of driving time [s] (0:
    /// none; the base's default: 5).
    #[arg(long)]
    htlca_drive_memory: Option<f64>,
    /// The bases' playback smoothing of the command stream [s] (0: exact;
    /// the base's default: 0.02).
    #[arg(long)]
    command_smoothing: Option<f64>,
    /// The fleet's emergency stop at this time [s] (as `taut estop`).
    #[arg(long)]
    estop_at: Option<f64>,
    /// Its release at this time [s] (as `taut estop --release`).
    #[arg(long, requires = "estop_at")]
    estop_release_at: Option<f64>,
    /// Starve this base (its id) of CPU: it misses its steps for 5-40 ms
    /// every 50-350 ms, as on a busy host (docs/TASKS.md).
    #[arg(long)]
    starve_base: Option<u32>,
    /// Seconds the master holds home after its first command before the
    /// path; metrics start after them (the master's default: 2).
    #[arg(long, alias = "warmup")]
    hold_time: Option<f64>,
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
    /// Override the scenario's seed (its placement, geometry and sensor
    /// draws).
    #[arg(long)]
    seed: Option<u32>,
    /// Control time of each command [s] (the master's default: 10/rate).
    #[arg(long)]
    control_time: Option<f64>,
    /// Override the cable stiffness EA [N].
    #[arg(long)]
    ea: Option<f64>,
    /// Override the exit pulleys' friction coefficient and model
    /// (stick-slip or smooth).
    #[arg(long)]
    pulley_friction: Option<f64>,
    #[arg(long)]
    pulley_model: Option<String>,
    /// Bases without the friction-aware tension estimate (the paper's loop).
    #[arg(long)]
    no_friction_estimate: bool,
    /// The friction coefficient the bases' estimate starts from.
    #[arg(long)]
    friction_mu: Option<f64>,
}

#[derive(Subcommand)]
pub enum ScenarioCommand {
    /// The fleet in one process (the nodes' cores through the link model)
    /// with the HTLCA paper's metrics.
    Run {
        file: PathBuf,
        /// Length-only control (the paper's "W/O HTLCA").
        #[arg(long)]
        no_htlca: bool,
        #[command(flatten)]
        overrides: Overrides,
        #[arg(long)]
        json: bool,
        /// Write the run's trace as CSV (time, then per cable TDA target,
        /// load cell and estimate, 50 Hz).
        #[arg(long)]
        trace: Option<PathBuf>,
        /// Run this task file (docs/TASKS.md) as the master's goal, as
        /// `/follow_path` takes it, until 1 s after its result (the circle's
        /// radius defaults to 0); exit 1 if it is refused or aborted.
        #[arg(long)]
        task: Option<PathBuf>,
    },
    /// Runs the scenario with HTLCA and length-only and writes an HTML report
    /// with SVG charts (target vs measured tension per cable, tension error
    /// over time, KDE of the error), like [HTLCA Figs. 8-13].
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
    /// HTLCA over seeds, cable stiffness, placement error and a lossy link,
    /// for both pulley models, with and without the friction-aware estimate
    /// and with its friction coefficient right or wrong by 2x; prints a
    /// markdown table and a line on every run outside [T_min, T_max].
    FrictionSweep {
        file: PathBuf,
        #[command(flatten)]
        overrides: Overrides,
        /// Seeds 1..=N.
        #[arg(long, default_value_t = 3)]
        seeds: u64,
    },
}

/// A scenario file with its robot (path and description).
struct Loaded {
    file: PathBuf,
    robot_path: PathBuf,
    robot: Robot,
    scenario: Scenario,
}

fn load(file: &Path) -> Result<Loaded, Failure> {
    let text = std::fs::read_to_string(file)
        .map_err(|e| Failure::Input(format!("{}: {e}", file.display())))?;
    let scenario = parse_scenario(&text, &file.display().to_string())
        .map_err(|e| Failure::Input(e.to_string()))?;
    let robot_path = file
        .parent()
        .unwrap_or(Path::new("."))
        .join(&scenario.robot);
    let robot = load_robot(&robot_path)?;
    if robot.bases.is_empty() {
        return Err(Failure::Input(format!(
            "{}: the fleet needs a robot with mobile bases",
            robot_path.display()
        )));
    }
    Ok(Loaded {
        file: file.to_path_buf(),
        robot_path,
        robot,
        scenario,
    })
}

fn check(name: &str, v: Option<f64>, max: f64) -> Result<(), Failure> {
    match v {
        Some(x) if !(x.is_finite() && (0.0..max).contains(&x)) => Err(Failure::Input(format!(
            "--{name}: {x} is outside [0, {max})"
        ))),
        _ => Ok(()),
    }
}

fn simulate(l: &Loaded, o: &Overrides, htlca: bool) -> Result<FleetRun, Failure> {
    simulate_traced(l, o, htlca, 0, None)
}

/// `--starve-base ID`: that base misses its steps for 5-40 ms every
/// 50-350 ms (the scenario's seed draws them).
fn starvation(l: &Loaded, base: Option<u32>, seed: u64) -> Result<Option<Starvation>, Failure> {
    let Some(id) = base else { return Ok(None) };
    let base = (l.robot.bases.iter().position(|b| b.id == id))
        .ok_or_else(|| Failure::Input(format!("--starve-base: the robot has no base {id}")))?;
    Ok(Some(Starvation {
        base,
        every: (0.05, 0.35),
        stall: (0.005, 0.04),
        seed,
    }))
}

/// The in-process fleet with the nodes' own parameters for this scenario
/// (as `taut fleet run` gives them), overridden by the flags.
fn simulate_traced(
    l: &Loaded,
    o: &Overrides,
    htlca: bool,
    every: usize,
    task: Option<&Task>,
) -> Result<FleetRun, Failure> {
    check("delay", o.delay, 10.0)?;
    check("jitter", o.jitter, 10.0)?;
    check("loss", o.loss, 1.0)?;
    check("placement-error", o.placement_error, 1.0)?;
    let mut sc = l.scenario.clone();
    let link = &mut sc.params.link;
    link.delay = o.delay.unwrap_or(link.delay);
    link.jitter = o.jitter.unwrap_or(link.jitter);
    link.loss = o.loss.unwrap_or(link.loss);
    sc.params.bases.placement_error = o.placement_error.unwrap_or(sc.params.bases.placement_error);
    sc.params.seed = o.seed.map_or(sc.params.seed, u64::from);
    if let Some(ea) = o.ea {
        if !(ea.is_finite() && ea > 0.0) {
            return Err(Failure::Input(format!("--ea: {ea} is not positive")));
        }
        sc.params.cable.ea = ea;
    }
    if let Some(mu) = o.pulley_friction {
        if !(mu.is_finite() && (0.0..=2.0).contains(&mu)) {
            return Err(Failure::Input(format!(
                "--pulley-friction: {mu} is outside [0, 2]"
            )));
        }
        sc.params.cable.pulley_friction = mu;
    }
    if let Some(model) = &o.pulley_model {
        sc.params.cable.pulley_model = match model.as_str() {
            "stick_slip" => PulleyModel::StickSlip,
            "smooth" => PulleyModel::Smooth,
            other => {
                return Err(Failure::Input(format!(
                    "--pulley-model: `{other}` is not stick_slip or smooth"
                )));
            }
        };
    }
    let opts = FleetOptions {
        htlca,
        starved: starvation(l, o.starve_base, sc.params.seed)?,
        friction_estimate: o.no_friction_estimate.then_some(false),
        friction_mu: o.friction_mu,
        radius: o.radius.or(task.map(|_| 0.0)),
        period: o.period,
        hold_time: o.hold_time,
        control_time: o.control_time,
        htlca_tau: o.htlca_tau,
        ee_feedback_tau: o.ee_feedback_tau,
        htlca_max_correction: o.htlca_max_correction,
        htlca_ramp_time: o.htlca_ramp_time,
        htlca_drive_memory: o.htlca_drive_memory,
        command_smoothing: o.command_smoothing,
        paths: true,
        emergency_stop: o
            .estop_at
            .map(|t| (t, true))
            .into_iter()
            .chain(o.estop_release_at.map(|t| (t, false)))
            .collect(),
    };
    let params = fleet_params(
        &l.file.display().to_string(),
        &l.robot_path.display().to_string(),
        &sc,
        &l.robot,
        &opts,
    );
    fleet::run_with(&sc, &l.robot, &params, every, task).map_err(|e| match e {
        // A flag's value the nodes refuse is bad input, named by the node.
        FleetError::Params(_) | FleetError::Setup { .. } => Failure::Input(e.to_string()),
        _ => Failure::Compute(e.to_string()),
    })
}

/// The friction sweep: per configuration the mean and worst over seeds.
fn friction_sweep(l: &Loaded, o: &Overrides, seeds: u64) -> Result<(), Failure> {
    if o.seed.is_some() {
        return Err(Failure::Input(
            "--seed: the sweep runs seeds 1 to --seeds".to_string(),
        ));
    }
    let sc = &l.scenario;
    let (ea0, mu0) = (sc.params.cable.ea, sc.params.cable.pulley_friction);
    let t_min = l
        .robot
        .cables
        .iter()
        .map(|c| c.tension_min)
        .fold(f64::INFINITY, f64::min);
    let t_max = l
        .robot
        .cables
        .iter()
        .map(|c| c.tension_max)
        .fold(0.0, f64::max);
    println!(
        "| pulley | estimate (mu at start) | EA [N] | placement [mm] | link | mean abs error [N] (worst seed) | true error [N] | max true T [N] (all seeds) | min true T [N] | longest slack [ms] | tipping |"
    );
    println!("|---|---|---|---|---|---|---|---|---|---|---|");
    let mut outside = 0;
    let mut runs = 0;
    for model in ["stick_slip", "smooth"] {
        for (estimate, mu) in [
            (true, mu0),
            (true, 2.0 * mu0),
            (true, 0.5 * mu0),
            (false, mu0),
        ] {
            for ea in [ea0, 4.0 * ea0] {
                for placement in [0.005, 0.02] {
                    for (name, delay, loss) in [
                        ("2 ms", None, None),
                        ("30 ms, 5 %", Some(0.03), Some(0.05)),
                        ("50 ms, 5 %", Some(0.05), Some(0.05)),
                    ] {
                        let mut worst: Option<Metrics> = None;
                        let (mut mean, mut truth) = (0.0, 0.0);
                        let (mut hi, mut lo, mut slack, mut tipping) =
                            (0.0f64, f64::INFINITY, 0.0f64, 0);
                        for seed in 1..=seeds {
                            let mut l2 = Loaded {
                                file: l.file.clone(),
                                robot_path: l.robot_path.clone(),
                                robot: l.robot.clone(),
                                scenario: sc.clone(),
                            };
                            l2.scenario.params.seed = seed;
                            let ov = Overrides {
                                ea: Some(ea),
                                placement_error: Some(placement),
                                delay: delay.or(o.delay),
                                jitter: delay.map(|d| 0.2 * d).or(o.jitter),
                                loss: loss.or(o.loss),
                                pulley_model: Some(model.into()),
                                no_friction_estimate: !estimate,
                                friction_mu: Some(mu),
                                ..o.clone()
                            };
                            let m = simulate(&l2, &ov, true)?.metrics;
                            runs += 1;
                            hi = hi.max(m.max_true_tension);
                            lo = lo.min(m.min_true_tension);
                            slack = slack.max(m.longest_slack);
                            tipping += m.tipping_events;
                            mean += m.mean_abs_tension_error / seeds as f64;
                            truth += m.mean_abs_true_tension_error / seeds as f64;
                            let bad = m.longest_slack > 0.01
                                || m.tipping_events > 0
                                || m.max_true_tension > t_max
                                || m.min_true_tension < t_min;
                            if bad {
                                outside += 1;
                                eprintln!(
                                    "outside: {model}, estimate {estimate} (mu {mu}), EA {ea}, {:.0} mm, {name}, seed {seed}: max {:.3} N, min {:.3} N, slack {:.3} s, tipping {}",
                                    placement * 1e3,
                                    m.max_true_tension,
                                    m.min_true_tension,
                                    m.longest_slack,
                                    m.tipping_events
                                );
                            }
                            if worst
                                .as_ref()
                                .is_none_or(|w| m.mean_abs_tension_error > w.mean_abs_tension_error)
                            {
                                worst = Some(m);
                            }
                        }
                        let w = worst.expect("a seed");
                        println!(
                            "| {model} | {} | {ea:.0} | {:.0} | {name} | {mean:.3} ({:.3}) | {truth:.3} | {:.3} | {:.3} | {:.0} | {} |",
                            if estimate {
                                format!("on ({mu})")
                            } else {
                                "off".to_string()
                            },
                            placement * 1e3,
                            w.mean_abs_tension_error,
                            hi,
                            lo,
                            slack * 1e3,
                            tipping,
                        );
                    }
                }
            }
        }
    }
    println!("\n{runs} runs, {outside} outside [T_min, T_max] or with slack over 10 ms or tipping");
    Ok(())
}

/// A run's trace as CSV.
fn write_trace(path: &Path, t: &Trace, robot: &Robot) -> Result<(), Failure> {
    let mut out = String::from("time");
    for c in &robot.cables {
        out += &format!(",target_{0},measured_{0},estimated_{0}", c.id);
    }
    out.push('\n');
    for k in 0..t.time.len() {
        out += &format!("{:.4}", t.time[k]);
        for c in 0..t.target.len() {
            let at = |v: &Vec<f64>| v.get(k).copied().unwrap_or(f64::NAN);
            out += &format!(
                ",{:.5},{:.5},{:.5}",
                at(&t.target[c]),
                at(&t.measured[c]),
                at(&t.estimated[c])
            );
        }
        out.push('\n');
    }
    std::fs::write(path, out).map_err(|e| Failure::Input(format!("{}: {e}", path.display())))
}

/// The metrics as `taut scenario run --json` prints them.
/// A run's `task` object: the result, the refusal (the check's, with where
/// and what; or the reason), the simulator's true final pose and its
/// distance from the task's last pose.
pub fn task_json(t: &TaskResult) -> serde_json::Value {
    let refusal = match &t.refusal {
        Some(TaskRefusal::Plan(r)) => serde_json::to_value(r).unwrap_or_default(),
        Some(other) => json!({ "message": other.to_string() }),
        None => serde_json::Value::Null,
    };
    json!({
        "result": t.result,
        "refusal": refusal,
        "message": t.aborted,
        "duration": t.duration,
        "min_margin": t.min_margin,
        "final_pose": t.final_pose,
        "final_error": t.final_error,
        "final_base_poses": t.final_bases.iter().map(|b| [b.x, b.y, b.yaw]).collect::<Vec<_>>(),
        "master_final_error": t.master_final_error,
    })
}

pub fn metrics_json(m: &Metrics) -> serde_json::Value {
    serde_json::to_value(m).unwrap_or_default()
}

fn report(l: &Loaded, o: &Overrides, out: &Path) -> Result<(), Failure> {
    // Base loop at 500 Hz: every 10th sample = 50 Hz in the charts.
    let h = simulate_traced(l, o, true, 10, None)?;
    let lo = simulate_traced(l, o, false, 10, None)?;
    let (mh, ml) = (&h.metrics, &lo.metrics);
    let rows = vec![
        ("max tension [N]", mh.max_tension, ml.max_tension),
        (
            "mean |T_TDA - T| [N]",
            mh.mean_abs_tension_error,
            ml.mean_abs_tension_error,
        ),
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
            mh.ee_tracking_error.max,
            ml.ee_tracking_error.max,
        ),
    ];
    let sc = &l.scenario;
    let intro = format!(
        "In-process fleet (the nodes' cores, taut_core::node::fleet), seed {seed}, {dur} s (metrics from {start:.2} s, after the master's hold).",
        seed = sc.params.seed,
        dur = sc.duration,
        start = mh.start,
    );
    let cables: Vec<u32> = l.robot.cables.iter().map(|c| c.id).collect();
    write_report(
        out,
        &sc.name,
        &intro,
        &rows,
        &cables,
        [(&h.trace, &h.errors), (&lo.trace, &lo.errors)],
        None,
    )?;
    println!(
        "{}",
        json!({"report": out.display().to_string(), "htlca_mean_error": mh.mean_abs_tension_error, "length_only_mean_error": ml.mean_abs_tension_error})
    );
    Ok(())
}

/// The HTML report of an HTLCA run against a length-only one, like
/// [HTLCA Figs. 8-13]. A table of `rows` (metric, HTLCA, length-only),
/// target vs measured tension per cable, the error over time, the KDE of
/// the error. `runs` = (trace, every error sample) of HTLCA, length-only.
pub fn write_report(
    out: &Path,
    name: &str,
    intro: &str,
    rows: &[(&str, f64, f64)],
    cables: &[u32],
    runs: [(&Trace, &Vec<f64>); 2],
    scene: Option<&str>,
) -> Result<(), Failure> {
    use crate::report::{Series, line_chart};
    let [(th, errors_h), (tl, errors_l)] = runs;
    let mut html = format!(
        "<!doctype html><html><head><meta charset=\"utf-8\"><title>taut report: {name}</title>\
         <style>body{{font-family:sans-serif;max-width:1000px;margin:auto}}table{{border-collapse:collapse}}td,th{{border:1px solid #ccc;padding:4px 8px}}</style></head><body>\
         <h1>Scenario {name}: HTLCA vs length-only</h1><p>{intro} \
         T = the tension each base regulates (its friction-aware estimate of the EE side, or the load cell without it), T_TDA = the command's tension; the charts show the load cell and the estimate. KDE: Gaussian, Silverman bandwidth.</p>"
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
    if let Some(scene) = scene {
        html += scene;
    }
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
                    label: "HTLCA: load cell",
                    color: "#1f77b4",
                    dashed: false,
                    x: &th.time,
                    y: &th.measured[c],
                },
                Series {
                    label: "HTLCA: EE-side estimate",
                    color: "#2ca02c",
                    dashed: false,
                    x: &th.time,
                    y: &th.estimated[c],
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
                    .zip(&t.estimated)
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
            trace,
            task,
        } => {
            let l = load(&file)?;
            let task = task.as_deref().map(read_task).transpose()?;
            let run = simulate_traced(
                &l,
                &overrides,
                !no_htlca,
                if trace.is_some() { 10 } else { 0 },
                task.as_ref(),
            )?;
            if let Some(path) = &trace {
                write_trace(path, &run.trace, &l.robot)?;
            }
            let mut v = metrics_json(&run.metrics);
            v["scenario"] = json!(l.scenario.name);
            v["htlca"] = json!(!no_htlca);
            // The supervisors' stops and the master's view of the e-stop
            // (beside the metrics, which are the fleet summary's too).
            let stops: Vec<_> = run
                .bases
                .iter()
                .zip(&l.robot.bases)
                .flat_map(|(s, b)| {
                    s.stops.iter().map(move |st| {
                        json!({
                            "base": b.id, "at": st.at, "cause": st.cause.to_string(), "released": st.released
                        })
                    })
                })
                .collect();
            v["safety"] = json!({
                "stops": stops,
                "commands_ignored": run.bases.iter().map(|b| b.commands_ignored).sum::<u64>(),
                "emergency_stops": run.master.emergency_stops,
            });
            // What ran into the scenario's site (its floor and obstacles).
            v["site"] = json!({
                "bases_blocked": run.sim.bases_blocked,
                "cables_through_obstacles": run.sim.cables_through_obstacles,
            });
            if std::env::var_os("TAUT_SCENARIO_NODES").is_some() {
                v["bases"] = serde_json::to_value(&run.bases).unwrap_or_default();
            }
            if let Some(t) = &run.task {
                v["task"] = task_json(t);
            }
            if json {
                println!("{v}");
            } else {
                println!("{}", serde_json::to_string_pretty(&v).unwrap_or_default());
            }
            match &run.task {
                Some(t) if t.result != "succeeded" => {
                    Err(Failure::Compute(format!("task {}", t.result)))
                }
                _ => Ok(()),
            }
        }
        ScenarioCommand::Report {
            file,
            out,
            overrides,
        } => {
            let l = load(&file)?;
            report(&l, &overrides, &out)
        }
        ScenarioCommand::FrictionSweep {
            file,
            overrides,
            seeds,
        } => friction_sweep(&load(&file)?, &overrides, seeds),
        ScenarioCommand::Sweep { file, overrides } => {
            let l = load(&file)?;
            println!(
                "| EA [N] | placement sigma [mm] | delay [ms] | mean err HTLCA / length-only [N] | change | max T HTLCA / length-only [N] | change | longest slack HTLCA [ms] | tipping HTLCA / length-only |"
            );
            println!("|---|---|---|---|---|---|---|---|---|");
            let base_ea = l.scenario.params.cable.ea;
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
                        let row = |r: Result<FleetRun, Failure>| r.ok().map(|r| r.metrics);
                        let (h, lo) = (row(simulate(&l, &o, true)), row(simulate(&l, &o, false)));
                        let cell = |m: &Option<Metrics>, f: fn(&Metrics) -> f64| {
                            m.as_ref()
                                .map_or("fails".to_string(), |m| format!("{:.3}", f(m)))
                        };
                        let change = |f: fn(&Metrics) -> f64| match (&h, &lo) {
                            (Some(a), Some(b)) if f(b) > 0.0 => {
                                format!("{:+.0} %", 100.0 * (f(a) / f(b) - 1.0))
                            }
                            _ => "-".into(),
                        };
                        println!(
                            "| {ea:.0} | {:.0} | {:.0} | {} / {} | {} | {} / {} | {} | {} | {} / {} |",
                            placement * 1e3,
                            delay * 1e3,
                            cell(&h, |m| m.mean_abs_tension_error),
                            cell(&lo, |m| m.mean_abs_tension_error),
                            change(|m| m.mean_abs_tension_error),
                            cell(&h, |m| m.max_tension),
                            cell(&lo, |m| m.max_tension),
                            change(|m| m.max_tension),
                            h.as_ref()
                                .map_or("-".into(), |m| format!("{:.0}", m.longest_slack * 1e3)),
                            h.as_ref()
                                .map_or("-".into(), |m| m.tipping_events.to_string()),
                            lo.as_ref()
                                .map_or("-".into(), |m| m.tipping_events.to_string()),
                        );
                    }
                }
            }
            Ok(())
        }
    }
}
