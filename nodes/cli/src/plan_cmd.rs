//! `taut plan`: a task checked and timed before anything moves, the same
//! code the master runs (taut_core::task). Exit 0 feasible, 1 refused, 2
//! bad input.

use std::path::{Path, PathBuf};

use clap::{Args, Subcommand};
use serde_json::json;
use taut_core::control::path::Drive;
use taut_core::model::PlanarPose;
use taut_core::model::Robot;
use taut_core::task::reconfigure::{self, NoPlan, Reconfigured};
use taut_core::task::site::Site;
use taut_core::task::workspace::{Workspace, axis};
use taut_core::task::{Outcome, Task, parse_task, plan};

use crate::Failure;
use crate::model_cmd::load_robot;

#[derive(Subcommand)]
pub enum PlanCommand {
    /// Times a task and checks it all along (IK, tensions under the full
    /// wrench inside the margin, winch speed and acceleration, the EE's
    /// limits, cable clearance, the platform's body, the floor): `feasible`, `duration`,
    /// `refusal`, `min_margin`, `max_winch_speed`, `samples`, `check_time_s`.
    Check(CheckArgs),
    /// The wrench-feasible workspace on a grid (a slice at --z or a --box):
    /// `points` ({x, y, z, feasible, margin}, the margin being the capacity
    /// margin [N]: how far the best tensions can stay inside their
    /// bounds), `area` or `volume`, `feasible`, `time_s`.
    Workspace(WorkspaceArgs),
    /// Plans the bases' motion with the task (taut_core::task::reconfigure:
    /// parked, or carrying the workspace as one formation, the cheaper
    /// feasible plan): `feasible`, `kind`, `duration`, `plan_time_s`,
    /// `base_paths` (per base [[t, x, y, yaw], ...]), `ee_path` ([[t, x, y,
    /// z, roll, pitch, yaw], ...] every 0.1 s), `min_margin`,
    /// `min_tipping_margin`, `min_floor_margin`, `base_travel`, `cost`,
    /// `refusal`.
    Path(PathArgs),
}

#[derive(Args)]
pub struct PathArgs {
    #[command(flatten)]
    task: CheckArgs,
    /// The bases' drive: top speed [m/s], turn rate [rad/s], acceleration
    /// [m/s^2] (the base node's `drive.*` defaults).
    #[arg(long, default_value_t = 0.1)]
    drive_max_speed: f64,
    #[arg(long, default_value_t = 1.0)]
    drive_max_turn_rate: f64,
    #[arg(long, default_value_t = 0.5)]
    drive_max_accel: f64,
}

#[derive(Args)]
pub struct CheckArgs {
    /// Robot description (params/robots/*.yaml).
    #[arg(long)]
    robot: PathBuf,
    /// The task file (YAML or CSV; docs/TASKS.md).
    task: PathBuf,
    /// Mobile base poses "x,y,yaw;x,y,yaw;..." in the order of the robot
    /// file (default: the nominal poses).
    #[arg(long, allow_hyphen_values = true)]
    base_poses: Option<String>,
    /// Where the EE is: x,y,z,roll,pitch,yaw (default: the task's first pose).
    #[arg(long, allow_hyphen_values = true)]
    start: Option<String>,
    /// Sampling step [s]: at most the master's control period (0.01 s at
    /// its default 100 Hz).
    #[arg(long, default_value_t = 0.01)]
    step: f64,
    /// Print JSON instead of text.
    #[arg(long)]
    json: bool,
    /// Write an HTML page: the planned tensions, the least margin and the
    /// winch speeds along the path (to its refusal).
    #[arg(long)]
    out: Option<PathBuf>,
}

pub fn run(cmd: PlanCommand) -> Result<(), Failure> {
    match cmd {
        PlanCommand::Check(args) => check(&args),
        PlanCommand::Workspace(args) => workspace(&args),
        PlanCommand::Path(args) => plan_path(&args),
    }
}

