//! The drive's integrated pose, fused by its increments between stamps.
//!
//! The EKF integrates its velocity states over the base's loop time, and
//! takes its twist command as a control input at once; the drive takes
//! the command a transport later (over DDS 1-10 ms), and the twists it
//! measures arrive later still. Each change of twist then leaves the
//! integrated pose off by the change times that skew: over the L of
//! docs/TASKS.md, with exact wheels and gyro, base 1's yaw estimate
//! walked 0.3-0.8 mrad per in-place turn to 2.9 mrad, 7 mm on its last
//! leg (a recorded DDS run). Encoders count displacement, not rate: the
//! pose a drive integrates (nav_msgs/Odometry's, as diff_drive_controller
//! publishes it) moves between two of its stamps by what the base moved
//! between them, however late either arrives. So at each wheel message
//! the estimate at its stamp is set to the estimate at the message
//! before, moved by the wheels' increment (its yaw weighted with the
//! gyro's integral over the same stamps, which sees a slipping turn), and
//! the difference is carried to the estimate now: the dead reckoning of
//! robot_localization's differential mode, without its differentiation
//! in time. Pure: stamps in, a pose correction out.

use std::collections::VecDeque;

use crate::model::{PlanarPose, wrap_angle};
use crate::time::{Span, Stamp};

/// How far back the estimates and gyro rates are kept [s] (a wheel
/// message older than this resets the anchor).
const MEMORY: f64 = 1.0;

/// A wheel message waits this long at most for the gyro's rates to pass
/// its stamp [s]; then its increment is the wheels' alone. A gyro silent
/// this long before a stamp is not integrated across it.
const GYRO_WAIT: f64 = 0.05;

/// A wheel increment farther than twice its twist over its time plus this
/// [m, rad] is a reset of the drive's odometry, not motion.
const JUMP: f64 = 0.01;

#[derive(Debug, Clone, PartialEq)]
pub struct WheelPoseFusion {
    /// The gyro's share of a yaw increment (0: the wheels' alone).
    gyro_weight: f64,
    /// The estimate after each loop, by its time.
    estimates: VecDeque<(Stamp, PlanarPose)>,
    /// Gyro rates by stamp.
    rates: VecDeque<(Stamp, f64)>,
    /// The last wheel message's stamp, its pose, and the estimate there.
    anchor: Option<(Stamp, PlanarPose, PlanarPose)>,
    /// Wheel messages waiting for the gyro (stamp, pose, twist).
    waiting: VecDeque<(Stamp, PlanarPose, (f64, f64))>,
}

impl WheelPoseFusion {
    /// `odom_w_variance`, `gyro_variance`: the EKF's variances of the two
    /// rates, which weight their yaw increments alike.
    pub fn new(odom_w_variance: f64, gyro_variance: f64) -> Self {
        Self {
            gyro_weight: odom_w_variance / (odom_w_variance + gyro_variance),
            estimates: VecDeque::new(),
            rates: VecDeque::new(),
            anchor: None,
            waiting: VecDeque::new(),
        }
    }

    /// The estimate after the loop at `now`.
    pub fn record(&mut self, now: Stamp, estimate: PlanarPose) {
        forget(&mut self.estimates, now);
        self.estimates.push_back((now, estimate));
    }

    pub fn gyro(&mut self, stamp: Stamp, rate: f64) {
        if rate.is_finite() && self.rates.back().is_none_or(|r| stamp > r.0) {
            forget(&mut self.rates, stamp);
            self.rates.push_back((stamp, rate));
        }
    }

    /// A wheel message: its stamp, the drive's integrated pose, its twist.
    pub fn wheel(&mut self, stamp: Stamp, pose: PlanarPose, twist: (f64, f64)) {
        self.waiting.push_back((stamp, pose, twist));
    }

    /// The correction (dx, dy, dyaw) to add to the estimate now, from the
    /// wheel messages whose stamps the gyro's rates have passed (a gyro
    /// integral cut at a stamp the rates have not reached would hold the
    /// last rate: 2.5 mrad at a 0.5 rad/s turn's end, 5 ms before it was
    /// seen), or that waited [`GYRO_WAIT`]. The estimates kept move with
    /// it.
    pub fn correction(&mut self, now: Stamp) -> Option<[f64; 3]> {
        let mut sum: Option<[f64; 3]> = None;
        let wait = Span::from_secs(GYRO_WAIT);
        while let Some(&(stamp, pose, twist)) = self.waiting.front() {
            // Waits for a live gyro only, and only for a stamp of the past
            // (one from a drive's clock ahead would hold the rest).
            let passed = self
                .rates
                .back()
                .is_none_or(|r| r.0 >= stamp || stamp - r.0 > wait);
            if !passed && now - stamp < wait && stamp <= now {
                break;
            }
            self.waiting.pop_front();
            if let Some(c) = self.take(stamp, pose, twist) {
                for (_, e) in self.estimates.iter_mut() {
                    e.x += c[0];
                    e.y += c[1];
                    e.yaw += c[2];
                }
                let s = sum.get_or_insert([0.0; 3]);
                (0..3).for_each(|i| s[i] += c[i]);
            }
        }
        sum
    }

