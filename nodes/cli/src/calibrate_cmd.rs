//! `taut calibrate initial-pose`: the initial-pose self-calibration offline,
//! on a bag of the robot's incremental sensors.

use std::path::PathBuf;

use clap::Subcommand;
use taut_calibration_node::Pipeline;
use taut_calibration_node::samples::{Topics, from_bag};
use taut_core::calibration::SensorSet;
use taut_core::model::EulerConvention;

use crate::Failure;
use crate::model_cmd::load_robot;

#[derive(Subcommand)]
pub enum CalibrateCommand {
    /// Estimate the initial EE pose (calibration paper, Eqs. 13-17).
    InitialPose {
        #[arg(long)]
        robot: PathBuf,
        #[arg(long)]
        bag: PathBuf,
        /// tlse (tensions, lengths, swivels, AHRS), lse (no tensions), or
        /// unified (tensions at equilibria, kinematics at every sample).
        #[arg(long, default_value = "tlse")]
        sensors: String,
        #[arg(long, default_value = "xyz")]
        euler: String,
        /// Kinematic samples after t0 for lse and unified.
        #[arg(long, default_value_t = 128)]
        samples: usize,
        #[arg(long, default_value = "/irma4u/cable_joints")]
        cables_topic: String,
        #[arg(long, default_value = "/irma4u/swivel_joints")]
        swivels_topic: String,
        #[arg(long, default_value = "/irma4u/ahrs")]
        ahrs_topic: String,
        /// Also estimate the AHRS yaw drift rate (for units that drift).
        #[arg(long)]
        estimate_yaw_drift: bool,
        /// Print the result as one JSON document.
        #[arg(long)]
        json: bool,
    },
}

pub fn run(cmd: CalibrateCommand) -> Result<(), Failure> {
    let CalibrateCommand::InitialPose {
        robot,
        bag,
        sensors,
        euler,
        samples,
        cables_topic,
        swivels_topic,
        ahrs_topic,
        estimate_yaw_drift,
        json,
    } = cmd;
    let set = SensorSet::parse(&sensors).ok_or_else(|| {
        Failure::Input(format!(
            "--sensors `{sensors}`: expected tlse, lse or unified"
        ))
    })?;
    let conv = EulerConvention::parse(&euler)
        .ok_or_else(|| Failure::Input(format!("--euler `{euler}`: expected xyz or zyx")))?;
    let robot = load_robot(&robot)?;
    let opened = taut_bag::Bag::open(&bag).map_err(|e| Failure::Input(e.to_string()))?;
    let topics = Topics {
        cables: cables_topic,
        swivels: swivels_topic,
        ahrs: ahrs_topic,
    };
    let (all, rejected) =
        from_bag(&opened, &topics, &robot).map_err(|e| Failure::Input(e.to_string()))?;
    for r in rejected.iter().take(20) {
        eprintln!(
            "warning: {} message at {:.3} s dropped: {}",
            r.topic, r.stamp, r.why
        );
    }
    if rejected.len() > 20 {
        eprintln!("warning: {} more messages dropped", rejected.len() - 20);
    }
    if all.is_empty() {
        return Err(Failure::Input(format!(
            "{}: no complete sample on {}, {} and {} (same header stamps)",
            bag.display(),
            topics.cables,
            topics.swivels,
            topics.ahrs
        )));
    }
    let pipeline = Pipeline {
        set,
        conv,
        kinematic_samples: samples,
        estimate_yaw_drift,
        ..Pipeline::default()
    };
    let result = pipeline.run(&robot, &all).map_err(|e| match e {
        taut_core::Error::NoConvergence { .. } => Failure::Compute(e.to_string()),
        other => Failure::Input(other.to_string()),
    })?;
    if json {
        println!("{}", result.to_json());
    } else {
        let z = result.estimate.zeta0;
        println!(
            "initial pose at t0 = {:.3} s ({} poses, {}): p = [{:.4}, {:.4}, {:.4}] m, euler ({}) = [{:.3}, {:.3}, {:.3}] deg; cost {:.4}, solved in {:.1} ms",
            result.t0,
            result.k(),
            set.name(),
            z[0],
            z[1],
            z[2],
            conv.name(),
            z[3].to_degrees(),
            z[4].to_degrees(),
            z[5].to_degrees(),
            result.estimate.cost,
            result.solve_time_s * 1e3
        );
    }
    Ok(())
}
