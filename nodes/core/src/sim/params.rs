//! Simulator settings and scenario files (`params/scenarios/*.yaml`), parsed
//! from text and validated with located errors like robot files.
//!
//! Defaults follow the calibration paper's sensor specifications ([UACDPR Sect. 4]:
//! 20-bit motor encoders, 16-bit swivel encoders +-0.03 deg, 100 kg load cells
//! at 0.02 % F.S., AHRS +-0.2 deg roll/pitch and +-1 deg yaw) and the HTLCA
//! paper's observations (5 mm placement error parked, about 50 mm of
//! localization error after driving).

use crate::error::ParamsError;
use crate::model::EulerConvention;
use crate::yaml::{Document, Map, Node};

/// Elastic cable: tension = max(0, (EA (l - L0) + D (dl/dt - dL0/dt)) / L0).
#[derive(Debug, Clone, PartialEq)]
pub struct CableParams {
    /// Axial stiffness EA [N].
    pub ea: f64,
    /// Axial damping D [N s] (per unit strain rate).
    pub damping: f64,
    /// Capstan friction coefficient mu of the exit pulley (see
    /// `pulley_model`): at slip the winch side's tension is exp(+-mu theta)
    /// times the EE side's, theta the wrap angle from the geometry.
    pub pulley_friction: f64,
    pub pulley_model: PulleyModel,
    /// Free length of cable between the drum and the exit pulley [m]: the
    /// drum-side segment whose stretch a stuck pulley keeps from the EE.
    pub drum_length: f64,
    /// Time constant [s] of the EE's drag (air, swivel friction): force
    /// -m v / T and moment -I omega / T. Axial cable damping cannot damp the
    /// swing of an underactuated EE, this does. 0 = no drag.
    pub drag_time: f64,
}

impl Default for CableParams {
    fn default() -> Self {
        // A 2 mm Dyneema line: E ~ 100 GPa on ~3 mm^2 -> EA ~ 3e5 N; damping
        // a few percent of critical on a 2 m cable.
        // The drag time is chosen so that IRMA 4U swings settle within the
        // ~10 s dwells of the real logs.
        Self {
            ea: 3.0e5,
            damping: 2.0e3,
            pulley_friction: 0.02,
            pulley_model: PulleyModel::StickSlip,
            drum_length: 0.5,
            drag_time: 1.5,
        }
    }
}

/// How the exit pulley's friction acts on the cable.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PulleyModel {
    /// Coulomb stick-slip (capstan): at rest the drum-side tension T_a may
    /// be anywhere in [T_b e^(-mu theta), T_b e^(mu theta)] of the EE side's
    /// T_b and the pulley holds the cable; leaving the band it slips, at
    /// the band's edge. The drum-side segment has its own stretch.
    StickSlip,
    /// A smooth ratio by the winch's speed: T_a = T_b exp(mu theta
    /// tanh(-dL0/dt / 1 mm/s)) (sessions 1-5's model).
    Smooth,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum WinchMode {
    /// Servo on the paid-out length (target length, rate/accel limited, lagged).
    Position,
    /// Torque-controlled drum holding a target tension (the calibration
    /// paper's joint-space force control).
    Force,
}

#[derive(Debug, Clone, PartialEq)]
pub struct WinchParams {
    pub mode: WinchMode,
    /// [m/s], [m/s^2]
    pub max_speed: f64,
    pub max_accel: f64,
    /// First-order lag of the position servo [s].
    pub lag: f64,
    /// Drum and motor inertia seen at the cable [kg] (J / r^2).
    pub inertia: f64,
    /// Viscous friction of the drum at the cable [N s/m].
    pub viscous: f64,
    /// Motor encoder counts per metre of cable (IRMA 4U: 1 / 2.676e-8).
    pub counts_per_metre: f64,
}

impl Default for WinchParams {
    fn default() -> Self {
        Self {
            mode: WinchMode::Position,
            max_speed: 0.5,
            max_accel: 5.0,
            lag: 0.01,
            inertia: 2.0,
            viscous: 50.0,
            counts_per_metre: 1.0 / 2.676436866832799e-8,
        }
    }
}

