//! `taut fleet run`: the simulated fleet as separate processes talking DDS:
//! one sim, one base node per mobile base, one master. Starts them, shows
//! progress, stops them with SIGTERM after `--duration` (or when it gets
//! SIGINT/SIGTERM itself), and merges their
//! summaries into one JSON document. Network isolation is the caller's job
//! (launch-scripts/sim-fleet runs this inside a private network namespace).

use std::io::Read;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use clap::Subcommand;
use serde_json::{Value, json};
use taut_core::control::planner::Planner;
use taut_core::model::EulerConvention;
use taut_core::sim::parse_scenario;

use crate::Failure;
use crate::model_cmd::load_robot;

#[derive(Subcommand, Clone)]
pub enum FleetCommand {
    /// Run sim + bases + master for a scenario and print the summary.
    Run {
        #[arg(long, default_value = "params/scenarios/mcdpr_parked_hold.yaml")]
        scenario: PathBuf,
        /// Seconds to run.
        #[arg(long, default_value_t = 10.0)]
        duration: f64,
        /// Radius of the EE circle [m] (0 = hold the home pose).
        #[arg(long, default_value_t = 0.05)]
        radius: f64,
        /// Seconds per revolution of the circle.
        #[arg(long, default_value_t = 20.0)]
        period: f64,
        /// Length-only cable loops (the paper's "W/O HTLCA").
        #[arg(long)]
        no_htlca: bool,
        /// Directory for each node's stderr log.
        #[arg(long)]
        logs: Option<PathBuf>,
        /// Record every topic of the run into this bag (`taut bag record -a`).
        #[arg(long)]
        record: Option<PathBuf>,
        /// Start each node as `WRAPPER NAME TAUT ARGS...`
        /// (launch-scripts/lan-host puts each node on its own host of a
        /// simulated LAN).
        #[arg(long)]
        host_wrapper: Option<PathBuf>,
        /// Start a node again when it exits before the end, as systemd's
        /// Restart=on-failure does on a real fleet.
        #[arg(long)]
        restart: bool,
        /// Run the scenario twice, with HTLCA and length-only, each recorded,
        /// and write the HTML report of the two (as `taut scenario report`,
        /// from what went over DDS).
        #[arg(long)]
        report: Option<PathBuf>,
    },
}

struct Proc {
    name: String,
    args: Vec<String>,
    child: Child,
}

/// How nodes are started: this executable, optionally through a wrapper,
/// stderr to a log per node.
struct Launcher {
    exe: PathBuf,
    wrapper: Option<PathBuf>,
    logs: Option<PathBuf>,
}

/// The fleet's processes: whatever is still in it when it is dropped (an
/// early error, a panic) is killed and reaped, never left running.
struct Fleet(Vec<Proc>);

impl Drop for Fleet {
    fn drop(&mut self) {
        for p in &mut self.0 {
            let _ = p.child.kill();
            let _ = p.child.wait();
        }
    }
}

impl Launcher {
    fn spawn(&self, name: &str, args: &[String]) -> Result<Proc, Failure> {
        let stderr = match &self.logs {
            // Appended: a restarted node's log continues its first life's.
            Some(dir) => Stdio::from(
                std::fs::File::options()
                    .create(true)
                    .append(true)
                    .open(dir.join(format!("{}.log", name.replace('/', "_"))))
                    .map_err(|e| Failure::Input(format!("{}: {e}", dir.display())))?,
            ),
            None => Stdio::inherit(),
        };
        let mut command = match &self.wrapper {
            Some(w) => {
                let mut c = Command::new(w);
                c.arg(name).arg(&self.exe);
                c
            }
            None => Command::new(&self.exe),
        };
        let child = command
            .args(args)
            .stdout(Stdio::piped())
            .stderr(stderr)
            .spawn()
            .map_err(|e| Failure::Compute(format!("cannot start {name}: {e}")))?;
        Ok(Proc {
            name: name.to_string(),
            args: args.to_vec(),
            child,
        })
    }
}

/// SIGTERM (what systemd sends): a node started in the background of a
/// non-interactive shell inherits SIGINT ignored, and a wrapper script
/// cannot trap it then.
fn interrupt(p: &Proc) {
    if let Some(pid) = rustix::process::Pid::from_raw(p.child.id() as i32) {
        let _ = rustix::process::kill_process(pid, rustix::process::Signal::TERM);
    }
}

