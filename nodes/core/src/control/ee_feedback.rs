//! The EE's pose feedback from the cables' lengths: the master plans at the
//! reference plus an offset that integrates where the cables' lengths put
//! the EE against the reference.
//!
//! Why: under the bases' tension loops the EE goes where the TDA's tensions
//! balance it on the TRUE geometry, and the TDA is computed on the nominal
//! one: bases misplaced by ~5 mm (the HTLCA paper's case) let the EE creep
//! 3-6 mm off a task (docs/TASKS.md). The winches see it: their lengths
//! count from the nominal lengths at the home pose (`WinchZero::Nominal`,
//! homed against the model), so the lengths' least-squares pose change is
//! the EE's, up to the model's error in the lengths' change along the way
//! (the length Jacobian's, a percent of the distance from home).
//!
//! Each cable's geometric length (the base's `cable_state`, stretched by
//! its tension) is compared with the length planned for the time it is
//! stamped with (interpolated between the plans' due times), and the
//! differences e give the EE's pose against its reference by least squares
//! on the length Jacobian J (dl/dzeta, [HTLCA Eq. 1] differentiated):
//! d = (J^T J)^-1 J^T e (normal equations, 6 x 6 on the stack), in zeta's
//! coordinates (position, XYZ Euler angles). The offset moves by
//! -d dt / tau; at rest it stands where the TDA's tensions balance the EE
//! at its reference.

use std::collections::VecDeque;

use nalgebra::{Matrix6, MatrixXx6, Vector6};

use crate::time::{Span, Stamp};

/// A length older than this is not used (a silent base: no feedback).
const FRESH: Span = Span::from_millis(250);
/// Plans are kept this long after their due time.
const KEPT: Span = Span::from_millis(1000);
/// The offset stays within these per axis [m], [rad] (a cable heard wrong
/// must not carry the EE away: the loop corrects millimetres and degrees).
const MAX_SHIFT: f64 = 0.02;
const MAX_TURN: f64 = 0.1;

#[derive(Debug, Clone)]
struct Planned {
    due: Stamp,
    lengths: Vec<f64>,
    /// The offset the lengths were planned with.
    offset: [f64; 6],
}

/// What an update may do.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Step {
    /// The zero may be taken at this update if it has not been: the EE
    /// stands where the fleet powered on (before and while the start pose
    /// is held; a zero taken later would take the EE's error then for the
    /// geometry's).
    pub may_zero: bool,
    /// The offset moves (else the error is estimated, the offset stands:
    /// before pretensioning, a stop, a fault).
    pub integrate: bool,
}

/// Why the last update estimated nothing (the offset stood).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Holding {
    /// Stopped for good, or a time constant of 0.
    Stopped,
    /// No plan yet to compare the lengths with (no length Jacobian).
    NoPlan,
    /// No zero: the cables were not all heard and planned for while the
    /// start pose was held, and cannot be any more.
    NoZero,
    /// This cable was not heard yet.
    NotHeard { cable: usize },
    /// This cable's last length is stamped `age` s before now (a silent
    /// base, or its clock behind the master's).
    Stale { cable: usize, age: f64 },
    /// This cable's last length is stamped `ahead` s from now (negative:
    /// before) outside the plans kept: its clock is off the master's.
    Unplanned { cable: usize, ahead: f64 },
    /// The lengths do not fix the pose (the Jacobian lost rank).
    Singular,
}

#[derive(Debug, Clone)]
pub struct EeFeedback {
    /// Time constant of the loop [s].
    tau: f64,
    planned: VecDeque<Planned>,
    /// Per cable: the geometric length last heard and its stamp.
    heard: Vec<Option<(Stamp, f64)>>,
    offset: [f64; 6],
    last: Option<Stamp>,
    /// The length differences first heard, where the EE stood at its
    /// reference (the fleet powers on holding it at home): what the
    /// lengths differ by there is the geometry's, not the EE's.
    zero: Option<Vec<f64>>,
    /// This update's differences, per cable (scratch).
    e: Vec<f64>,
    error: Option<[f64; 6]>,
    holding: Option<Holding>,
    /// Why the last update that could have taken the zero did not.
    missed: Option<Holding>,
}

impl EeFeedback {
    pub fn new(cables: usize, tau: f64) -> Self {
        Self {
            tau,
            planned: VecDeque::new(),
            heard: vec![None; cables],
            offset: [0.0; 6],
            last: None,
            zero: None,
            e: vec![0.0; cables],
            error: None,
            holding: None,
            missed: None,
        }
    }