/// Rates [Hz] and errors of the sensors. Uncertainties quoted as "+-x" in the
/// papers are taken as 2 sigma.
#[derive(Debug, Clone, PartialEq)]
pub struct SensorParams {
    pub encoder_rate: f64,
    pub load_cell_rate: f64,
    /// Full scale [N]: 100 kg.
    pub load_cell_full_scale: f64,
    /// Noise sigma [N]. The real IRMA 4U logs show ~3 N peak-to-peak at rest
    /// (shared/data README), far above the 0.02 % F.S. spec.
    pub load_cell_noise: f64,
    /// Bias bound [N] (each cell draws a constant bias in +-this).
    pub load_cell_bias: f64,
    pub swivel_rate: f64,
    pub swivel_bits: u32,
    /// +-[rad] accuracy of the swivel encoders.
    pub swivel_accuracy: f64,
    pub ahrs_rate: f64,
    /// +-[rad] roll/pitch and yaw.
    pub ahrs_roll_pitch: f64,
    pub ahrs_yaw: f64,
    /// Yaw drift [rad/s].
    pub ahrs_yaw_drift: f64,
    pub imu_rate: f64,
    /// Gyro noise sigma [rad/s] and bias bound [rad/s].
    pub gyro_noise: f64,
    pub gyro_bias: f64,
    pub odometry_rate: f64,
    /// Load cells driven off their true reading for a while (a knock, a
    /// loose connector): `load_cell_faults: [{cable: ID, from: S, until: S,
    /// add: N}]`.
    pub load_cell_faults: Vec<LoadCellFault>,
}

/// A load cell reading `add` [N] off its true value in [from, until) [s].
#[derive(Debug, Clone, PartialEq)]
pub struct LoadCellFault {
    /// The cable's id in the robot file.
    pub cable: u32,
    pub from: f64,
    pub until: f64,
    pub add: f64,
}

impl Default for SensorParams {
    fn default() -> Self {
        let deg = std::f64::consts::PI / 180.0;
        Self {
            encoder_rate: 1000.0,
            load_cell_rate: 1000.0,
            load_cell_full_scale: 100.0 * 9.80665,
            load_cell_noise: 0.5,
            load_cell_bias: 0.0002 * 100.0 * 9.80665,
            swivel_rate: 1000.0,
            swivel_bits: 16,
            swivel_accuracy: 0.03 * deg,
            ahrs_rate: 100.0,
            ahrs_roll_pitch: 0.2 * deg,
            ahrs_yaw: 1.0 * deg,
            ahrs_yaw_drift: 0.5 * deg / 60.0,
            imu_rate: 200.0,
            gyro_noise: 0.005,
            gyro_bias: 0.002,
            odometry_rate: 50.0,
            load_cell_faults: Vec::new(),
        }
    }
}

#[derive(Debug, Clone, PartialEq)]
pub struct BaseParams {
    /// Sigma of the parked placement error per axis [m] (HTLCA: ~5 mm).
    pub placement_error: f64,
    /// Sigma of the parked yaw error [rad].
    pub placement_yaw_error: f64,
    /// Wheel slip under the cables' pull, sigma of each base's fraction:
    /// driving against the pull loses that share of the distance, driving
    /// with it gains it (by the cosine between motion and pull); turning
    /// loses it. The wheel encoders do not see it.
    pub slip: f64,
    /// Odometry noise: sigma of the measured speed per sqrt(Hz) fraction.
    pub odometry_noise: f64,
    /// Speed limits [m/s], [rad/s].
    pub max_speed: f64,
    pub max_turn_rate: f64,
    /// The speed's rate limit of the bases' drive [m/s^2] (their
    /// `drive.max_accel` in a fleet).
    pub max_accel: f64,
    /// Height of the base's centre of mass above the floor [m].
    pub com_height: f64,
    /// Drives blocked for a while (`stalls: [[base_id, at, duration], ...]`,
    /// seconds of simulated time): the wheels stand, and their encoders
    /// with them.
    pub stalls: Vec<Stall>,
}

/// A base's drive blocked from `at` for `duration` [s].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Stall {
    pub base_id: u32,
    pub at: f64,
    pub duration: f64,
}

