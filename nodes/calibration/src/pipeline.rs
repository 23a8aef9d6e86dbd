//! The automatic pipeline: detect the static equilibria (tension ripple
//! over a trailing window), take the first as the initial pose, pick the
//! measurement samples of the sensor set, guess [UACDPR Sect. 3.3] and solve.

use std::time::Instant;

use serde_json::{Value, json};
use taut_core::Error;
use taut_core::calibration::agreement::{Check, calibrate_checked};
use taut_core::calibration::crossval::CrossValidation;
use taut_core::calibration::extract::{EquilibriumOptions, detect_equilibria, uniform_samples};
use taut_core::calibration::{
    Estimate, Problem, Sample, SensorSet, SolveOptions, Weighting, Weights, calibrate,
};
use taut_core::model::{EulerConvention, Geometry, Robot};

#[derive(Debug, Clone)]
pub struct Pipeline {
    pub set: SensorSet,
    pub conv: EulerConvention,
    pub weights: Weights,
    pub equilibrium: EquilibriumOptions,
    /// Kinematic samples after t0 (uniform in time) for `lse` and `unified`.
    pub kinematic_samples: usize,
    /// Estimate the AHRS yaw drift rate as one more unknown.
    pub estimate_yaw_drift: bool,
    /// Estimate each cable length's drift rate (creep) as more unknowns.
    pub estimate_creep: bool,
    /// Estimate each cable's compliance (stretch with tension) too.
    pub estimate_stretch: bool,
    /// Estimate each encoder's scale error (a drum radius error) too.
    pub estimate_drum_scale: bool,
    /// Estimate the AHRS's roll and pitch bias too (tlse and unified).
    pub estimate_ahrs_bias: bool,
    /// Estimate the motor and the swivel encoders' latency too (lse and
    /// unified).
    pub estimate_latency: bool,
    /// For unified: also solve its static and kinematic parts alone and
    /// test whether they agree (`agreement`), a disagreement in `warnings`.
    pub agreement: bool,
    /// For unified, where its parts disagree: keep the unified estimate
    /// (the default) or take the static part's (tlse over the equilibria),
    /// the policy that holds on the simulated faults (docs/CALIBRATION.md).
    pub on_disagreement: OnDisagreement,
    /// None: the sensor set's default (estimated for unified, fixed for
    /// tlse and lse).
    pub weighting: Option<Weighting>,
}

impl Default for Pipeline {
    fn default() -> Self {
        Self {
            set: SensorSet::Tlse,
            conv: EulerConvention::Xyz,
            weights: Weights::default(),
            equilibrium: EquilibriumOptions::default(),
            kinematic_samples: 128,
            estimate_yaw_drift: false,
            estimate_creep: false,
            estimate_stretch: false,
            estimate_drum_scale: false,
            estimate_ahrs_bias: false,
            estimate_latency: false,
            agreement: true,
            on_disagreement: OnDisagreement::Keep,
            weighting: None,
        }
    }
}

#[derive(Debug, Clone)]
pub struct PipelineResult {
    pub estimate: Estimate,
    pub set: SensorSet,
    pub conv: EulerConvention,
    /// Stamp of the initial sample [s].
    pub t0: f64,
    /// Stamps of the measurement samples [s].
    pub samples_t: Vec<f64>,
    /// Equilibria detected in the whole log (the initial one included).
    pub equilibria: usize,
    /// Guess and solve, wall clock [s].
    pub solve_time_s: f64,
    /// Unified only: whether its static and kinematic parts agree, and the
    /// three estimates' cross-validation.
    pub check: Option<Check>,
}

impl Pipeline {
    /// The weighting the solve uses.
    pub fn weighting(&self) -> Weighting {
        self.weighting.unwrap_or(match self.set {
            SensorSet::Unified => Weighting::estimated(),
            SensorSet::Tlse | SensorSet::Lse => Weighting::Fixed,
        })
    }