    /// One wheel message's correction; none for the first message, an old
    /// or non-finite one, or a drive that integrates no pose (its pose
    /// stands while its twist says it moves).
    fn take(&mut self, stamp: Stamp, pose: PlanarPose, twist: (f64, f64)) -> Option<[f64; 3]> {
        let finite = [pose.x, pose.y, pose.yaw, twist.0, twist.1]
            .iter()
            .all(|v| v.is_finite());
        let here = self.estimate_at(stamp).filter(|_| finite);
        let Some(here) = here else {
            self.anchor = None;
            return None;
        };
        let Some((t0, wheel0, from)) = self.anchor.filter(|a| stamp > a.0) else {
            self.anchor = Some((stamp, pose, here));
            return None;
        };
        // The increment in the drive's frame at the message before.
        let (s, c) = wheel0.yaw.sin_cos();
        let (dx, dy) = (pose.x - wheel0.x, pose.y - wheel0.y);
        let (fwd, left) = (dx * c + dy * s, -dx * s + dy * c);
        let wheel_turn = wrap_angle(pose.yaw - wheel0.yaw);
        if fwd == 0.0 && left == 0.0 && wheel_turn == 0.0 && twist != (0.0, 0.0) {
            self.anchor = None;
            return None;
        }
        // A jump the twist cannot have made (the drive's odometry reset):
        // anchored afresh, nothing carried over.
        let dt = (stamp - t0).secs();
        let (reach, turn_reach) = (
            JUMP + 2.0 * twist.0.abs() * dt,
            JUMP + 2.0 * twist.1.abs() * dt,
        );
        if fwd.hypot(left) > reach || wheel_turn.abs() > turn_reach {
            self.anchor = Some((stamp, pose, here));
            return None;
        }
        // Standing wheels: no turn (the EKF's zero-velocity update).
        let turn = match (self.turned(t0, stamp), twist == (0.0, 0.0)) {
            (Some(g), false) => wheel_turn + self.gyro_weight * (g - wheel_turn),
            _ => wheel_turn,
        };
        // The wheels' translation, turned by what the gyro's yaw changes of
        // their mid-heading.
        let heading = from.yaw + 0.5 * (turn - wheel_turn);
        let (hs, hc) = heading.sin_cos();
        let to = PlanarPose::new(
            from.x + fwd * hc - left * hs,
            from.y + fwd * hs + left * hc,
            from.yaw + turn,
        );
        self.anchor = Some((stamp, pose, to));
        Some([to.x - here.x, to.y - here.y, wrap_angle(to.yaw - here.yaw)])
    }

    /// The estimate at `t`, between the loops' (none before the first or
    /// after the last kept: a stamp from the future is the last's).
    fn estimate_at(&self, t: Stamp) -> Option<PlanarPose> {
        let k = self.estimates.partition_point(|e| e.0 <= t);
        let last = self.estimates.back()?;
        if k == self.estimates.len() {
            return Some(last.1);
        }
        let (t1, b) = self.estimates[k];
        let (t0, a) = *self.estimates.get(k.checked_sub(1)?)?;
        let s = (t - t0).secs() / (t1 - t0).secs();
        Some(PlanarPose::new(
            a.x + (b.x - a.x) * s,
            a.y + (b.y - a.y) * s,
            a.yaw + wrap_angle(b.yaw - a.yaw) * s,
        ))
    }

    /// The gyro's integral over [a, b] (trapezoids between its stamps, its
    /// last rate held past its last stamp); none without a rate at or
    /// before `a`.
    fn turned(&self, a: Stamp, b: Stamp) -> Option<f64> {
        let first = self.rates.partition_point(|r| r.0 <= a).checked_sub(1)?;
        if self
            .rates
            .back()
            .is_some_and(|r| b - r.0 > Span::from_secs(GYRO_WAIT))
        {
            return None;
        }
        let rate_at = |t: Stamp| -> f64 {
            let k = self.rates.partition_point(|r| r.0 <= t);
            match self.rates.get(k) {
                Some(&(t1, w1)) => {
                    let (t0, w0) = self.rates[k - 1];
                    w0 + (w1 - w0) * (t - t0).secs() / (t1 - t0).secs()
                }
                None => self.rates[k - 1].1,
            }
        };
        // Trapezoids from a through the rates between to b, allocating
        // nothing (this runs in the base's loop).
        let inner = self
            .rates
            .iter()
            .skip(first + 1)
            .take_while(|r| r.0 < b)
            .copied();
        let (mut sum, mut last) = (0.0, (a, rate_at(a)));
        for p in inner.chain(std::iter::once((b, rate_at(b)))) {
            sum += 0.5 * (last.1 + p.1) * (p.0 - last.0).secs();
            last = p;
        }
        Some(sum)
    }
}