#[derive(Args)]
pub struct WorkspaceArgs {
    /// Robot description (params/robots/*.yaml).
    #[arg(long)]
    robot: PathBuf,
    /// Mobile base poses "x,y,yaw;x,y,yaw;..." (default: the nominal poses).
    #[arg(long, allow_hyphen_values = true)]
    base_poses: Option<String>,
    /// The EE's orientation roll,pitch,yaw [rad] at every point.
    #[arg(long, allow_hyphen_values = true, default_value = "0,0,0")]
    orientation: String,
    /// A horizontal slice at this height [m], over the bases' extent.
    #[arg(long, allow_hyphen_values = true, conflicts_with = "region")]
    z: Option<f64>,
    /// A box x0,y0,z0,x1,y1,z1 [m].
    #[arg(long = "box", allow_hyphen_values = true)]
    region: Option<String>,
    /// Grid step [m].
    #[arg(long, default_value_t = 0.02)]
    step: f64,
    /// A point counts as feasible when its capacity margin is at least
    /// this [N].
    #[arg(long, default_value_t = 0.0)]
    margin: f64,
    /// Print JSON instead of text.
    #[arg(long)]
    json: bool,
    /// Write an HTML page: a heat map of the capacity margin per height,
    /// with the bases and pulleys.
    #[arg(long)]
    out: Option<PathBuf>,
}

/// The grid's axes: the box's, or the bases' extent at one height.
fn axes(args: &WorkspaceArgs, bases: &[PlanarPose]) -> Result<[Vec<f64>; 3], Failure> {
    let n = |a: f64, b: f64| ((b - a) / args.step).round() as usize + 1;
    let (lo, hi) = match (&args.region, args.z) {
        (Some(b), _) => match numbers(b, "--box")?[..] {
            [x0, y0, z0, x1, y1, z1] if x0 <= x1 && y0 <= y1 && z0 <= z1 => {
                ([x0, y0, z0], [x1, y1, z1])
            }
            _ => {
                return Err(Failure::Input(
                    "--box: expected x0,y0,z0,x1,y1,z1 with x0 <= x1 ...".into(),
                ));
            }
        },
        (None, Some(z)) if z.is_finite() => {
            let xs = bases.iter().map(|b| b.x);
            let ys = bases.iter().map(|b| b.y);
            let (x0, x1) = (
                xs.clone().fold(f64::INFINITY, f64::min),
                xs.fold(f64::NEG_INFINITY, f64::max),
            );
            let (y0, y1) = (
                ys.clone().fold(f64::INFINITY, f64::min),
                ys.fold(f64::NEG_INFINITY, f64::max),
            );
            ([x0, y0, z], [x1, y1, z])
        }
        _ => {
            return Err(Failure::Input(
                "give --z Z or --box x0,y0,z0,x1,y1,z1".into(),
            ));
        }
    };
    Ok(std::array::from_fn(|k| axis(lo[k], hi[k], n(lo[k], hi[k]))))
}

fn workspace(args: &WorkspaceArgs) -> Result<(), Failure> {
    let robot = load_robot(&args.robot)?;
    let bases = match &args.base_poses {
        Some(s) => base_poses(s)?,
        None => robot.nominal_base_poses(),
    };
    if !(args.step > 1e-4 && args.step.is_finite() && args.margin.is_finite()) {
        return Err(Failure::Input(
            "--step must be above 0.1 mm and --margin finite".into(),
        ));
    }
    let orientation = <[f64; 3]>::try_from(numbers(&args.orientation, "--orientation")?)
        .map_err(|_| Failure::Input("--orientation: expected roll,pitch,yaw".into()))?;
    let [xs, ys, zs] = axes(args, &bases)?;
    let clock = std::time::Instant::now();
    let points = Workspace::new(&robot, &bases).grid(&xs, &ys, &zs, orientation, args.margin);
    let time_s = clock.elapsed().as_secs_f64();
    let feasible = points.iter().filter(|p| p.feasible).count();
    let cell = args.step.powi(if zs.len() > 1 { 3 } else { 2 });
    let (key, size) = if zs.len() > 1 {
        ("volume", feasible as f64 * cell)
    } else {
        ("area", feasible as f64 * cell)
    };
    let summary = format!(
        "{feasible} of {} points feasible, {key} {size:.4}, in {:.1} ms",
        points.len(),
        time_s * 1e3
    );
    if let Some(out) = &args.out {
        let html = crate::plan_page::workspace_page(&robot, &bases, &points, args.step, &summary);
        write_page(out, &html)?;
    }
    if args.json {
        println!(
            "{}",
            json!({"points": points, key: size, "feasible": feasible, "time_s": time_s})
        );
    } else {
        println!("{summary}");
    }
    Ok(())
}