/// Waits for a child (SIGKILL after 5 s) and parses the JSON it printed.
fn finish(mut p: Proc) -> (String, Result<Value, String>) {
    let deadline = Instant::now() + Duration::from_secs(5);
    let status = loop {
        match p.child.try_wait() {
            Ok(Some(s)) => break Some(s),
            Ok(None) if Instant::now() < deadline => std::thread::sleep(Duration::from_millis(20)),
            _ => {
                let _ = p.child.kill();
                break p.child.wait().ok();
            }
        }
    };
    let mut out = String::new();
    if let Some(mut s) = p.child.stdout.take() {
        let _ = s.read_to_string(&mut out);
    }
    let result = match status {
        Some(s) if s.success() => serde_json::from_str(out.trim().lines().last().unwrap_or(""))
            .map_err(|e| format!("no summary ({e}): {out}")),
        other => Err(format!("exited with {other:?}")),
    };
    (p.name, result)
}

/// Stops the recorder (SIGTERM: it finishes the bag) and reads back what it
/// recorded, per topic.
fn stop_recorder(p: Proc, dir: &Path) -> Result<Value, Failure> {
    interrupt(&p);
    let (_, result) = finish(p);
    let mut report = result.map_err(|e| Failure::Compute(format!("recorder: {e}")))?;
    let bag = taut_bag::Bag::open(dir).map_err(|e| Failure::Compute(e.to_string()))?;
    let s = bag.summary().map_err(|e| Failure::Compute(e.to_string()))?;
    let topics: serde_json::Map<String, Value> = s
        .topics
        .iter()
        .map(|t| (t.name.clone(), json!(t.message_count)))
        .collect();
    report["per_topic"] = Value::Object(topics);
    Ok(report)
}

fn list(v: &[f64]) -> String {
    format!(
        "[{}]",
        v.iter()
            .map(|x| format!("{x}"))
            .collect::<Vec<_>>()
            .join(",")
    )
}

