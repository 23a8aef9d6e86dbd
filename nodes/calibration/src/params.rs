//! The calibration node's typed parameters, one struct per mode, read with
//! located errors (file:line:column: name: message).

use crate::pipeline::OnDisagreement;
use taut_core::ParamsError;
use taut_core::calibration::extract::EquilibriumOptions;
use taut_core::calibration::{SensorSet, Weighting};
use taut_core::cdsm::RoutingOptions;
use taut_core::model::EulerConvention;
use taut_core::params::{Parameters, Reader};

/// Which calibration the node serves.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Mode {
    InitialPose,
    Routing,
}

pub fn mode(p: &Parameters) -> Result<Mode, ParamsError> {
    // Read alone: the rest of the names depend on it.
    Reader::new(p).choice(
        "mode",
        "initial_pose",
        &[
            ("initial_pose", Mode::InitialPose),
            ("routing", Mode::Routing),
        ],
    )
}

/// `mode: initial_pose` [UACDPR Sect. 3-4].
#[derive(Debug, Clone, PartialEq)]
pub struct InitialPoseParams {
    pub robot: String,
    pub sensors: SensorSet,
    pub euler: EulerConvention,
    pub equilibrium: EquilibriumOptions,
    pub kinematic_samples: usize,
    /// Where the acquisition starts and its grid of equilibrium positions.
    pub home: [f64; 3],
    pub grid_lb: [f64; 3],
    pub grid_ub: [f64; 3],
    pub grid_n: [usize; 3],
    /// Set-point transition and dwell [s].
    pub transition: f64,
    pub dwell: f64,
    pub frame_id: String,
    pub estimate_yaw_drift: bool,
    pub estimate_creep: bool,
    pub estimate_stretch: bool,
    pub estimate_drum_scale: bool,
    pub estimate_ahrs_bias: bool,
    pub estimate_latency: bool,
    /// Where unified's parts disagree: keep unified, or take the static part.
    pub on_disagreement: OnDisagreement,
    /// None (`auto`): the sensor set's default.
    pub weighting: Option<Weighting>,
}

impl InitialPoseParams {
    pub fn from_params(p: &Parameters) -> Result<Self, ParamsError> {
        let r = Reader::new(p);
        r.string("mode", "initial_pose")?;
        let grid_n = r.integers("grid_n", &[3, 3, 3])?;
        let grid_n: [usize; 3] = match grid_n.as_slice() {
            [a, b, c] if grid_n.iter().all(|&n| (1..=100).contains(&n)) => {
                [*a as usize, *b as usize, *c as usize]
            }
            _ => {
                return Err(r.error(
                    "grid_n",
                    format!("expected 3 integers in [1, 100], got {grid_n:?}"),
                ));
            }
        };
        let params = Self {
            robot: r.string("robot", "params/robots/uacdpr_irma4u.yaml")?,
            sensors: r.choice(
                "sensors",
                "tlse",
                &[
                    ("tlse", SensorSet::Tlse),
                    ("lse", SensorSet::Lse),
                    ("unified", SensorSet::Unified),
                ],
            )?,
            euler: r.choice(
                "euler",
                "xyz",
                &[("xyz", EulerConvention::Xyz), ("zyx", EulerConvention::Zyx)],
            )?,
            equilibrium: EquilibriumOptions {
                window: r.positive("window", 2.0)?,
                ripple: r.positive("ripple", 5.0)?,
                ..EquilibriumOptions::default()
            },
            kinematic_samples: r.i64_in("kinematic_samples", 128, 1, 100_000)? as usize,
            home: r.array("home", [0.0, 0.0, 0.9])?,
            grid_lb: r.array("grid_lb", [-0.4, -0.4, 0.6])?,
            grid_ub: r.array("grid_ub", [0.4, 0.4, 1.2])?,
            grid_n,
            transition: r.positive("transition", 3.0)?,
            dwell: r.positive("dwell", 3.0)?,
            frame_id: r.string("frame_id", "world")?,
            estimate_yaw_drift: r.bool("estimate_yaw_drift", false)?,
            estimate_creep: r.bool("estimate_creep", false)?,
            estimate_stretch: r.bool("estimate_stretch", false)?,
            estimate_drum_scale: r.bool("estimate_drum_scale", false)?,
            estimate_ahrs_bias: r.bool("estimate_ahrs_bias", false)?,
            estimate_latency: r.bool("estimate_latency", false)?,
            on_disagreement: r.choice(
                "on_disagreement",
                "keep",
                &[
                    ("keep", OnDisagreement::Keep),
                    ("static", OnDisagreement::Static),
                ],
            )?,
            weighting: r.choice(
                "weights",
                "auto",
                &[
                    ("auto", None),
                    ("fixed", Some(Weighting::Fixed)),
                    ("estimated", Some(Weighting::estimated())),
                ],
            )?,
        };
        r.finish()?;
        Ok(params)
    }
}

