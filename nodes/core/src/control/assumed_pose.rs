//! Where the master had a driving base when it planned each target of its
//! stream, and the lengths' gradients there: the cable loop moves its
//! set-points by the difference to where the base is.
//!
//! The master plans each command a control time ahead with every base
//! predicted along its plan; a base that is not where it was predicted
//! when the target falls due (its drive blocked, or its follower off the
//! prediction) gets lengths for a pulley it does not have. A base blocked
//! for 1 s in the carry strained its cables to 5.6 N and then let them to
//! 0.26 N within 0.25 s, before the master saw it stand (docs/TASKS.md).
//! To first order its lengths at pose p are L(p0) + dL/dp (p - p0): the
//! base knows p (its estimate) at every step, the command says p0 and
//! dL/dp. Pure: the loop's clock in, a length shift out.

use std::collections::VecDeque;

use crate::model::{PlanarPose, wrap_angle};

/// What a command says of its base (`CableCommand.base_pose`,
/// `length_gradient`).
#[derive(Debug, Clone, PartialEq)]
pub struct Assumed {
    /// [x, y, yaw] at the command's due time (world frame).
    pub pose: [f64; 3],
    /// Per cable, dL/d[x, y, yaw] there.
    pub gradient: Vec<[f64; 3]>,
}

/// The assumed poses of the targets the loop plays back, kept as its
/// targets are (by due time on the loop's clock, superseded alike).
#[derive(Debug, Clone, PartialEq, Default)]
pub struct AssumedPoses {
    from: (f64, Option<[f64; 3]>),
    pending: VecDeque<(f64, Option<[f64; 3]>)>,
    /// Between the last two commands [per s].
    rate: [f64; 3],
    gradient: Vec<[f64; 3]>,
    /// The base's estimate (pose, v, w), as last given.
    base: Option<(PlanarPose, f64, f64)>,
}

impl AssumedPoses {
    /// No targets (the loop holds where it is).
    pub fn clear(&mut self, clock: f64) {
        self.pending.clear();
        self.from = (clock, None);
        self.rate = [0.0; 3];
    }

    /// A fresh stream starts from where the set-points are, which hold the
    /// shift so far: they were planned, in effect, where the base is now
    /// (else the shift would drop out over the first segment and come back
    /// at its end).
    fn restart(&mut self, clock: f64) {
        self.pending.clear();
        let here = self.base.map(|(p, _, _)| [p.x, p.y, p.yaw]);
        self.from = (clock, here);
    }

    /// The base's estimate now: pose and twist (v [m/s], w [rad/s]).
    pub fn set_base(&mut self, pose: PlanarPose, v: f64, w: f64) {
        let finite = [pose.x, pose.y, pose.yaw, v, w]
            .iter()
            .all(|x| x.is_finite());
        self.base = finite.then_some((pose, v, w));
    }

    /// A command's target joins at `due`, as the loop's does: superseding
    /// any due later, or starting afresh (`restart`: a first command, or
    /// one after a silence). `gap`: the time since the command before
    /// [s], for the rate (None: no rate).
    pub fn command(
        &mut self,
        due: f64,
        assumed: Option<&Assumed>,
        restart: bool,
        gap: Option<f64>,
        clock: f64,
    ) {
        let pose = assumed.map(|a| a.pose);
        let last = self.pending.back().map_or(self.from.1, |e| e.1);
        self.rate = match (gap, last, pose) {
            (Some(gap), Some(a), Some(b)) => [
                (b[0] - a[0]) / gap,
                (b[1] - a[1]) / gap,
                wrap_angle(b[2] - a[2]) / gap,
            ],
            _ => [0.0; 3],
        };
        while self.pending.back().is_some_and(|(t, _)| *t >= due) {
            self.pending.pop_back();
        }
        if restart {
            // The loop keeps its lengths' rate when a stream whose targets
            // have all passed goes on; the poses keep theirs alike.
            self.restart(clock);
        }
        self.pending.push_back((due, pose));
        match assumed {
            Some(a) => self.gradient.clone_from(&a.gradient),
            None => self.gradient.clear(),
        }
    }

    /// The targets due by `look` are passed.
    pub fn pass(&mut self, look: f64) {
        while self.pending.front().is_some_and(|(t, _)| *t <= look) {
            self.from = self.pending.pop_front().expect("a pending pose");
        }
    }

    /// How far each length moves at `look` (`ahead` [s] from the base's
    /// estimate; `past_due`: how far past the last target, as the loop's
    /// lengths extrapolate): zero without an assumed pose or an estimate.
    pub fn shift(&self, cable: usize, look: f64, ahead: f64, past_due: f64) -> f64 {
        let (Some(p0), Some((pose, v, w)), Some(g)) = (
            self.assumed_at(look, past_due),
            self.base,
            self.gradient.get(cable),
        ) else {
            return 0.0;
        };
        let p = pose.advanced(v, w, ahead);
        g[0] * (p.x - p0[0]) + g[1] * (p.y - p0[1]) + g[2] * wrap_angle(p.yaw - p0[2])
    }

    fn assumed_at(&self, look: f64, past_due: f64) -> Option<[f64; 3]> {
        let (t0, p0) = (self.from.0, self.from.1?);
        match self.pending.front() {
            Some(&(t1, Some(p1))) if t1 > t0 => {
                let s = ((look - t0) / (t1 - t0)).clamp(0.0, 1.0);
                Some([
                    p0[0] + (p1[0] - p0[0]) * s,
                    p0[1] + (p1[1] - p0[1]) * s,
                    p0[2] + wrap_angle(p1[2] - p0[2]) * s,
                ])
            }
            Some(&(_, p1)) => p1,
            None => Some([
                p0[0] + self.rate[0] * past_due,
                p0[1] + self.rate[1] * past_due,
                p0[2] + self.rate[2] * past_due,
            ]),
        }
    }
}