fn numbers(s: &str, what: &str) -> Result<Vec<f64>, Failure> {
    s.split(',')
        .map(|t| t.trim().parse::<f64>().ok().filter(|x| x.is_finite()))
        .collect::<Option<Vec<f64>>>()
        .ok_or_else(|| Failure::Input(format!("{what}: `{s}` is not a list of finite numbers")))
}

fn base_poses(s: &str) -> Result<Vec<PlanarPose>, Failure> {
    s.split(';')
        .map(|p| match numbers(p, "--base-poses")?[..] {
            [x, y, yaw] => Ok(PlanarPose::new(x, y, yaw)),
            _ => Err(Failure::Input(format!(
                "--base-poses: `{p}` is not x,y,yaw"
            ))),
        })
        .collect()
}

fn write_page(out: &Path, html: &str) -> Result<(), Failure> {
    std::fs::write(out, html).map_err(|e| Failure::Input(format!("--out {}: {e}", out.display())))
}

pub fn read_task(path: &Path) -> Result<taut_core::task::Task, Failure> {
    let text = std::fs::read_to_string(path)
        .map_err(|e| Failure::Input(format!("{}: {e}", path.display())))?;
    parse_task(&text, &path.display().to_string()).map_err(|e| Failure::Input(e.to_string()))
}

/// The robot, the task, the bases and the EE's start of `plan check` and
/// `plan path`, checked.
type Inputs = (Robot, Task, Vec<PlanarPose>, [f64; 6]);

fn inputs(args: &CheckArgs) -> Result<Inputs, Failure> {
    let robot = load_robot(&args.robot)?;
    let task = read_task(&args.task)?;
    let bases = match &args.base_poses {
        Some(s) => base_poses(s)?,
        None => robot.nominal_base_poses(),
    };
    if bases.len() != robot.bases.len() {
        return Err(Failure::Input(format!(
            "--base-poses: {} poses for {} bases",
            bases.len(),
            robot.bases.len()
        )));
    }
    let start = match &args.start {
        Some(s) => <[f64; 6]>::try_from(numbers(s, "--start")?)
            .map_err(|_| Failure::Input("--start: expected x,y,z,roll,pitch,yaw".into()))?,
        None => *task.poses.first().expect("a task has 2 poses"),
    };
    if !(args.step > 0.0 && args.step <= 1.0) {
        return Err(Failure::Input(format!(
            "--step: {} is not in (0, 1] s",
            args.step
        )));
    }
    Ok((robot, task, bases, start))
}

fn check(args: &CheckArgs) -> Result<(), Failure> {
    let (robot, task, bases, start) = inputs(args)?;
    let clock = std::time::Instant::now();
    let (outcome, _) = plan(&task, &robot, &bases, &start, args.step);
    let check_time = clock.elapsed().as_secs_f64();
    if let Some(out) = &args.out {
        let name = args.task.display().to_string();
        let html = crate::plan_page::check_page(&name, &task, &robot, &bases, &start, &outcome);
        write_page(out, &html)?;
    }
    print(&outcome, check_time, args.json);
    match outcome.refusal {
        None => Ok(()),
        Some(r) => Err(Failure::Compute(format!("refused: {r}"))),
    }
}

