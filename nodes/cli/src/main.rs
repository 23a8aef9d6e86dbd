//! `taut`: every node and tool of the stack as a subcommand.
//!
//! Exit status: 0 success, 1 a computation failed (e.g. no convergence),
//! 2 bad input (a params or robot file with errors, bad arguments).

mod action_cmd;
mod bag_cmd;
mod calibrate_cmd;
mod fleet_cmd;
mod fleet_report;
mod foxglove_cmd;
mod hw_cmd;
mod lifecycle_cmd;
mod model_cmd;
mod monitor;
mod plan_cmd;
mod plan_page;
mod player_keys;
mod report;
mod scenario_cmd;
mod scene_view;
mod service_cmd;
mod sim_cmd;
mod topic_cmd;

use std::process::ExitCode;

use clap::{Parser, Subcommand};

#[derive(Parser)]
#[command(
    name = "taut",
    version,
    about = "ROS 2 stack for cable-driven parallel robots"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Robot model: inverse kinematics, tension distribution, statics.
    #[command(subcommand)]
    Model(model_cmd::ModelCommand),
    /// The simulator: `taut sim --ros-args ...` runs it as a ROS 2 node;
    /// `taut sim run --scenario F` runs a scenario in-process.
    #[command(args_conflicts_with_subcommands = true)]
    Sim {
        #[command(subcommand)]
        action: Option<sim_cmd::SimCommand>,
        /// ROS arguments of the node (`--ros-args -p scenario:=F ...`).
        #[arg(trailing_var_arg = true, allow_hyphen_values = true)]
        ros_args: Vec<String>,
    },
    /// The master node: trajectory, IK and TDA, one cable command per base.
    Master {
        #[arg(trailing_var_arg = true, allow_hyphen_values = true)]
        ros_args: Vec<String>,
    },
    /// The calibration node: initial-pose self-calibration over ROS 2.
    Calibration {
        #[arg(trailing_var_arg = true, allow_hyphen_values = true)]
        ros_args: Vec<String>,
    },
    /// A base node: odometry and the cable loop of one mobile base.
    Base {
        #[arg(trailing_var_arg = true, allow_hyphen_values = true)]
        ros_args: Vec<String>,
    },
    /// The fleet in one process with the HTLCA paper's metrics.
    #[command(subcommand)]
    Scenario(scenario_cmd::ScenarioCommand),
    /// The simulated fleet over DDS (sim + bases + master as processes).
    #[command(subcommand)]
    Fleet(fleet_cmd::FleetCommand),
    /// Tasks: `taut plan check --robot F TASK` times a task and checks it
    /// against the robot's limits before anything moves.
    #[command(subcommand)]
    Plan(plan_cmd::PlanCommand),
    /// Call an action: `taut action move-to --pose ...` (synchronous EE move).
    #[command(subcommand)]
    Action(action_cmd::ActionCommand),
    /// A node's parameters through its parameter services.
    #[command(subcommand)]
    Param(topic_cmd::ParamCommand),
    /// A managed node's lifecycle: `taut lifecycle get /sim`, `taut
    /// lifecycle set /sim configure`.
    #[command(subcommand)]
    Lifecycle(lifecycle_cmd::LifecycleCommand),
    /// Self-calibration: `taut calibrate initial-pose --robot F --bag B`.
    #[command(subcommand)]
    Calibrate(calibrate_cmd::CalibrateCommand),
    /// Bags: record, play, info, reindex, import-csv (rosbag2 layout, mcap).
    #[command(subcommand)]
    Bag(bag_cmd::BagCommand),
    /// Publish to a topic from the command line.
    #[command(subcommand)]
    Topic(topic_cmd::TopicCommand),
    /// Call a service: `taut service call /rosbag2_player/pause
    /// rosbag2_interfaces/srv/Pause` (the player's services).
    #[command(subcommand)]
    Service(service_cmd::ServiceCommand),
    /// The hardware's tools: device emulators on pseudo-terminals, the load
    /// cells' tare and gain calibration.
    #[command(subcommand)]
    Hw(hw_cmd::HwCommand),
    /// The graph live in Foxglove: every topic of a known type over the
    /// Foxglove WebSocket protocol (ros2msg schemas, CDR). Nodes take
    /// `--foxglove HOST:PORT` before `--ros-args` to serve it themselves.
    Foxglove {
        /// HOST:PORT to listen on, e.g. 127.0.0.1:8765.
        #[arg(long, default_value = "127.0.0.1:8765")]
        bind: String,
        /// Only these topics (default: every one discovered).
        #[arg(long, num_args = 1..)]
        topics: Option<Vec<String>>,
    },
    /// The fleet's emergency stop: every base holds its winches and stops
    /// its drive until `taut estop --release` (`/emergency_stop`,
    /// std_msgs/Bool, reliable, transient local).
    Estop {
        /// Release the stop (and any trip latched in the bases).
        #[arg(long)]
        release: bool,
        /// Seconds to stay on the topic for late joiners.
        #[arg(long, default_value_t = 2.0)]
        linger: f64,
    },
}