    /// The loop stops for good, its offset standing (the bases drove: the
    /// lengths' zero no longer holds).
    pub fn stop(&mut self) {
        self.tau = 0.0;
    }

    /// What the reference is moved by for the plan [m, rad] (zeta's order).
    pub fn offset(&self) -> [f64; 6] {
        self.offset
    }

    pub fn hear(&mut self, cable: usize, stamp: Stamp, length: f64) {
        if let Some(h) = self.heard.get_mut(cable)
            && length.is_finite()
        {
            *h = Some((stamp, length));
        }
    }

    /// The plan sent for `due`, made at the reference plus `offset`.
    pub fn planned(&mut self, due: Stamp, lengths: &[f64], offset: [f64; 6]) {
        if self.planned.back().is_some_and(|p| p.due >= due) {
            self.planned.clear();
        }
        // The oldest plan's buffer serves again once it is past keeping
        // (100 plans a second: no allocation once the second is full).
        let expired = self.planned.front().is_some_and(|p| due - p.due > KEPT);
        let mut entry = match expired {
            true => self.planned.pop_front().unwrap(),
            false => Planned {
                due,
                lengths: Vec::with_capacity(lengths.len()),
                offset,
            },
        };
        entry.due = due;
        entry.offset = offset;
        entry.lengths.clear();
        entry.lengths.extend_from_slice(lengths);
        self.planned.push_back(entry);
        while self.planned.front().is_some_and(|p| due - p.due > KEPT) {
            self.planned.pop_front();
        }
    }

    /// One step at `now` with `jacobian` (dl/dzeta at the last plan): the
    /// EE's pose against the reference where every cable was heard lately
    /// and planned for, and, if `step` integrates, the offset moved by it.
    /// None (the offset stands): a cable not heard, stale, or out of the
    /// plans' times, no zero taken while it may be, or the loop stopped.
    pub fn update(
        &mut self,
        now: Stamp,
        jacobian: &MatrixXx6<f64>,
        step: Step,
    ) -> Option<[f64; 6]> {
        let dt = self.last.map_or(0.0, |l| (now - l).secs().clamp(0.0, 0.1));
        self.last = Some(now);
        self.error = None;
        let holding = match self.holds(jacobian.nrows(), step) {
            None => self.differences(now, jacobian).err(),
            why => why,
        };
        self.holding = holding;
        if holding.is_some() {
            if self.zero.is_none() && step.may_zero {
                self.missed = holding;
            }
            return None;
        }
        let zero = self.zero.get_or_insert_with(|| self.e.clone());
        let (mut jtj, mut jte) = (Matrix6::zeros(), Vector6::zeros());
        for (c, (e, z)) in self.e.iter().zip(zero.iter()).enumerate() {
            let row = jacobian.row(c).transpose();
            jtj += row * row.transpose();
            jte += row * (e - z);
        }
        let Some(cholesky) = jtj.cholesky() else {
            self.holding = Some(Holding::Singular);
            return None;
        };
        let d = cholesky.solve(&jte);
        let d: [f64; 6] = std::array::from_fn(|k| d[k]);
        self.error = Some(d);
        if !step.integrate {
            return Some(d);
        }
        let gain = dt / self.tau;
        // The orientation too: the misplaced bases tilt the EE where the
        // TDA's torques balance it (0.04-0.05 rad in roll and pitch at the
        // tasks' ends, 0.002 rad with it corrected).
        for (k, (o, d)) in self.offset.iter_mut().zip(&d).enumerate() {
            let limit = if k < 3 { MAX_SHIFT } else { MAX_TURN };
            *o = (*o - gain * d).clamp(-limit, limit);
        }
        Some(d)
    }

    /// The EE's pose against its reference by the last update's lengths
    /// (None: that update had none).
    pub fn error(&self) -> Option<[f64; 6]> {
        self.error
    }

    /// Why the last update had no estimate (None: it had one, or none ran).
    pub fn holding(&self) -> Option<Holding> {
        self.holding
    }

    /// Why an update cannot estimate whatever the lengths: stopped, no
    /// plan yet, or the zero missed for good (why: `missed`).
    fn holds(&self, rows: usize, step: Step) -> Option<Holding> {
        if self.tau <= 0.0 {
            return Some(Holding::Stopped);
        }
        if rows != self.heard.len() {
            return Some(Holding::NoPlan);
        }
        (self.zero.is_none() && !step.may_zero).then_some(Holding::NoZero)
    }

