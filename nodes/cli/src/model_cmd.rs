//! `taut model ...`: the model maths on the command line, for people and
//! for scripted checks (`--json`).

use std::path::{Path, PathBuf};

use clap::{Args, Subcommand, ValueEnum};
use nalgebra::{Vector3, Vector6};
use serde_json::{Value, json};
use taut_core::model::statics::{self, gravity_wrench};
use taut_core::model::{
    CableState, EulerConvention, Geometry, PlanarPose, Pose, Robot, euler_rate_matrix,
    jacobians_into, parse_robot, structure_matrix,
};
use taut_core::tda::{self, Bound, TdaSolver};

use crate::Failure;

#[derive(Subcommand)]
pub enum ModelCommand {
    /// Inverse kinematics: cable lengths, swivel and tangency angles, unit
    /// vectors (EE anchor toward pulley), structure matrix, Jacobians.
    Ik(PoseArgs),
    /// Tension distribution for a redundant robot at a pose.
    Tda {
        #[command(flatten)]
        pose: PoseArgs,
        /// Extra external wrench on the EE about P, fx,fy,fz,mx,my,mz [N, N m]
        /// (gravity is always included).
        #[arg(long, value_parser = parse_list::<6>, allow_hyphen_values = true)]
        wrench: Option<[f64; 6]>,
        #[arg(long, value_enum, default_value_t = TdaMethod::Exact)]
        method: TdaMethod,
    },
    /// Model tensions of an underactuated robot at a pose [UACDPR Eqs. 11-12].
    Statics(PoseArgs),
    /// Equilibrium poses: the orientation and tensions at a position (inverse
    /// geometrico-static), or the pose for given cable lengths or tensions.
    Equilibrium(EquilibriumArgs),
}

#[derive(Clone, Copy, ValueEnum)]
pub enum TdaMethod {
    ClosedForm,
    Exact,
    Qp,
}

#[derive(Clone, Copy, ValueEnum)]
pub enum Euler {
    Xyz,
    Zyx,
}

impl From<Euler> for EulerConvention {
    fn from(e: Euler) -> Self {
        match e {
            Euler::Xyz => Self::Xyz,
            Euler::Zyx => Self::Zyx,
        }
    }
}

#[derive(Args)]
pub struct RobotArgs {
    /// Robot description (params/robots/*.yaml).
    #[arg(long)]
    robot: PathBuf,
    /// Euler convention of the angles: xyz = Rx Ry Rz, zyx = Rz Ry Rx.
    #[arg(long, value_enum, default_value_t = Euler::Xyz)]
    euler: Euler,
    /// Mobile base poses "x,y,yaw;x,y,yaw;..." in the order of the file
    /// (default: the nominal poses).
    #[arg(long, allow_hyphen_values = true)]
    base_poses: Option<String>,
    /// Print JSON instead of text.
    #[arg(long)]
    json: bool,
}

#[derive(Args)]
pub struct PoseArgs {
    #[command(flatten)]
    robot: RobotArgs,
    /// EE pose x,y,z,roll,pitch,yaw [m, rad].
    #[arg(long, value_parser = parse_list::<6>, allow_hyphen_values = true)]
    pose: [f64; 6],
}

#[derive(Args)]
pub struct EquilibriumArgs {
    #[command(flatten)]
    robot: RobotArgs,
    /// Position x,y,z: solve for the orientation and tensions.
    #[arg(long, value_parser = parse_list::<3>, allow_hyphen_values = true, conflicts_with_all = ["lengths", "tensions"])]
    position: Option<[f64; 3]>,
    /// Cable lengths l1,..,ln: solve for the pose where the EE hangs.
    #[arg(long, allow_hyphen_values = true, conflicts_with = "tensions")]
    lengths: Option<String>,
    /// Cable tensions t1,..,tn: solve for the pose they hold.
    #[arg(long, allow_hyphen_values = true)]
    tensions: Option<String>,
    /// Starting pose x,y,z,roll,pitch,yaw (default: the frame's centre, level).
    #[arg(long, value_parser = parse_list::<6>, allow_hyphen_values = true)]
    guess: Option<[f64; 6]>,
}

fn parse_list<const N: usize>(s: &str) -> Result<[f64; N], String> {
    let v = parse_floats(s)?;
    v.try_into()
        .map_err(|v: Vec<f64>| format!("expected {N} comma-separated numbers, got {}", v.len()))
}

fn parse_floats(s: &str) -> Result<Vec<f64>, String> {
    s.split(',')
        .map(|t| {
            let x: f64 = t
                .trim()
                .parse()
                .map_err(|_| format!("`{}` is not a number", t.trim()))?;
            if x.is_finite() {
                Ok(x)
            } else {
                Err(format!("`{}` is not finite", t.trim()))
            }
        })
        .collect()
}

pub fn load_robot(path: &Path) -> Result<Robot, Failure> {
    let text = std::fs::read_to_string(path)
        .map_err(|e| Failure::Input(format!("{}: {e}", path.display())))?;
    parse_robot(&text, &path.display().to_string()).map_err(|e| Failure::Input(e.to_string()))
}

