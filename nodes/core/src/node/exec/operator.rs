//! The operator of an in-process run: `/emergency_stop` at the scenario's
//! times, as `taut estop [--release]` would publish it.

use taut_msgs::Bool;

use super::{Inbox, Node, Outbox, StepError};
use crate::node::ports::{Ports, Qos, types};
use crate::time::{Span, Stamp};

pub struct EstopSchedule {
    /// (time, engaged), by time.
    events: Vec<(Stamp, bool)>,
    next: usize,
    period: Span,
    table: Ports,
}

impl EstopSchedule {
    /// `events` at their times, looked at every `period`.
    pub fn new(mut events: Vec<(Stamp, bool)>, period: Span) -> Self {
        events.sort_by_key(|e| e.0);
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

    fn period(&self) -> Span {
        self.period
    }

    fn step(&mut self, now: Stamp, _: &mut Inbox, out: &mut Outbox) -> Result<(), StepError> {
        while let Some(&(_, engaged)) = self.events.get(self.next).filter(|(at, _)| *at <= now) {
            self.next += 1;
            out.publish(0, Bool { data: engaged });
        }
        Ok(())
    }
}
