//! A task's poses as a timed path of the EE: its pose, twist and
//! acceleration at any time.
//!
//! - Untimed poses: straight segments (linear in position, slerp in
//!   orientation) stopping at each corner, each time-scaled time-optimally
//!   by a TOPP-RA-style pass (Pham & Pham 2018) over the path parameter
//!   s in [0, 1]: with x = s'^2 and u = s'', every limit here is linear in
//!   (u, x) at a grid point (EE speed and acceleration, angular speed and
//!   acceleration, each winch's speed and acceleration through the cable
//!   lengths' derivatives in s), so each stage is a two-variable linear
//!   program. The tension bounds enter as rows too, sufficient ones: the
//!   tensions at rest corrected by the least-norm tensions of the inertial
//!   wrench, which is affine in (u, x), stay inside the margin
//!   (`Checker::tension_rows`); the check verifies the result with the
//!   exact TDA.
//! - Timed poses: a cubic spline through them at their times per
//!   coordinate, C2 (as joint_trajectory_controller's splines are) and
//!   clamped at rest at both ends (a task starts from and ends in a hold),
//!   checked as given.

use nalgebra::{UnitQuaternion, Vector3};

use super::file::Zeta;
use crate::model::{EulerConvention, Pose, euler_rate_matrix, euler_rate_matrix_derivatives};

/// The EE at one time: its pose, its velocity and acceleration, angular
/// velocity and acceleration (world frame).
#[derive(Debug, Clone, PartialEq)]
pub struct State {
    pub pose: Pose,
    pub velocity: Vector3<f64>,
    pub acceleration: Vector3<f64>,
    pub omega: Vector3<f64>,
    pub alpha: Vector3<f64>,
}

/// One straight segment between two poses, timed by its profile.
#[derive(Debug, Clone)]
pub struct Segment {
    pub p0: Vector3<f64>,
    pub dp: Vector3<f64>,
    q0: UnitQuaternion<f64>,
    /// The rotation from the start's to the end's orientation: world axis
    /// and angle.
    axis: Vector3<f64>,
    angle: f64,
    /// Times [s from the segment's start] of the grid points of s, and x =
    /// s'^2 there; s is linear in the grid index.
    pub profile: Profile,
}

/// A time scaling s(t) of [0, 1]: s' and s'' between grid points follow
/// constant s'' (x linear in s), the TOPP-RA discretization.
#[derive(Debug, Clone, PartialEq)]
pub struct Profile {
    pub x: Vec<f64>,
    pub times: Vec<f64>,
}

impl Profile {
    pub fn duration(&self) -> f64 {
        *self.times.last().unwrap_or(&0.0)
    }

    /// (s, s', s'') at `t` [s from the start].
    pub fn at(&self, t: f64) -> (f64, f64, f64) {
        let n = self.x.len() - 1;
        let ds = 1.0 / n as f64;
        let k = self.times.partition_point(|&tk| tk <= t).clamp(1, n) - 1;
        let u = (self.x[k + 1] - self.x[k]) / (2.0 * ds);
        let tau = (t - self.times[k]).clamp(0.0, self.times[k + 1] - self.times[k]);
        let v0 = self.x[k].max(0.0).sqrt();
        let v = v0 + u * tau;
        let s = k as f64 * ds + v0 * tau + 0.5 * u * tau * tau;
        (s.clamp(0.0, 1.0), v.max(0.0), u)
    }
}

impl Segment {
    pub fn new(from: &Zeta, to: &Zeta, conv: EulerConvention) -> Self {
        let (a, b) = (Pose::from_zeta(from, conv), Pose::from_zeta(to, conv));
        let (q0, q1) = (a.quaternion(), b.quaternion());
        let rel = q1 * q0.inverse();
        let (axis, angle) = rel
            .axis_angle()
            .map_or((Vector3::z(), 0.0), |(ax, an)| (ax.into_inner(), an));
        Self {
            p0: a.position,
            dp: b.position - a.position,
            q0,
            axis,
            angle,
            profile: Profile {
                x: vec![0.0, 0.0],
                times: vec![0.0, 0.0],
            },
        }
    }

