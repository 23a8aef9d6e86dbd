//! Paths of the mobile bases: timed waypoints, where a path puts a base at
//! a time (the master's prediction of a driving base), and the velocity
//! command that drives a base along it from its own estimate.

use crate::model::{PlanarPose, wrap_angle};
use crate::time::Span;

/// A waypoint: reach (x, y, yaw) by time t [s]. In a fleet t counts from
/// the master's `drive_from` (once the cables are pretensioned); the
/// simulator alone (`sim::run`) counts from its start.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Waypoint {
    pub t: f64,
    pub x: f64,
    pub y: f64,
    pub yaw: f64,
}

/// Waypoints from a flat list `[t, x, y, yaw, t, x, y, yaw, ...]` (the form
/// a ROS 2 parameter can carry); None unless its length is a multiple of 4
/// and its times increase.
pub fn waypoints_from_flat(v: &[f64]) -> Option<Vec<Waypoint>> {
    if !v.len().is_multiple_of(4) {
        return None;
    }
    let path: Vec<Waypoint> = v
        .chunks(4)
        .map(|c| Waypoint {
            t: c[0],
            x: c[1],
            y: c[2],
            yaw: c[3],
        })
        .collect();
    path.windows(2).all(|w| w[1].t > w[0].t).then_some(path)
}

/// The flat form of `path` (inverse of [`waypoints_from_flat`]).
pub fn flat(path: &[Waypoint]) -> Vec<f64> {
    path.iter().flat_map(|w| [w.t, w.x, w.y, w.yaw]).collect()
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

/// A driving base's follower: its drive's limits and the rate of its twist
/// commands (`drive.*`). The base drives by it; the master predicts the
/// base by running the same follower.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Drive {
    /// [m/s]
    pub max_speed: f64,
    /// [rad/s]
    pub max_turn_rate: f64,
    /// The speed's rate of change [m/s^2]: a base reversing at a waypoint
    /// ramps through zero instead of flipping within a tick, slowly enough
    /// for the winches' commands, which lag the master's plan by their
    /// smoothing, to follow.
    pub max_accel: f64,
    /// [Hz]
    pub rate: f64,
}

impl Drive {
    /// Its tick's period (1 / rate, to the ns).
    pub fn period(&self) -> Span {
        Span::period(self.rate)
    }

    /// The drive's tick at or before `since` (from `drive_from`), k
    /// periods. The base commands a new twist on each tick, and the
    /// master's prediction steps on the same ticks: a twist that flips (a
    /// base reversing at a waypoint) then flips at the same time in both,
    /// where a phase apart they would differ by up to a period's travel at
    /// twice the speed (1.3 mm at 33 mm/s and 50 Hz: 3 N on a 1.5 m cable
    /// of EA 4000 N). In integer ns a tick is exact: no margin for the
    /// rounding of f64 Unix seconds.
    pub fn tick(&self, since: Span) -> Span {
        let period = self.period();
        period * since.ticks(period)
    }

    /// The twist along `path` at `t` [s along the path] from `est`, the
    /// path's time running at `rate` (1 driving, toward 0 as the master's
    /// clock slows to hold), its speed within a tick's `max_accel` of the
    /// last one's (`last_speed`).
    pub fn follow(
        &self,
        path: &[Waypoint],
        t: f64,
        rate: f64,
        est: &PlanarPose,
        last_speed: f64,
    ) -> (f64, f64) {
        let limits = (self.max_speed, self.max_turn_rate);
        let (v, w) = follow(path, t, rate, est, limits);
        let dv = self.max_accel / self.rate;
        (v.clamp(last_speed - dv, last_speed + dv), w)
    }
}

/// Feedback gains of the tracking law in [`follow`] (Kanayama et al. 1990,
/// "A stable tracking control method for an autonomous mobile robot",
/// ICRA, eq. 4): along-track [1/s]; lateral [1/m^2] and heading [1/m], per
/// metre driven, critically damped (K_THETA = 2 sqrt(K_Y): a lateral error
/// decays over ~5 cm of travel); heading when the reference stands [1/s].
const K_X: f64 = 3.0;
const K_Y: f64 = 400.0;
const K_THETA: f64 = 40.0;
const K_TURN: f64 = 2.0;

