//! The physics simulator standing in for the hardware: a rigid EE on elastic,
//! unilateral cables routed over the swivel pulleys of the robot model,
//! position- or force-controlled winches, mobile bases, and the sensors with
//! their rates, resolutions, noise and power-on zeros. Deterministic for a
//! given seed; pure (time is the step count, randomness is seeded).
//!
//! Integration: kick-drift-kick leapfrog (velocity Verlet) with substeps, on
//! the centre of mass G and the world-frame angular velocity, exact for a
//! free fall and free of energy growth on undamped springs.

pub mod link;
pub mod params;
pub mod pulley;
pub mod run;

use nalgebra::{Matrix3, UnitQuaternion, Vector3};
use rand::{RngExt, SeedableRng};
use rand_distr::StandardNormal;
use rand_pcg::Pcg64;
use thiserror::Error;

use crate::model::statics::{gravity_wrench, inverse_geometrico_static};
use crate::model::{
    CableState, EulerConvention, Geometry, PlanarPose, Pose, Robot, structure_matrix,
};
use crate::task::site::Block;
use crate::tda::{Method, Problem, TdaSolver};
pub use params::{PulleyModel, Scenario, SimParams, Stall, WinchMode, parse_scenario};

#[derive(Debug, Clone, PartialEq, Error)]
pub enum SimError {
    #[error(
        "unstable: an integration step of {step:.3e} s exceeds the limit {limit:.3e} s of the stiffest mode \
         (omega {omega:.0} rad/s); use at least {needed} substeps or a smaller time_step"
    )]
    Unstable {
        step: f64,
        limit: f64,
        omega: f64,
        needed: usize,
    },
    #[error("initial state: {0}")]
    Initial(String),
    #[error("winch {winch}: {what} command is not finite ({value})")]
    BadCommand {
        winch: usize,
        what: &'static str,
        value: f64,
    },
    #[error("base {base}: velocity command is not finite ({v}, {w})")]
    BadBaseCommand { base: usize, v: f64, w: f64 },
    #[error("kinematics failed: {0}")]
    Kinematics(String),
    #[error("expected {expected} {what}, got {got}")]
    WrongSize {
        what: &'static str,
        expected: usize,
        got: usize,
    },
}

/// How the simulation starts.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Initial {
    /// EE pose x, y, z, roll, pitch, yaw in `euler`.
    pub pose: [f64; 6],
    pub euler: EulerConvention,
    pub start: Start,
    /// Initial twist: velocity of G [m/s] and angular velocity [rad/s].
    pub twist: [f64; 6],
    /// Where the winch encoders count from.
    pub winch_zero: WinchZero,
}

/// The zero of the winch encoders (the winch state's "since power-on").
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub enum WinchZero {
    /// Wherever the winches were at the start.
    #[default]
    PowerOn,
    /// The nominal model's rest lengths at the initial pose: winches homed
    /// against the model (a fleet whose bases are misplaced then knows
    /// its lengths only as well as its model: the HTLCA paper's case).
    Nominal,
}

#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Start {
    /// Cables pretensioned so that the EE is in static equilibrium on the
    /// true geometry (tensions from the TDA; for underactuated robots the
    /// inverse geometrico-static problem at the position, which also sets
    /// the orientation).
    Equilibrium,
    /// As the controller would start: pretensioned to the equilibrium of the
    /// NOMINAL model (nominal geometry, mass and base poses); the true robot
    /// then settles wherever that puts it. This is what the unmodelled
    /// effects act on.
    Nominal,
    /// Every cable this much longer than its path [m]: no tension.
    Slack(f64),
}

/// Static equilibrium at `pose` on a robot: the pose (orientation from the
/// inverse geometrico-static problem if underactuated), tensions from the
/// exact TDA otherwise, and the geometric cable lengths.
fn equilibrium(
    robot: &Robot,
    geometry: &Geometry,
    pose: &Pose,
    euler: EulerConvention,
) -> Result<(Pose, Vec<f64>, Vec<f64>), SimError> {
    let initial = |e: crate::Error| SimError::Initial(e.to_string());
    let (pose, tensions) = if robot.is_underactuated() {
        let position = pose.position;
        let eq =
            inverse_geometrico_static(robot, geometry, position, euler, Vector3::zeros(), None)
                .map_err(|e| {
                    SimError::Initial(format!("no static equilibrium at {position:?}: {e}"))
                })?;
        (eq.pose, eq.tensions.iter().copied().collect())
    } else {
        let w = structure_matrix(&geometry.inverse_kinematics(pose).map_err(initial)?);
        let wrench = gravity_wrench(robot, &pose.rotation);
        let (t_min, t_max) = (robot.tension_min(), robot.tension_max());
        let sol = TdaSolver::new()
            .solve(
                &Problem {
                    structure: &w,
                    wrench: &wrench,
                    t_min: &t_min,
                    t_max: &t_max,
                },
                Method::Exact,
            )
            .map_err(initial)?;
        if !sol.feasible {
            return Err(SimError::Initial(format!(
                "the initial pose {:?} is not wrench-feasible ({} bounds violated)",
                pose.position,
                sol.violated.len()
            )));
        }
        (*pose, sol.tensions)
    };
    let lengths = geometry
        .inverse_kinematics(&pose)
        .map_err(initial)?
        .iter()
        .map(|c| c.length)
        .collect();
    Ok((pose, tensions, lengths))
}