    /// The pose at path parameter `s` in [0, 1].
    pub fn pose_at(&self, s: f64) -> Pose {
        let q = UnitQuaternion::from_scaled_axis(self.axis * (self.angle * s)) * self.q0;
        Pose::from_quaternion(self.p0 + self.dp * s, &q)
    }

    pub fn state(&self, t: f64) -> State {
        let (s, sd, sdd) = self.profile.at(t);
        self.state_with(s, sdd, sd * sd)
    }

    /// The state at `s` moving with s'' = `u` and s'^2 = `x`.
    pub fn state_with(&self, s: f64, u: f64, x: f64) -> State {
        let sd = x.max(0.0).sqrt();
        State {
            pose: self.pose_at(s),
            velocity: self.dp * sd,
            acceleration: self.dp * u,
            omega: self.axis * (self.angle * sd),
            alpha: self.axis * (self.angle * u),
        }
    }

    pub fn angle(&self) -> f64 {
        self.angle
    }
}

/// A cubic spline through (t_k, y_k): the second derivatives at the knots.
/// Clamped (at rest at both ends) for a task, natural (no acceleration at
/// the ends) for a piece of an ongoing motion.
#[derive(Debug, Clone, PartialEq)]
pub struct Spline {
    pub t: Vec<f64>,
    pub y: Vec<f64>,
    m: Vec<f64>,
}

impl Spline {
    /// Through `t` (increasing, at least 2) and `y`, with zero second
    /// derivatives at the ends.
    pub fn natural(t: &[f64], y: &[f64]) -> Self {
        Self::solve(t, y, None)
    }

    /// Through `t` and `y`, with zero first derivatives at the ends: from
    /// rest to rest, as a task starts and ends.
    pub fn clamped(t: &[f64], y: &[f64]) -> Self {
        Self::solve(t, y, Some((0.0, 0.0)))
    }

    /// The tridiagonal system for the second derivatives (Thomas
    /// algorithm): the interior rows, and at the ends either M = 0
    /// (natural) or the end slopes `ends`.
    fn solve(t: &[f64], y: &[f64], ends: Option<(f64, f64)>) -> Self {
        let n = t.len();
        let h = |i: usize| t[i + 1] - t[i];
        let slope = |i: usize| (y[i + 1] - y[i]) / h(i);
        // Row i: lower[i] M[i-1] + diag[i] M[i] + upper[i] M[i+1] = rhs[i].
        let (mut lower, mut diag, mut upper, mut rhs) =
            (vec![0.0; n], vec![1.0; n], vec![0.0; n], vec![0.0; n]);
        for i in 1..n - 1 {
            (lower[i], diag[i], upper[i]) = (h(i - 1), 2.0 * (h(i - 1) + h(i)), h(i));
            rhs[i] = 6.0 * (slope(i) - slope(i - 1));
        }
        if let Some((v0, v1)) = ends {
            (diag[0], upper[0]) = (2.0 * h(0), h(0));
            rhs[0] = 6.0 * (slope(0) - v0);
            (lower[n - 1], diag[n - 1]) = (h(n - 2), 2.0 * h(n - 2));
            rhs[n - 1] = 6.0 * (v1 - slope(n - 2));
        }
        for i in 1..n {
            let w = lower[i] / diag[i - 1];
            diag[i] -= w * upper[i - 1];
            rhs[i] -= w * rhs[i - 1];
        }
        let mut m = vec![0.0; n];
        m[n - 1] = rhs[n - 1] / diag[n - 1];
        for i in (0..n - 1).rev() {
            m[i] = (rhs[i] - upper[i] * m[i + 1]) / diag[i];
        }
        Self {
            t: t.to_vec(),
            y: y.to_vec(),
            m,
        }
    }