struct Loaded {
    robot: Robot,
    geometry: Geometry,
    conv: EulerConvention,
    json: bool,
}

fn load(args: &RobotArgs) -> Result<Loaded, Failure> {
    let robot = load_robot(&args.robot)?;
    let bases = match &args.base_poses {
        None => robot.nominal_base_poses(),
        Some(s) => s
            .split(';')
            .map(|p| parse_list::<3>(p).map(|[x, y, yaw]| PlanarPose::new(x, y, yaw)))
            .collect::<Result<Vec<_>, _>>()
            .map_err(|e| Failure::Input(format!("--base-poses: {e}")))?,
    };
    let geometry =
        Geometry::new(&robot, &bases).map_err(|e| Failure::Input(format!("--base-poses: {e}")))?;
    Ok(Loaded {
        robot,
        geometry,
        conv: args.euler.into(),
        json: args.json,
    })
}

fn kinematics(l: &Loaded, zeta: &[f64; 6]) -> Result<(Pose, Vec<CableState>), Failure> {
    let pose = Pose::from_zeta(zeta, l.conv);
    let cables = l
        .geometry
        .inverse_kinematics(&pose)
        .map_err(|e| Failure::Input(format!("--pose: {e}")))?;
    Ok((pose, cables))
}

fn matrix_rows<R: nalgebra::Dim, C: nalgebra::Dim, S: nalgebra::storage::Storage<f64, R, C>>(
    m: &nalgebra::Matrix<f64, R, C, S>,
) -> Value {
    json!(
        (0..m.nrows())
            .map(|r| (0..m.ncols()).map(|c| m[(r, c)]).collect::<Vec<_>>())
            .collect::<Vec<_>>()
    )
}

fn print(json: bool, value: Value, text: impl FnOnce() -> String) {
    if json {
        println!("{value}");
    } else {
        print!("{}", text());
    }
}

pub fn run(cmd: ModelCommand) -> Result<(), Failure> {
    match cmd {
        ModelCommand::Ik(args) => ik(&args),
        ModelCommand::Tda {
            pose,
            wrench,
            method,
        } => tda_cmd(&pose, wrench, method),
        ModelCommand::Statics(args) => statics_cmd(&args),
        ModelCommand::Equilibrium(args) => equilibrium(&args),
    }
}

fn ik(args: &PoseArgs) -> Result<(), Failure> {
    let l = load(&args.robot)?;
    let (_, cables) = kinematics(&l, &args.pose)?;
    let euler = Vector3::new(args.pose[3], args.pose[4], args.pose[5]);
    let (mut dl, mut ds) = Default::default();
    jacobians_into(
        &cables,
        &euler_rate_matrix(&euler, l.conv),
        &mut dl,
        &mut ds,
    );
    let w = structure_matrix(&cables);
    let value = json!({
        "robot": l.robot.name,
        "euler": l.conv.name(),
        "lengths": cables.iter().map(|c| c.length).collect::<Vec<_>>(),
        "swivel": cables.iter().map(|c| c.sigma).collect::<Vec<_>>(),
        "tangency": cables.iter().map(|c| c.psi).collect::<Vec<_>>(),
        "unit_vectors": cables.iter().map(|c| [c.unit.x, c.unit.y, c.unit.z]).collect::<Vec<_>>(),
        "structure_matrix": matrix_rows(&w),
        "dl_dzeta": matrix_rows(&dl),
        "dsigma_dzeta": matrix_rows(&ds),
    });
    print(l.json, value, || {
        let mut s = format!(
            "{} at {:?} ({})\ncable  length [m]  swivel [rad]  tangency [rad]\n",
            l.robot.name,
            args.pose,
            l.conv.name()
        );
        for (c, st) in l.robot.cables.iter().zip(&cables) {
            s += &format!(
                "{:>5}  {:>10.6}  {:>12.6}  {:>14.6}\n",
                c.id, st.length, st.sigma, st.psi
            );
        }
        s
    });
    Ok(())
}

