//! `taut base`: a mobile base's node ([`taut_core::node::exec::BaseNode`]:
//! its core, port table and codecs) over DDS, one per base (in
//! `/base_<i>`, on its Jetson/PC). In: the master's `cable_command`
//! (taut_msgs/CableCommand), the winches' `winch/joint_states`, the drive's
//! `wheel_odom` and the `imu`. Out: `winch/command` (JointState positions =
//! paid-out lengths at the stamp, velocity = their rates), `cable_state` (JointState: length [m] as position,
//! load cell [N] as effort), `tension_estimate` (JointState effort: the EE
//! side's tension the loop regulates, with `friction.estimate`), `odom`
//! (nav_msgs/Odometry of the EKF in the world frame, with covariance),
//! `/tf` (base_<i>_odom -> base_<i>), `/tf_static` (world -> base_<i>_odom,
//! base_<i> -> its pulleys; [`taut_core::node::frames`]), `cmd_vel`
//! (geometry_msgs/Twist to the drive) and `/diagnostics`. What the base
//! does, and its parameters, are the core's.
//!
//! The winches are the simulator's topics, or with `hardware: dynamixel`
//! Dynamixel servos and the load cells' serial line (taut_hw, a
//! [`taut_core::hw::WinchInterface`]), which the node reads and writes
//! itself each period, publishing what it read on `winch/joint_states`
//! (for bags and tools). A trip of its own supervisor raises
//! `/emergency_stop` for the fleet.

use std::time::Duration;

use taut_core::hw::{Hardware, WinchInterface};
use taut_core::model::Robot;
use taut_core::node::base::{BaseCore, BaseParams, SetupError};
use taut_core::node::exec::BaseNode;
use taut_hw::winches::Winches;
use taut_ros::convert::{self, load_robot};
use taut_ros::params::Parameters;
use taut_ros::transport::{Extras, spin};
use taut_ros::util::Rate;
use taut_ros::{LiveParameters, RosError, RosNode, configure};

pub fn run(argv: &[String]) -> Result<(), RosError> {
    let (_, cfg) = configure(argv, "base", "/")?;
    let params = BaseParams::from_params(&cfg.params)?;
    let robot = load_robot(&params.robot)?;
    let period = Duration::from_secs_f64(1.0 / params.rate);
    let core = BaseCore::new(params, &robot).map_err(|e| match e {
        SetupError::Compute(e) => RosError::from(e),
        e => RosError::Params(cfg.params.error(e.field(), e.to_string())),
    })?;
    // The hardware opens first: a wrong port, baud, id or model stops the
    // node here, naming the parameter, before anything moves. A managed
    // base opens it at configure and arms it at activate.
    let managed = taut_core::params::Reader::new(&cfg.params).bool("managed", false)?;
    let winches = open_hardware(&core, &robot, &cfg.params, managed)?;
    let name = cfg.fqn();
    let live = LiveParameters::new(BaseParams::LIVE, BaseParams::from_params);
    let ros = RosNode::with_live(cfg, Some(live))?;
    let mut node = BaseNode::new(core, &robot, winches);
    let p = node.core().params();
    log::info!(
        "base {}: cables {:?}, {} Hz, HTLCA {}, hardware {}",
        p.base_id,
        node.core().names(),
        p.rate,
        if p.htlca { "on" } else { "off" },
        match p.hardware {
            Hardware::Sim => "sim",
            Hardware::Dynamixel { .. } => "dynamixel",
        }
    );
    let exec = spin(ros, &mut node, &mut Retune, &mut Rate::new(period))?;
    // Ctrl-C / SIGTERM: the servos hold where they are (torque stays on
    // unless dynamixel.torque_off_at_exit: the EE hangs on its cables).
    if let Some(Err(e)) = node.winches().map(|w| w.shut_down()) {
        log::error!("holding at exit failed: {e}");
    }
    let ros = exec.transport().ros();
    let mut summary = convert::summary(&name, &node.core().summary(ros.now()));
    summary["undecodable"] = serde_json::json!(ros.undecodable());
    println!("{summary}");
    taut_ros::exit_within(taut_ros::TEARDOWN_GRACE);
    Ok(())
}

/// The Dynamixel servos and load cells of `hardware: dynamixel` (None: the
/// simulator's topics), open and armed, or closed for a managed base.
fn open_hardware(
    core: &BaseCore,
    robot: &Robot,
    params: &Parameters,
    managed: bool,
) -> Result<Option<Box<dyn WinchInterface>>, RosError> {
    let Hardware::Dynamixel { bus, load_cells } = &core.params().hardware else {
        return Ok(None);
    };
    let winch = robot.winch.as_ref().expect("checked by BaseCore::new");
    let max_age = core.params().reading_timeout;
    let hw = if managed {
        Winches::closed(bus, load_cells, winch, max_age)
    } else {
        Winches::open(bus, load_cells, winch, max_age)
            .map_err(|e| RosError::Params(params.error(e.field, e.message)))?
    };
    Ok(Some(Box::new(hw)))
}

/// Takes a parameter set the node accepted since the last period.
struct Retune;

impl Extras<BaseNode> for Retune {
    fn before(
        &mut self,
        node: &mut BaseNode,
        ros: &mut RosNode,
        _: taut_core::time::Stamp,
    ) -> Result<(), RosError> {
        let Some(p) = ros.parameter_changes() else {
            return Ok(());
        };
        // Checked by the validator; a failure here is a bug, not input.
        match BaseParams::from_params(&p) {
            Ok(p) => {
                node.core_mut().set_live(&p);
                log::info!(
                    "HTLCA retuned: tau {} s, max correction {} m, ramp {} s",
                    p.htlca_tau,
                    p.htlca_max_correction,
                    p.htlca_ramp_time
                );
            }
            Err(e) => log::error!("parameters refused after the check: {e}"),
        }
        Ok(())
    }
}
