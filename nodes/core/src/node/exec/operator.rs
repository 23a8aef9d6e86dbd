//! The operator of an in-process run: `/emergency_stop` at the scenario's
//! times, as `taut estop [--release]` would publish it.

use taut_msgs::Bool;

use super::{Inbox, Node, Outbox, StepError};
use crate::node::ports::{Ports, Qos, types};

pub struct EstopSchedule {
    /// (time [s], engaged), by time.
    events: Vec<(f64, bool)>,
    next: usize,
    period: f64,
    table: Ports,
}

impl EstopSchedule {
    /// `events` at their times, looked at every `period` [s].
    pub fn new(mut events: Vec<(f64, bool)>, period: f64) -> Self {
        events.sort_by(|a, b| a.0.total_cmp(&b.0));
        Self {
            events,
            next: 0,
            period,
            table: Ports::default().output("/emergency_stop", types::BOOL, Qos::Latched),
        }
    }
}

impl Node for EstopSchedule {
    fn name(&self) -> &str {
        "estop"
    }

    fn namespace(&self) -> &str {
        "/"
    }

    fn ports(&self) -> &Ports {
        &self.table
    }

    fn period(&self) -> f64 {
        self.period
    }

    fn step(&mut self, now: f64, _: &mut Inbox, out: &mut Outbox) -> Result<(), StepError> {
        while let Some(&(_, engaged)) = self.events.get(self.next).filter(|(at, _)| *at <= now) {
            self.next += 1;
            out.publish(0, Bool { data: engaged });
        }
        Ok(())
    }
}