    /// Each cable's length against the length planned for its stamp at the
    /// reference itself (the plan's, less the offset's share: linear,
    /// millimetres), into `e`; or the first cable not heard, stale, or
    /// outside the plans kept.
    fn differences(&mut self, now: Stamp, jacobian: &MatrixXx6<f64>) -> Result<(), Holding> {
        for (cable, h) in self.heard.iter().enumerate() {
            let Some((stamp, length)) = *h else {
                return Err(Holding::NotHeard { cable });
            };
            let age = (now - stamp).secs();
            if age > FRESH.secs() {
                return Err(Holding::Stale { cable, age });
            }
            let Some((planned, offset)) = planned_at(&self.planned, cable, stamp) else {
                return Err(Holding::Unplanned { cable, ahead: -age });
            };
            let shift = jacobian.row(cable).transpose().dot(&Vector6::from(offset));
            self.e[cable] = length - (planned - shift);
        }
        Ok(())
    }

    /// Why the zero was not taken while it could be (with `NoZero`).
    pub fn missed_zero(&self) -> Option<Holding> {
        self.missed
    }
}

/// Cable `c`'s planned length and the plan's offset at `at`, interpolated
/// between the plans due before and after it.
fn planned_at(planned: &VecDeque<Planned>, c: usize, at: Stamp) -> Option<(f64, [f64; 6])> {
    let after = planned.iter().position(|p| p.due >= at)?;
    let b = &planned[after];
    if after == 0 {
        return (b.due == at).then(|| (b.lengths[c], b.offset));
    }
    let a = &planned[after - 1];
    let u = (at - a.due).secs() / (b.due - a.due).secs().max(1e-9);
    let lerp = |x: f64, y: f64| x + (y - x) * u;
    Some((
        lerp(a.lengths[c], b.lengths[c]),
        std::array::from_fn(|k| lerp(a.offset[k], b.offset[k])),
    ))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn at(s: f64) -> Stamp {
        Stamp::from_secs(s)
    }

    /// Three cables along x, y, z and three more diagonal: a full-rank
    /// Jacobian for the position; the orientation columns zero (the test
    /// moves the position only).
    fn jacobian() -> MatrixXx6<f64> {
        let rows = [
            [1.0, 0.0, 0.0],
            [0.0, 1.0, 0.0],
            [0.0, 0.0, 1.0],
            [0.6, 0.8, 0.0],
            [0.0, 0.6, 0.8],
            [0.8, 0.0, 0.6],
        ];
        let mut j = MatrixXx6::zeros(6);
        for (r, row) in rows.iter().enumerate() {
            for k in 0..3 {
                j[(r, k)] = row[k];
            }
            // Orientation: distinct columns so that J has full rank.
            j[(r, 3 + r % 3)] = 0.1 * (r + 1) as f64;
        }
        j
    }

    /// Lengths that differ from the plan's by the geometry's error (a
    /// misplaced base's cables, 8 and 11 mm) from the start, and an EE
    /// that creeps 3 mm off in x from where its lengths are planned (its
    /// tensions balance it there) and tilts 0.01 rad in roll: the offset
    /// goes to -3 mm and -0.01 rad with the loop's time constant, and the
    /// geometry's difference is not taken for the EE's.
    #[test]
    fn the_offset_takes_the_ee_back_to_its_reference_at_the_loops_rate() {
        let j = jacobian();
        let home = [1.0, 1.1, 1.2, 1.3, 1.4, 1.5];
        let geometry = [0.0, 0.0, 0.0, 0.0, 0.008, 0.011];
        let creep = [0.003, 0.0, 0.0, 0.01, 0.0, 0.0];
        let mut fb = EeFeedback::new(6, 1.0);
        let dt = 0.01;
        let mut first = None;
        for k in 0..=301 {
            let now = at(k as f64 * dt);
            // Planned at the reference plus the offset; the EE stands at
            // the planned pose, plus the creep once it is tensioned.
            let off = fb.offset();
            let planned: Vec<f64> = (0..6)
                .map(|c| home[c] + (0..6).map(|q| j[(c, q)] * off[q]).sum::<f64>())
                .collect();
            fb.planned(now, &planned, off);
            let creep = if k == 0 { [0.0; 6] } else { creep };
            for c in 0..6 {
                let l =
                    planned[c] + geometry[c] + (0..6).map(|q| j[(c, q)] * creep[q]).sum::<f64>();
                fb.hear(c, now, l);
            }
            let step = Step {
                may_zero: k == 0,
                integrate: k > 0,
            };
            let d = fb.update(now, &j, step).unwrap();
            assert_eq!(fb.error(), Some(d));
            if k == 0 {
                assert!(d.iter().all(|v| v.abs() < 1e-12), "{d:?}");
            } else {
                first.get_or_insert(d);
            }
        }
        let first = first.unwrap();
        assert!(
            (0..6).all(|k| (first[k] - creep[k]).abs() < 1e-9),
            "{first:?}"
        );
        // 3 s = 3 tau: e^-3 of the creep left (1 % of it for the
        // discrete steps).
        let o = fb.offset();
        for k in 0..6 {
            let left = o[k] + creep[k];
            let expected = creep[k] * (-3.0f64).exp();
            assert!(
                (left - expected).abs() <= 0.01 * creep[k].abs() + 1e-12,
                "{o:?}"
            );
        }
    }

    #[test]
    fn a_stale_or_unplanned_length_or_no_zero_stands_the_offset() {
        let j = jacobian();
        let mut fb = EeFeedback::new(6, 1.0);
        fb.planned(at(1.0), &[1.0; 6], [0.0; 6]);
        fb.planned(at(1.1), &[1.0; 6], [0.0; 6]);
        for c in 0..6 {
            fb.hear(c, at(1.05), 1.001);
        }
        let on = Step {
            may_zero: false,
            integrate: true,
        };
        // No zero taken while the EE stood at home: nothing to say.
        assert!(fb.update(at(1.06), &j, on).is_none());
        assert_eq!(fb.holding(), Some(Holding::NoZero));
        let zeroing = Step {
            may_zero: true,
            integrate: false,
        };
        assert!(fb.update(at(1.06), &j, zeroing).is_some());
        assert!(fb.update(at(1.06), &j, on).is_some());
        assert_eq!(fb.holding(), None);
        // Stamped after the last plan's due time (its host's clock 0.13 s
        // ahead of the master's): nothing to compare with.
        fb.hear(2, at(1.2), 1.0);
        assert!(fb.update(at(1.07), &j, on).is_none());
        let Some(Holding::Unplanned { cable: 2, ahead }) = fb.holding() else {
            panic!("{:?}", fb.holding());
        };
        assert!((ahead - 0.13).abs() < 1e-9, "{ahead}");
        // Heard in time but long ago.
        fb.hear(2, at(1.05), 1.0);
        let before = fb.offset();
        assert!(fb.update(at(1.5), &j, on).is_none());
        let Some(Holding::Stale { cable: 0, age }) = fb.holding() else {
            panic!("{:?}", fb.holding());
        };
        assert!((age - 0.45).abs() < 1e-9, "{age}");
        assert_eq!(fb.offset(), before);
        fb.stop();
        assert!(fb.update(at(1.5), &j, on).is_none());
        assert_eq!(fb.holding(), Some(Holding::Stopped));
    }

    #[test]
    fn a_cable_not_heard_is_named() {
        let mut fb = EeFeedback::new(6, 1.0);
        fb.planned(at(1.0), &[1.0; 6], [0.0; 6]);
        for c in [0, 1, 2, 4, 5] {
            fb.hear(c, at(1.0), 1.0);
        }
        let zeroing = Step {
            may_zero: true,
            integrate: true,
        };
        assert!(fb.update(at(1.0), &jacobian(), zeroing).is_none());
        assert_eq!(fb.holding(), Some(Holding::NotHeard { cable: 3 }));
        // The start pose's time over, the zero never taken: off for good,
        // and why it was not taken is kept.
        let on = Step {
            may_zero: false,
            integrate: true,
        };
        fb.hear(3, at(1.0), 1.0);
        assert!(fb.update(at(1.0), &jacobian(), on).is_none());
        assert_eq!(fb.holding(), Some(Holding::NoZero));
        assert_eq!(fb.missed_zero(), Some(Holding::NotHeard { cable: 3 }));
        // No plan yet: no Jacobian.
        assert!(fb.update(at(1.0), &MatrixXx6::zeros(0), on).is_none());
        assert_eq!(fb.holding(), Some(Holding::NoPlan));
    }

    #[test]
    fn the_offset_is_bounded() {
        let j = jacobian();
        let mut fb = EeFeedback::new(6, 0.01);
        for k in 0..100 {
            let now = at(k as f64 * 0.01);
            fb.planned(now, &[1.0; 6], fb.offset());
            for c in 0..6 {
                fb.hear(c, now, if k == 0 { 1.0 } else { 1.5 });
            }
            let step = Step {
                may_zero: k == 0,
                integrate: true,
            };
            fb.update(now, &j, step);
        }
        let o = fb.offset();
        assert!(
            o[..3].iter().all(|v| (v.abs() - MAX_SHIFT).abs() < 1e-12),
            "{o:?}"
        );
        assert!(
            o[3..].iter().all(|v| (v.abs() - MAX_TURN).abs() < 1e-12),
            "{o:?}"
        );
    }
}