    /// The samples the calibration uses: (initial, measurement, equilibria found).
    pub fn select(&self, all: &[Sample]) -> Result<(Sample, Vec<Sample>, usize), Error> {
        let times: Vec<f64> = all.iter().map(|s| s.t).collect();
        let tensions: Vec<Vec<f64>> = all.iter().map(|s| s.tensions.clone()).collect();
        let eq = detect_equilibria(&times, &tensions, &self.equilibrium);
        let Some(&first) = eq.first() else {
            return Err(Error::NotEnoughData(format!(
                "no static equilibrium in {} samples ({:.1} s): no window of {} s where every tension stays within {} N peak-to-peak for {} samples",
                all.len(),
                times.last().unwrap_or(&0.0) - times.first().unwrap_or(&0.0),
                self.equilibrium.window,
                self.equilibrium.ripple,
                self.equilibrium.min_samples
            )));
        };
        // Each stream's rate at a sample: central differences over the log
        // (one-sided at its ends), what a late stream is off by per second.
        let rate = |i: usize, read: fn(&Sample) -> &Vec<f64>| -> Vec<f64> {
            let (a, b) = (&all[i.saturating_sub(1)], &all[(i + 1).min(all.len() - 1)]);
            let dt = b.t - a.t;
            (read(a).iter().zip(read(b)))
                .map(|(x, y)| if dt > 0.0 { (y - x) / dt } else { 0.0 })
                .collect()
        };
        let mark = |i: usize, eq_flag: bool| Sample {
            equilibrium: eq_flag,
            length_rates: rate(i, |s| &s.lengths),
            swivel_rates: rate(i, |s| &s.swivels),
            ..all[i].clone()
        };
        let mut picked: Vec<(usize, bool)> = match self.set {
            SensorSet::Tlse => eq[1..].iter().map(|&i| (i, true)).collect(),
            SensorSet::Lse => uniform_samples(&times, first, self.kinematic_samples)
                .into_iter()
                .map(|i| (i, false))
                .collect(),
            SensorSet::Unified => {
                let mut v: Vec<(usize, bool)> = eq[1..].iter().map(|&i| (i, true)).collect();
                for i in uniform_samples(&times, first, self.kinematic_samples) {
                    if !eq.contains(&i) {
                        v.push((i, false));
                    }
                }
                v
            }
        };
        picked.sort();
        Ok((
            mark(first, true),
            picked.into_iter().map(|(i, e)| mark(i, e)).collect(),
            eq.len(),
        ))
    }

    pub fn run(&self, robot: &Robot, all: &[Sample]) -> Result<PipelineResult, Error> {
        let geometry = Geometry::nominal(robot);
        let (initial, samples, equilibria) = self.select(all)?;
        let problem = Problem {
            robot,
            geometry: &geometry,
            conv: self.conv,
            set: self.set,
            weights: self.weights,
            initial: &initial,
            samples: &samples,
            initial_residuals: false,
            estimate_yaw_drift: self.estimate_yaw_drift,
            estimate_creep: self.estimate_creep,
            estimate_stretch: self.estimate_stretch,
            estimate_drum_scale: self.estimate_drum_scale,
            estimate_ahrs_bias: self.estimate_ahrs_bias,
            estimate_latency: self.estimate_latency,
            weighting: self.weighting(),
        };
        let started = Instant::now();
        let (estimate, check) = if self.agreement && self.set == SensorSet::Unified {
            let (mut e, c) =
                calibrate_checked(&problem, SolveOptions::default(), self.equilibrium.ripple)?;
            if !c.agreement.agree() && self.on_disagreement == OnDisagreement::Static {
                e = self.static_part(robot, &geometry, &initial, &samples, e.warnings)?;
            }
            (e, Some(c))
        } else {
            (calibrate(&problem, SolveOptions::default())?, None)
        };
        Ok(PipelineResult {
            estimate,
            set: self.set,
            conv: self.conv,
            t0: initial.t,
            samples_t: samples.iter().map(|s| s.t).collect(),
            equilibria,
            solve_time_s: started.elapsed().as_secs_f64(),
            check,
        })
    }
}

/// What a unified run does where its parts disagree.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum OnDisagreement {
    /// Keep the unified estimate (the warning says they disagree).
    Keep,
    /// Take the static part's: tlse over the equilibria, fixed weights.
    Static,
}

impl OnDisagreement {
    pub fn parse(s: &str) -> Option<Self> {
        match s {
            "keep" => Some(Self::Keep),
            "static" => Some(Self::Static),
            _ => None,
        }
    }
}