impl Initial {
    pub fn at_rest(pose: [f64; 6], euler: EulerConvention, start: Start) -> Self {
        Self {
            pose,
            euler,
            start,
            twist: [0.0; 6],
            winch_zero: WinchZero::PowerOn,
        }
    }
}

/// A winch command; it also selects the winch's control mode.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum WinchCommand {
    /// Target paid-out (unstretched) length [m].
    Length(f64),
    /// Target tension at the winch [N].
    Tension(f64),
}

#[derive(Debug, Clone, Copy, PartialEq)]
struct Winch {
    /// Paid-out (unstretched) length between drum and anchor [m], the
    /// winch's coordinate, and its rate.
    l0: f64,
    l0_dot: f64,
    command: WinchCommand,
    /// Stick-slip pulley: the EE side's unstretched length [m] (`l0` plus
    /// the drum segment's extra stretch) and the drum side's tension at the
    /// start [N]; see `pulley`. With the smooth model it stays `l0`.
    l_ee: f64,
    t_drum0: f64,
    /// The pulley held the cable at the last evaluation.
    stuck: bool,
}

/// Ground truth of a mobile base.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BaseTruth {
    pub pose: PlanarPose,
    /// What wheel odometry has integrated (starts at the nominal pose).
    pub odometry: PlanarPose,
    /// Speed and turn rate actually achieved.
    pub speed: f64,
    pub turn_rate: f64,
    /// Speed and turn rate the wheel encoders measure (slip unseen).
    pub wheel_speed: f64,
    pub wheel_turn_rate: f64,
    /// Distance of the centre of pressure to the footprint edge [m];
    /// negative = tipping.
    pub tipping_margin: f64,
    /// Normal force of the ground [N] (<= 0: lifted).
    pub normal_force: f64,
    /// What stopped it this step, driving (the site's floor or an obstacle).
    pub blocked: Option<Block>,
}

#[derive(Debug, Clone, Copy)]
struct Body {
    x_g: Vector3<f64>,
    v_g: Vector3<f64>,
    q: UnitQuaternion<f64>,
    omega: Vector3<f64>,
}

/// A sensor sample with a flag saying whether it was refreshed this step.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Sampled<T> {
    pub fresh: bool,
    pub value: T,
}

/// What the sensors report (incremental where the hardware is).
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Readings {
    pub time: f64,
    /// Motor encoder counts (random power-on zero).
    pub encoder_counts: Sampled<Vec<i64>>,
    /// Swivel angle increments since power-on [rad], quantized.
    pub swivel: Sampled<Vec<f64>>,
    /// Load cells at the winches [N].
    pub load_cells: Sampled<Vec<f64>>,
    /// AHRS roll, pitch, yaw (R = Rz Ry Rx), yaw relative to power-on [rad].
    pub ahrs: Sampled<[f64; 3]>,
    /// Per base: gyro z [rad/s].
    pub gyro_z: Sampled<Vec<f64>>,
    /// Per base: wheel odometry pose and measured speed / turn rate.
    pub odometry: Sampled<Vec<(PlanarPose, f64, f64)>>,
}

fn period(rate: f64, dt: f64) -> u64 {
    ((1.0 / (rate * dt)).round() as u64).max(1)
}

fn gauss(rng: &mut Pcg64, sigma: f64) -> f64 {
    if sigma > 0.0 {
        rng.sample::<f64, _>(StandardNormal) * sigma
    } else {
        0.0
    }
}

/// Independent random streams, so that e.g. a change of sensor rate leaves
/// the geometry errors of a seed unchanged.
fn stream(seed: u64, id: u64) -> Pcg64 {
    Pcg64::seed_from_u64(seed ^ id.wrapping_mul(0x9E37_79B9_7F4A_7C15))
}