fn tda_cmd(args: &PoseArgs, extra: Option<[f64; 6]>, method: TdaMethod) -> Result<(), Failure> {
    let l = load(&args.robot)?;
    let (pose, cables) = kinematics(&l, &args.pose)?;
    let w = structure_matrix(&cables);
    let wrench =
        gravity_wrench(&l.robot, &pose.rotation) + Vector6::from(extra.unwrap_or([0.0; 6]));
    let (t_min, t_max) = (l.robot.tension_min(), l.robot.tension_max());
    let problem = tda::Problem {
        structure: &w,
        wrench: &wrench,
        t_min: &t_min,
        t_max: &t_max,
    };
    let method = match method {
        TdaMethod::ClosedForm => tda::Method::ClosedForm,
        TdaMethod::Exact => tda::Method::Exact,
        TdaMethod::Qp => tda::Method::Qp,
    };
    let sol = TdaSolver::new()
        .solve(&problem, method)
        .map_err(|e| match e {
            taut_core::Error::Singular { .. } => Failure::Compute(e.to_string()),
            _ => Failure::Input(e.to_string()),
        })?;
    let violated: Vec<Value> = sol
        .violated
        .iter()
        .map(|v| {
            json!({
                "cable": l.robot.cables[v.cable].id,
                "bound": match v.bound { Bound::Min => "min", Bound::Max => "max" },
                "tension": v.tension,
                "limit": v.limit,
            })
        })
        .collect();
    let value = json!({
        "tensions": sol.tensions,
        "feasible": sol.feasible,
        "violated": violated,
        "method": sol.method.name(),
    });
    print(l.json, value, || {
        let mut s = format!(
            "{} tension distribution: {}\n",
            sol.method.name(),
            if sol.feasible {
                "feasible"
            } else {
                "INFEASIBLE"
            }
        );
        for (c, t) in l.robot.cables.iter().zip(&sol.tensions) {
            s += &format!(
                "cable {:>3}: {:>10.4} N   [{}, {}]\n",
                c.id, t, c.tension_min, c.tension_max
            );
        }
        for v in &sol.violated {
            s += &format!(
                "violated: cable {} {:?} bound {} (tension {:.4})\n",
                l.robot.cables[v.cable].id, v.bound, v.limit, v.tension
            );
        }
        s
    });
    Ok(())
}

fn statics_cmd(args: &PoseArgs) -> Result<(), Failure> {
    let l = load(&args.robot)?;
    if !l.robot.is_underactuated() {
        return Err(Failure::Input(format!(
            "{}: model tensions are defined for underactuated robots (fewer than 6 cables, this one has {}); use `taut model tda`",
            args.robot.robot.display(),
            l.robot.cable_count()
        )));
    }
    let (_, cables) = kinematics(&l, &args.pose)?;
    let euler = Vector3::new(args.pose[3], args.pose[4], args.pose[5]);
    let tau = statics::model_tensions(&l.robot, &cables, &euler, l.conv)
        .map_err(|e| Failure::Compute(e.to_string()))?;
    let value = json!({
        "tensions": tau.iter().collect::<Vec<_>>(),
        "controlled": l.robot.controlled.iter().map(|c| c.name()).collect::<Vec<_>>(),
        "euler": l.conv.name(),
    });
    print(l.json, value, || {
        l.robot
            .cables
            .iter()
            .zip(tau.iter())
            .map(|(c, t)| format!("cable {:>3}: {:>10.4} N\n", c.id, t))
            .collect()
    });
    Ok(())
}

fn equilibrium(args: &EquilibriumArgs) -> Result<(), Failure> {
    let l = load(&args.robot)?;
    let centre =
        l.geometry.pulleys.iter().map(|p| p.d).sum::<Vector3<f64>>() / l.geometry.len() as f64;
    let guess = args
        .guess
        .unwrap_or([centre.x, centre.y, 0.5 * centre.z, 0.0, 0.0, 0.0]);
    let n = l.geometry.len();
    let values = |s: &str, what: &str| -> Result<Vec<f64>, Failure> {
        let v = parse_floats(s).map_err(|e| Failure::Input(format!("--{what}: {e}")))?;
        if v.len() != n {
            return Err(Failure::Input(format!(
                "--{what}: expected {n} values (one per cable), got {}",
                v.len()
            )));
        }
        Ok(v)
    };
    let result = if let Some(p) = args.position {
        statics::inverse_geometrico_static(
            &l.robot,
            &l.geometry,
            Vector3::from(p),
            l.conv,
            Vector3::new(guess[3], guess[4], guess[5]),
            None,
        )
    } else if let Some(s) = &args.lengths {
        statics::direct_geometrico_static(
            &l.robot,
            &l.geometry,
            &values(s, "lengths")?,
            l.conv,
            &guess,
        )
    } else if let Some(s) = &args.tensions {
        statics::direct_static(
            &l.robot,
            &l.geometry,
            &values(s, "tensions")?,
            l.conv,
            &guess,
        )
    } else {
        return Err(Failure::Input(
            "give one of --position, --lengths or --tensions".into(),
        ));
    };
    let sol = result.map_err(|e| Failure::Compute(e.to_string()))?;
    // The angles solved for (not re-derived from the matrix, which could wrap).
    let p = sol.pose.position;
    let zeta = [p.x, p.y, p.z, sol.euler.x, sol.euler.y, sol.euler.z];
    let value = json!({
        "pose": zeta,
        "euler": l.conv.name(),
        "tensions": sol.tensions.iter().collect::<Vec<_>>(),
        "within_bounds": sol.within_bounds,
        "residual": sol.residual,
    });
    print(l.json, value, || {
        format!(
            "pose {:.6?} ({})\ntensions {:.4?} N, within bounds: {}\n",
            zeta,
            l.conv.name(),
            sol.tensions.as_slice(),
            sol.within_bounds
        )
    });
    Ok(())
}
