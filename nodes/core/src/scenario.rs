//! The whole fleet in one process, deterministic and faster than real time:
//! the master's planner (100 Hz), one cable loop per base (500 Hz, length
//! only or HTLCA), the simulator (its time step), and the links between
//! them (delay, jitter, loss from the scenario). The same pieces the DDS
//! nodes wrap; here for experiments and their metrics (HTLCA paper Tables
//! 1-2).

use crate::control::cable_loop::{CableLoop, Command, paid_out};
use crate::control::htlca::HtlcaGains;
use crate::control::planner::Planner;
use crate::control::trajectory::Circle;
use crate::estimation::ekf::{EkfParams, PlanarEkf};
use crate::model::{EulerConvention, PlanarPose, Robot, wrap_angle};
use crate::sim::link::Link;
use crate::sim::params::Scenario;
use crate::sim::run::planned_pose;
use crate::sim::{SimError, Simulator, WinchCommand};

/// Control time of each command [s]: ten command periods at 100 Hz. The
/// master plans for its end and the base reaches each target on time by its
/// stamp, so a long one costs no lag in steady motion (only when a base
/// changes speed: the master predicts its pose that far ahead).
pub const DEFAULT_CONTROL_TIME: f64 = 0.1;

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ClosedLoopOptions {
    pub htlca: bool,
    /// Integral time constant of HTLCA [s].
    pub htlca_tau: f64,
    /// Bound of HTLCA's length correction [m].
    pub htlca_max_correction: f64,
    pub master_rate: f64,
    pub base_rate: f64,
    pub circle: Circle,
    /// The fleet first holds the home pose under its controller for this
    /// long [s] (the pretensioning before an experiment); metrics start
    /// after it, for both controllers alike.
    pub warmup: f64,
    /// Control time sent with each command [s] (HTLCA paper: t_c).
    pub control_time: f64,
}

impl ClosedLoopOptions {
    pub fn new(htlca: bool, home: &[f64; 6]) -> Self {
        Self {
            htlca,
            htlca_tau: 0.1,
            htlca_max_correction: crate::control::htlca::DEFAULT_MAX_CORRECTION,
            master_rate: 100.0,
            base_rate: 500.0,
            circle: Circle {
                centre: [home[0], home[1], home[2]],
                radius: 0.05,
                period: 10.0,
                ramp: 2.0,
                orientation: [0.0; 3],
            },
            warmup: 2.0,
            control_time: DEFAULT_CONTROL_TIME,
        }
    }
}

/// Metrics as the HTLCA paper's Table 1, over every cable and sample.
#[derive(Debug, Clone, PartialEq)]
pub struct Metrics {
    /// Largest measured tension [N].
    pub max_tension: f64,
    /// Mean |T_TDA - T_measured| [N].
    pub mean_abs_error: f64,
    /// Peak of the Gaussian KDE of T_TDA - T_measured (Silverman's rule of
    /// thumb bandwidth, h = 1.06 sigma n^-1/5) [1/N], and where it is [N].
    pub kde_peak: f64,
    pub kde_mode: f64,
    pub bandwidth: f64,
    /// Time any cable spent below T_min [s] (true tensions), and the longest
    /// single stretch [s].
    pub slack_time: f64,
    pub longest_slack: f64,
    pub tipping_events: usize,
    /// EE position error against the reference: mean and max [m].
    pub tracking_mean: f64,
    pub tracking_max: f64,
    pub samples: usize,
    pub commands_lost: u64,
    pub refused_readings: u64,
    /// Largest distance between a base's true and estimated position [m].
    pub localization_error_max: f64,
    /// Every T_TDA - T_measured sample [N] (for the KDE plot).
    pub errors: Vec<f64>,
}