pub struct Simulator {
    params: SimParams,
    /// The true robot (nominal + unmodelled errors).
    robot: Robot,
    geometry: Geometry,
    body: Body,
    accel: (Vector3<f64>, Vector3<f64>),
    winches: Vec<Winch>,
    bases: Vec<BaseTruth>,
    base_commands: Vec<(f64, f64)>,
    /// Per cable: the obstacle it passes through this step, if any.
    cable_obstacles: Vec<Option<usize>>,
    base_slip: Vec<f64>,
    substeps: usize,
    step: u64,
    cables: Vec<CableState>,
    tension: Vec<f64>,
    tension_winch: Vec<f64>,
    ea: f64,
    // Sensor state.
    encoder_zero: Vec<i64>,
    l0_power_on: Vec<f64>,
    swivel_power_on: Vec<f64>,
    yaw_power_on: f64,
    load_cell_bias: Vec<f64>,
    /// `sensors.load_cell_faults`, each with its cable's index.
    load_cell_faults: Vec<(usize, params::LoadCellFault)>,
    gyro_bias: Vec<f64>,
    rng_sensors: Pcg64,
    rng_bases: Pcg64,
    readings: Readings,
}

impl Simulator {
    /// Builds the true robot from the nominal one, places the bases and the EE
    /// and, with `settle`, pretensions the cables to a static equilibrium.
    pub fn new(nominal: &Robot, params: SimParams, initial: &Initial) -> Result<Self, SimError> {
        let (initial_pose, euler) = (&initial.pose, initial.euler);
        let mut rng_geometry = stream(params.seed, 1);
        let mut rng_bases = stream(params.seed, 2);
        let mut rng_sensors = stream(params.seed, 3);
        let u = &params.unmodelled;

        let mut robot = nominal.clone();
        let e = u.geometry_error;
        let mut jitter = |v: &mut Vector3<f64>| {
            if e > 0.0 {
                *v += Vector3::from_fn(|_, _| rng_geometry.random_range(-e..=e));
            }
        };
        for c in robot.cables.iter_mut() {
            jitter(&mut c.anchor);
            jitter(&mut c.pulley.d);
        }
        if u.mass_error > 0.0 {
            robot.platform.mass *= 1.0 + rng_geometry.random_range(-u.mass_error..=u.mass_error);
        }
        let bp = &params.bases;
        let bases: Vec<BaseTruth> = robot
            .bases
            .iter()
            .map(|b| {
                let pose = PlanarPose::new(
                    b.pose.x + gauss(&mut rng_bases, bp.placement_error),
                    b.pose.y + gauss(&mut rng_bases, bp.placement_error),
                    b.pose.yaw + gauss(&mut rng_bases, bp.placement_yaw_error),
                );
                BaseTruth {
                    pose,
                    odometry: b.pose,
                    speed: 0.0,
                    turn_rate: 0.0,
                    wheel_speed: 0.0,
                    wheel_turn_rate: 0.0,
                    tipping_margin: 0.0,
                    normal_force: 0.0,
                    blocked: None,
                }
            })
            .collect();
        let base_slip = bases
            .iter()
            .map(|_| gauss(&mut rng_bases, bp.slip).abs())
            .collect();
        let true_poses: Vec<PlanarPose> = bases.iter().map(|b| b.pose).collect();
        let geometry =
            Geometry::new(&robot, &true_poses).map_err(|e| SimError::Initial(e.to_string()))?;
        let n = robot.cables.len();
        let ea = if u.elasticity {
            params.cable.ea
        } else {
            params.cable.ea * 1000.0
        };

        // Initial pose and pretension.
        let pose = Pose::from_zeta(initial_pose, euler);
        let (pose, tensions, lengths) = match initial.start {
            Start::Slack(slack) => {
                let cables = geometry
                    .inverse_kinematics(&pose)
                    .map_err(|e| SimError::Initial(e.to_string()))?;
                (
                    pose,
                    vec![0.0; n],
                    cables.iter().map(|c| c.length + slack).collect::<Vec<_>>(),
                )
            }
            Start::Equilibrium => equilibrium(&robot, &geometry, &pose, euler)?,
            Start::Nominal => equilibrium(nominal, &Geometry::nominal(nominal), &pose, euler)?,
        };
        let rest = |lengths: &[f64], tensions: &[f64]| -> Vec<f64> {
            lengths
                .iter()
                .zip(tensions)
                .map(|(c, t)| ea * c / (ea + t))
                .collect()
        };
        let l0_power_on = match initial.winch_zero {
            WinchZero::PowerOn => rest(&lengths, &tensions),
            WinchZero::Nominal => {
                let (_, t, l) = equilibrium(nominal, &Geometry::nominal(nominal), &pose, euler)?;
                rest(&l, &t)
            }
        };
        // tau = EA (l - L0) / L0  =>  L0 = EA l / (EA + tau)
        let winches: Vec<Winch> = lengths
            .iter()
            .zip(&tensions)
            .map(|(c, &t)| {
                let l0 = ea * c / (ea + t);
                let command = match params.winch.mode {
                    WinchMode::Position => WinchCommand::Length(l0),
                    WinchMode::Force => WinchCommand::Tension(t),
                };
                Winch {
                    l0,
                    l0_dot: 0.0,
                    command,
                    l_ee: l0,
                    t_drum0: t,
                    stuck: false,
                }
            })
            .collect();
        let cables = geometry
            .inverse_kinematics(&pose)
            .map_err(|e| SimError::Initial(e.to_string()))?;
        let body = Body {
            x_g: pose.transform_point(&robot.platform.com),
            v_g: Vector3::new(initial.twist[0], initial.twist[1], initial.twist[2]),
            q: pose.quaternion(),
            omega: Vector3::new(initial.twist[3], initial.twist[4], initial.twist[5]),
        };

        let s = &params.sensors;
        let encoder_zero = (0..n)
            .map(|_| rng_sensors.random_range(-(1i64 << 30)..(1i64 << 30)))
            .collect();
        let load_cell_bias = (0..n)
            .map(|_| rng_sensors.random_range(-1.0..=1.0) * s.load_cell_bias)
            .collect();
        let gyro_bias = bases
            .iter()
            .map(|_| rng_sensors.random_range(-1.0..=1.0) * s.gyro_bias)
            .collect();
        let load_cell_faults = s
            .load_cell_faults
            .iter()
            .map(
                |f| match robot.cables.iter().position(|c| c.id == f.cable) {
                    Some(c) => Ok((c, f.clone())),
                    None => Err(SimError::Initial(format!(
                        "sensors.load_cell_faults: the robot has no cable {}",
                        f.cable
                    ))),
                },
            )
            .collect::<Result<_, _>>()?;
        let yaw_power_on = crate::model::matrix_to_euler(&pose.rotation, EulerConvention::Zyx).z;

        let nb = bases.len();
        let mut sim = Self {
            robot,
            geometry,
            body,
            accel: (Vector3::zeros(), Vector3::zeros()),
            l0_power_on,
            swivel_power_on: cables.iter().map(|c| c.sigma).collect(),
            winches,
            bases,
            base_commands: vec![(0.0, 0.0); nb],
            cable_obstacles: vec![None; n],
            base_slip,
            substeps: 1,
            step: 0,
            cables,
            tension: vec![0.0; n],
            tension_winch: vec![0.0; n],
            ea,
            encoder_zero,
            yaw_power_on,
            load_cell_bias,
            load_cell_faults,
            gyro_bias,
            rng_sensors,
            rng_bases,
            readings: Readings::default(),
            params,
        };
        sim.substeps = sim.choose_substeps()?;
        sim.accel = sim.evaluate(&sim.body.clone())?;
        sim.sample_sensors(true);
        Ok(sim)
    }

