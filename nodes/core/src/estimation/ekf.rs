//! Planar EKF of a mobile base ([HTLCA Sect. 2.3]: each mobile node fuses
//! its odometry with an IMU), in the spirit of robot_localization's
//! two-dimensional mode: state [x, y, yaw, v, w] (v along the base's x
//! axis), constant-velocity process with white acceleration noise, fused
//! measurements: the wheel odometry twist (v, w) and the gyro rate w.
//! Wheels that turn no encoder tick read exactly zero: the base stands, and
//! that twist is fused as a zero-velocity update (ZUPT, as inertial
//! navigation does at standstill) with `standstill_variance`; until the
//! wheels turn again the gyro, whose noise and bias are then all it
//! reads, is not fused. Otherwise the
//! EKF's w follows the gyro's noise (sd 0.004 rad/s at the defaults), and
//! the master, predicting a parked base by its twist over a control time,
//! turned that into pulley motion of 0.1-0.2 mm: 0.1-0.2 N on a 1000 N/m
//! cable (docs/EXPERIMENTS.md).
//! Pure: time enters only as the dt given to `predict`.

use nalgebra::{Matrix2, Matrix5, RowVector5, SMatrix, Vector2, Vector5};

use crate::model::wrap_angle as wrap;

/// Noise settings (variances), as in an ekf.yaml.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EkfParams {
    /// Process noise spectral densities of [x, y, yaw, v, w] per second.
    pub process_noise: [f64; 5],
    /// Variances of the wheel odometry's v [m^2/s^2] and w [rad^2/s^2].
    pub odom_twist_variance: [f64; 2],
    /// Variance of the gyro's w [rad^2/s^2].
    pub gyro_variance: f64,
    /// Variance of v [m^2/s^2] and w [rad^2/s^2] when the wheel odometry
    /// reads exactly zero (0: no zero-velocity update, the odometry's own).
    pub standstill_variance: f64,
    /// Initial pose variances [m^2, m^2, rad^2] (e.g. the parking error).
    pub initial_pose_variance: [f64; 3],
}

impl Default for EkfParams {
    fn default() -> Self {
        Self {
            process_noise: [1e-6, 1e-6, 1e-6, 0.05, 0.05],
            odom_twist_variance: [1e-4, 1e-3],
            gyro_variance: 2.5e-5,
            standstill_variance: 1e-8,
            initial_pose_variance: [2.5e-5, 2.5e-5, 2.5e-5],
        }
    }
}

#[derive(Debug, Clone, PartialEq)]
pub struct PlanarEkf {
    params: EkfParams,
    x: Vector5<f64>,
    p: Matrix5<f64>,
    /// The last wheel odometry read exactly zero (with the update on).
    standing: bool,
    /// The last twist command given (`command`).
    commanded: (f64, f64),
}

impl PlanarEkf {
    pub fn new(params: EkfParams, x: f64, y: f64, yaw: f64) -> Self {
        let [px, py, pyaw] = params.initial_pose_variance;
        let p = Matrix5::from_diagonal(&Vector5::new(px, py, pyaw, 1e-4, 1e-4));
        Self {
            params,
            x: Vector5::new(x, y, yaw, 0.0, 0.0),
            p,
            standing: false,
            commanded: (0.0, 0.0),
        }
    }

    pub fn pose(&self) -> (f64, f64, f64) {
        (self.x[0], self.x[1], self.x[2])
    }

    /// The last twist command given (`command`).
    pub fn commanded(&self) -> (f64, f64) {
        self.commanded
    }

    pub fn twist(&self) -> (f64, f64) {
        (self.x[3], self.x[4])
    }

    pub fn covariance(&self) -> &Matrix5<f64> {
        &self.p
    }

    /// Propagates by dt (midpoint unicycle model) and grows the covariance.
    pub fn predict(&mut self, dt: f64) {
        let (yaw, v, w) = (self.x[2], self.x[3], self.x[4]);
        let mid = yaw + 0.5 * w * dt;
        let (s, c) = mid.sin_cos();
        self.x[0] += v * c * dt;
        self.x[1] += v * s * dt;
        self.x[2] = wrap(yaw + w * dt);
        let mut f = Matrix5::identity();
        f[(0, 2)] = -v * s * dt;
        f[(0, 3)] = c * dt;
        f[(0, 4)] = -0.5 * v * s * dt * dt;
        f[(1, 2)] = v * c * dt;
        f[(1, 3)] = s * dt;
        f[(1, 4)] = 0.5 * v * c * dt * dt;
        f[(2, 4)] = dt;
        let q = Matrix5::from_diagonal(&Vector5::from(self.params.process_noise)) * dt;
        self.p = f * self.p * f.transpose() + q;
    }