/// Gaussian KDE of `x` on a grid: (peak density, its location, bandwidth).
pub fn kde_peak(x: &[f64]) -> (f64, f64, f64) {
    let n = x.len() as f64;
    if x.is_empty() {
        return (0.0, 0.0, 0.0);
    }
    let mean = x.iter().sum::<f64>() / n;
    let sd = (x.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / (n - 1.0).max(1.0)).sqrt();
    let h = (1.06 * sd * n.powf(-0.2)).max(1e-9);
    let (lo, hi) = x
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), &v| {
            (a.min(v), b.max(v))
        });
    // Subsample for speed: the density is smooth on the scale of h.
    let stride = (x.len() / 20_000).max(1);
    let pts: Vec<f64> = x.iter().step_by(stride).copied().collect();
    let m = pts.len() as f64;
    let norm = 1.0 / (m * h * (2.0 * std::f64::consts::PI).sqrt());
    let (mut best, mut at) = (0.0, lo);
    for k in 0..=400 {
        let g = lo - 3.0 * h + (hi - lo + 6.0 * h) * k as f64 / 400.0;
        let d: f64 = pts
            .iter()
            .map(|v| (-0.5 * ((g - v) / h).powi(2)).exp())
            .sum::<f64>()
            * norm;
        if d > best {
            (best, at) = (d, g);
        }
    }
    (best, at, h)
}

/// Time series of a run, decimated (every `every`-th base loop sample).
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Trace {
    pub time: Vec<f64>,
    /// Per cable: TDA target and load cell [N].
    pub target: Vec<Vec<f64>>,
    pub measured: Vec<Vec<f64>>,
}

/// The Gaussian KDE of `x` (Silverman bandwidth) evaluated on `grid`.
pub fn kde_curve(x: &[f64], grid: &[f64]) -> Vec<f64> {
    let (_, _, h) = kde_peak(x);
    let stride = (x.len() / 20_000).max(1);
    let pts: Vec<f64> = x.iter().step_by(stride).copied().collect();
    let norm = 1.0 / (pts.len().max(1) as f64 * h.max(1e-12) * (2.0 * std::f64::consts::PI).sqrt());
    grid.iter()
        .map(|g| {
            pts.iter()
                .map(|v| (-0.5 * ((g - v) / h).powi(2)).exp())
                .sum::<f64>()
                * norm
        })
        .collect()
}

struct Sent {
    base: usize,
    cmd: Command,
}

pub fn run_closed_loop(
    robot: &Robot,
    scenario: &Scenario,
    opts: &ClosedLoopOptions,
) -> Result<Metrics, SimError> {
    run_closed_loop_traced(robot, scenario, opts, 0).map(|(m, _)| m)
}