    /// Bound on the fastest mode: omega^2 <= sum_i k_i (1/m + |r_i|^2 / I_min)
    /// (and k_i / m_winch for force-controlled drums), with damping folded
    /// in: leapfrog is stable for h omega <= 2 (sqrt(1 + z^2) - z).
    fn stability_limit(&self) -> (f64, f64) {
        let m = self.robot.platform.mass;
        let eig = self.robot.platform.inertia.symmetric_eigenvalues();
        let i_min = eig.min().max(1e-12);
        let (mut w2, mut c) = (0.0, 0.0);
        for (cab, w) in self.cables.iter().zip(&self.winches) {
            let r = (cab.arm - self.robot.platform.com).norm();
            let inv = 1.0 / m + r * r / i_min;
            let k = self.ea / w.l0.max(1e-3);
            w2 += k * inv;
            c += self.params.cable.damping / w.l0.max(1e-3) * inv;
            if self.params.winch.mode == WinchMode::Force {
                w2 = f64::max(w2, k / self.params.winch.inertia);
            }
        }
        let omega = w2.sqrt();
        let zeta = if omega > 0.0 { c / (2.0 * omega) } else { 0.0 };
        let limit = 2.0 * ((1.0 + zeta * zeta).sqrt() - zeta) / omega.max(1e-9);
        (limit, omega)
    }

    fn choose_substeps(&self) -> Result<usize, SimError> {
        let (limit, omega) = self.stability_limit();
        let dt = self.params.time_step;
        // Auto: two thirds of the limit (the bound on omega is conservative:
        // it adds every cable's stiffness as if all modes coincided).
        let needed = (dt / limit).ceil() as usize;
        match self.params.substeps {
            Some(s) if dt / s as f64 > limit => Err(SimError::Unstable {
                step: dt / s as f64,
                limit,
                omega,
                needed: needed.max(1),
            }),
            Some(s) => Ok(s),
            None => Ok(((1.5 * dt / limit).ceil() as usize).max(1)),
        }
    }