impl Default for BaseParams {
    fn default() -> Self {
        Self {
            placement_error: 0.005,
            placement_yaw_error: 0.005,
            slip: 0.03,
            odometry_noise: 0.01,
            max_speed: 0.3,
            max_turn_rate: 1.0,
            max_accel: 0.5,
            com_height: 0.1,
            stalls: Vec::new(),
        }
    }
}

/// Effects the controllers' models ignore; each can be switched off.
#[derive(Debug, Clone, PartialEq)]
pub struct Unmodelled {
    /// +- bound of the uniform error of anchors and pulley points [m].
    pub geometry_error: f64,
    /// +- relative error of the EE mass.
    pub mass_error: f64,
    /// Cables stretch (false: nearly rigid, EA x 1000).
    pub elasticity: bool,
    pub pulley_friction: bool,
}

impl Default for Unmodelled {
    fn default() -> Self {
        Self {
            geometry_error: 0.001,
            mass_error: 0.01,
            elasticity: true,
            pulley_friction: true,
        }
    }
}

/// Communication between nodes: fixed delay, Gaussian jitter, loss rate.
#[derive(Debug, Clone, PartialEq)]
pub struct LinkParams {
    pub delay: f64,
    pub jitter: f64,
    pub loss: f64,
}

impl Default for LinkParams {
    /// A loaded Wi-Fi link between a PC and a Jetson: 2 ms +- 0.5 ms, no loss.
    fn default() -> Self {
        Self {
            delay: 0.002,
            jitter: 0.0005,
            loss: 0.0,
        }
    }
}

impl LinkParams {
    pub fn ideal() -> Self {
        Self {
            delay: 0.0,
            jitter: 0.0,
            loss: 0.0,
        }
    }
}

#[derive(Debug, Clone, PartialEq)]
pub struct SimParams {
    /// Outer step [s] (sensors and commands); 1 kHz by default.
    pub time_step: f64,
    /// Integration substeps per step; None = chosen from the stiffness.
    pub substeps: Option<usize>,
    pub seed: u64,
    pub cable: CableParams,
    pub winch: WinchParams,
    pub sensors: SensorParams,
    pub bases: BaseParams,
    pub unmodelled: Unmodelled,
    pub link: LinkParams,
    /// The floor and the obstacles (`site: {floor, obstacles}`, as a task
    /// file's): a base driving off the floor or into an obstacle stops
    /// there, a cable through an obstacle is reported.
    pub site: crate::task::site::Site,
}

impl Default for SimParams {
    fn default() -> Self {
        Self {
            time_step: 0.001,
            substeps: None,
            seed: 1,
            cable: CableParams::default(),
            winch: WinchParams::default(),
            sensors: SensorParams::default(),
            bases: BaseParams::default(),
            unmodelled: Unmodelled::default(),
            link: LinkParams::default(),
            site: crate::task::site::Site::default(),
        }
    }
}

impl SimParams {
    /// Everything ideal: exact geometry, no noise, no friction, no errors.
    pub fn ideal() -> Self {
        let d = Self::default();
        Self {
            unmodelled: Unmodelled {
                geometry_error: 0.0,
                mass_error: 0.0,
                elasticity: true,
                pulley_friction: false,
            },
            sensors: SensorParams {
                load_cell_noise: 0.0,
                load_cell_bias: 0.0,
                swivel_accuracy: 0.0,
                ahrs_roll_pitch: 0.0,
                ahrs_yaw: 0.0,
                ahrs_yaw_drift: 0.0,
                gyro_noise: 0.0,
                gyro_bias: 0.0,
                ..d.sensors
            },
            bases: BaseParams {
                placement_error: 0.0,
                placement_yaw_error: 0.0,
                slip: 0.0,
                odometry_noise: 0.0,
                ..d.bases
            },
            ..d
        }
    }
}

pub use crate::control::path::Waypoint;

/// A scenario file: which robot, where it starts, what the sim does, how long.
#[derive(Debug, Clone, PartialEq)]
pub struct Scenario {
    pub name: String,
    /// Robot description path, relative to the scenario file.
    pub robot: String,
    pub duration: f64,
    pub params: SimParams,
    pub initial: super::Initial,
    /// Base paths (one list per base, may be empty = parked).
    pub base_paths: Vec<Vec<Waypoint>>,
}