fn print(o: &Outcome, check_time: f64, as_json: bool) {
    if as_json {
        let mut v = serde_json::to_value(o).expect("an outcome is JSON");
        v["check_time_s"] = json!(check_time);
        if let Some(m) = v.as_object_mut() {
            m.remove("trace");
        }
        println!("{v}");
        return;
    }
    println!(
        "{}: {:.2} s, least tension margin {:.3} N, fastest winch {:.4} m/s, least clearance {:.4} m, {} samples in {:.1} ms",
        if o.feasible { "feasible" } else { "refused" },
        o.duration,
        o.report.min_margin,
        o.report.max_winch_speed,
        o.report.min_clearance,
        o.report.samples,
        check_time * 1e3
    );
}

fn plan_path(args: &PathArgs) -> Result<(), Failure> {
    let (robot, task, bases, start) = inputs(&args.task)?;
    let drive = Drive {
        max_speed: args.drive_max_speed,
        max_turn_rate: args.drive_max_turn_rate,
        max_accel: args.drive_max_accel,
        rate: 50.0,
    };
    if ![drive.max_speed, drive.max_turn_rate, drive.max_accel]
        .iter()
        .all(|v| v.is_finite() && *v > 0.0)
    {
        return Err(Failure::Input("--drive-*: must be > 0".into()));
    }
    let site = task.reconfigure.clone().unwrap_or_else(Site::default);
    let clock = std::time::Instant::now();
    let planned = reconfigure::plan(&reconfigure::Request {
        task: &task,
        site: &site,
        robot: &robot,
        bases: &bases,
        drive: &drive,
        start: &start,
        step: args.task.step,
    });
    let plan_time = clock.elapsed().as_secs_f64();
    if let Some(out) = &args.task.out {
        let name = args.task.task.display().to_string();
        let html = crate::plan_page::reconfigure_page(&name, &robot, &bases, &site, &planned);
        write_page(out, &html)?;
    }
    let doc = path_json(&planned, plan_time);
    if args.task.json {
        println!("{doc}");
    } else {
        match &planned {
            Ok(p) => println!(
                "feasible ({}): {:.2} s, the bases drive {:.2} m, least tension margin {:.3} N, least tipping margin {:.3} m, planned in {:.1} ms",
                p.kind,
                p.report.duration,
                p.report.base_travel,
                p.report.min_margin,
                p.report.min_tipping_margin,
                plan_time * 1e3
            ),
            Err(e) => println!("refused: {e}"),
        }
    }
    match planned {
        Ok(_) => Ok(()),
        Err(e) => Err(Failure::Compute(format!("refused: {e}"))),
    }
}

/// `plan path`'s JSON.
fn path_json(planned: &Result<Reconfigured, NoPlan>, plan_time: f64) -> serde_json::Value {
    match planned {
        Ok(p) => {
            let r = &p.report;
            let n = (r.duration / 0.1).ceil() as usize;
            let ee: Vec<Vec<f64>> = (0..=n)
                .map(|k| {
                    let t = (k as f64 * 0.1).min(r.duration);
                    let z = reconfigure::state_at(&p.planned, t)
                        .pose
                        .zeta(taut_core::model::EulerConvention::Xyz);
                    std::iter::once(t).chain(z).collect()
                })
                .collect();
            let paths: Vec<Vec<[f64; 4]>> = (p.base_paths.iter())
                .map(|w| w.iter().map(|w| [w.t, w.x, w.y, w.yaw]).collect())
                .collect();
            json!({
                "feasible": true, "kind": p.kind, "duration": r.duration,
                "plan_time_s": plan_time, "base_paths": paths, "ee_path": ee,
                "min_margin": r.min_margin, "min_tipping_margin": r.min_tipping_margin,
                "min_floor_margin": r.min_floor_margin, "base_travel": r.base_travel,
                "cost": r.cost, "samples": r.samples, "refusal": null,
            })
        }
        Err(e) => json!({
            "feasible": false, "plan_time_s": plan_time,
            "refusal": {"reason": e.to_string(), "parked": e.parked, "carried": e.carried,
                        "first": e.refusal},
        }),
    }
}
