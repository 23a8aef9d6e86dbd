//! `taut calibrate initial-pose`: the initial-pose self-calibration offline,
//! on a bag of the robot's incremental sensors.

use std::path::PathBuf;

use clap::Subcommand;
use taut_calibration_node::samples::{Topics, from_bag};
use taut_calibration_node::{OnDisagreement, Pipeline};
use taut_core::calibration::{SensorSet, Weighting};
use taut_core::model::EulerConvention;

use crate::Failure;
use crate::model_cmd::load_robot;

#[derive(clap::Args)]
pub struct InitialPoseArgs {
    #[arg(long)]
    pub robot: PathBuf,
    #[arg(long)]
    pub bag: PathBuf,
    /// tlse (tensions, lengths, swivels, AHRS), lse (no tensions), or
    /// unified (tensions at equilibria, kinematics at every sample).
    #[arg(long, default_value = "tlse")]
    pub sensors: String,
    #[arg(long, default_value = "xyz")]
    pub euler: String,
    /// Kinematic samples after t0 for lse and unified.
    #[arg(long, default_value_t = 128)]
    pub samples: usize,
    #[arg(long, default_value = "/irma4u/cable_joints")]
    pub cables_topic: String,
    #[arg(long, default_value = "/irma4u/swivel_joints")]
    pub swivels_topic: String,
    #[arg(long, default_value = "/irma4u/ahrs")]
    pub ahrs_topic: String,
    /// Also estimate the AHRS yaw drift rate (for units that drift).
    #[arg(long)]
    pub estimate_yaw_drift: bool,
    /// Also estimate each cable length's drift rate (creep, slow slip on
    /// the drum).
    #[arg(long)]
    pub estimate_creep: bool,
    /// Also estimate each cable's compliance (stretch with its tension,
    /// unseen by the encoder).
    #[arg(long)]
    pub estimate_stretch: bool,
    /// Also estimate each encoder's scale error (a drum radius off).
    #[arg(long)]
    pub estimate_drum_scale: bool,
    /// Also estimate the AHRS's roll and pitch bias (tlse, unified).
    #[arg(long)]
    pub estimate_ahrs_bias: bool,
    /// Also estimate the motor and the swivel encoders' latency (lse,
    /// unified).
    #[arg(long)]
    pub estimate_latency: bool,
    /// unified, where its static and kinematic parts disagree: keep (the
    /// unified estimate, the default) or static (the static part's).
    #[arg(long, default_value = "keep")]
    pub on_disagreement: String,
    /// fixed (the a-priori errors of [UACDPR Eq. 17]) or estimated
    /// (variance components per sensor group and a Huber loss); default:
    /// estimated for unified, fixed for tlse and lse.
    #[arg(long)]
    pub weights: Option<String>,
    /// Print the result as one JSON document.
    #[arg(long)]
    pub json: bool,
}

#[derive(Subcommand)]
pub enum CalibrateCommand {
    /// Estimate the initial EE pose [UACDPR Eqs. 13-17].
    InitialPose(InitialPoseArgs),
    /// Routing self-calibration of a cable-driven serial manipulator (CDSM
    /// paper): motor and joint encoders only.
    Routing {
        /// A CDSM description (params/robots/cdsm_*.yaml).
        #[arg(long)]
        robot: PathBuf,
        #[arg(long)]
        bag: PathBuf,
        /// sensor_msgs/JointState, position = motor encoder counts, names motor_<cable id>.
        #[arg(long, default_value = "/cdsm/motor_positions")]
        motors_topic: String,
        /// sensor_msgs/JointState, position = joint encoders [rad], names joint_<k>.
        #[arg(long, default_value = "/cdsm/joint_states")]
        joints_topic: String,
        /// Also estimate each transmission's backlash (from the motion
        /// directions along the recorded trajectory).
        #[arg(long)]
        estimate_backlash: bool,
        /// Standard deviation of the joint encoders' noise [rad]: it moves
        /// all of a pose's motor predictions together, which the reported
        /// standard deviations then account for.
        #[arg(long, default_value_t = 0.0, value_parser = non_negative, allow_hyphen_values = true)]
        joint_sd: f64,
        #[arg(long)]
        json: bool,
    },
}

