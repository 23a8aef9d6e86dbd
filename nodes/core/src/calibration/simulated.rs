//! The acquisition run on the simulator: the UACDPR in joint-space force
//! control follows the planned tension schedule (quintic transitions, wait
//! for equilibrium, dwell) while its incremental sensors are logged like the
//! real robot's (10 Hz), with the true pose beside every sample.

use crate::calibration::Sample;
use crate::calibration::acquisition::{Acquisition, PlannedPose};
use crate::error::Error;
use crate::model::{EulerConvention, Robot};
use crate::sim::{Initial, SimParams, Simulator, Start, WinchCommand, WinchMode};

#[derive(Debug, Clone)]
pub struct SimulatedRun {
    pub samples: Vec<Sample>,
    /// The true pose (zeta in the run's convention) at each sample.
    pub truth: Vec<[f64; 6]>,
    /// Set-points reached (tau_0 included) and waits that timed out.
    pub reached: usize,
    pub timeouts: usize,
}

#[derive(Debug, Clone, Copy)]
pub struct RunOptions {
    pub transition: f64,
    pub dwell: f64,
    /// Logging period [s] (the real logs: 0.1).
    pub log_period: f64,
    /// Set-point update period of the force controller [s].
    pub control_period: f64,
    /// Stop after this much simulated time [s] even if not done.
    pub limit: f64,
}

impl Default for RunOptions {
    fn default() -> Self {
        Self {
            transition: 3.0,
            dwell: 3.0,
            log_period: 0.1,
            control_period: 0.01,
            limit: 1200.0,
        }
    }
}

/// Runs the acquisition: power on at rest at `start`, go to `tau0`, then
/// through `grid` in the given order.
pub fn simulated_acquisition(
    nominal: &Robot,
    mut params: SimParams,
    start: [f64; 6],
    conv: EulerConvention,
    tau0: &[f64],
    grid: &[PlannedPose],
    opts: RunOptions,
) -> Result<SimulatedRun, Error> {
    params.winch.mode = WinchMode::Force;
    let dt = params.time_step;
    let sim_err = |e: crate::sim::SimError| Error::Simulation(e.to_string());
    let mut sim = Simulator::new(
        nominal,
        params,
        &Initial::at_rest(start, conv, Start::Equilibrium),
    )
    .map_err(sim_err)?;
    let n = nominal.cable_count();
    let first = sim.step().map_err(sim_err)?.clone();
    let mut setpoints = vec![tau0.to_vec()];
    setpoints.extend(grid.iter().map(|p| p.tensions.clone()));
    let mut acq = Acquisition::new(
        first.load_cells.value.clone(),
        setpoints,
        opts.transition,
        opts.dwell,
    );
    let cpm = sim.params().winch.counts_per_metre;
    let counts0 = first.encoder_counts.value.clone();
    let mut out = SimulatedRun {
        samples: Vec::new(),
        truth: Vec::new(),
        reached: 0,
        timeouts: 0,
    };
    let every = |period: f64| ((period / dt).round() as u64).max(1);
    let (control_every, log_every) = (every(opts.control_period), every(opts.log_period));
    let mut step = 1u64;
    while !acq.done() && sim.time() < opts.limit {
        let r = sim.step().map_err(sim_err)?.clone();
        step += 1;
        if step.is_multiple_of(control_every) {
            let sp = acq.step(r.time, &r.load_cells.value);
            for (c, t) in sp.iter().enumerate().take(n) {
                sim.command_winch(c, WinchCommand::Tension(*t))
                    .map_err(sim_err)?;
            }
        }
        if step.is_multiple_of(log_every) {
            let [roll, pitch, yaw] = r.ahrs.value;
            out.samples.push(Sample {
                t: r.time,
                lengths: r
                    .encoder_counts
                    .value
                    .iter()
                    .zip(&counts0)
                    .map(|(c, c0)| (c - c0) as f64 / cpm)
                    .collect(),
                swivels: r.swivel.value.clone(),
                roll,
                pitch,
                yaw,
                tensions: r.load_cells.value.clone(),
                equilibrium: false,
                length_rates: Vec::new(),
                swivel_rates: Vec::new(),
            });
            out.truth.push(sim.pose().zeta(conv));
        }
    }
    out.reached = acq.reached.len();
    out.timeouts = acq.timeouts;
    Ok(out)
}