impl Pipeline {
    /// The static part's estimate (tlse over the equilibria of `samples`),
    /// with `warnings` and the fallback said.
    fn static_part(
        &self,
        robot: &Robot,
        geometry: &Geometry,
        initial: &Sample,
        samples: &[Sample],
        mut warnings: Vec<String>,
    ) -> Result<Estimate, Error> {
        let equilibria: Vec<Sample> = samples.iter().filter(|s| s.equilibrium).cloned().collect();
        let problem = Problem {
            robot,
            geometry,
            conv: self.conv,
            set: SensorSet::Tlse,
            weights: self.weights,
            initial,
            samples: &equilibria,
            initial_residuals: false,
            estimate_yaw_drift: self.estimate_yaw_drift,
            estimate_creep: self.estimate_creep,
            estimate_stretch: self.estimate_stretch,
            estimate_drum_scale: self.estimate_drum_scale,
            estimate_ahrs_bias: self.estimate_ahrs_bias,
            // Equilibria only: no motion to see a latency by.
            estimate_latency: false,
            weighting: Weighting::Fixed,
        };
        let mut e = calibrate(&problem, SolveOptions::default())?;
        warnings.push(format!(
            "on_disagreement static: the estimate is the static part's (tlse over {} equilibria)",
            equilibria.len()
        ));
        e.warnings = warnings;
        Ok(e)
    }
}

impl PipelineResult {
    /// k as the paper counts it: the measurement poses and the initial one.
    pub fn k(&self) -> usize {
        self.samples_t.len() + 1
    }

    pub fn to_json(&self) -> Value {
        let e = &self.estimate;
        json!({
            "zeta0": e.zeta0,
            "t0": self.t0,
            "k": self.k(),
            "samples_t": self.samples_t,
            "l0": e.l0,
            "sigma0": e.sigma0,
            "chi0": e.chi0,
            "covariance": e.covariance,
            "cost": e.cost,
            "solve_time_s": self.solve_time_s,
            "sensors": self.set.name(),
            "euler": self.conv.name(),
            "iterations": e.iterations,
            "yaw_drift_rad_s": e.yaw_drift,
            "creep_m_per_n_s": e.creep,
            "compliance_m_per_n": e.stretch,
            "drum_scale": e.drum_scale,
            "ahrs_bias_rad": e.ahrs_bias,
            "latency_s": e.latency,
            "equilibria_detected": self.equilibria,
            "weights": e.weighting.name(),
            "reweightings": e.reweightings,
            "groups": e.groups.iter().map(|g| json!({
                "group": g.group.name(),
                "unit": g.group.unit(),
                "rows": g.rows,
                "redundancy": g.redundancy,
                "sigma_prior": g.prior,
                "sigma": g.sigma,
                "rms": g.rms,
                "downweighted_rows": g.downweighted,
            })).collect::<Vec<_>>(),
            "warnings": e.warnings,
            "cross_validation": self.check.as_ref().map(|c| json!({
                "unified": cv_json(&c.unified),
                "tlse": cv_json(&c.static_part),
                "lse": cv_json(&c.kinematic_part),
            })),
            "agreement": self.check.as_ref().map(|c| &c.agreement).map(|a| json!({
                "agree": a.agree(),
                "chi2": a.chi2,
                "dof": a.dof,
                "threshold_99": a.threshold,
                "static_zeta0": a.static_zeta0,
                "kinematic_zeta0": a.kinematic_zeta0,
                "position_difference_m": a.position_difference,
                "angle_difference_rad": a.angle_difference,
            })),
            "residual_rms": {
                "tension_n": e.rms.tension,
                "length_m": e.rms.length,
                "swivel_rad": e.rms.swivel,
                "euler_rad": e.rms.euler,
            },
        })
    }
}

/// A cross-validation in the JSON result (N, m, rad).
fn cv_json(cv: &CrossValidation) -> Value {
    json!({
        "folds": cv.folds,
        "tension_rms_n": cv.tension,
        "length_rms_m": cv.length,
        "swivel_rms_rad": cv.swivel,
        "ahrs_rms_rad": cv.ahrs,
        "score": cv.score,
    })
}