    pub fn substeps(&self) -> usize {
        self.substeps
    }

    pub fn params(&self) -> &SimParams {
        &self.params
    }

    pub fn time(&self) -> f64 {
        self.step as f64 * self.params.time_step
    }

    /// True EE pose (of P).
    pub fn pose(&self) -> Pose {
        let r = self.body.q.to_rotation_matrix().into_inner();
        Pose {
            position: self.body.x_g - r * self.robot.platform.com,
            rotation: r,
        }
    }

    pub fn velocity(&self) -> (Vector3<f64>, Vector3<f64>) {
        (self.body.v_g, self.body.omega)
    }

    /// True tensions at the EE [N].
    pub fn tensions(&self) -> &[f64] {
        &self.tension
    }

    /// True tensions at the winches (after pulley friction) [N].
    pub fn winch_tensions(&self) -> &[f64] {
        &self.tension_winch
    }

    /// Unstretched lengths L0 [m].
    pub fn paid_out(&self) -> Vec<f64> {
        self.winches.iter().map(|w| w.l0).collect()
    }

    pub fn cables(&self) -> &[CableState] {
        &self.cables
    }

    pub fn bases(&self) -> &[BaseTruth] {
        &self.bases
    }

    pub fn readings(&self) -> &Readings {
        &self.readings
    }

    /// A winch's paid-out length at power-on [m] (its encoder's zero).
    pub fn power_on_length(&self, winch: usize) -> f64 {
        self.l0_power_on[winch]
    }

    /// What winch `winch` is commanded to (None: no such winch).
    pub fn winch_command(&self, winch: usize) -> Option<WinchCommand> {
        self.winches.get(winch).map(|w| w.command)
    }

    pub fn command_winch(&mut self, winch: usize, cmd: WinchCommand) -> Result<(), SimError> {
        let n = self.winches.len();
        let w = self.winches.get_mut(winch).ok_or(SimError::WrongSize {
            what: "winch index below",
            expected: n,
            got: winch,
        })?;
        match cmd {
            WinchCommand::Length(v) if !v.is_finite() || v <= 0.0 => {
                return Err(SimError::BadCommand {
                    winch,
                    what: "length",
                    value: v,
                });
            }
            WinchCommand::Tension(v) if !v.is_finite() => {
                return Err(SimError::BadCommand {
                    winch,
                    what: "tension",
                    value: v,
                });
            }
            _ => {}
        }
        w.command = cmd;
        Ok(())
    }

    /// Speed [m/s] along the base's x axis and turn rate [rad/s].
    pub fn command_base(
        &mut self,
        base: usize,
        speed: f64,
        turn_rate: f64,
    ) -> Result<(), SimError> {
        if !(speed.is_finite() && turn_rate.is_finite()) {
            return Err(SimError::BadBaseCommand {
                base,
                v: speed,
                w: turn_rate,
            });
        }
        let n = self.base_commands.len();
        let bp = &self.params.bases;
        let c = self
            .base_commands
            .get_mut(base)
            .ok_or(SimError::WrongSize {
                what: "base index below",
                expected: n,
                got: base,
            })?;
        *c = (
            speed.clamp(-bp.max_speed, bp.max_speed),
            turn_rate.clamp(-bp.max_turn_rate, bp.max_turn_rate),
        );
        Ok(())
    }