/// Sensor errors the calibration model does not have, put on a logged run
/// (the simulator study of the unified calibration): each is what the real
/// sensor does that white noise does not.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Disturbances {
    /// The AHRS mounted turned by this angle [rad] about the EE's x and y
    /// axes each: it reads R_ee R_x(a) R_y(a).
    pub ahrs_misalignment: f64,
    /// Cable creep [m per N s]: each cable grows by this times the integral
    /// of its tension, which its encoder does not see.
    pub creep: f64,
    /// Swivel backlash [rad]: a dead band; the reading moves only once the
    /// pulley has turned half of it past the reading (a play operator).
    pub swivel_backlash: f64,
    /// Latency of each stream against the load cells [s]: the motor
    /// encoders', the swivel encoders' and the AHRS's readings logged at t
    /// are what they measured at t - delay (linear between log samples).
    pub delay: StreamDelays,
    /// Cable compliance the model lacks [m per N]: each cable stretches by
    /// this times its tension, unseen by its encoder (1e-4 m/N is an axial
    /// stiffness EA of 2e4 N on a 2 m cable; the simulator's is 3e5 N).
    pub stretch: f64,
    /// Drum (or counts-per-metre) scale error: the encoders read each
    /// length increment times 1 + this (a drum radius off by this fraction,
    /// every drum alike: a cable's diameter on the drum, say).
    pub drum_scale: f64,
    /// AHRS bias [rad] on its roll and pitch readings each (a gravity
    /// reference off level; yaw is an increment, its bias cancels).
    pub ahrs_bias: f64,
}

/// Per-stream latencies [s] of `Disturbances::delay`.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct StreamDelays {
    pub motor: f64,
    pub swivel: f64,
    pub ahrs: f64,
}

/// The run's samples as sensors with `d` would have logged them.
pub fn disturb(run: &SimulatedRun, d: &Disturbances, conv: EulerConvention) -> Vec<Sample> {
    let mut out = delayed(&run.samples, &d.delay);
    let Some(first) = run.samples.first() else {
        return out;
    };
    let n = first.lengths.len();
    let mut creep = vec![0.0; n];
    let mut reading = first.swivels.clone();
    let half = d.swivel_backlash / 2.0;
    for (i, s) in out.iter_mut().enumerate() {
        if i > 0 {
            let (now, before) = (&run.samples[i], &run.samples[i - 1]);
            for (c, acc) in creep.iter_mut().enumerate() {
                let mean = 0.5 * (now.tensions[c] + before.tensions[c]);
                *acc += d.creep * mean * (now.t - before.t);
            }
        }
        let tensions = &run.samples[i].tensions;
        for c in 0..n {
            let stretch = d.stretch * (tensions[c] - first.tensions[c]);
            let scale = (s.lengths[c] - first.lengths[c]) * d.drum_scale;
            s.lengths[c] -= creep[c] + stretch - scale;
            let x = s.swivels[c];
            reading[c] = reading[c].clamp(x - half, x + half);
            s.swivels[c] = reading[c];
        }
        misaligned(s, d, conv);
    }
    out
}

/// The AHRS's readings of a sample turned by its mounting and biased.
fn misaligned(s: &mut Sample, d: &Disturbances, conv: EulerConvention) {
    use crate::model::{euler_to_matrix, matrix_to_euler};
    use nalgebra::{Rotation3, Vector3};
    let mount = (Rotation3::from_axis_angle(&Vector3::x_axis(), d.ahrs_misalignment)
        * Rotation3::from_axis_angle(&Vector3::y_axis(), d.ahrs_misalignment))
    .into_inner();
    let r = euler_to_matrix(&Vector3::new(s.roll, s.pitch, s.yaw), conv) * mount;
    let e = matrix_to_euler(&r, conv);
    (s.roll, s.pitch, s.yaw) = (e.x + d.ahrs_bias, e.y + d.ahrs_bias, e.z);
}

/// The samples with each stream read `delay` late: its value at t is the
/// one it had at t - delay, linear between samples (held before the first).
fn delayed(samples: &[Sample], delay: &StreamDelays) -> Vec<Sample> {
    let at = |t: f64| -> (usize, f64) {
        // The sample pair around t: samples[j] <= t < samples[j + 1].
        let j = samples.partition_point(|s| s.t <= t).saturating_sub(1);
        let Some(next) = samples.get(j + 1) else {
            return (j, 0.0);
        };
        let u = ((t - samples[j].t) / (next.t - samples[j].t)).clamp(0.0, 1.0);
        (j, u)
    };
    let lerp = |a: f64, b: f64, u: f64| a + (b - a) * u;
    samples
        .iter()
        .map(|s| {
            let mut out = s.clone();
            let read = |lag: f64| at(s.t - lag);
            let (j, u) = read(delay.motor);
            let next = samples.get(j + 1).unwrap_or(&samples[j]);
            for (c, l) in out.lengths.iter_mut().enumerate() {
                *l = lerp(samples[j].lengths[c], next.lengths[c], u);
            }
            let (j, u) = read(delay.swivel);
            let next = samples.get(j + 1).unwrap_or(&samples[j]);
            for (c, v) in out.swivels.iter_mut().enumerate() {
                *v = lerp(samples[j].swivels[c], next.swivels[c], u);
            }
            let (j, u) = read(delay.ahrs);
            let next = samples.get(j + 1).unwrap_or(&samples[j]);
            out.roll = lerp(samples[j].roll, next.roll, u);
            out.pitch = lerp(samples[j].pitch, next.pitch, u);
            out.yaw = lerp(samples[j].yaw, next.yaw, u);
            out
        })
        .collect()
}