/// Runs a node, with a Foxglove bridge beside it when its arguments
/// (before `--ros-args`) have `--foxglove HOST:PORT`.
fn with_foxglove(
    args: Vec<String>,
    run: impl FnOnce(&[String]) -> Result<(), taut_ros::RosError>,
) -> Result<(), Failure> {
    let ros = args
        .iter()
        .position(|a| a == "--ros-args")
        .unwrap_or(args.len());
    let Some(at) = args[..ros].iter().position(|a| a == "--foxglove") else {
        return node(run(&args));
    };
    let bind = args
        .get(at + 1)
        .filter(|_| at + 1 < ros)
        .cloned()
        .ok_or_else(|| Failure::Input("--foxglove needs HOST:PORT".into()))?;
    foxglove_cmd::parse_bind(&bind)?;
    let mut rest = args;
    rest.drain(at..at + 2);
    let stop = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
    let bridge = {
        let stop = stop.clone();
        std::thread::spawn(move || foxglove_cmd::bridge(&bind, None, Some(stop)))
    };
    let result = node(run(&rest));
    stop.store(true, std::sync::atomic::Ordering::Relaxed);
    match bridge.join() {
        Ok(Err(e)) if result.is_ok() => Err(e),
        _ => result,
    }
}

fn node(result: Result<(), taut_ros::RosError>) -> Result<(), Failure> {
    result.map_err(|e| {
        if e.is_bad_input() {
            Failure::Input(e.to_string())
        } else {
            Failure::Compute(e.to_string())
        }
    })
}

/// `x,y,z,roll,pitch,yaw` as given, non-finite values included (for tools
/// that test how nodes refuse them); `taut model` validates strictly.
pub fn pose6_raw(s: &str) -> Result<[f64; 6], Failure> {
    let v: Vec<f64> = s
        .split(',')
        .map(|t| {
            t.trim()
                .parse::<f64>()
                .map_err(|_| Failure::Input(format!("--pose: `{}` is not a number", t.trim())))
        })
        .collect::<Result<_, _>>()?;
    let n = v.len();
    v.try_into()
        .map_err(|_| Failure::Input(format!("--pose: expected 6 numbers, got {n}")))
}

/// A failure with the exit status it maps to.
#[derive(Debug)]
pub enum Failure {
    /// Bad input: exit 2.
    Input(String),
    /// A computation that could not finish: exit 1.
    Compute(String),
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    let result = match cli.command {
        Command::Model(cmd) => model_cmd::run(cmd),
        Command::Sim {
            action: Some(cmd), ..
        } => sim_cmd::run(cmd),
        Command::Sim {
            action: None,
            ros_args,
        } => with_foxglove(ros_args, taut_sim_node::run),
        Command::Master { ros_args } => with_foxglove(ros_args, taut_master_node::run),
        Command::Base { ros_args } => with_foxglove(ros_args, taut_base_node::run),
        Command::Calibration { ros_args } => {
            with_foxglove(ros_args, taut_calibration_node::node::run)
        }
        Command::Foxglove { bind, topics } => foxglove_cmd::bridge(&bind, topics, None),
        Command::Fleet(cmd) => fleet_cmd::run(cmd),
        Command::Scenario(cmd) => scenario_cmd::run(cmd),
        Command::Topic(cmd) => topic_cmd::run(cmd),
        Command::Service(cmd) => service_cmd::run(cmd),
        Command::Param(cmd) => topic_cmd::run_param(cmd),
        Command::Lifecycle(cmd) => lifecycle_cmd::run(cmd),
        Command::Action(cmd) => action_cmd::run(cmd),
        Command::Plan(cmd) => plan_cmd::run(cmd),
        Command::Bag(cmd) => bag_cmd::run(cmd),
        Command::Calibrate(cmd) => calibrate_cmd::run(cmd),
        Command::Hw(cmd) => hw_cmd::run(cmd),
        Command::Estop { release, linger } => topic_cmd::estop(!release, linger),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(Failure::Input(msg)) => {
            eprintln!("error: {msg}");
            ExitCode::from(2)
        }
        Err(Failure::Compute(msg)) => {
            eprintln!("error: {msg}");
            ExitCode::from(1)
        }
    }
}