fn forget<T>(q: &mut VecDeque<(Stamp, T)>, now: Stamp) {
    while q
        .front()
        .is_some_and(|e| now - e.0 > Span::from_secs(MEMORY))
    {
        q.pop_front();
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn at(ms: i64) -> Stamp {
        Stamp::from_secs(100.0) + Span::from_secs(ms as f64 * 1e-3)
    }

    /// A base turning at 0.5 rad/s from 0 ms, its wheel and gyro samples
    /// exact; the estimate (as the EKF's with a skewed command) ahead by
    /// 10 ms of turn. At the second wheel message the estimate at its
    /// stamp is put back on the wheels' pose.
    #[test]
    fn an_estimate_ahead_of_the_wheels_is_put_back_on_their_increment() {
        let mut f = WheelPoseFusion::new(1e-3, 2.5e-5);
        let w = 0.5;
        let truth = |ms: i64| (ms.max(0) as f64 * 1e-3) * w;
        for ms in (-40..=40).step_by(2) {
            f.record(at(ms), PlanarPose::new(0.0, 0.0, truth(ms + 10)));
            f.gyro(at(ms), if ms >= 0 { w } else { 0.0 });
        }
        let wheel = |ms: i64| PlanarPose::new(5.0, 5.0, 1.0 + truth(ms));
        f.wheel(at(-20), wheel(-20), (0.0, 0.0));
        assert_eq!(f.correction(at(40)), None);
        f.wheel(at(20), wheel(20), (0.0, w));
        let c = f.correction(at(40)).unwrap();
        // At 20 ms the estimate read 15 mrad, the truth is 10 mrad; the
        // estimate at -20 ms was 0 (the turn began at 0). The gyro's
        // trapezoid across the start at 0 ms is off by half its rate over
        // half a sample's step (0.5 mrad), weighted 0.976.
        assert!((c[2] - (-5e-3)).abs() < 0.6e-3, "{c:?}");
        assert!(c[0].abs() < 1e-12 && c[1].abs() < 1e-12, "{c:?}");
    }

    /// A base driving 0.1 m/s along its heading (yaw 0.5), its estimate
    /// 2 mm ahead: the wheels' increment between two stamps, whatever the
    /// drive's own frame, puts it back.
    #[test]
    fn the_wheels_translation_is_taken_in_the_estimates_frame() {
        let mut f = WheelPoseFusion::new(1e-3, 2.5e-5);
        let (yaw, v) = (0.5_f64, 0.1);
        let along = |ms: i64| {
            PlanarPose::new(
                v * ms as f64 * 1e-3 * yaw.cos(),
                v * ms as f64 * 1e-3 * yaw.sin(),
                yaw,
            )
        };
        for ms in 0..=100 {
            let mut e = along(ms);
            if ms > 20 {
                e.x += 2e-3 * yaw.cos();
                e.y += 2e-3 * yaw.sin();
            }
            f.record(at(ms), e);
            f.gyro(at(ms), 0.0);
        }
        // The drive's frame: turned 1 rad and moved from the world's.
        let drive = |ms: i64| {
            let d = v * ms as f64 * 1e-3;
            PlanarPose::new(3.0 + d * 1.0_f64.cos(), -1.0 + d * 1.0_f64.sin(), 1.0)
        };
        f.wheel(at(10), drive(10), (v, 0.0));
        assert_eq!(f.correction(at(100)), None);
        f.wheel(at(90), drive(90), (v, 0.0));
        let c = f.correction(at(100)).unwrap();
        assert!((c[0] + 2e-3 * yaw.cos()).abs() < 1e-9, "{c:?}");
        assert!((c[1] + 2e-3 * yaw.sin()).abs() < 1e-9, "{c:?}");
        assert!(c[2].abs() < 1e-12, "{c:?}");
    }

    /// A drive whose odometry resets (its pose jumps 1 m in 20 ms at 0.1
    /// m/s) moves nothing: the next increment counts from after the jump.
    #[test]
    fn a_reset_of_the_drives_odometry_is_no_motion() {
        let mut f = WheelPoseFusion::new(1e-3, 2.5e-5);
        for ms in 0..=100 {
            f.record(at(ms), PlanarPose::new(1e-4 * ms as f64, 0.0, 0.0));
        }
        let drive = |x: f64| PlanarPose::new(x, 0.0, 0.0);
        f.wheel(at(20), drive(2e-3), (0.1, 0.0));
        f.wheel(at(40), drive(1.004), (0.1, 0.0));
        assert_eq!(f.correction(at(100)), None);
        f.wheel(at(60), drive(1.006), (0.1, 0.0));
        let c = f.correction(at(100)).unwrap();
        assert!(c.iter().all(|v| v.abs() < 1e-9), "{c:?}");
    }

    /// A drive that integrates no pose (zeros while its twist moves) gives
    /// no correction: the estimate stays the EKF's.
    #[test]
    fn a_drive_without_a_pose_corrects_nothing() {
        let mut f = WheelPoseFusion::new(1e-3, 2.5e-5);
        for ms in 0..=100 {
            f.record(at(ms), PlanarPose::new(ms as f64 * 1e-4, 0.0, 0.0));
        }
        let zero = PlanarPose::new(0.0, 0.0, 0.0);
        for ms in [10, 30, 50] {
            f.wheel(at(ms), zero, (0.1, 0.0));
            assert_eq!(f.correction(at(100)), None);
        }
    }
}