pub fn run(cmd: CalibrateCommand) -> Result<(), Failure> {
    match cmd {
        CalibrateCommand::InitialPose(args) => initial_pose(args),
        CalibrateCommand::Routing {
            robot,
            bag,
            motors_topic,
            joints_topic,
            estimate_backlash,
            joint_sd,
            json,
        } => routing(
            &robot,
            &bag,
            &motors_topic,
            &joints_topic,
            taut_core::cdsm::RoutingOptions {
                estimate_backlash,
                joint_sd,
                ..Default::default()
            },
            json,
        ),
    }
}

fn initial_pose(args: InitialPoseArgs) -> Result<(), Failure> {
    let InitialPoseArgs {
        robot,
        bag,
        sensors,
        euler,
        samples,
        cables_topic,
        swivels_topic,
        ahrs_topic,
        estimate_yaw_drift,
        estimate_creep,
        estimate_stretch,
        estimate_drum_scale,
        estimate_ahrs_bias,
        estimate_latency,
        on_disagreement,
        weights,
        json,
    } = args;
    let on_disagreement = OnDisagreement::parse(&on_disagreement).ok_or_else(|| {
        Failure::Input(format!(
            "--on-disagreement `{on_disagreement}`: expected keep or static"
        ))
    })?;
    let weighting = weights
        .map(|w| {
            Weighting::parse(&w).ok_or_else(|| {
                Failure::Input(format!("--weights `{w}`: expected fixed or estimated"))
            })
        })
        .transpose()?;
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
        estimate_creep,
        estimate_stretch,
        estimate_drum_scale,
        estimate_ahrs_bias,
        estimate_latency,
        on_disagreement,
        weighting,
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
        for g in &result.estimate.groups {
            println!("  {g}");
        }
    }
    for w in &result.estimate.warnings {
        eprintln!("warning: {w}");
    }
    Ok(())
}

fn routing(
    robot: &std::path::Path,
    bag: &std::path::Path,
    motors_topic: &str,
    joints_topic: &str,
    opts: taut_core::cdsm::RoutingOptions,
    json: bool,
) -> Result<(), Failure> {
    use taut_calibration_node::routing::{RoutingAssembler, report};
    use taut_core::cdsm::{calibrate_routing, parse_cdsm};
    let text = std::fs::read_to_string(robot)
        .map_err(|e| Failure::Input(format!("{}: {e}", robot.display())))?;
    let cdsm = parse_cdsm(&text, &robot.display().to_string())
        .map_err(|e| Failure::Input(e.to_string()))?;
    let opened = taut_bag::Bag::open(bag).map_err(|e| Failure::Input(e.to_string()))?;
    let mut a = RoutingAssembler::new(&cdsm);
    for m in opened
        .stream_topics(&[motors_topic, joints_topic])
        .map_err(|e| Failure::Input(e.to_string()))?
    {
        let m = m.map_err(|e| Failure::Input(e.to_string()))?;
        let topic = m.channel.topic.as_str();
        if topic != motors_topic && topic != joints_topic {
            continue;
        }
        let js: taut_msgs::JointState =
            taut_bag::cdr::decode(&m.data).map_err(|e| Failure::Input(format!("{topic}: {e}")))?;
        if topic == motors_topic {
            a.motors(&js);
        } else {
            a.joints(&js);
        }
    }
    for r in a.rejected.iter().take(20) {
        eprintln!(
            "warning: {} message at {:.3} s dropped: {}",
            r.topic, r.stamp, r.why
        );
    }
    let data = a.measurements();
    if data.is_empty() {
        return Err(Failure::Input(format!(
            "{}: no pair of {motors_topic} and {joints_topic} messages with the same stamp",
            bag.display()
        )));
    }
    let started = std::time::Instant::now();
    let r = calibrate_routing(&cdsm, &data, opts).map_err(|e| Failure::Input(e.to_string()))?;
    let out = report(&cdsm, &r, data.len(), started.elapsed().as_secs_f64());
    if json {
        println!("{out}");
    } else {
        println!(
            "{} poses: {} identifiable combinations of {} parameters (condition {:.3e}); motor RMS {:.1} -> {:.1} counts",
            data.len(),
            r.rank,
            r.names.len(),
            r.condition,
            r.rms_before,
            r.rms_after
        );
    }
    Ok(())
}

/// A finite number at or above zero.
fn non_negative(s: &str) -> Result<f64, String> {
    match s.parse::<f64>() {
        Ok(v) if v.is_finite() && v >= 0.0 => Ok(v),
        _ => Err(format!("expected a finite number >= 0, got {s:?}")),
    }
}