    fn update<const M: usize>(
        &mut self,
        h: SMatrix<f64, M, 5>,
        z: SMatrix<f64, M, 1>,
        r: SMatrix<f64, M, M>,
    ) {
        let innovation = z - h * self.x;
        let s = h * self.p * h.transpose() + r;
        let Some(s_inv) = s.try_inverse() else { return };
        let k = self.p * h.transpose() * s_inv;
        self.x += k * innovation;
        self.x[2] = wrap(self.x[2]);
        // Joseph form keeps P symmetric positive definite.
        let i_kh = Matrix5::identity() - k * h;
        self.p = i_kh * self.p * i_kh.transpose() + k * r * k.transpose();
    }

    /// The base's own twist command as a control input (robot_localization
    /// moves its velocity toward the command within acceleration limits;
    /// here the drive itself ramps): a change of command changes the
    /// velocity states by as much, keeping what the odometry and gyro have
    /// corrected them by (a slipping turn's rate, a wheel that does not
    /// turn). Left to the odometry alone they lag each change by up to its
    /// period, and the pose integrates that lag (0.64 mm over a reversal at
    /// 33 mm/s, the unit test). Non-finite commands are ignored (false).
    pub fn command(&mut self, v: f64, w: f64) -> bool {
        if !(v.is_finite() && w.is_finite()) {
            return false;
        }
        let (v0, w0) = self.commanded;
        self.x[3] += v - v0;
        self.x[4] += w - w0;
        self.commanded = (v, w);
        true
    }

    /// Moves the pose by (dx, dy, dyaw): the wheels' increments fused
    /// (`estimation::wheel_pose`). The covariance stays: the correction
    /// is of when the pose integrated its twist, not of what it knew.
    pub fn shift(&mut self, d: [f64; 3]) {
        self.x[0] += d[0];
        self.x[1] += d[1];
        self.x[2] = wrap(self.x[2] + d[2]);
    }

    /// Wheel odometry twist (v, w); exactly zero is a standstill.
    /// Non-finite values are ignored (false).
    pub fn update_odometry(&mut self, v: f64, w: f64) -> bool {
        self.update_odometry_late(v, w, (0.0, 0.0))
    }

    /// [`Self::update_odometry`] with a twist measured before the last
    /// commands reached the drive: `unseen` is their sum of changes (dv,
    /// dw), which the velocity states already hold. Compared with the
    /// states less those, a stale twist is no innovation; taken as it is,
    /// the twist of before a turn pulled w back and, through w's
    /// covariance with the yaw, kicked the yaw: 18 mrad at a 1 rad/s turn's
    /// start over DDS, 59 mm off after the L (docs/TASKS.md).
    pub fn update_odometry_late(&mut self, v: f64, w: f64, unseen: (f64, f64)) -> bool {
        if !(v.is_finite() && w.is_finite()) {
            return false;
        }
        let mut h = SMatrix::<f64, 2, 5>::zeros();
        h[(0, 3)] = 1.0;
        h[(1, 4)] = 1.0;
        let standstill = self.params.standstill_variance;
        self.standing = v == 0.0 && w == 0.0 && standstill > 0.0;
        let [rv, rw] = if self.standing {
            [standstill; 2]
        } else {
            self.params.odom_twist_variance
        };
        let z = Vector2::new(v + unseen.0, w + unseen.1);
        self.update(h, z, Matrix2::new(rv, 0.0, 0.0, rw));
        true
    }

    /// Gyro yaw rate. Non-finite values are ignored (false), and a
    /// standing base's are not fused.
    pub fn update_gyro(&mut self, w: f64) -> bool {
        self.update_gyro_late(w, 0.0)
    }

