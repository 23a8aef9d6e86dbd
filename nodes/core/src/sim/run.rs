//! Runs a scenario in-process with the simplest controller: every winch holds
//! its initial command, every base follows its waypoints by its own odometry
//! (so localization error shows). The summary is what `taut sim run` prints.

use super::params::Scenario;
use super::{SimError, Simulator};
use crate::control::path::follow;
use crate::model::{EulerConvention, PlanarPose, Robot};

#[derive(Debug, Clone, PartialEq)]
pub struct CableSummary {
    pub id: u32,
    pub min: f64,
    pub max: f64,
    pub mean: f64,
    pub final_tension: f64,
    /// Time below the cable's T_min [s].
    pub slack_time: f64,
}

#[derive(Debug, Clone, PartialEq)]
pub struct BaseSummary {
    pub id: u32,
    pub final_pose: PlanarPose,
    /// |true - odometry| at the end [m].
    pub localization_error: f64,
    /// Worst tipping margin over the run [m] (negative: tipped).
    pub min_tipping_margin: f64,
    /// Number of times the margin went negative.
    pub tipping_events: usize,
}

#[derive(Debug, Clone, PartialEq)]
pub struct RunSummary {
    pub scenario: String,
    pub simulated_seconds: f64,
    pub steps: u64,
    pub substeps: usize,
    pub final_pose: [f64; 6],
    /// Largest distance of P from its initial position [m].
    pub max_displacement: f64,
    pub cables: Vec<CableSummary>,
    pub bases: Vec<BaseSummary>,
}

pub fn run_scenario(robot: &Robot, scenario: &Scenario) -> Result<RunSummary, SimError> {
    let mut sim = Simulator::new(robot, scenario.params.clone(), &scenario.initial)?;
    let n = robot.cables.len();
    let steps = (scenario.duration / scenario.params.time_step).round() as u64;
    let dt = scenario.params.time_step;
    let p0 = sim.pose().position;
    let (mut tmin, mut tmax, mut tsum, mut slack) = (
        vec![f64::INFINITY; n],
        vec![0.0f64; n],
        vec![0.0; n],
        vec![0.0; n],
    );
    let nb = robot.bases.len();
    let (mut margin, mut events, mut tipped) =
        (vec![f64::INFINITY; nb], vec![0usize; nb], vec![false; nb]);
    let mut max_disp: f64 = 0.0;
    let bp = &scenario.params.bases;
    for _ in 0..steps {
        let t = sim.time();
        for (b, path) in scenario.base_paths.iter().enumerate().take(nb) {
            if !path.is_empty() {
                let est = sim.bases()[b].odometry;
                let (v, w) = follow(path, t, 1.0, &est, (bp.max_speed, bp.max_turn_rate));
                sim.command_base(b, v, w)?;
            }
        }
        sim.step()?;
        for (c, &tau) in sim.tensions().iter().enumerate() {
            tmin[c] = tmin[c].min(tau);
            tmax[c] = tmax[c].max(tau);
            tsum[c] += tau;
            if tau < robot.cables[c].tension_min {
                slack[c] += dt;
            }
        }
        for (b, truth) in sim.bases().iter().enumerate() {
            margin[b] = margin[b].min(truth.tipping_margin);
            let now = truth.tipping_margin < 0.0;
            if now && !tipped[b] {
                events[b] += 1;
            }
            tipped[b] = now;
        }
        max_disp = max_disp.max((sim.pose().position - p0).norm());
    }
    let cables = (0..n)
        .map(|c| CableSummary {
            id: robot.cables[c].id,
            min: tmin[c],
            max: tmax[c],
            mean: tsum[c] / steps.max(1) as f64,
            final_tension: sim.tensions()[c],
            slack_time: slack[c],
        })
        .collect();
    let bases = sim
        .bases()
        .iter()
        .enumerate()
        .map(|(b, truth)| BaseSummary {
            id: robot.bases[b].id,
            final_pose: truth.pose,
            localization_error: (truth.pose.x - truth.odometry.x)
                .hypot(truth.pose.y - truth.odometry.y),
            min_tipping_margin: margin[b],
            tipping_events: events[b],
        })
        .collect();
    Ok(RunSummary {
        scenario: scenario.name.clone(),
        simulated_seconds: sim.time(),
        steps,
        substeps: sim.substeps(),
        final_pose: sim.pose().zeta(EulerConvention::Xyz),
        max_displacement: max_disp,
        cables,
        bases,
    })
}
