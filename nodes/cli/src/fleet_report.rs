//! The HTLCA report of a DDS fleet run, from its bag: the TDA targets the
//! master sent (`/base_<i>/cable_command`), the load cells the bases
//! reported (`/base_<i>/cable_state` effort) and the simulator's true
//! tensions (`/sim/tensions`, for the time below T_min).

use std::collections::HashMap;
use std::path::Path;

use taut_core::model::Robot;
use taut_core::scenario::{Trace, kde_peak};
use taut_msgs::{CableCommand, JointState};

use crate::Failure;

/// What a recorded fleet run gives for the report.
pub struct RecordedRun {
    pub trace: Trace,
    /// Every T_TDA - T_load_cell sample after the warm-up [N].
    pub errors: Vec<f64>,
    pub max_tension: f64,
    pub mean_abs_error: f64,
    pub kde_peak: f64,
    /// Longest time any cable's true tension stayed below its T_min [s].
    pub longest_slack: f64,
}

fn stamp(h: &taut_msgs::Header) -> f64 {
    h.stamp.seconds()
}

/// Reads the run recorded in `bag`; the charts keep every `every`-th state
/// message of each base (500 Hz / 10 = 50 Hz); the metrics start `warmup`
/// seconds after the master's first command (the settling of the hanging
/// EE, as the in-process scenarios' warm-up).
pub fn from_bag(
    bag: &Path,
    robot: &Robot,
    every: usize,
    warmup: f64,
) -> Result<RecordedRun, Failure> {
    let bad = |e: String| Failure::Compute(format!("{}: {e}", bag.display()));
    let messages = taut_bag::Bag::open(bag)
        .and_then(|b| b.messages())
        .map_err(|e| bad(e.to_string()))?;
    let index: HashMap<String, usize> = robot
        .cables
        .iter()
        .enumerate()
        .map(|(k, c)| (format!("cable_{}", c.id), k))
        .collect();
    let n = robot.cables.len();
    let mut target: Vec<Option<f64>> = vec![None; n];
    let mut trace = Trace {
        time: Vec::new(),
        target: vec![Vec::new(); n],
        measured: vec![Vec::new(); n],
    };
    let (mut errors, mut max_tension) = (Vec::new(), 0.0f64);
    let mut state_count: HashMap<String, usize> = HashMap::new();
    let mut t0: Option<f64> = None;
    let mut below_since: Vec<Option<f64>> = vec![None; n];
    let mut longest_slack = 0.0f64;
    // The charts' rows: the latest load cell per cable at each charted tick.
    let mut latest: Vec<f64> = vec![f64::NAN; n];
    for m in &messages {
        let topic = m.channel.topic.as_str();
        if topic.ends_with("/cable_command") {
            let c: CableCommand = taut_bag::cdr::decode(&m.data).map_err(bad)?;
            t0.get_or_insert(stamp(&c.header));
            for (name, t) in c.names.iter().zip(&c.target_tensions) {
                if let Some(&k) = index.get(name) {
                    target[k] = Some(*t);
                }
            }
        } else if topic.ends_with("/cable_state") {
            let s: JointState = taut_bag::cdr::decode(&m.data).map_err(bad)?;
            let measuring = t0.is_some_and(|t0| stamp(&s.header) >= t0 + warmup);
            for (name, t) in s.name.iter().zip(&s.effort) {
                let Some(&k) = index.get(name) else { continue };
                latest[k] = *t;
                if let (true, Some(tt)) = (measuring, target[k]) {
                    max_tension = max_tension.max(*t);
                    errors.push(tt - t);
                }
            }
            let count = state_count.entry(topic.to_string()).or_insert(0);
            *count += 1;
            // One chart row per `every` states of the first base.
            if let Some(t0) = t0
                && target.iter().all(Option::is_some)
                && latest.iter().all(|v| v.is_finite())
                && topic == format!("/base_{}/cable_state", robot.bases[0].id)
                && (*count).is_multiple_of(every.max(1))
            {
                trace.time.push(stamp(&s.header) - t0);
                for k in 0..n {
                    trace.target[k].push(target[k].unwrap_or_default());
                    trace.measured[k].push(latest[k]);
                }
            }
        } else if topic == "/sim/tensions" {
            let s: JointState = taut_bag::cdr::decode(&m.data).map_err(bad)?;
            let t = stamp(&s.header);
            if !t0.is_some_and(|t0| t >= t0 + warmup) {
                continue;
            }
            for (name, tau) in s.name.iter().zip(&s.effort) {
                let Some(&k) = index.get(name) else { continue };
                if *tau < robot.cables[k].tension_min {
                    let since = *below_since[k].get_or_insert(t);
                    longest_slack = longest_slack.max(t - since);
                } else {
                    below_since[k] = None;
                }
            }
        }
    }
    if errors.is_empty() {
        return Err(bad(
            "no /base_<i>/cable_command with /base_<i>/cable_state: not a fleet run".into(),
        ));
    }
    let mean_abs_error = errors.iter().map(|e| e.abs()).sum::<f64>() / errors.len() as f64;
    Ok(RecordedRun {
        trace,
        max_tension,
        mean_abs_error,
        kde_peak: kde_peak(&errors).0,
        errors,
        longest_slack,
    })
}