    /// [`Self::update_gyro`] with a rate measured before the last commands
    /// reached the drive (`unseen`: their change of w; see
    /// [`Self::update_odometry_late`]).
    pub fn update_gyro_late(&mut self, w: f64, unseen: f64) -> bool {
        if !w.is_finite() {
            return false;
        }
        if self.standing {
            return true;
        }
        let h = RowVector5::new(0.0, 0.0, 0.0, 0.0, 1.0);
        self.update(
            h,
            SMatrix::<f64, 1, 1>::new(w + unseen),
            SMatrix::<f64, 1, 1>::new(self.params.gyro_variance),
        );
        true
    }

    /// Pose covariance as nav_msgs/Odometry wants it: 6x6 row-major over
    /// (x, y, z, roll, pitch, yaw); z/roll/pitch are not estimated (large).
    pub fn pose_covariance_6x6(&self) -> [f64; 36] {
        let mut c = [0.0; 36];
        let idx = [0usize, 1, 5];
        for (a, &ia) in idx.iter().enumerate() {
            for (b, &ib) in idx.iter().enumerate() {
                c[ia * 6 + ib] = self.p[(a, b)];
            }
        }
        for d in [2usize, 3, 4] {
            c[d * 6 + d] = 1e6;
        }
        c
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn follows_exact_odometry_on_a_circle() {
        let mut ekf = PlanarEkf::new(EkfParams::default(), 0.0, 0.0, 0.0);
        let (v, w, dt) = (0.2, 0.5, 0.005);
        for _ in 0..2000 {
            ekf.predict(dt);
            ekf.update_odometry(v, w);
            ekf.update_gyro(w);
        }
        // 10 s on a circle of radius v / w = 0.4 m: the arc end point (the
        // first step predicts with the initial zero twist: one dt late).
        let t = 10.0 - dt;
        let (x, y, yaw) = ekf.pose();
        let (ex, ey) = (v / w * (w * t).sin(), v / w * (1.0 - (w * t).cos()));
        assert!(
            (x - ex).abs() < 2e-3 && (y - ey).abs() < 2e-3,
            "({x}, {y}) vs ({ex}, {ey})"
        );
        assert!((yaw - wrap(w * t)).abs() < 1e-3, "{yaw}");
        let (ve, we) = ekf.twist();
        assert!((ve - v).abs() < 1e-6 && (we - w).abs() < 1e-6);
    }

    #[test]
    fn the_command_keeps_the_pose_from_lagging_a_change_of_speed() {
        // A base reversing from -0.033 to +0.033 m/s in one command; its
        // odometry (50 Hz) says so at its next sample, 18 ms later.
        let (dt, v) = (0.002, 0.033);
        let run = |commanded: bool| {
            let mut e = PlanarEkf::new(EkfParams::default(), 0.0, 0.0, 0.0);
            e.command(-v, 0.0);
            for k in 1..=100 {
                e.predict(dt);
                if k % 10 == 0 {
                    e.update_odometry(v, 0.0);
                }
                if k == 1 && commanded {
                    e.command(v, 0.0);
                }
            }
            e.pose().0
        };
        // It turns at the end of the first step.
        let truth = -v * dt + v * (0.2 - dt);
        assert!((run(true) - truth).abs() < 1e-9, "{}", run(true));
        // By the odometry alone: 18 ms at -v, then the filter's catch-up:
        // 0.64 mm short.
        assert!(truth - run(false) > 5e-4, "{}", run(false));
    }

    #[test]
    fn a_twist_measured_before_a_command_does_not_kick_the_yaw() {
        // A standing base commanded to turn at 1 rad/s; its first wheel
        // twist and gyro rate after the command were measured before the
        // drive had it (zero), the next ones after (1 rad/s).
        let dt = 0.002;
        let run = |late: bool| {
            let mut e = PlanarEkf::new(EkfParams::default(), 0.0, 0.0, 0.0);
            for _ in 0..50 {
                e.predict(dt);
                e.update_odometry(0.0, 0.0);
            }
            e.command(0.0, 1.0);
            for k in 1..=50 {
                e.predict(dt);
                let (w, unseen) = if k == 1 { (0.0, 1.0) } else { (1.0, 0.0) };
                if late {
                    e.update_gyro_late(w, unseen);
                    e.update_odometry_late(0.0, w, (0.0, unseen));
                } else {
                    e.update_gyro(w);
                    e.update_odometry(0.0, w);
                }
            }
            e.pose().2
        };
        let truth = 50.0 * dt;
        assert!((run(true) - truth).abs() < 1e-6, "{}", run(true));
        // Taken as current, the stale zero pulls w back and, through its
        // covariance with the yaw, moves the yaw too.
        assert!((run(false) - truth).abs() > 1e-3, "{}", run(false));
    }

    #[test]
    fn a_command_held_keeps_what_the_gyro_corrected() {
        // Commanded 0.3 rad/s, turning 0.27 (slip); the drive repeats its
        // command every 10 steps, the gyro reads the truth.
        let (dt, w_cmd, w_true) = (0.002, 0.3, 0.27);
        let mut e = PlanarEkf::new(EkfParams::default(), 0.0, 0.0, 0.0);
        for k in 0..1000 {
            if k % 10 == 0 {
                e.command(0.05, w_cmd);
            }
            e.predict(dt);
            e.update_gyro(w_true);
        }
        assert!((e.twist().1 - w_true).abs() < 1e-3, "{:?}", e.twist());
        // A new command moves it by the change: 0.27 + 0.1.
        e.command(0.05, w_cmd + 0.1);
        assert!(
            (e.twist().1 - (w_true + 0.1)).abs() < 1e-3,
            "{:?}",
            e.twist()
        );
    }

    #[test]
    fn the_gyro_corrects_a_slipping_turn() {
        // Wheels report 10 % too much turn (slip); the gyro the truth.
        let (v, w_true, dt) = (0.1, 0.3, 0.01);
        let mut fused = PlanarEkf::new(EkfParams::default(), 0.0, 0.0, 0.0);
        let mut odom_only = PlanarEkf::new(EkfParams::default(), 0.0, 0.0, 0.0);
        for _ in 0..1000 {
            for e in [&mut fused, &mut odom_only] {
                e.predict(dt);
                e.update_odometry(v, 1.1 * w_true);
            }
            fused.update_gyro(w_true);
        }
        let truth = wrap(w_true * 10.0);
        let err_fused = wrap(fused.pose().2 - truth).abs();
        let err_odom = wrap(odom_only.pose().2 - truth).abs();
        assert!(
            err_fused < 0.3 * err_odom,
            "fused {err_fused} vs odometry only {err_odom}"
        );
    }

    #[test]
    fn a_standing_base_holds_still_against_the_gyros_noise() {
        // Parked: the wheels read exactly zero, the gyro 0.005 rad/s of
        // noise (sd, the default's variance) around a 0.002 rad/s bias.
        let run = |standstill_variance: f64| {
            let params = EkfParams {
                standstill_variance,
                ..Default::default()
            };
            let mut ekf = PlanarEkf::new(params, 0.0, 0.0, 0.0);
            let mut noise = 0.0f64;
            let mut w_max = 0.0f64;
            for k in 0..2000 {
                ekf.predict(0.002);
                // A deterministic spread of +-0.0087 rad/s (uniform, sd 0.005).
                noise = (noise + 0.618_034) % 1.0;
                ekf.update_gyro(0.002 + 0.0087 * (2.0 * noise - 1.0));
                if k % 10 == 0 {
                    ekf.update_odometry(0.0, 0.0);
                }
                w_max = w_max.max(ekf.twist().1.abs());
            }
            (w_max, ekf.pose().2.abs())
        };
        let (w_zupt, yaw_zupt) = run(1e-8);
        let (w_free, yaw_free) = run(0.0);
        assert!(
            w_zupt < 2e-4 && yaw_zupt < 1e-4,
            "{w_zupt} rad/s, {yaw_zupt} rad"
        );
        assert!(
            w_free > 3e-3 && yaw_free > 3e-3,
            "{w_free} rad/s, {yaw_free} rad"
        );
    }

    #[test]
    fn covariance_grows_without_pose_fixes_and_stays_symmetric() {
        let mut ekf = PlanarEkf::new(EkfParams::default(), 0.0, 0.0, 0.0);
        let p0 = ekf.covariance()[(0, 0)];
        for _ in 0..500 {
            ekf.predict(0.01);
            ekf.update_odometry(0.2, 0.0);
            assert!(!ekf.update_odometry(f64::NAN, 0.0));
        }
        let p = ekf.covariance();
        assert!(p[(0, 0)] > p0);
        assert!((p - p.transpose()).norm() < 1e-15);
        assert!(p.symmetric_eigenvalues().min() > 0.0);
    }
}