    /// Cable forces at a state: returns (acceleration of G, angular
    /// acceleration), fills `cables`, `tension`, `tension_winch`.
    fn evaluate(&mut self, body: &Body) -> Result<(Vector3<f64>, Vector3<f64>), SimError> {
        let r = body.q.to_rotation_matrix().into_inner();
        let com_w = r * self.robot.platform.com;
        let pose = Pose {
            position: body.x_g - com_w,
            rotation: r,
        };
        self.geometry
            .inverse_kinematics_into(&pose, &mut self.cables)
            .map_err(|e| SimError::Kinematics(e.to_string()))?;
        let mut force = Vector3::new(0.0, 0.0, -self.robot.platform.mass * self.robot.gravity);
        let mut moment = Vector3::zeros();
        let (d, mu) = (
            self.params.cable.damping,
            if self.params.unmodelled.pulley_friction {
                self.params.cable.pulley_friction
            } else {
                0.0
            },
        );
        let stick_slip = self.params.cable.pulley_model == PulleyModel::StickSlip && mu > 0.0;
        let k_drum = self.ea / self.params.cable.drum_length;
        for (i, (c, w)) in self.cables.iter().zip(self.winches.iter_mut()).enumerate() {
            let lever = c.arm - com_w; // G -> A
            let l_dot = -c.unit.dot(&(body.v_g + body.omega.cross(&lever)));
            // Wrap angle over the exit pulley: the cable comes up from the
            // drum along -k and leaves toward the EE at the tangency angle.
            let wrap = std::f64::consts::PI - c.psi + std::f64::consts::FRAC_PI_2;
            // The EE side's unstretched length and its rate: the winch's
            // (smooth model), or what the stuck or slipping pulley leaves,
            // with the drum side's tension.
            let (l_ee, l_ee_dot, drum) = if stick_slip {
                let capstan = pulley::Capstan {
                    ea: self.ea,
                    k_drum,
                    t_drum0: w.t_drum0,
                    q: w.l0,
                    l: c.length,
                    band: mu * wrap,
                };
                let (l_ee, slipped) = capstan.slip(w.l_ee);
                w.l_ee = l_ee;
                let drum = capstan.drum(l_ee);
                w.stuck = !slipped && drum > 0.0;
                (l_ee, if w.stuck { 0.0 } else { w.l0_dot }, Some(drum))
            } else {
                w.l_ee = w.l0;
                (w.l0, w.l0_dot, None)
            };
            let stretch = c.length - l_ee;
            let t = if stretch > 0.0 {
                ((self.ea * stretch + d * (l_dot - l_ee_dot)) / l_ee).max(0.0)
            } else {
                0.0
            };
            self.tension[i] = t;
            // Smooth capstan: reeling in (L0 shrinking) the winch pulls
            // against friction.
            self.tension_winch[i] =
                drum.unwrap_or_else(|| t * (mu * wrap * (-w.l0_dot / 1e-3).tanh()).exp());
            let f = c.unit * t;
            force += f;
            moment += lever.cross(&f);
        }
        let i_world = r * self.robot.platform.inertia * r.transpose();
        if self.params.cable.drag_time > 0.0 {
            force -= body.v_g * (self.robot.platform.mass / self.params.cable.drag_time);
            moment -= i_world * body.omega / self.params.cable.drag_time;
        }
        let acc = force / self.robot.platform.mass;
        let gyro = body.omega.cross(&(i_world * body.omega));
        let alpha = i_world
            .cholesky()
            .map(|ch| ch.solve(&(moment - gyro)))
            .unwrap_or_else(Vector3::zeros);
        Ok((acc, alpha))
    }

    fn update_winches(&mut self, h: f64) {
        let wp = &self.params.winch;
        for (i, w) in self.winches.iter_mut().enumerate() {
            let accel = match w.command {
                WinchCommand::Length(target) => {
                    let v_des = ((target - w.l0) / wp.lag).clamp(-wp.max_speed, wp.max_speed);
                    (v_des - w.l0_dot) / h
                }
                // The cable pulls line off the drum, the motor reels it in.
                WinchCommand::Tension(target) => {
                    (self.tension_winch[i] - target - wp.viscous * w.l0_dot) / wp.inertia
                }
            };
            let accel = accel.clamp(-wp.max_accel, wp.max_accel);
            w.l0_dot = (w.l0_dot + accel * h).clamp(-wp.max_speed, wp.max_speed);
            w.l0 = (w.l0 + w.l0_dot * h).max(1e-3);
        }
    }

    /// Horizontal pull of each base's cables (world frame) [N].
    fn cable_pull(&self) -> Vec<(f64, f64)> {
        let mut pull = vec![(0.0f64, 0.0f64); self.bases.len()];
        for ((cab, c), &t) in (self.robot.cables.iter())
            .zip(&self.cables)
            .zip(&self.tension)
        {
            if let Some(b) = cab.base {
                pull[b].0 -= c.unit.x * t;
                pull[b].1 -= c.unit.y * t;
            }
        }
        pull
    }