pub fn run(cmd: FleetCommand) -> Result<(), Failure> {
    let FleetCommand::Run {
        report: Some(out), ..
    } = &cmd
    else {
        println!("{}", run_once(cmd)?);
        return Ok(());
    };
    let out = out.clone();
    let scratch = std::env::temp_dir().join(format!("taut-fleet-report-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&scratch);
    std::fs::create_dir_all(&scratch).map_err(|e| Failure::Input(e.to_string()))?;
    let mut summaries = Vec::new();
    let mut runs = Vec::new();
    for htlca in [true, false] {
        let mut c = cmd.clone();
        let FleetCommand::Run {
            no_htlca,
            record,
            report,
            ..
        } = &mut c;
        let bag = scratch.join(if htlca { "htlca" } else { "length_only" });
        (*no_htlca, *record, *report) = (!htlca, Some(bag.clone()), None);
        eprintln!(
            "fleet: the {} run",
            if htlca { "HTLCA" } else { "length-only" }
        );
        summaries.push(run_once(c)?);
        runs.push(bag);
    }
    let FleetCommand::Run {
        scenario, duration, ..
    } = &cmd;
    let text = std::fs::read_to_string(scenario)
        .map_err(|e| Failure::Input(format!("{}: {e}", scenario.display())))?;
    let sc = parse_scenario(&text, &scenario.display().to_string())
        .map_err(|e| Failure::Input(e.to_string()))?;
    let robot = load_robot(&scenario.parent().unwrap_or(Path::new(".")).join(&sc.robot))?;
    // Metrics from 2 s after the first command, as `taut scenario`'s warm-up.
    let warmup = 2.0;
    let h = crate::fleet_report::from_bag(&runs[0], &robot, 10, warmup)?;
    let l = crate::fleet_report::from_bag(&runs[1], &robot, 10, warmup)?;
    let tracking = |s: &Value| s["ee_tracking_error"]["max"].as_f64().unwrap_or(f64::NAN);
    let rows = vec![
        ("max tension (load cells) [N]", h.max_tension, l.max_tension),
        ("mean |T_TDA - T| [N]", h.mean_abs_error, l.mean_abs_error),
        ("KDE peak [1/N]", h.kde_peak, l.kde_peak),
        (
            "longest time below T_min (true tension) [s]",
            h.longest_slack,
            l.longest_slack,
        ),
        (
            "EE tracking error, max [m]",
            tracking(&summaries[0]),
            tracking(&summaries[1]),
        ),
    ];
    let intro = format!(
        "The fleet over DDS (sim, {} base nodes, master as processes), {duration} s per run, from the runs' bags; metrics after a {warmup} s warm-up.",
        robot.bases.len()
    );
    let cables: Vec<u32> = robot.cables.iter().map(|c| c.id).collect();
    crate::scenario_cmd::write_report(
        &out,
        &sc.name,
        &intro,
        &rows,
        &cables,
        [(&h.trace, &h.errors), (&l.trace, &l.errors)],
    )?;
    let _ = std::fs::remove_dir_all(&scratch);
    println!(
        "{}",
        json!({
            "report": out.display().to_string(),
            "htlca_mean_error": h.mean_abs_error,
            "length_only_mean_error": l.mean_abs_error,
            "htlca_max_tension": h.max_tension,
            "length_only_max_tension": l.max_tension,
            "htlca": summaries[0],
            "length_only": summaries[1],
        })
    );
    Ok(())
}

/// One run of the fleet; returns its summary.
fn run_once(cmd: FleetCommand) -> Result<Value, Failure> {
    let FleetCommand::Run {
        scenario,
        duration,
        radius,
        period,
        no_htlca,
        logs,
        record,
        host_wrapper,
        restart,
        report: _,
    } = cmd;
    let text = std::fs::read_to_string(&scenario)
        .map_err(|e| Failure::Input(format!("{}: {e}", scenario.display())))?;
    let sc = parse_scenario(&text, &scenario.display().to_string())
        .map_err(|e| Failure::Input(e.to_string()))?;
    let robot_path = scenario.parent().unwrap_or(Path::new(".")).join(&sc.robot);
    let robot = load_robot(&robot_path)?;
    if robot.bases.is_empty() {
        return Err(Failure::Input(format!(
            "{}: the fleet needs a robot with mobile bases",
            robot_path.display()
        )));
    }
    // Refuse a home pose the fleet cannot hold before starting anything.
    let home = sc.initial.pose;
    Planner::new(robot.clone(), EulerConvention::Xyz)
        .plan(&home, &robot.nominal_base_poses())
        .map_err(|e| Failure::Compute(e.to_string()))?
        .map_err(|r| Failure::Input(format!("{}: initial pose: {r}", scenario.display())))?;
    if let Some(dir) = &logs {
        std::fs::create_dir_all(dir)
            .map_err(|e| Failure::Input(format!("{}: {e}", dir.display())))?;
    }
    let launcher = Launcher {
        exe: std::env::current_exe().map_err(|e| Failure::Compute(e.to_string()))?,
        wrapper: host_wrapper,
        logs: logs.clone(),
    };
    let robot_arg = robot_path.display().to_string();
    let ea = sc.params.cable.ea;
    let s = |v: &str| v.to_string();
    let mut fleet = Fleet(Vec::new());
    // The recorder first, so that it sees every topic from its first message.
    let mut recorder = Fleet(Vec::new());
    if let Some(dir) = &record {
        recorder.0.push(launcher.spawn(
            "recorder",
            &[
                s("bag"),
                s("record"),
                s("-a"),
                s("-o"),
                dir.display().to_string(),
            ],
        )?);
        std::thread::sleep(Duration::from_millis(300));
    }
    let procs = &mut fleet.0;
    procs.push(launcher.spawn(
        "sim",
        &[
            s("sim"),
            s("--ros-args"),
            s("-p"),
            format!("scenario:={}", scenario.display()),
        ],
    )?);
    for base in &robot.bases {
        let args = vec![
            s("base"),
            s("--ros-args"),
            s("-r"),
            format!("__ns:=/base_{}", base.id),
            s("-p"),
            format!("robot:={robot_arg}"),
            s("-p"),
            format!("base_id:={}", base.id),
            s("-p"),
            format!("cable_ea:={ea:?}"),
            s("-p"),
            format!("home_pose:={}", list(&home)),
            s("-p"),
            format!("htlca:={}", !no_htlca),
            s("-p"),
            format!(
                "load_cell_range:={:?}",
                sc.params.sensors.load_cell_full_scale
            ),
        ];
        procs.push(launcher.spawn(&format!("base_{}", base.id), &args)?);
    }
    // Let discovery settle before the master starts commanding.
    std::thread::sleep(Duration::from_millis(500));
    let master_args = vec![
        s("master"),
        s("--ros-args"),
        s("-p"),
        format!("robot:={robot_arg}"),
        s("-p"),
        format!("circle.centre:={}", list(&home[..3])),
        s("-p"),
        format!("circle.radius:={radius:?}"),
        s("-p"),
        format!("circle.period:={period:?}"),
    ];
    procs.push(launcher.spawn("master", &master_args)?);
    let mut restarts = std::collections::BTreeMap::<String, Vec<Value>>::new();

    // Ctrl-C or SIGTERM ends the run early, as cleanly as --duration does.
    let stop = taut_ros::shutdown_flag().map_err(|e| Failure::Compute(e.to_string()))?;
    let started = Instant::now();
    let mut last_report = 0;
    while started.elapsed().as_secs_f64() < duration && !taut_ros::should_stop(&stop) {
        if let Some((k, status)) = procs
            .iter_mut()
            .enumerate()
            .find_map(|(k, p)| p.child.try_wait().ok().flatten().map(|s| (k, s)))
        {
            let name = procs[k].name.clone();
            if !restart {
                for p in procs.iter() {
                    interrupt(p);
                }
                return Err(Failure::Compute(format!("{name} stopped early ({status})")));
            }
            eprintln!("\nfleet: {name} exited ({status}); restarting it");
            restarts.entry(name.clone()).or_default().push(json!({
                "exited": status.to_string(),
                "at": taut_ros::now(),
            }));
            let args = procs[k].args.clone();
            procs[k] = launcher.spawn(&name, &args)?;
        }
        let secs = started.elapsed().as_secs();
        if secs != last_report {
            last_report = secs;
            eprint!(
                "\rfleet: {secs:>4} / {duration:.0} s, {} nodes running",
                procs.len()
            );
        }
        std::thread::sleep(Duration::from_millis(50));
    }
    eprintln!();
    // Stop in reverse order: master, bases, sim.
    let mut summaries = Vec::new();
    while let Some(p) = procs.pop() {
        interrupt(&p);
        summaries.push(finish(p));
    }
    let recorded = match recorder.0.pop() {
        Some(p) => Some(stop_recorder(
            p,
            record.as_deref().unwrap_or(Path::new(".")),
        )?),
        None => None,
    };
    let mut failures = Vec::new();
    let mut nodes = serde_json::Map::new();
    for (name, r) in summaries {
        match r {
            Ok(v) => {
                nodes.insert(name, v);
            }
            Err(e) => failures.push(format!("{name}: {e}")),
        }
    }
    if !failures.is_empty() {
        return Err(Failure::Compute(format!(
            "nodes failed: {}",
            failures.join("; ")
        )));
    }
    // Per cable, in the robot file's order.
    let mut per_cable = Vec::new();
    let mut lost = 0;
    for base in &robot.bases {
        let v = &nodes[&format!("base_{}", base.id)];
        lost += v["commands_lost"].as_u64().unwrap_or(0);
        for (k, name) in v["cables"].as_array().into_iter().flatten().enumerate() {
            per_cable.push(json!({
                "cable": name,
                "tension_error_mean": v["tension_error_mean"][k],
                "tension_error_max": v["tension_error_max"][k],
            }));
        }
    }
    let sim = &nodes["sim"];
    for (k, c) in per_cable.iter_mut().enumerate() {
        c["slack_time"] = sim["slack_time"][k].clone();
        c["tension_min"] = sim["tension_min"][k].clone();
        c["tension_max"] = sim["tension_max"][k].clone();
    }
    let summary = json!({
        "scenario": sc.name,
        "duration": duration,
        "cables": per_cable,
        "ee_tracking_error": sim["ee_tracking_error"],
        "messages_lost": lost,
        "commands_sent": nodes["master"]["commands_sent"],
        "references_refused": nodes["master"]["references_refused"],
        "bases_lost": nodes["master"]["bases_lost"],
        "restarts": restarts,
        "nodes": Value::Object(nodes),
    });
    let mut summary = summary;
    if let Some(r) = recorded {
        summary["bag"] = r;
    }
    Ok(summary)
}
