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
use taut_core::model::{EulerConvention, Robot};
use taut_core::node::fleet::{FleetOptions, FleetParams, fleet_params};
use taut_core::node::master::MasterParams;
use taut_core::params::{ParamValue, Parameters};
use taut_core::sim::parse_scenario;
use taut_msgs::{CableCommand, JointState, Odometry, PoseArray, PoseStamped};
use taut_ros::{RosNode, Subscription, configure, qos};

use crate::Failure;
use crate::model_cmd::load_robot;
use crate::monitor::Monitor;

#[derive(Subcommand, Clone)]
pub enum FleetCommand {
    /// Run sim + bases + master for a scenario and print the summary.
    Run(Box<RunArgs>),
    /// The fleet's metrics from its topics (what `run` starts on a host of
    /// its own): prints them as JSON when stopped (SIGINT/SIGTERM).
    #[command(hide = true)]
    Monitor {
        #[arg(long)]
        robot: PathBuf,
        /// The master's hold time [s] (the metrics start after it).
        #[arg(long)]
        hold_time: f64,
    },
}

#[derive(clap::Args, Clone)]
pub struct RunArgs {
    #[arg(long, default_value = "params/scenarios/mcdpr_parked_hold.yaml")]
    scenario: PathBuf,
    /// Seconds to run.
    #[arg(long, default_value_t = 10.0)]
    duration: f64,
    /// Radius of the EE circle [m] (0 = hold the home pose; default:
    /// the master's, 0.05 m).
    #[arg(long)]
    radius: Option<f64>,
    /// Seconds per revolution of the circle (the master's default: 10).
    #[arg(long)]
    period: Option<f64>,
    /// Seconds the master holds home after its first command (the
    /// metrics start after them; the master's default: 2).
    #[arg(long)]
    hold_time: Option<f64>,
    /// Control time of each command [s] (the master's default: 10/rate).
    #[arg(long)]
    control_time: Option<f64>,
    /// Length-only cable loops (the paper's "W/O HTLCA").
    #[arg(long)]
    no_htlca: bool,
    /// HTLCA's integral time constant [s] on every base (the base's
    /// default: 0.05; docs/TASKS.md has what a slower one gives a task).
    #[arg(long)]
    htlca_tau: Option<f64>,
    /// Time constant of the master's EE pose feedback from the cables'
    /// lengths [s] (0: off; the master's default).
    #[arg(long)]
    ee_feedback_tau: Option<f64>,
    /// Directory for each node's stderr log.
    #[arg(long)]
    logs: Option<PathBuf>,
    /// Record every topic of the run into this bag (`taut bag record -a`).
    #[arg(long)]
    record: Option<PathBuf>,
    /// Serve the run live in Foxglove at HOST:PORT (`taut foxglove`).
    #[arg(long)]
    foxglove: Option<String>,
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
    /// Run this task file (docs/TASKS.md) through the master's
    /// `/follow_path` once the fleet is up (the circle's radius defaults to
    /// 0): the run ends 1 s after its result (`--duration` caps it) and the
    /// summary has a `task` object; exit 1 unless it succeeded.
    #[arg(long)]
    task: Option<PathBuf>,
    /// Bases and master as managed (lifecycle) nodes, brought up in order
    /// as a lifecycle manager does: every base configured, then the master,
    /// then every base activated, then the master; the summary's `managed`
    /// says how long it took.
    #[arg(long)]
    managed: bool,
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
        // Root only (CAP_SYS_NICE); else everything runs at 0, as it was.
        if let Some(pid) = rustix::process::Pid::from_raw(child.id() as i32) {
            let _ = rustix::process::setpriority_process(Some(pid), nice_of(name));
        }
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

/// How long a stopped node may take to exit before SIGKILL.
const NODE_GRACE: Duration = Duration::from_secs(5);
const RECORDER_GRACE: Duration = Duration::from_secs(30);
/// The nodes' and the monitor's nice value: a base's, as its deployment
/// unit runs it (launch-scripts/deploy/taut-base@.service: its 500 Hz loop
/// before anything else on the machine), and the master's and the sim's
/// (which stands in for the base's hardware) alike. At 0 beside two busy
/// loops, the LAN rehearsal's mean tension error rose from 0.021 N to
/// 0.031-0.101 N in 3 runs of 5 (tests/lan.rs).
const NODE_NICE: i32 = -10;
/// The recorder's, before the nodes it records: starved, its sockets
/// overflow and best-effort streams lose samples (kernel RcvbufErrors
/// under two busy loops).
const RECORDER_NICE: i32 = -15;

/// The nice value a fleet process starts with. The Foxglove bridge's is
/// the nodes': it is how the lab watches the run, and at 0 beside two busy
/// loops it passed on no marker array in 2 s (tests/ros2_tools.rs).
fn nice_of(name: &str) -> i32 {
    match name {
        "recorder" => RECORDER_NICE,
        _ => NODE_NICE,
    }
}

/// Waits for a child (SIGKILL after `grace`) and parses the JSON it printed.
fn finish(mut p: Proc, grace: Duration) -> (String, Result<Value, String>) {
    let deadline = Instant::now() + grace;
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
    // Longer than a node's: a recorder that fell behind on a loaded machine
    // takes what its readers hold, then finishes the bag (killed, the bag
    // would have no summary).
    let (_, result) = finish(p, RECORDER_GRACE);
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

/// `--ros-args` for a node's parameters: `-p name:=value ...`.
fn ros_args(params: &[(String, ParamValue)]) -> Vec<String> {
    let mut args = vec!["--ros-args".to_string()];
    for (name, value) in params {
        args.push("-p".into());
        args.push(format!("{name}:={}", value.to_arg()));
    }
    args
}

/// The master's hold time for these parameters (the metrics start after it).
fn hold_time(params: &FleetParams) -> Result<f64, Failure> {
    let p = Parameters::load(&[], &params.master, "/master")
        .and_then(|p| MasterParams::from_params(&p))
        .map_err(|e| Failure::Input(e.to_string()))?;
    Ok(p.hold_time)
}

/// The fleet's metrics, live: the monitor's topics over DDS.
struct LiveMonitor {
    _node: RosNode,
    monitor: Monitor,
    commands: Vec<Subscription<CableCommand>>,
    states: Vec<(String, Subscription<JointState>)>,
    estimates: Vec<Subscription<JointState>>,
    odometry: Vec<Subscription<Odometry>>,
    tensions: Subscription<JointState>,
    tipping: Subscription<JointState>,
    ee: Subscription<PoseStamped>,
    bases: Subscription<PoseArray>,
    reference: Subscription<PoseStamped>,
}

impl LiveMonitor {
    fn new(robot: &Robot, hold_time: f64) -> Result<Self, Failure> {
        let dds = |e: taut_ros::RosError| Failure::Compute(format!("fleet monitor: {e}"));
        let (_, cfg) = configure(&[], "taut_fleet_monitor", "/").map_err(dds)?;
        let mut node = RosNode::new(cfg).map_err(dds)?;
        let (mut commands, mut states, mut odometry) = (Vec::new(), Vec::new(), Vec::new());
        let mut estimates = Vec::new();
        for b in &robot.bases {
            let ns = format!("/base_{}", b.id);
            commands.push(
                node.subscription(&format!("{ns}/cable_command"), qos::command())
                    .map_err(dds)?,
            );
            let topic = format!("{ns}/cable_state");
            states.push((
                topic.clone(),
                node.subscription(&topic, qos::sensor()).map_err(dds)?,
            ));
            odometry.push(
                node.subscription(&format!("{ns}/odom"), qos::sensor())
                    .map_err(dds)?,
            );
            estimates.push(
                node.subscription(&format!("{ns}/tension_estimate"), qos::sensor())
                    .map_err(dds)?,
            );
        }
        Ok(Self {
            tensions: node
                .subscription("/sim/tensions", qos::sensor())
                .map_err(dds)?,
            tipping: node
                .subscription("/sim/tipping_margins", qos::sensor())
                .map_err(dds)?,
            ee: node
                .subscription("/sim/ee_pose", qos::sensor())
                .map_err(dds)?,
            bases: node
                .subscription("/sim/base_poses", qos::sensor())
                .map_err(dds)?,
            reference: node
                .subscription("/ee_reference", qos::sensor())
                .map_err(dds)?,
            _node: node,
            monitor: Monitor::new(robot, hold_time, 0),
            commands,
            states,
            estimates,
            odometry,
        })
    }

    fn poll(&mut self) {
        let m = &mut self.monitor;
        for (b, sub) in self.commands.iter().enumerate() {
            for c in sub.drain() {
                m.cable_command(&c);
            }
            for o in self.odometry[b].drain() {
                m.odometry(b, &o);
            }
            for e in self.estimates[b].drain() {
                m.tension_estimate(b, &e);
            }
        }
        for (topic, sub) in &self.states {
            for s in sub.drain() {
                m.cable_state(topic, &s);
            }
        }
        for r in self.reference.drain() {
            m.reference(&r);
        }
        for t in self.tensions.drain() {
            m.true_tensions(&t);
        }
        for t in self.tipping.drain() {
            m.tipping(&t);
        }
        for e in self.ee.drain() {
            m.ee_pose(&e);
        }
        for b in self.bases.drain() {
            m.base_poses(&b);
        }
    }
}

pub fn run(cmd: FleetCommand) -> Result<(), Failure> {
    match cmd {
        FleetCommand::Run(args) => run_fleet(*args),
        FleetCommand::Monitor { robot, hold_time } => monitor(&robot, hold_time),
    }
}

/// `taut fleet monitor`: the monitor until SIGINT/SIGTERM, then its metrics.
fn monitor(robot: &Path, hold_time: f64) -> Result<(), Failure> {
    let robot = load_robot(robot)?;
    let stop = taut_ros::shutdown_flag().map_err(|e| Failure::Compute(e.to_string()))?;
    let mut live = LiveMonitor::new(&robot, hold_time)?;
    while !taut_ros::should_stop(&stop) {
        live.poll();
        std::thread::sleep(Duration::from_millis(5));
    }
    live.poll();
    println!(
        "{}",
        crate::scenario_cmd::metrics_json(&live.monitor.metrics())
    );
    Ok(())
}

fn run_fleet(cmd: RunArgs) -> Result<(), Failure> {
    let RunArgs {
        report: Some(out), ..
    } = &cmd
    else {
        let summary = run_once(cmd)?;
        println!("{summary}");
        return match summary["task"]["result"].as_str() {
            None | Some("succeeded") => Ok(()),
            Some(r) => Err(Failure::Compute(format!("task {r}"))),
        };
    };
    let out = out.clone();
    let scratch = std::env::temp_dir().join(format!("taut-fleet-report-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&scratch);
    std::fs::create_dir_all(&scratch).map_err(|e| Failure::Input(e.to_string()))?;
    let mut summaries = Vec::new();
    let mut runs = Vec::new();
    for htlca in [true, false] {
        let mut c = cmd.clone();
        let RunArgs {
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
    let RunArgs { duration, .. } = &cmd;
    let (robot, params) = setup(&cmd)?;
    let hold = hold_time(&params)?;
    let h = crate::fleet_report::from_bag(&runs[0], &robot, 10, hold)?;
    let l = crate::fleet_report::from_bag(&runs[1], &robot, 10, hold)?;
    let (mh, ml) = (&h.metrics, &l.metrics);
    let rows = vec![
        (
            "max tension (load cells) [N]",
            mh.max_tension,
            ml.max_tension,
        ),
        (
            "mean |T_TDA - T| [N]",
            mh.mean_abs_tension_error,
            ml.mean_abs_tension_error,
        ),
        ("KDE peak [1/N]", mh.kde_peak, ml.kde_peak),
        (
            "longest time below T_min (true tension) [s]",
            mh.longest_slack,
            ml.longest_slack,
        ),
        (
            "EE tracking error, max [m]",
            mh.ee_tracking_error.max,
            ml.ee_tracking_error.max,
        ),
    ];
    let intro = format!(
        "The fleet over DDS (sim, {} base nodes, master as processes), {duration} s per run, from the runs' bags; metrics after the master's {hold} s hold.",
        robot.bases.len()
    );
    let sc_name = summaries[0]["scenario"].as_str().unwrap_or("").to_string();
    let cables: Vec<u32> = robot.cables.iter().map(|c| c.id).collect();
    crate::scenario_cmd::write_report(
        &out,
        &sc_name,
        &intro,
        &rows,
        &cables,
        [(&h.trace, &h.errors), (&l.trace, &l.errors)],
        Some(&crate::scene_view::scene_html(
            &crate::scene_view::frames_from_bag(&runs[0])?,
        )),
    )?;
    let _ = std::fs::remove_dir_all(&scratch);
    println!(
        "{}",
        json!({
            "report": out.display().to_string(),
            "htlca_mean_error": mh.mean_abs_tension_error,
            "length_only_mean_error": ml.mean_abs_tension_error,
            "htlca_max_tension": mh.max_tension,
            "length_only_max_tension": ml.max_tension,
            "htlca": summaries[0],
            "length_only": summaries[1],
        })
    );
    Ok(())
}

/// The robot and every node's parameters of a run.
fn setup(cmd: &RunArgs) -> Result<(Robot, FleetParams), Failure> {
    let RunArgs {
        scenario,
        radius,
        period,
        hold_time,
        control_time,
        no_htlca,
        htlca_tau,
        ee_feedback_tau,
        task,
        ..
    } = cmd;
    let text = std::fs::read_to_string(scenario)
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
    Planner::new(robot.clone(), EulerConvention::Xyz)
        .plan(&sc.initial.pose, &robot.nominal_base_poses())
        .map_err(|e| Failure::Compute(e.to_string()))?
        .map_err(|r| Failure::Input(format!("{}: initial pose: {r}", scenario.display())))?;
    let opts = FleetOptions {
        htlca: !no_htlca,
        radius: radius.or(task.as_ref().map(|_| 0.0)),
        period: *period,
        hold_time: *hold_time,
        control_time: *control_time,
        htlca_tau: *htlca_tau,
        ee_feedback_tau: *ee_feedback_tau,
        // The nodes run on the wall clock: the bases stay parked.
        paths: false,
        ..Default::default()
    };
    let params = fleet_params(
        &scenario.display().to_string(),
        &robot_path.display().to_string(),
        &sc,
        &robot,
        &opts,
    );
    Ok((robot, params))
}

/// One run of the fleet; returns its summary.
fn run_once(cmd: RunArgs) -> Result<Value, Failure> {
    let (robot, params) = setup(&cmd)?;
    let RunArgs {
        scenario,
        duration,
        logs,
        record,
        host_wrapper,
        restart,
        foxglove,
        task,
        managed,
        ..
    } = cmd;
    // A bad task file stops the run before anything starts.
    let goal = task
        .as_deref()
        .map(crate::plan_cmd::read_task)
        .transpose()?;
    let scenario_name = parse_scenario(&std::fs::read_to_string(&scenario).unwrap_or_default(), "")
        .map(|s| s.name)
        .unwrap_or_default();
    if let Some(dir) = &logs {
        std::fs::create_dir_all(dir)
            .map_err(|e| Failure::Input(format!("{}: {e}", dir.display())))?;
    }
    let launcher = Launcher {
        exe: std::env::current_exe().map_err(|e| Failure::Compute(e.to_string()))?,
        wrapper: host_wrapper,
        logs: logs.clone(),
    };
    let s = |v: &str| v.to_string();
    let mut fleet = Fleet(Vec::new());
    // The monitor and the recorder first, so that they see every topic from
    // its first message.
    let robot_path = params.bases[0]
        .1
        .iter()
        .find(|(k, _)| k == "robot")
        .map(|(_, v)| v.to_arg())
        .unwrap_or_default();
    let mut monitor = Fleet(vec![launcher.spawn(
        "monitor",
        &[
            s("fleet"),
            s("monitor"),
            s("--robot"),
            robot_path,
            s("--hold-time"),
            format!("{:?}", hold_time(&params)?),
        ],
    )?]);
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
    let mut bridge = Fleet(Vec::new());
    if let Some(bind) = &foxglove {
        crate::foxglove_cmd::parse_bind(bind)?;
        bridge
            .0
            .push(launcher.spawn("foxglove", &[s("foxglove"), s("--bind"), bind.clone()])?);
    }
    let procs = &mut fleet.0;
    let launched = Instant::now();
    spawn_nodes(&launcher, &params, managed, procs)?;
    let bring_up = if managed {
        let ids: Vec<u32> = params.bases.iter().map(|(id, _)| *id).collect();
        Some(bring_up(&ids, Duration::from_secs(10), launched)?)
    } else {
        None
    };
    let mut client = match &task {
        Some(file) => {
            // The master's first commands first: the task starts from them.
            std::thread::sleep(Duration::from_millis(500));
            let args = [s("action"), s("follow-path"), file.display().to_string()];
            let mut args = args.to_vec();
            args.extend([s("--timeout"), format!("{duration}")]);
            Some(launcher.spawn("task", &args)?)
        }
        None => None,
    };
    let restarts = supervise(procs, &mut client, &launcher, restart, duration)?;
    eprintln!();
    let task_reply = client.map(|c| {
        interrupt(&c);
        task_reply(c)
    });
    // The monitor first: its window ends while the whole fleet still runs
    // (stopping the master first left the sim holding stale commands, a
    // transient of up to 0.19 N above anything the run had, in its max).
    let (_, measured) = finish(
        {
            let p = monitor.0.pop().expect("the monitor");
            interrupt(&p);
            p
        },
        NODE_GRACE,
    );
    // Then in reverse order: master, bases, sim.
    let mut summaries = Vec::new();
    while let Some(p) = procs.pop() {
        interrupt(&p);
        summaries.push(finish(p, NODE_GRACE));
    }
    let mut metrics = measured.map_err(|e| Failure::Compute(format!("monitor: {e}")))?;
    for p in bridge.0.drain(..) {
        interrupt(&p);
        let _ = finish(p, NODE_GRACE);
    }
    let recorded = match recorder.0.pop() {
        Some(p) => Some(stop_recorder(
            p,
            record.as_deref().unwrap_or(Path::new(".")),
        )?),
        None => None,
    };
    let nodes = node_summaries(summaries)?;
    let (per_cable, lost, refused) = per_cable(&robot, &nodes);
    let sim = &nodes["sim"];
    metrics["commands_lost"] = json!(lost);
    metrics["refused_readings"] = json!(refused);
    let mut summary = json!({
        "scenario": scenario_name,
        "duration": duration,
        "metrics": metrics,
        "cables": per_cable,
        "ee_tracking_error": sim["ee_tracking_error"],
        "messages_lost": lost,
        "commands_sent": nodes["master"]["commands_sent"],
        "references_refused": nodes["master"]["references_refused"],
        "bases_lost": nodes["master"]["bases_lost"],
        "restarts": restarts,
        "nodes": Value::Object(nodes),
    });
    if let Some(r) = recorded {
        summary["bag"] = r;
    }
    if let Some(b) = bring_up {
        summary["managed"] = b;
    }
    if let (Some(reply), Some(goal)) = (task_reply, &goal) {
        summary["task"] = task_summary(&reply, goal, &summary["nodes"]["sim"]["final_ee_pose"]);
    }
    Ok(summary)
}

/// Runs the fleet for `duration` (or until Ctrl-C, or 1 s after the task
/// client's end): a node that exits stops the run, or with `restart` is
/// started again. The restarts, by node.
fn supervise(
    procs: &mut [Proc],
    client: &mut Option<Proc>,
    launcher: &Launcher,
    restart: bool,
    duration: f64,
) -> Result<std::collections::BTreeMap<String, Vec<Value>>, Failure> {
    let mut task_over: Option<Instant> = None;
    let mut restarts = std::collections::BTreeMap::<String, Vec<Value>>::new();

    // Ctrl-C or SIGTERM ends the run early, as cleanly as --duration does.
    let stop = taut_ros::shutdown_flag().map_err(|e| Failure::Compute(e.to_string()))?;
    let started = Instant::now();
    let mut last_report = 0;
    while started.elapsed().as_secs_f64() < duration
        && !taut_ros::should_stop(&stop)
        && task_over.is_none_or(|t| t.elapsed() < TASK_SETTLE)
    {
        if let Some(c) = client.as_mut().filter(|_| task_over.is_none())
            && c.child.try_wait().ok().flatten().is_some()
        {
            task_over = Some(Instant::now());
        }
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
    Ok(restarts)
}

/// The sim, the bases and, once discovery settled, the master (`managed`:
/// bases and master as lifecycle nodes), into `procs` in that order.
fn spawn_nodes(
    launcher: &Launcher,
    params: &FleetParams,
    managed: bool,
    procs: &mut Vec<Proc>,
) -> Result<(), Failure> {
    let s = |v: &str| v.to_string();
    let lifecycle = |args: &mut Vec<String>| {
        if managed {
            args.extend([s("-p"), s("managed:=true")]);
        }
    };
    let mut args = vec![s("sim")];
    args.extend(ros_args(&params.sim));
    procs.push(launcher.spawn("sim", &args)?);
    for (id, p) in &params.bases {
        let mut args = vec![
            s("base"),
            s("--ros-args"),
            s("-r"),
            format!("__ns:=/base_{id}"),
        ];
        args.extend(ros_args(p).into_iter().skip(1));
        lifecycle(&mut args);
        procs.push(launcher.spawn(&format!("base_{id}"), &args)?);
    }
    // Let discovery settle before the master starts commanding.
    std::thread::sleep(Duration::from_millis(500));
    let mut args = vec![s("master")];
    args.extend(ros_args(&params.master));
    lifecycle(&mut args);
    procs.push(launcher.spawn("master", &args)?);
    Ok(())
}

/// The nodes' JSON summaries by name; an error if any failed.
fn node_summaries(
    summaries: Vec<(String, Result<Value, String>)>,
) -> Result<serde_json::Map<String, Value>, Failure> {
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
    Ok(nodes)
}

/// Per cable, in the robot file's order: the bases' tension errors and the
/// sim's true tensions and slack; and the bases' lost commands and refused
/// readings, summed.
fn per_cable(robot: &Robot, nodes: &serde_json::Map<String, Value>) -> (Vec<Value>, u64, u64) {
    let mut per_cable = Vec::new();
    let (mut lost, mut refused) = (0, 0);
    for base in &robot.bases {
        let v = &nodes[&format!("base_{}", base.id)];
        lost += v["commands_lost"].as_u64().unwrap_or(0);
        refused += v["refused_readings"].as_u64().unwrap_or(0);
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
    (per_cable, lost, refused)
}

/// `--managed`: the fleet brought up as a lifecycle manager would, each
/// transition asked for and answered in turn: configure every base, then
/// the master (it reads the robot and hears the bases), then activate every
/// base, then the master (it pretensions and runs).
fn bring_up(bases: &[u32], timeout: Duration, launched: Instant) -> Result<Value, Failure> {
    use taut_ros::lifecycle_client::LifecycleClient;
    let compute = |e: taut_ros::RosError| Failure::Compute(e.to_string());
    let (_, cfg) =
        configure(&[], "taut_fleet_manager", "/").map_err(|e| Failure::Input(e.to_string()))?;
    let mut ros = RosNode::new(cfg).map_err(compute)?;
    let mut names: Vec<String> = bases.iter().map(|id| format!("/base_{id}/base")).collect();
    names.push("/master".into());
    let clients = names
        .iter()
        .map(|n| LifecycleClient::new(&mut ros, n))
        .collect::<Result<Vec<_>, _>>()
        .map_err(compute)?;
    let started = Instant::now();
    let mut steps = Vec::new();
    for transition in ["configure", "activate"] {
        for (name, client) in names.iter().zip(&clients) {
            if !client.change(0, transition, timeout).map_err(compute)? {
                return Err(Failure::Compute(format!("{name} refused {transition}")));
            }
            let at = started.elapsed().as_secs_f64();
            steps.push(json!({"node": name, "transition": transition, "at_s": at}));
        }
    }
    Ok(json!({
        // From the first transition asked for, and from the first node's launch.
        "active_after_s": started.elapsed().as_secs_f64(),
        "active_after_launch_s": launched.elapsed().as_secs_f64(),
        "steps": steps,
    }))
}

/// How long the fleet runs on after its task's result.
const TASK_SETTLE: Duration = Duration::from_secs(1);

/// The action client's JSON (its last line), whatever its exit.
fn task_reply(mut p: Proc) -> Value {
    let _ = p.child.wait();
    let mut out = String::new();
    if let Some(mut s) = p.child.stdout.take() {
        let _ = s.read_to_string(&mut out);
    }
    serde_json::from_str(out.trim().lines().last().unwrap_or("")).unwrap_or(Value::Null)
}

/// The `task` object of a run: the master's result and refusal, the
/// simulator's true final pose and its distance from the task's last pose.
fn task_summary(reply: &Value, goal: &taut_core::task::Task, final_pose: &Value) -> Value {
    let result = match (reply["accepted"].as_bool(), reply["result"].as_str()) {
        (Some(true), Some(r)) => r.to_string(),
        (Some(false), _) => "refused".to_string(),
        _ => "no answer".to_string(),
    };
    let pose: Option<[f64; 6]> = serde_json::from_value(final_pose.clone()).ok();
    let final_error = pose
        .zip(goal.poses.last())
        .map(|(p, l)| taut_core::task::position_distance(&p, l));
    json!({
        "result": result,
        "refusal": reply.get("refusal").cloned().unwrap_or(Value::Null),
        "message": reply["message"],
        "duration": reply["duration"],
        "min_margin": reply["min_margin"],
        "master_final_error": reply["final_error"],
        "final_pose": pose,
        "final_error": final_error,
    })
}