    fn update_bases(&mut self, dt: f64) {
        let pull = self.cable_pull();
        let bp = &self.params.bases;
        let time = self.time();
        let site = &self.params.site;
        for (i, b) in self.bases.iter_mut().enumerate() {
            let id = self.robot.bases[i].id;
            let half = self.robot.bases[i].footprint;
            let stalled = (bp.stalls.iter())
                .any(|s| s.base_id == id && time >= s.at && time < s.at + s.duration);
            let (v_cmd, w_cmd) = match stalled {
                true => (0.0, 0.0),
                false => self.base_commands[i],
            };
            let moving = v_cmd != 0.0 || w_cmd != 0.0;
            // The wheels creep toward the cables' pull: a base loses its slip
            // share of the distance driving against the pull and gains it
            // driving with it (cos of the angle between motion and pull), so
            // the error of a base driving out and back does not cancel.
            let (px, py) = pull[i];
            let along = if px.hypot(py) > 1e-9 {
                (px * b.pose.yaw.cos() + py * b.pose.yaw.sin()) / px.hypot(py) * v_cmd.signum()
            } else {
                0.0
            };
            let (v, w) = if moving {
                (
                    v_cmd * (1.0 + self.base_slip[i] * along)
                        + gauss(&mut self.rng_bases, bp.slip * v_cmd.abs()),
                    w_cmd * (1.0 - self.base_slip[i])
                        + gauss(&mut self.rng_bases, bp.slip * w_cmd.abs()),
                )
            } else {
                (0.0, 0.0)
            };
            b.speed = v;
            b.turn_rate = w;
            let integrate = |p: &mut PlanarPose, v: f64, w: f64| {
                let mid = p.yaw + 0.5 * w * dt;
                p.x += v * mid.cos() * dt;
                p.y += v * mid.sin() * dt;
                p.yaw += w * dt;
            };
            // A base that would drive off the floor or into an obstacle
            // stops where it is, its wheels with it (one that starts there
            // may drive out).
            let mut next = b.pose;
            integrate(&mut next, v, w);
            b.blocked = match moving {
                true => site
                    .blocks(half, &next)
                    .filter(|_| site.blocks(half, &b.pose).is_none()),
                false => None,
            };
            if b.blocked.is_some() {
                (b.speed, b.turn_rate, b.wheel_speed, b.wheel_turn_rate) = (0.0, 0.0, 0.0, 0.0);
                continue;
            }
            b.pose = next;
            // Wheel encoders see the commanded wheel motion (slip is invisible), with noise.
            let (vm, wm) = if moving {
                (
                    v_cmd + gauss(&mut self.rng_bases, bp.odometry_noise * v_cmd.abs()),
                    w_cmd + gauss(&mut self.rng_bases, bp.odometry_noise * w_cmd.abs()),
                )
            } else {
                (0.0, 0.0)
            };
            integrate(&mut b.odometry, vm, wm);
            (b.wheel_speed, b.wheel_turn_rate) = (vm, wm);
        }
        if self
            .bases
            .iter()
            .any(|b| b.speed != 0.0 || b.turn_rate != 0.0)
        {
            let poses: Vec<PlanarPose> = self.bases.iter().map(|b| b.pose).collect();
            self.robot
                .world_pulleys_into(&poses, &mut self.geometry.pulleys);
        }
    }

    /// Centre of pressure of each base under its weight and cable forces.
    /// Which obstacle each cable passes through, from its anchor to just
    /// short of its exit (where it leaves its own base).
    fn update_cable_obstacles(&mut self) {
        if self.params.site.obstacles.is_empty() {
            return;
        }
        let position = self.pose().position;
        for (c, s) in self.cables.iter().enumerate() {
            let anchor = position + s.arm;
            let exit = anchor + (s.exit - anchor) * (1.0 - 1e-6);
            self.cable_obstacles[c] = self.params.site.obstacle_on(&anchor, &exit);
        }
    }

    /// Per cable: the obstacle (its index in the site) it passes through.
    pub fn cable_obstacles(&self) -> &[Option<usize>] {
        &self.cable_obstacles
    }

    fn update_tipping(&mut self) {
        for (bi, (b, spec)) in self.bases.iter_mut().zip(&self.robot.bases).enumerate() {
            let mine = (self
                .robot
                .cables
                .iter()
                .zip(&self.cables)
                .zip(&self.tension))
            .filter(|((cab, _), _)| cab.base == Some(bi))
            .map(|((_, c), &t)| (c, t));
            let (g, h) = (self.robot.gravity, self.params.bases.com_height);
            (b.tipping_margin, b.normal_force) =
                crate::model::statics::tipping_margin(spec, &b.pose, g, h, mine);
        }
    }

    /// Advances one time step (`params.time_step`).
    pub fn step(&mut self) -> Result<&Readings, SimError> {
        let dt = self.params.time_step;
        self.update_bases(dt);
        let h = dt / self.substeps as f64;
        for _ in 0..self.substeps {
            let (a, alpha) = self.accel;
            let mut b = self.body;
            b.v_g += a * (0.5 * h);
            b.omega += alpha * (0.5 * h);
            b.x_g += b.v_g * h;
            b.q = UnitQuaternion::from_scaled_axis(b.omega * h) * b.q;
            self.update_winches(h);
            let (a2, alpha2) = self.evaluate(&b)?;
            b.v_g += a2 * (0.5 * h);
            b.omega += alpha2 * (0.5 * h);
            self.body = b;
            self.accel = (a2, alpha2);
        }
        self.step += 1;
        self.update_tipping();
        self.update_cable_obstacles();
        self.sample_sensors(false);
        Ok(&self.readings)
    }