fn opt_f64<'a>(
    m: &Map<'a>,
    key: &str,
    default: f64,
    check: fn(&Node<'a>) -> Result<f64, ParamsError>,
) -> Result<f64, ParamsError> {
    match m.opt(key) {
        Some(n) => check(&n),
        None => Ok(default),
    }
}

fn opt_bool(m: &Map, key: &str, default: bool) -> Result<bool, ParamsError> {
    match m.opt(key) {
        Some(n) => n.bool(),
        None => Ok(default),
    }
}

/// Parses a scenario file's text.
pub fn parse_scenario(text: &str, origin: &str) -> Result<Scenario, ParamsError> {
    let doc = Document::parse(text, origin)?;
    let root = doc.root().map()?;
    let name = root.req("name")?.str()?.to_string();
    let robot = root.req("robot")?.str()?.to_string();
    let duration = root.req("duration")?.positive_f64()?;
    let mut p = SimParams::default();
    p.seed = match root.opt("seed") {
        Some(n) => n.u32()? as u64,
        None => p.seed,
    };
    p.time_step = opt_f64(&root, "time_step", p.time_step, Node::positive_f64)?;
    if let Some(n) = root.opt("site") {
        p.site = crate::task::file::site_from(&n.map_of(&["floor", "obstacles"])?)?;
    }
    if let Some(n) = root.opt("substeps") {
        let s = n.u32()?;
        if s == 0 {
            return Err(
                n.error("must be at least 1 (or leave it out to choose from the stiffness)")
            );
        }
        p.substeps = Some(s as usize);
    }
    let initial = root.req("initial")?.map()?;
    let initial_pose = initial.req("pose")?.f64_array::<6>()?;
    let euler = match initial.opt("euler") {
        Some(n) => {
            let s = n.str()?;
            EulerConvention::parse(s)
                .ok_or_else(|| n.error(format!("unknown convention `{s}` (xyz or zyx)")))?
        }
        None => EulerConvention::Xyz,
    };
    let start = match (initial.opt("start"), initial.opt("slack")) {
        (_, Some(n)) => super::Start::Slack(n.non_negative_f64()?),
        (None, None) => super::Start::Nominal,
        (Some(n), None) => match n.str()? {
            "nominal" => super::Start::Nominal,
            "equilibrium" | "true" => super::Start::Equilibrium,
            other => {
                return Err(n.error(format!(
                    "unknown start `{other}` (nominal, equilibrium, or give `slack`)"
                )));
            }
        },
    };
    let twist = match initial.opt("twist") {
        Some(n) => n.f64_array::<6>()?,
        None => [0.0; 6],
    };
    let winch_zero = match initial.opt("winch_zero") {
        None => super::WinchZero::PowerOn,
        Some(n) => match n.str()? {
            "power_on" => super::WinchZero::PowerOn,
            "nominal" => super::WinchZero::Nominal,
            other => {
                return Err(n.error(format!("unknown winch_zero `{other}` (power_on, nominal)")));
            }
        },
    };
    initial.finish()?;
    let initial = super::Initial {
        pose: initial_pose,
        euler,
        start,
        twist,
        winch_zero,
    };

    if let Some(n) = root.opt("cable") {
        let m = n.map()?;
        let c = &mut p.cable;
        c.ea = opt_f64(&m, "ea", c.ea, Node::positive_f64)?;
        c.damping = opt_f64(&m, "damping", c.damping, Node::non_negative_f64)?;
        c.pulley_friction = opt_f64(
            &m,
            "pulley_friction",
            c.pulley_friction,
            Node::non_negative_f64,
        )?;
        c.drag_time = opt_f64(&m, "drag_time", c.drag_time, Node::non_negative_f64)?;
        if let Some(model) = m.opt("pulley_model") {
            c.pulley_model = match model.str()? {
                "stick_slip" => PulleyModel::StickSlip,
                "smooth" => PulleyModel::Smooth,
                other => {
                    return Err(model.error(format!(
                        "unknown pulley model `{other}` (stick_slip or smooth)"
                    )));
                }
            };
        }
        c.drum_length = opt_f64(&m, "drum_length", c.drum_length, Node::positive_f64)?;
        m.finish()?;
    }
    if let Some(n) = root.opt("winch") {
        let m = n.map()?;
        let w = &mut p.winch;
        if let Some(mode) = m.opt("mode") {
            w.mode = match mode.str()? {
                "position" => WinchMode::Position,
                "force" => WinchMode::Force,
                other => {
                    return Err(
                        mode.error(format!("unknown winch mode `{other}` (position or force)"))
                    );
                }
            };
        }
        w.max_speed = opt_f64(&m, "max_speed", w.max_speed, Node::positive_f64)?;
        w.max_accel = opt_f64(&m, "max_accel", w.max_accel, Node::positive_f64)?;
        w.lag = opt_f64(&m, "lag", w.lag, Node::positive_f64)?;
        w.inertia = opt_f64(&m, "inertia", w.inertia, Node::positive_f64)?;
        w.viscous = opt_f64(&m, "viscous", w.viscous, Node::non_negative_f64)?;
        w.counts_per_metre = opt_f64(
            &m,
            "counts_per_metre",
            w.counts_per_metre,
            Node::positive_f64,
        )?;
        m.finish()?;
    }
    if let Some(n) = root.opt("sensors") {
        let m = n.map()?;
        let s = &mut p.sensors;
        let deg = std::f64::consts::PI / 180.0;
        for (key, field) in [
            ("encoder_rate", &mut s.encoder_rate),
            ("load_cell_rate", &mut s.load_cell_rate),
            ("swivel_rate", &mut s.swivel_rate),
            ("ahrs_rate", &mut s.ahrs_rate),
            ("imu_rate", &mut s.imu_rate),
            ("odometry_rate", &mut s.odometry_rate),
            ("load_cell_full_scale", &mut s.load_cell_full_scale),
        ] {
            *field = opt_f64(&m, key, *field, Node::positive_f64)?;
        }
        s.load_cell_noise = opt_f64(
            &m,
            "load_cell_noise",
            s.load_cell_noise,
            Node::non_negative_f64,
        )?;
        s.load_cell_bias = opt_f64(
            &m,
            "load_cell_bias",
            s.load_cell_bias,
            Node::non_negative_f64,
        )?;
        if let Some(b) = m.opt("swivel_bits") {
            let bits = b.u32()?;
            if !(8..=32).contains(&bits) {
                return Err(b.error(format!("must be 8 to 32 (got {bits})")));
            }
            s.swivel_bits = bits;
        }
        s.swivel_accuracy = opt_f64(
            &m,
            "swivel_accuracy_deg",
            s.swivel_accuracy / deg,
            Node::non_negative_f64,
        )? * deg;
        s.ahrs_roll_pitch = opt_f64(
            &m,
            "ahrs_roll_pitch_deg",
            s.ahrs_roll_pitch / deg,
            Node::non_negative_f64,
        )? * deg;
        s.ahrs_yaw = opt_f64(&m, "ahrs_yaw_deg", s.ahrs_yaw / deg, Node::non_negative_f64)? * deg;
        s.ahrs_yaw_drift = opt_f64(
            &m,
            "ahrs_yaw_drift_deg_per_min",
            s.ahrs_yaw_drift * 60.0 / deg,
            Node::non_negative_f64,
        )? * deg
            / 60.0;
        s.gyro_noise = opt_f64(&m, "gyro_noise", s.gyro_noise, Node::non_negative_f64)?;
        s.gyro_bias = opt_f64(&m, "gyro_bias", s.gyro_bias, Node::non_negative_f64)?;
        if let Some(faults) = m.opt("load_cell_faults") {
            for f in faults.seq()? {
                let fm = f.map_of(&["cable", "from", "until", "add"])?;
                let fault = LoadCellFault {
                    cable: fm.req("cable")?.u32()?,
                    from: fm.req("from")?.non_negative_f64()?,
                    until: fm.req("until")?.f64()?,
                    add: fm.req("add")?.f64()?,
                };
                if fault.until <= fault.from {
                    return Err(f.error(format!(
                        "until ({}) must come after from ({})",
                        fault.until, fault.from
                    )));
                }
                s.load_cell_faults.push(fault);
            }
        }
        m.finish()?;
    }
    let mut base_paths = Vec::new();
    if let Some(n) = root.opt("bases") {
        let m = n.map()?;
        let b = &mut p.bases;
        b.placement_error = opt_f64(
            &m,
            "placement_error",
            b.placement_error,
            Node::non_negative_f64,
        )?;
        b.placement_yaw_error = opt_f64(
            &m,
            "placement_yaw_error",
            b.placement_yaw_error,
            Node::non_negative_f64,
        )?;
        b.slip = opt_f64(&m, "slip", b.slip, Node::non_negative_f64)?;
        b.odometry_noise = opt_f64(
            &m,
            "odometry_noise",
            b.odometry_noise,
            Node::non_negative_f64,
        )?;
        b.max_speed = opt_f64(&m, "max_speed", b.max_speed, Node::positive_f64)?;
        b.max_turn_rate = opt_f64(&m, "max_turn_rate", b.max_turn_rate, Node::positive_f64)?;
        b.max_accel = opt_f64(&m, "max_accel", b.max_accel, Node::positive_f64)?;
        b.com_height = opt_f64(&m, "com_height", b.com_height, Node::non_negative_f64)?;
        if let Some(stalls) = m.opt("stalls") {
            for stall in stalls.seq()? {
                let [id, at, duration] = stall.f64_array::<3>()?;
                if !(id >= 0.0 && id.fract() == 0.0 && at >= 0.0 && duration > 0.0) {
                    return Err(
                        stall.error("a stall is [base_id, at, duration], at >= 0, duration > 0")
                    );
                }
                b.stalls.push(Stall {
                    base_id: id as u32,
                    at,
                    duration,
                });
            }
        }
        if let Some(paths) = m.opt("paths") {
            for path in paths.seq()? {
                let mut wps = Vec::new();
                let mut last_t = f64::NEG_INFINITY;
                for wp in path.seq()? {
                    let [t, x, y, yaw] = wp.f64_array::<4>()?;
                    if t <= last_t {
                        return Err(wp.error(format!(
                            "waypoint times must increase (t = {t} after {last_t})"
                        )));
                    }
                    last_t = t;
                    wps.push(Waypoint { t, x, y, yaw });
                }
                base_paths.push(wps);
            }
        }
        m.finish()?;
    }
    if let Some(n) = root.opt("unmodelled") {
        let m = n.map()?;
        let u = &mut p.unmodelled;
        u.geometry_error = opt_f64(
            &m,
            "geometry_error",
            u.geometry_error,
            Node::non_negative_f64,
        )?;
        u.mass_error = opt_f64(&m, "mass_error", u.mass_error, Node::non_negative_f64)?;
        u.elasticity = opt_bool(&m, "elasticity", u.elasticity)?;
        u.pulley_friction = opt_bool(&m, "pulley_friction", u.pulley_friction)?;
        m.finish()?;
    }
    if let Some(n) = root.opt("link") {
        let m = n.map()?;
        let l = &mut p.link;
        l.delay = opt_f64(&m, "delay", l.delay, Node::non_negative_f64)?;
        l.jitter = opt_f64(&m, "jitter", l.jitter, Node::non_negative_f64)?;
        let loss_node = m.opt("loss");
        l.loss = opt_f64(&m, "loss", l.loss, Node::non_negative_f64)?;
        if l.loss >= 1.0 {
            return Err(loss_node
                .expect("read above")
                .error(format!("must be below 1 (got {})", l.loss)));
        }
        m.finish()?;
    }
    root.finish()?;
    Ok(Scenario {
        name,
        robot,
        duration,
        params: p,
        initial,
        base_paths,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    const GOOD: &str = "\
name: t
robot: ../robots/x.yaml
duration: 2.0
initial:
  pose: [0, 0, 0.5, 0, 0, 0]
winch: {mode: force, lag: 0.02}
sensors:
  load_cell_noise: 0.3
link: {delay: 0.01, jitter: 0.002, loss: 0.05}
";

    fn err(text: &str) -> ParamsError {
        parse_scenario(text, "s.yaml").expect_err("must be rejected")
    }

    #[test]
    fn a_site_is_a_floor_and_obstacles_and_its_errors_are_located() {
        let site = "site:\n  floor: {min: [-2, -2], max: [3, 2]}\n  obstacles:\n    - {polygon: [[1, 0], [1.2, 0], [1.2, 0.2]], height: 0.3}\n";
        let s = parse_scenario(&format!("{GOOD}{site}"), "s.yaml").unwrap();
        assert_eq!(s.params.site.floor.unwrap().max, [3.0, 2.0]);
        assert_eq!(s.params.site.obstacles[0].height, 0.3);
        // Two corners are no prism; an unknown key is named.
        let e = err(&format!("{GOOD}{}", site.replace(", [1.2, 0.2]]", "]")));
        assert_eq!(
            (e.line, e.field.as_str()),
            (13, "site.obstacles[0].polygon"),
            "{e}"
        );
        let e = err(&format!("{GOOD}site: {{walls: []}}\n"));
        assert!(e.to_string().contains("walls"), "{e}");
    }

    #[test]
    fn a_stall_is_a_base_id_a_time_and_a_duration() {
        let s = parse_scenario(
            &format!("{GOOD}bases: {{stalls: [[1, 20.0, 1.5]]}}\n"),
            "s.yaml",
        )
        .unwrap();
        let want = Stall {
            base_id: 1,
            at: 20.0,
            duration: 1.5,
        };
        assert_eq!(s.params.bases.stalls, [want]);
        let e = err(&format!("{GOOD}bases: {{stalls: [[1, 20.0, 0.0]]}}\n"));
        assert!(e.message.contains("duration > 0"), "{e}");
        assert_eq!(e.line, 10, "{e}");
    }

    #[test]
    fn parses_with_defaults() {
        let s = parse_scenario(GOOD, "s.yaml").unwrap();
        assert_eq!(s.params.winch.mode, WinchMode::Force);
        assert_eq!(s.params.winch.lag, 0.02);
        assert_eq!(s.params.sensors.load_cell_noise, 0.3);
        assert_eq!(
            s.params.link,
            LinkParams {
                delay: 0.01,
                jitter: 0.002,
                loss: 0.05
            }
        );
        assert_eq!(s.params.cable, CableParams::default());
        assert_eq!(s.initial.start, crate::sim::Start::Nominal);
    }

    #[test]
    fn errors_name_file_line_and_field() {
        let e = err(&GOOD.replace("mode: force", "mode: torque"));
        assert_eq!((e.line, e.field.as_str()), (6, "winch.mode"), "{e}");
        assert!(e.message.contains("unknown winch mode `torque`"), "{e}");
        let e = err(&GOOD.replace("duration: 2.0", "duration: -1"));
        assert_eq!((e.line, e.field.as_str()), (3, "duration"), "{e}");
        let e = err(&GOOD.replace("loss: 0.05", "loss: 1.5"));
        assert!(e.message.contains("must be below 1"), "{e}");
        let e = err(&GOOD.replace("load_cell_noise", "load_cel_noise"));
        assert_eq!(
            (e.line, e.field.as_str()),
            (8, "sensors.load_cel_noise"),
            "{e}"
        );
        let e = err(&GOOD.replace("  pose: [0, 0, 0.5, 0, 0, 0]", "  pose: [0, 0, 0.5]"));
        assert!(e.message.contains("expected 6 numbers, found 3"), "{e}");
        let e = err(&format!("{GOOD}substeps: 0\n"));
        assert!(e.message.contains("at least 1"), "{e}");
    }

    #[test]
    fn waypoints_must_be_in_time_order() {
        let text = format!("{GOOD}bases:\n  paths:\n    - [[1.0, 0, 0, 0], [0.5, 1, 0, 0]]\n");
        let e = err(&text);
        assert!(e.message.contains("waypoint times must increase"), "{e}");
        assert_eq!(e.field, "bases.paths[0][1]");
    }
}