    /// (y, y', y'') at `t` (held at the ends outside [t_0, t_n]).
    pub fn at(&self, t: f64) -> (f64, f64, f64) {
        let n = self.t.len();
        if t <= self.t[0] || t >= self.t[n - 1] {
            let k = if t <= self.t[0] { 0 } else { n - 1 };
            return (self.y[k], 0.0, 0.0);
        }
        let k = self.t.partition_point(|&tk| tk <= t).clamp(1, n - 1) - 1;
        let (t0, t1, h) = (self.t[k], self.t[k + 1], self.t[k + 1] - self.t[k]);
        let (a, b) = ((t1 - t) / h, (t - t0) / h);
        let (m0, m1, y0, y1) = (self.m[k], self.m[k + 1], self.y[k], self.y[k + 1]);
        let y = a * y0 + b * y1 + ((a * a * a - a) * m0 + (b * b * b - b) * m1) * h * h / 6.0;
        let dy = (y1 - y0) / h + (-(3.0 * a * a - 1.0) * m0 + (3.0 * b * b - 1.0) * m1) * h / 6.0;
        (y, dy, a * m0 + b * m1)
    }
}

/// The EE's path: segments one after the other, or one spline of the six
/// coordinates.
#[derive(Debug, Clone)]
pub enum Path {
    Segments(Vec<Segment>),
    Spline {
        coords: Vec<Spline>,
        conv: EulerConvention,
    },
}

impl Path {
    /// A task's timed poses: a clamped spline per coordinate, from rest at
    /// the first pose to rest at the last.
    pub fn timed(poses: &[(f64, Zeta)], conv: EulerConvention) -> Self {
        Self::spline(poses, conv, Spline::clamped)
    }

    /// Poses of an ongoing motion (the circle's): natural splines, which
    /// leave the ends' speed free.
    pub fn through(poses: &[(f64, Zeta)], conv: EulerConvention) -> Self {
        Self::spline(poses, conv, Spline::natural)
    }

    fn spline(
        poses: &[(f64, Zeta)],
        conv: EulerConvention,
        fit: fn(&[f64], &[f64]) -> Spline,
    ) -> Self {
        let t: Vec<f64> = poses.iter().map(|p| p.0).collect();
        let coords = (0..6)
            .map(|k| fit(&t, &poses.iter().map(|p| p.1[k]).collect::<Vec<_>>()))
            .collect();
        Self::Spline { coords, conv }
    }

    /// Start [s] and end of the path's time.
    pub fn span(&self) -> (f64, f64) {
        match self {
            Self::Segments(s) => (0.0, s.iter().map(|s| s.profile.duration()).sum()),
            Self::Spline { coords, .. } => {
                let t = &coords[0].t;
                (t[0], t[t.len() - 1])
            }
        }
    }

    pub fn state(&self, t: f64) -> State {
        match self {
            Self::Segments(segments) => {
                let mut t0 = 0.0;
                for (k, s) in segments.iter().enumerate() {
                    let d = s.profile.duration();
                    if t < t0 + d || k + 1 == segments.len() {
                        return s.state(t - t0);
                    }
                    t0 += d;
                }
                unreachable!("a path has a segment")
            }
            Self::Spline { coords, conv } => spline_state(coords, *conv, t),
        }
    }
}

/// The twist of Euler angles e: omega = E(e) e', alpha = E e'' + (dE/dt) e'.
fn spline_state(coords: &[Spline], conv: EulerConvention, t: f64) -> State {
    let v: Vec<(f64, f64, f64)> = coords.iter().map(|c| c.at(t)).collect();
    let zeta: Zeta = std::array::from_fn(|k| v[k].0);
    let d = |k: usize| Vector3::new(v[k].1, v[k + 1].1, v[k + 2].1);
    let dd = |k: usize| Vector3::new(v[k].2, v[k + 1].2, v[k + 2].2);
    let e = Vector3::new(zeta[3], zeta[4], zeta[5]);
    let (ed, edd) = (d(3), dd(3));
    let h = euler_rate_matrix(&e, conv);
    let dh = euler_rate_matrix_derivatives(&e, conv);
    let h_dot = dh[0] * ed.x + dh[1] * ed.y + dh[2] * ed.z;
    State {
        pose: Pose::from_zeta(&zeta, conv),
        velocity: d(0),
        acceleration: dd(0),
        omega: h * ed,
        alpha: h * edd + h_dot * ed,
    }
}

