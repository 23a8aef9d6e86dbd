//! `taut sim`: the simulator's node ([`taut_core::node::exec::SimNode`]:
//! its core, port table and codecs) over DDS, standing in for the hardware
//! in real time. Per base (`/base_<i>`; a fixed-frame robot is
//! `/winches`): takes `winch/command` (JointState positions = paid-out
//! lengths, velocity = their rates: the goal is played on at them until
//! the next) and `cmd_vel` (geometry_msgs/Twist), publishes
//! `winch/joint_states` (position = paid-out length since power-on [m],
//! effort = load cell [N]), `wheel_odom` (nav_msgs/Odometry) and `imu`
//! (sensor_msgs/Imu, gyro z). A fixed-frame robot (e.g. IRMA 4U) also
//! publishes what its self-calibration subscribes to, at the AHRS rate
//! with one stamp: `/winches/cable_joints`, `/winches/swivel_joints`,
//! `/winches/ahrs`, and takes `/winches/tension_command` (JointState
//! effort: force control). Ground truth: `/sim/tensions` (JointState
//! effort, every step), `/sim/ee_pose`, `/tf` (world -> ee_true),
//! `/sim/base_poses` (geometry_msgs/PoseArray) and `/sim/tipping_margins`
//! (JointState position [m] per base) at `truth_rate`.

use std::path::Path;
use std::time::Duration;

use taut_core::node::exec::SimNode;
use taut_core::node::sim::{MAX_CATCH_UP, SimCore, SimNodeParams};
use taut_core::sim::parse_scenario;
use taut_ros::convert::{self, load_robot};
use taut_ros::transport::{Plain, spin};
use taut_ros::util::RealTime;
use taut_ros::{RosError, RosNode, configure};

fn input(e: impl std::fmt::Display) -> RosError {
    RosError::Compute(e.to_string())
}

pub fn run(argv: &[String]) -> Result<(), RosError> {
    let (_, cfg) = configure(argv, "sim", "/")?;
    let params = SimNodeParams::from_params(&cfg.params)?;
    let text = std::fs::read_to_string(&params.scenario).map_err(|e| RosError::File {
        file: params.scenario.clone(),
        message: e.to_string(),
    })?;
    let scenario = parse_scenario(&text, &params.scenario)?;
    let robot_path = Path::new(&params.scenario)
        .parent()
        .unwrap_or(Path::new("."))
        .join(&scenario.robot);
    let robot = load_robot(&robot_path.display().to_string())?;
    let rtf = params.realtime_factor;
    let core = SimCore::new(params, &scenario, &robot).map_err(input)?;
    let dt = core.time_step();
    let ros = RosNode::new(cfg)?;
    let mut node = SimNode::new(core, &robot);
    // Simulated time kept on the wall clock the nodes stamp with: a sim
    // starved of CPU for a moment catches up instead of falling behind the
    // master's plan (the bases' and winches' motion would part).
    let mut rate = RealTime::new(
        Duration::from_secs_f64(dt / rtf),
        Duration::from_nanos(MAX_CATCH_UP.nanos() as u64),
    );
    let exec = spin(ros, &mut node, &mut Plain, &mut rate)?;
    let mut summary = convert::summary("sim", &node.core().summary());
    summary["realtime_lag_max"] = rate.lag_max.as_secs_f64().into();
    summary["realtime_resyncs"] = rate.resyncs.into();
    summary["joint_states_published"] = node.joint_states_published.into();
    summary["publish_failures"] = exec.publish_failures(0).into();
    summary["undecodable"] = serde_json::json!(exec.transport().ros().undecodable());
    println!("{summary}");
    taut_ros::exit_within(taut_ros::TEARDOWN_GRACE);
    Ok(())
}