/// `mode: routing` [CDSM Sect. 3].
#[derive(Debug, Clone)]
pub struct RoutingParams {
    pub robot: String,
    pub options: RoutingOptions,
}

impl RoutingParams {
    pub fn from_params(p: &Parameters) -> Result<Self, ParamsError> {
        let r = Reader::new(p);
        r.string("mode", "routing")?;
        let params = Self {
            robot: r.string("robot", "params/robots/cdsm_3dof_6cable.yaml")?,
            options: RoutingOptions {
                estimate_backlash: r.bool("estimate_backlash", false)?,
                // The joint encoders' noise sd [rad], for honest standard
                // deviations.
                joint_sd: r.non_negative("joint_sd", 0.0)?,
                ..RoutingOptions::default()
            },
        };
        r.finish()?;
        Ok(params)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use taut_core::params::ParamValue;

    fn load(yaml: &str) -> Parameters {
        Parameters::load(
            &[("calib.yaml".to_string(), yaml.to_string())],
            &[],
            "/calibration",
        )
        .unwrap()
    }

    #[test]
    fn errors_are_located_at_the_field_arrays_included() {
        let p = load("calibration:\n  ros__parameters:\n    grid_lb: [0.1, 0.2]\n");
        let e = InitialPoseParams::from_params(&p).unwrap_err();
        assert_eq!(
            (e.file.as_str(), e.line, e.field.as_str()),
            ("calib.yaml", 3, "grid_lb")
        );
        assert!(e.message.contains("expected 3 numbers, got 2"), "{e}");
        let p = load("calibration:\n  ros__parameters:\n    grid_n: [3, 0, 3]\n");
        let e = InitialPoseParams::from_params(&p).unwrap_err();
        assert_eq!(e.field, "grid_n");
        let p = load("calibration:\n  ros__parameters:\n    sensors: all\n");
        let e = InitialPoseParams::from_params(&p).unwrap_err();
        assert_eq!((e.line, e.field.as_str()), (3, "sensors"));
        assert!(e.message.contains("tlse, lse, unified"), "{e}");
        let p =
            load("calibration:\n  ros__parameters:\n    sensors: unified\n    weights: robust\n");
        let e = InitialPoseParams::from_params(&p).unwrap_err();
        assert_eq!((e.line, e.field.as_str()), (4, "weights"));
        assert!(e.message.contains("auto, fixed, estimated"), "{e}");
        let p = load(
            "calibration:\n  ros__parameters:\n    weights: fixed\n    estimate_creep: true\n",
        );
        let ok = InitialPoseParams::from_params(&p).unwrap();
        assert_eq!(ok.weighting, Some(Weighting::Fixed));
        assert!(ok.estimate_creep);
        let p = load("calibration:\n  ros__parameters:\n    mode: routing\n    window: 2.0\n");
        assert_eq!(mode(&p).unwrap(), Mode::Routing);
        let e = RoutingParams::from_params(&p).unwrap_err();
        assert_eq!((e.line, e.field.as_str()), (4, "window"));
        let p =
            Parameters::load(&[], &[("joint_sd".into(), ParamValue::Double(-1.0))], "/c").unwrap();
        assert_eq!(
            RoutingParams::from_params(&p).unwrap_err().field,
            "joint_sd"
        );
    }
}
