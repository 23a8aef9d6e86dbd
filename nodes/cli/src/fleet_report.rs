//! The HTLCA report of a DDS fleet run, from its bag: the recorded topics
//! through the [`Monitor`](crate::monitor::Monitor), as `taut fleet run`
//! computes its summary's metrics live.

use std::path::Path;

use taut_core::metrics::{Metrics, Trace};
use taut_core::model::Robot;

use crate::Failure;
use crate::monitor::Monitor;

/// What a recorded fleet run gives for the report.
pub struct RecordedRun {
    pub metrics: Metrics,
    pub trace: Trace,
    /// Every T_TDA - T_load_cell sample after the hold [N].
    pub errors: Vec<f64>,
}

/// Reads the run recorded in `bag`; the charts keep every `every`-th state
/// message of the first base (500 Hz / 10 = 50 Hz); the metrics start
/// `hold_time` after the master's first command.
pub fn from_bag(
    bag: &Path,
    robot: &Robot,
    every: usize,
    hold_time: f64,
) -> Result<RecordedRun, Failure> {
    let bad = |e: String| Failure::Compute(format!("{}: {e}", bag.display()));
    let messages = taut_bag::Bag::open(bag)
        .and_then(|b| b.stream())
        .map_err(|e| bad(e.to_string()))?;
    let bases: Vec<u32> = robot.bases.iter().map(|b| b.id).collect();
    let mut monitor = Monitor::new(robot, hold_time, every);
    for m in messages {
        let m = m.map_err(|e| bad(e.to_string()))?;
        monitor
            .feed(&m.channel.topic, &m.data, &bases)
            .map_err(bad)?;
    }
    let (metrics, trace, errors) = monitor.finish();
    if errors.is_empty() {
        return Err(bad(
            "no /base_<i>/cable_command with /base_<i>/cable_state: not a fleet run".into(),
        ));
    }
    Ok(RecordedRun {
        metrics,
        trace,
        errors,
    })
}
