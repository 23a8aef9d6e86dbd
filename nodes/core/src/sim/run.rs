//! Runs a scenario in-process with the simplest controller: every winch holds
//! its initial command, every base follows its waypoints by its own odometry
//! (so localization error shows). The summary is what `taut sim run` prints.

use super::params::{Scenario, Waypoint};
use super::{SimError, Simulator};
use crate::model::{EulerConvention, PlanarPose, Robot, wrap_angle};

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

/// Where the path puts the base at `t`: on the straight line from the
/// waypoint before to the one after (`follow` drives it there by the
/// next waypoint's time); at the first waypoint before it, the last after.
pub fn planned_pose(path: &[Waypoint], t: f64) -> Option<PlanarPose> {
    let at = |w: &Waypoint| PlanarPose::new(w.x, w.y, w.yaw);
    let next = path.iter().position(|w| w.t > t);
    match next {
        None => path.last().map(at),
        Some(0) => path.first().map(at),
        Some(k) => {
            let (a, b) = (&path[k - 1], &path[k]);
            let s = (t - a.t) / (b.t - a.t);
            Some(PlanarPose::new(
                a.x + (b.x - a.x) * s,
                a.y + (b.y - a.y) * s,
                a.yaw + wrap_angle(b.yaw - a.yaw) * s,
            ))
        }
    }
}

/// Velocity command toward the next waypoint, from the base's own estimate.
pub fn follow(
    path: &[Waypoint],
    t: f64,
    est: &PlanarPose,
    max_speed: f64,
    max_turn: f64,
) -> (f64, f64) {
    let Some(wp) = path.iter().find(|w| w.t > t).or(path.last()) else {
        return (0.0, 0.0);
    };
    let (dx, dy) = (wp.x - est.x, wp.y - est.y);
    let dist = dx.hypot(dy);
    if dist < 1e-3 {
        let turn = wrap_angle(wp.yaw - est.yaw);
        return (0.0, (2.0 * turn).clamp(-max_turn, max_turn));
    }
    let remaining = (wp.t - t).max(0.05);
    // Drive forwards or backwards, whichever keeps the heading closer.
    let heading = dy.atan2(dx);
    let mut err = wrap_angle(heading - est.yaw);
    let mut dir = 1.0;
    if err.abs() > std::f64::consts::FRAC_PI_2 {
        err = wrap_angle(err + std::f64::consts::PI);
        dir = -1.0;
    }
    let speed = (dist / remaining).min(max_speed) * err.cos().max(0.0);
    (dir * speed, (3.0 * err).clamp(-max_turn, max_turn))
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
                let (v, w) = follow(path, t, &est, bp.max_speed, bp.max_turn_rate);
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_planned_pose_runs_straight_between_waypoints() {
        let wp = |t, x, y, yaw| Waypoint { t, x, y, yaw };
        // Out and back, turning through +-pi on the way.
        let path = [
            wp(1.0, 0.0, 0.0, 3.0),
            wp(3.0, 0.2, -0.1, -3.0),
            wp(4.0, 0.0, 0.0, 3.0),
        ];
        let at = |t| planned_pose(&path, t).unwrap();
        assert_eq!(at(0.0), PlanarPose::new(0.0, 0.0, 3.0));
        let mid = at(2.5);
        assert!((mid.x - 0.15).abs() < 1e-12 && (mid.y + 0.075).abs() < 1e-12);
        // The short way round: 3.0 -> -3.0 is +0.283 rad, not -6 rad.
        let turn = std::f64::consts::TAU - 6.0;
        assert!((mid.yaw - (3.0 + 0.75 * turn)).abs() < 1e-12, "{}", mid.yaw);
        assert!((at(3.5).x - 0.1).abs() < 1e-12);
        assert_eq!(at(9.0), PlanarPose::new(0.0, 0.0, 3.0));
        assert_eq!(planned_pose(&[], 1.0), None);
    }
}