/// One row of a stage's limits: a u + b x <= c.
#[derive(Debug, Clone, Copy)]
pub struct Row {
    pub a: f64,
    pub b: f64,
    pub c: f64,
}

/// Both signs of |a u + b x| <= c.
pub fn both(a: f64, b: f64, c: f64) -> [Row; 2] {
    [Row { a, b, c }, Row { a: -a, b: -b, c }]
}

/// The interval of u the rows admit at x with x + 2 ds u in [lo, hi]
/// (possibly empty: lo > hi), or None if a row on x alone fails.
fn u_interval(rows: &[Row], x: f64, ds: f64, lo: f64, hi: f64) -> Option<(f64, f64)> {
    let (mut u_lo, mut u_hi) = ((lo - x) / (2.0 * ds), (hi - x) / (2.0 * ds));
    for r in rows {
        let rest = r.c - r.b * x;
        if r.a > 1e-15 {
            u_hi = u_hi.min(rest / r.a);
        } else if r.a < -1e-15 {
            u_lo = u_lo.max(rest / r.a);
        } else if rest < -1e-12 * (1.0 + r.c.abs()) {
            return None;
        }
    }
    Some((u_lo, u_hi))
}

/// Whether x admits some u.
fn admits(rows: &[Row], x: f64, ds: f64, lo: f64, hi: f64) -> bool {
    u_interval(rows, x, ds, lo, hi).is_some_and(|(a, b)| a <= b + 1e-12)
}

/// The largest x in {(u, x): rows, x >= 0, lo <= x + 2 ds u <= hi}, or
/// None if x = 0 is not in it. The set is a convex polygon, so the x it
/// admits are an interval from 0: bisected to 1e-12 of the speed bound.
fn max_x(rows: &[Row], ds: f64, lo: f64, hi: f64) -> Option<f64> {
    if !admits(rows, 0.0, ds, lo, hi) {
        return None;
    }
    // Above the pure speed rows' bound nothing is admitted.
    let mut top = rows
        .iter()
        .filter(|r| r.a == 0.0 && r.b > 0.0)
        .map(|r| r.c / r.b)
        .fold(f64::INFINITY, f64::min)
        .min(hi + 2.0 * ds * 1e6);
    if admits(rows, top, ds, lo, hi) {
        return Some(top);
    }
    let mut bottom = 0.0;
    for _ in 0..60 {
        let mid = 0.5 * (bottom + top);
        if admits(rows, mid, ds, lo, hi) {
            bottom = mid;
        } else {
            top = mid;
        }
        if top - bottom <= 1e-12 * top.max(1e-12) {
            break;
        }
    }
    Some(bottom)
}

/// The largest u at (x, rows) with x + 2 ds u in [lo, hi] (the least
/// bad one if none is admitted: rounding at the controllable set's edge).
fn max_u(rows: &[Row], x: f64, ds: f64, lo: f64, hi: f64) -> f64 {
    let (u_lo, u_hi) = u_interval(rows, x, ds, lo, hi).unwrap_or((0.0, 0.0));
    u_hi.max(u_lo)
}