    fn sample_sensors(&mut self, all: bool) {
        let s = self.params.sensors.clone();
        let dt = self.params.time_step;
        let due = |rate: f64| all || self.step.is_multiple_of(period(rate, dt));
        let (enc, lc, sw, ahrs, imu, odo) = (
            due(s.encoder_rate),
            due(s.load_cell_rate),
            due(s.swivel_rate),
            due(s.ahrs_rate),
            due(s.imu_rate),
            due(s.odometry_rate),
        );
        let r = &mut self.readings;
        r.time = self.step as f64 * dt;
        let rng = &mut self.rng_sensors;
        r.encoder_counts.fresh = enc;
        if enc {
            let cpm = self.params.winch.counts_per_metre;
            r.encoder_counts.value.clear();
            r.encoder_counts.value.extend(
                self.winches
                    .iter()
                    .zip(&self.l0_power_on)
                    .zip(&self.encoder_zero)
                    .map(|((w, l_on), z)| z + ((w.l0 - l_on) * cpm).round() as i64),
            );
        }
        r.load_cells.fresh = lc;
        if lc {
            r.load_cells.value.clear();
            for (c, (t, b)) in self
                .tension_winch
                .iter()
                .zip(&self.load_cell_bias)
                .enumerate()
            {
                let fault: f64 = self
                    .load_cell_faults
                    .iter()
                    .filter(|(k, f)| *k == c && (f.from..f.until).contains(&r.time))
                    .map(|(_, f)| f.add)
                    .sum();
                r.load_cells.value.push(
                    (t + b + gauss(rng, s.load_cell_noise) + fault)
                        .clamp(-s.load_cell_full_scale, s.load_cell_full_scale),
                );
            }
        }
        r.swivel.fresh = sw;
        if sw {
            let q = std::f64::consts::TAU / (1u64 << s.swivel_bits) as f64;
            r.swivel.value.clear();
            for (c, on) in self.cables.iter().zip(&self.swivel_power_on) {
                let inc = (c.sigma - on + gauss(rng, 0.5 * s.swivel_accuracy))
                    .rem_euclid(std::f64::consts::TAU);
                let inc = if inc > std::f64::consts::PI {
                    inc - std::f64::consts::TAU
                } else {
                    inc
                };
                r.swivel.value.push((inc / q).round() * q);
            }
        }
        r.ahrs.fresh = ahrs;
        if ahrs {
            let rot = self.body.q.to_rotation_matrix().into_inner();
            let e = crate::model::matrix_to_euler(&rot, EulerConvention::Zyx);
            let yaw = e.z - self.yaw_power_on + s.ahrs_yaw_drift * r.time;
            r.ahrs.value = [
                e.x + gauss(rng, 0.5 * s.ahrs_roll_pitch),
                e.y + gauss(rng, 0.5 * s.ahrs_roll_pitch),
                crate::model::wrap_angle(yaw + gauss(rng, 0.5 * s.ahrs_yaw)),
            ];
        }
        r.gyro_z.fresh = imu;
        if imu {
            r.gyro_z.value.clear();
            for (b, bias) in self.bases.iter().zip(&self.gyro_bias) {
                r.gyro_z
                    .value
                    .push(b.turn_rate + bias + gauss(rng, s.gyro_noise));
            }
        }
        r.odometry.fresh = odo;
        if odo {
            r.odometry.value.clear();
            r.odometry.value.extend(
                self.bases
                    .iter()
                    .map(|b| (b.odometry, b.wheel_speed, b.wheel_turn_rate)),
            );
        }
    }

    /// Total mechanical energy: kinetic + gravity + elastic [J].
    pub fn energy(&self) -> f64 {
        let r = self.body.q.to_rotation_matrix().into_inner();
        let i_world: Matrix3<f64> = r * self.robot.platform.inertia * r.transpose();
        let m = self.robot.platform.mass;
        let kinetic = 0.5 * m * self.body.v_g.norm_squared()
            + 0.5 * self.body.omega.dot(&(i_world * self.body.omega));
        let potential = m * self.robot.gravity * self.body.x_g.z;
        let elastic: f64 = self
            .cables
            .iter()
            .zip(&self.winches)
            .map(|(c, w)| {
                let s = (c.length - w.l_ee).max(0.0);
                0.5 * self.ea / w.l_ee * s * s
            })
            .sum();
        kinetic + potential + elastic
    }
}