/// Velocity command that drives a base along `path` at `t` from its own
/// estimate. Before the first waypoint it drives straight to it, arriving
/// by its time; from there it tracks the pose [`planned_pose`] gives at
/// `t`, with the path's own speed (times `rate`, the path time's pace)
/// fed forward, so that it is where the plan has it along a leg and turns
/// when the plan turns (where steering toward the next waypoint ran
/// ahead, overshot a stop and only turned once back on the point: 30 mm
/// and 4 s late on a zigzag). `limits`: (max speed, max turn rate).
pub fn follow(
    path: &[Waypoint],
    t: f64,
    rate: f64,
    est: &PlanarPose,
    limits: (f64, f64),
) -> (f64, f64) {
    let (max_speed, max_turn) = limits;
    let Some(first) = path.first() else {
        return (0.0, 0.0);
    };
    if t < first.t {
        return approach(first, t, est, max_speed, max_turn);
    }
    let (r, vx, vy, w_r) = reference(path, t);
    // Moving, the reference heading is the way it travels (or the reverse,
    // whichever is nearer the waypoints' yaw): a unicycle cannot drive
    // sideways, whatever a waypoint's yaw says.
    let speed = vx.hypot(vy);
    let mut yaw_r = r.yaw;
    if speed > 1e-6 {
        let travel = vy.atan2(vx);
        yaw_r = if wrap_angle(travel - r.yaw).abs() <= std::f64::consts::FRAC_PI_2 {
            travel
        } else {
            travel + std::f64::consts::PI
        };
    }
    let rate = rate.clamp(0.0, 1.0);
    let (v_r, w_r) = (rate * (vx * yaw_r.cos() + vy * yaw_r.sin()), rate * w_r);
    let (c, s) = (est.yaw.cos(), est.yaw.sin());
    let (dx, dy) = (r.x - est.x, r.y - est.y);
    let (ex, ey) = (c * dx + s * dy, -s * dx + c * dy);
    let e_yaw = wrap_angle(yaw_r - est.yaw);
    let v = v_r * e_yaw.cos() + K_X * ex;
    // |v_r| on the heading term: driving backwards (v_r < 0) it still
    // damps (the linearised lateral error obeys s^2 + |v_r| K_THETA s +
    // v_r^2 K_Y = 0, where v_r K_THETA would make it grow).
    let w = w_r + v_r * K_Y * ey + (v_r.abs() * K_THETA + K_TURN) * e_yaw.sin();
    (v.clamp(-max_speed, max_speed), w.clamp(-max_turn, max_turn))
}

/// The planned pose at `t` and its rate: the velocity [m/s] of the leg
/// it is on and its yaw rate [rad/s] (zero before the first waypoint and
/// after the last).
fn reference(path: &[Waypoint], t: f64) -> (PlanarPose, f64, f64, f64) {
    let pose = planned_pose(path, t).expect("a path with waypoints");
    match path.iter().position(|w| w.t > t) {
        Some(k) if k > 0 => {
            let (a, b) = (&path[k - 1], &path[k]);
            let dt = b.t - a.t;
            let w = wrap_angle(b.yaw - a.yaw) / dt;
            (pose, (b.x - a.x) / dt, (b.y - a.y) / dt, w)
        }
        _ => (pose, 0.0, 0.0, 0.0),
    }
}

/// Toward the first waypoint from wherever the base starts: straight
/// (forwards or backwards, whichever keeps the heading closer), at the
/// speed that arrives by its time; on it, a turn to its yaw.
fn approach(wp: &Waypoint, t: f64, est: &PlanarPose, max_speed: f64, max_turn: f64) -> (f64, f64) {
    let (dx, dy) = (wp.x - est.x, wp.y - est.y);
    let dist = dx.hypot(dy);
    if dist < 1e-3 {
        let turn = wrap_angle(wp.yaw - est.yaw);
        return (0.0, (K_TURN * turn).clamp(-max_turn, max_turn));
    }
    let remaining = (wp.t - t).max(0.05);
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

    #[test]
    fn the_drive_ramps_through_a_reversal_on_its_ticks() {
        let drive = Drive {
            max_speed: 0.1,
            max_turn_rate: 1.0,
            max_accel: 0.5,
            rate: 50.0,
        };
        // 10 cm out along x in 3 s, back in 3 s (33 mm/s each way).
        let path = [
            Waypoint {
                t: 3.0,
                x: 0.1,
                y: 0.0,
                yaw: 0.0,
            },
            Waypoint {
                t: 6.0,
                x: 0.0,
                y: 0.0,
                yaw: 0.0,
            },
        ];
        let (mut pose, mut speed) = (PlanarPose::new(0.0, 0.0, 0.0), 0.0);
        let mut speeds = Vec::new();
        for k in 0..400 {
            let tick = drive.tick(Span::from_millis(20) * k);
            let (v, w) = drive.follow(&path, tick.secs(), 1.0, &pose, speed);
            assert!(
                (v - speed).abs() <= 0.5 / 50.0 + 1e-12,
                "tick {k}: {speed} -> {v}"
            );
            pose = pose.advanced(v, w, 0.02);
            speed = v;
            speeds.push(v);
        }
        // Out at 33 mm/s, through zero, back at -33 mm/s: the reversal
        // takes 0.067 / 0.5 = 0.13 s, not a tick.
        let at = |t: f64| speeds[(t * 50.0) as usize];
        assert!((at(2.0) - 0.0333).abs() < 1e-3 && (at(4.5) + 0.0333).abs() < 2e-3);
        let ramp = speeds[125..175].iter().filter(|v| v.abs() < 0.03).count();
        assert!((6..=14).contains(&ramp), "{ramp} ticks under 30 mm/s");
        // It still ends where the path does.
        assert!(pose.x.hypot(pose.y) < 2e-3, "{pose:?}");
        // On a tick is that tick; a ns before it, the one before.
        let eight = Span::from_secs(8.0);
        assert_eq!(drive.tick(eight), eight);
        assert_eq!(drive.tick(eight + Span::from_millis(19)), eight);
        assert_eq!(
            drive.tick(eight - Span::from_nanos(1)),
            eight - Span::from_millis(20)
        );
    }
}