/// As `run_closed_loop`, also recording every `trace_every`-th base-loop
/// sample of every cable (0 = no trace).
pub fn run_closed_loop_traced(
    robot: &Robot,
    scenario: &Scenario,
    opts: &ClosedLoopOptions,
    trace_every: usize,
) -> Result<(Metrics, Trace), SimError> {
    let n_cables = robot.cables.len();
    let mut trace = Trace {
        time: Vec::new(),
        target: vec![Vec::new(); n_cables],
        measured: vec![Vec::new(); n_cables],
    };
    let mut base_ticks = 0usize;
    let mut sim = Simulator::new(robot, scenario.params.clone(), &scenario.initial)?;
    let dt = scenario.params.time_step;
    let steps = (scenario.duration / dt).round() as u64;
    let master_every = ((1.0 / (opts.master_rate * dt)).round() as u64).max(1);
    let base_every = ((1.0 / (opts.base_rate * dt)).round() as u64).max(1);
    let base_dt = base_every as f64 * dt;
    let ea = scenario.params.cable.ea;
    let mut planner = Planner::new(robot.clone(), EulerConvention::Xyz);
    let nb = robot.bases.len();
    let groups: Vec<Vec<usize>> = (0..nb).map(|b| planner.cables_of_base(b)).collect();
    let home = scenario.initial.pose;
    let plan0 = planner
        .plan(&home, &robot.nominal_base_poses())
        .map_err(|e| SimError::Initial(e.to_string()))?
        .map_err(|r| SimError::Initial(r.to_string()))?;
    let mut loops: Vec<CableLoop> = groups
        .iter()
        .map(|g| {
            let initial = g
                .iter()
                .map(|&c| paid_out(ea, plan0.lengths[c], plan0.tensions[c]))
                .collect();
            let t_max = g
                .iter()
                .map(|&c| robot.cables[c].tension_max)
                .fold(0.0, f64::max);
            let l = CableLoop::new(initial, ea, 0.25)
                .with_limits(t_max, scenario.params.winch.max_speed);
            if opts.htlca {
                // Stiffness seen at the EE for this cable's nominal length.
                let k = ea / plan0.lengths[g[0]].max(0.1);
                l.with_htlca(
                    HtlcaGains::for_stiffness(k, opts.htlca_tau, opts.htlca_max_correction),
                    scenario.params.sensors.load_cell_full_scale,
                )
            } else {
                l
            }
        })
        .collect();
    // Each base estimates its pose from wheel odometry and gyro (EKF); the
    // master plans with those estimates, as over DDS.
    let mut ekfs: Vec<PlanarEkf> = robot
        .bases
        .iter()
        .map(|b| PlanarEkf::new(EkfParams::default(), b.pose.x, b.pose.y, b.pose.yaw))
        .collect();
    let mut link: Link<Sent> =
        Link::new(scenario.params.link.clone(), scenario.params.seed ^ 0x5EED);
    let mut arrived = Vec::new();
    let mut sequence = 0u64;
    let mut last_seq = vec![0u64; nb];
    let mut lost = 0u64;
    let control_time = opts.control_time;

    let mut errors: Vec<f64> = Vec::new();
    let (mut max_tension, mut slack_time, mut longest, mut tipping) = (0.0f64, 0.0, 0.0f64, 0usize);
    let mut slack_run = vec![0.0f64; robot.cables.len()];
    let mut tipped = vec![false; nb];
    let (mut track_sum, mut track_max, mut track_n) = (0.0, 0.0f64, 0usize);
    let mut loc_max: f64 = 0.0;
    let bp = scenario.params.bases.clone();
    for step in 0..steps {
        let t = step as f64 * dt;
        {
            let r = sim.readings();
            for (b, e) in ekfs.iter_mut().enumerate() {
                e.predict(dt);
                if r.odometry.fresh {
                    let (_, v, w) = r.odometry.value[b];
                    e.update_odometry(v, w);
                }
                if r.gyro_z.fresh {
                    e.update_gyro(r.gyro_z.value[b]);
                }
            }
        }
        if step % master_every == 0 {
            // The exit points where the bases will be when the command's
            // control time ends, as the master predicts them: moved by what
            // their planned paths do over the control time where they
            // follow one (a reversal is foreseen), else by their twist.
            let est: Vec<PlanarPose> = ekfs
                .iter()
                .enumerate()
                .map(|(b, e)| {
                    let (x, y, yaw) = e.pose();
                    let path = scenario.base_paths.get(b).map_or(&[][..], |p| &p[..]);
                    match (planned_pose(path, t), planned_pose(path, t + control_time)) {
                        (Some(a), Some(z)) => PlanarPose::new(
                            x + z.x - a.x,
                            y + z.y - a.y,
                            yaw + wrap_angle(z.yaw - a.yaw),
                        ),
                        _ => {
                            let (v, w) = e.twist();
                            PlanarPose::new(x, y, yaw).advanced(v, w, control_time)
                        }
                    }
                })
                .collect();
            // The EE pose due when the control time ends.
            let r = opts.circle.pose((t + control_time - opts.warmup).max(0.0));
            if let Ok(Ok(plan)) = planner.plan(&r, &est) {
                sequence += 1;
                for (b, g) in groups.iter().enumerate() {
                    let cmd = Command {
                        stamp: t,
                        sequence,
                        lengths: g.iter().map(|&c| plan.lengths[c]).collect(),
                        tensions: g.iter().map(|&c| plan.tensions[c]).collect(),
                        control_time,
                    };
                    link.send(t, Sent { base: b, cmd });
                }
            }
        }
        arrived.clear();
        link.receive(t, &mut arrived);
        for s in arrived.drain(..) {
            if s.cmd.sequence > last_seq[s.base] + 1 && last_seq[s.base] > 0 {
                lost += s.cmd.sequence - last_seq[s.base] - 1;
            }
            if loops[s.base].command(&s.cmd, t).is_ok() {
                last_seq[s.base] = s.cmd.sequence;
            }
        }
        let measuring = t >= opts.warmup;
        if step % base_every == 0 {
            let cells = sim.readings().load_cells.value.clone();
            base_ticks += 1;
            let record = measuring && trace_every > 0 && base_ticks.is_multiple_of(trace_every);
            if record {
                trace.time.push(t - opts.warmup);
            }
            for (b, g) in groups.iter().enumerate() {
                let measured: Vec<f64> = g.iter().map(|&c| cells[c]).collect();
                let set = match loops[b].step_with_tensions(base_dt, &measured) {
                    Ok(s) => s.to_vec(),
                    Err(_) => loops[b].setpoints().to_vec(),
                };
                for (k, &c) in g.iter().enumerate() {
                    sim.command_winch(c, WinchCommand::Length(set[k]))?;
                    if measuring && loops[b].last_sequence().is_some() {
                        errors.push(loops[b].target_tensions[k] - measured[k]);
                    }
                    if record {
                        trace.target[c].push(loops[b].target_tensions[k]);
                        trace.measured[c].push(measured[k]);
                    }
                }
            }
        }
        // Bases follow their paths by their own estimates.
        for (b, path) in scenario.base_paths.iter().enumerate().take(nb) {
            if !path.is_empty() {
                let (x, y, yaw) = ekfs[b].pose();
                let (v, w) = crate::sim::run::follow(
                    path,
                    t,
                    &PlanarPose::new(x, y, yaw),
                    bp.max_speed,
                    bp.max_turn_rate,
                );
                sim.command_base(b, v, w)?;
            }
        }
        sim.step()?;
        for (b, e) in ekfs.iter().enumerate() {
            let (x, y, _) = e.pose();
            let truth = sim.bases()[b].pose;
            loc_max = loc_max.max((truth.x - x).hypot(truth.y - y));
        }
        if !measuring {
            continue;
        }
        for &tau in &sim.readings().load_cells.value {
            max_tension = max_tension.max(tau);
        }
        for (c, &tau) in sim.tensions().iter().enumerate() {
            if tau < robot.cables[c].tension_min {
                slack_time += dt;
                slack_run[c] += dt;
                longest = longest.max(slack_run[c]);
            } else {
                slack_run[c] = 0.0;
            }
        }
        for (b, truth) in sim.bases().iter().enumerate() {
            let now = truth.tipping_margin < 0.0;
            if now && !tipped[b] {
                tipping += 1;
            }
            tipped[b] = now;
        }
        let p = sim.pose().position;
        let reference = opts.circle.pose((t - opts.warmup).max(0.0));
        let e = ((p.x - reference[0]).powi(2)
            + (p.y - reference[1]).powi(2)
            + (p.z - reference[2]).powi(2))
        .sqrt();
        track_sum += e;
        track_max = track_max.max(e);
        track_n += 1;
    }
    let (kde, mode, h) = kde_peak(&errors);
    let metrics = Metrics {
        max_tension,
        mean_abs_error: errors.iter().map(|e| e.abs()).sum::<f64>() / errors.len().max(1) as f64,
        kde_peak: kde,
        kde_mode: mode,
        bandwidth: h,
        slack_time,
        longest_slack: longest,
        tipping_events: tipping,
        tracking_mean: track_sum / track_n.max(1) as f64,
        tracking_max: track_max,
        samples: errors.len(),
        // Link losses show up as sequence gaps: counted once, there.
        commands_lost: lost,
        refused_readings: loops.iter().map(|l| l.refused_readings).sum(),
        localization_error_max: loc_max,
        errors,
    };
    Ok((metrics, trace))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn kde_of_a_normal_sample_peaks_near_its_mean() {
        // Deterministic standard normal sample by Box-Muller on a grid.
        let x: Vec<f64> = (1..2000)
            .map(|i| {
                let u = i as f64 / 2000.0;
                let v = ((i * 7919) % 2000) as f64 / 2000.0 + 1e-4;
                (-2.0 * u.ln()).sqrt() * (std::f64::consts::TAU * v).cos()
            })
            .collect();
        let (peak, mode, h) = kde_peak(&x);
        // N(0, 1) density at 0 = 0.399; the KDE smooths it a little.
        assert!((peak - 0.399).abs() < 0.05, "{peak}");
        assert!(mode.abs() < 0.3, "{mode}");
        assert!(h > 0.1 && h < 0.5, "{h}");
    }
}