/// The time-optimal profile from rest to rest over the grid of `stages`
/// (the rows at s_0 .. s_N, N + 1 of them); None if some stage admits no
/// motion at all.
pub fn time_optimal(stages: &[Vec<Row>]) -> Option<Profile> {
    let n = stages.len() - 1;
    let ds = 1.0 / n as f64;
    // Backward: the controllable sets [0, hi_i] (to rest at the end).
    let mut hi = vec![0.0; n + 1];
    for i in (0..n).rev() {
        hi[i] = max_x(&stages[i], ds, 0.0, hi[i + 1])?;
    }
    // Forward: the greatest admissible acceleration that stays controllable.
    let mut x = vec![0.0; n + 1];
    for i in 0..n {
        let u = max_u(&stages[i], x[i], ds, 0.0, hi[i + 1]);
        x[i + 1] = (x[i] + 2.0 * ds * u).clamp(0.0, hi[i + 1]);
    }
    let mut times = vec![0.0; n + 1];
    for i in 0..n {
        let v = x[i].sqrt() + x[i + 1].sqrt();
        if v <= 0.0 {
            return None;
        }
        times[i + 1] = times[i] + 2.0 * ds / v;
    }
    Some(Profile { x, times })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_straight_move_under_speed_and_acceleration_is_the_trapezoid() {
        // 0.3 m at 0.05 m/s and 0.2 m/s^2: 0.25 s up, 5.75 s cruise, 0.25 s
        // down = 6.25 s.
        let (len, v, a) = (0.3, 0.05, 0.2);
        let stages: Vec<Vec<Row>> = (0..=400)
            .map(|_| {
                let mut r = vec![Row {
                    a: 0.0,
                    b: len * len,
                    c: v * v,
                }];
                r.extend(both(len, 0.0, a));
                r
            })
            .collect();
        let p = time_optimal(&stages).unwrap();
        assert!((p.duration() - 6.25).abs() < 0.01, "{}", p.duration());
        let (s, sd, _) = p.at(p.duration() / 2.0);
        assert!(
            (s - 0.5).abs() < 1e-3 && (sd * len - v).abs() < 1e-6,
            "{s} {sd}"
        );
        assert_eq!(p.at(p.duration() + 1.0).0, 1.0);
    }

    #[test]
    fn the_spline_goes_through_its_knots_with_continuous_acceleration() {
        let t = [0.0, 1.0, 2.5, 4.0];
        let y = [0.0, 0.1, -0.05, 0.2];
        for s in [Spline::natural(&t, &y), Spline::clamped(&t, &y)] {
            for (tk, yk) in t.iter().zip(&y) {
                assert!((s.at(*tk).0 - yk).abs() < 1e-12 || *tk == 4.0);
            }
            for tk in [1.0, 2.5] {
                let (a, b) = (s.at(tk - 1e-7), s.at(tk + 1e-7));
                assert!(
                    (a.1 - b.1).abs() < 1e-5 && (a.2 - b.2).abs() < 1e-4,
                    "{a:?} {b:?}"
                );
            }
            // y' agrees with a finite difference.
            let h = 1e-6;
            let fd = (s.at(1.7 + h).0 - s.at(1.7 - h).0) / (2.0 * h);
            assert!((fd - s.at(1.7).1).abs() < 1e-6);
        }
        // Natural: no acceleration at the ends; clamped: at rest there.
        let (natural, clamped) = (Spline::natural(&t, &y), Spline::clamped(&t, &y));
        let inside = |s: &Spline, tk: f64| s.at(tk);
        assert!(inside(&natural, 1e-9).2.abs() < 1e-6);
        assert!(inside(&natural, 1e-9).1.abs() > 0.01);
        assert!(inside(&clamped, 1e-9).1.abs() < 1e-6);
        assert!(inside(&clamped, 4.0 - 1e-9).1.abs() < 1e-6);
        // Two knots, clamped: the cubic from rest to rest, 3 u^2 - 2 u^3.
        let two = Spline::clamped(&[0.0, 2.0], &[0.0, 1.0]);
        assert!((two.at(1.0).0 - 0.5).abs() < 1e-12);
        assert!((two.at(0.5).0 - (3.0 * 0.0625 - 2.0 * 0.015625)).abs() < 1e-12);
    }

    #[test]
    fn a_segment_slerps_about_one_axis_at_the_profile_s_rate() {
        let conv = EulerConvention::Xyz;
        let mut seg = Segment::new(&[0.0; 6], &[0.1, 0.0, 0.0, 0.0, 0.0, 0.2], conv);
        seg.profile = Profile {
            x: vec![1.0, 1.0],
            times: vec![0.0, 1.0],
        };
        assert!((seg.angle() - 0.2).abs() < 1e-12);
        let st = seg.state(0.5);
        assert!((st.pose.position.x - 0.05).abs() < 1e-12);
        assert!((st.omega.z - 0.2).abs() < 1e-12 && st.omega.x.abs() < 1e-12);
        let yaw = st.pose.euler(conv).z;
        assert!((yaw - 0.1).abs() < 1e-12, "{yaw}");
    }
}
