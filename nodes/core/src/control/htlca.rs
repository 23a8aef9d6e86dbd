//! HTLCA, the hybrid tension-length compensation of the HTLCA paper
//! [HTLCA Sect. 2.4, Eqs. 12-13], per cable: an incremental PID on the error
//! between the TDA tension and the measured tension [HTLCA Eq. 12] whose
//! output corrects the absolute target length. [HTLCA Eq. 13] scales it by
//! the remaining share of the control time, so that the set-point converges to the
//! master's target length L_C; the cable loop instead holds it while the
//! master's commands stream and freezes it once they stop (why: see
//! `cable_loop`). A plain struct given dt; it never reads a clock.

/// Gains and limits. The length correction is in metres of cable paid out:
/// a cable tighter than its TDA tension (negative error) is paid out.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct HtlcaGains {
    /// [m/N]
    pub kp: f64,
    /// [m/(N s)]
    pub ki: f64,
    /// [m s/N]
    pub kd: f64,
    /// Second integral [m/(N s^2)]: a ramp of the length error (a base's
    /// localization error growing while it drives) leaves a PI loop behind
    /// by ramp rate x tau; this integrates it away. 0 = the paper's PID.
    pub ki2: f64,
    /// Slack take-up speed [m/s]: a cable reading slack is reeled in at
    /// least this fast by the integral, whatever its stiffness (the reel-in
    /// share alone scales with 1 / k: a stiff cable slack by its placement
    /// error took seconds to catch). 0 = none.
    pub take_up: f64,
    /// Drive feed-forward's memory [s] (0 = none): a driving base's wheel
    /// slip grows its localization error, and so each cable's length
    /// error, with the distance it drives, in the same direction whichever
    /// way it drives (the wheels creep toward the cables' pull). The PI
    /// follows that ramp a lag behind (ramp rate x tau: 0.1 N on the moving
    /// MCDPR) and a time-based second integral overshoots at every stop.
    /// So the correction's rate is regressed on the base's wheel speed,
    /// over this memory of driving time, and that slope x speed is fed
    /// forward: it works only while the base drives and keeps what it
    /// learned while parked.
    pub drive_memory: f64,
    /// Anti-windup: bound of the integral terms' contribution [m].
    pub integral_limit: f64,
    /// Bound of the whole correction [m].
    pub output_limit: f64,
}

/// Default bound of the length correction [m]: the ~50 mm localization
/// error of driving bases [HTLCA Sect. 3.2] with margin. A larger
/// error than this is not a tension problem but a lost base.
pub const DEFAULT_MAX_CORRECTION: f64 = 0.08;

/// Default memory of the drive feed-forward [s] of driving.
pub const DEFAULT_DRIVE_MEMORY: f64 = 5.0;

/// Largest reel-in error the integral is fed, as a share of the TDA
/// tension (see `Htlca::step`): 0.5 cleared the limit cycle over 10-80 mm
/// of placement error (0.75 left 15 and 30 mm tipping; 0.3 left 60 mm
/// 0.7 s below T_min, docs/EXPERIMENTS.md).
pub const REEL_IN_INTEGRAL_SHARE: f64 = 0.5;

/// Slack take-up speed [m/s]: what the reel-in share gives a 1 m cable of
/// EA 1000 N at its TDA tension (13 mm/s there; the stiffer the cable, the
/// slower the share alone).
pub const DEFAULT_TAKE_UP: f64 = 0.01;

/// A reading below this share of the TDA tension is a slack cable.
const SLACK_SHARE: f64 = 0.1;

/// The drive feed-forward learns only above this wheel speed [m/s] (the
/// encoders' noise at rest is no drive).
const DRIVE_MIN_SPEED: f64 = 1e-3;

/// Its prior: the slope starts at 0 as if learned over this much driving,
/// (speed [m/s], time [s]), so the first noisy samples do not set it.
const DRIVE_PRIOR: (f64, f64) = (0.01, 0.5);

/// Largest slope it takes [m of cable per m driven]: a 20 % slip.
const DRIVE_MAX_SLOPE: f64 = 0.2;

impl HtlcaGains {
    /// Gains for a cable of axial stiffness `k` [N/m] at the EE (EA / L):
    /// proportional share 0.3 (stable for any delay below the loop period),
    /// integral time constant `tau` [s]; the correction and, for
    /// anti-windup, the integral term bounded by `max_correction` [m].
    pub fn for_stiffness(k: f64, tau: f64, max_correction: f64) -> Self {
        Self {
            kp: 0.3 / k,
            ki: 1.0 / (k * tau),
            ki2: 0.0,
            kd: 0.0,
            take_up: DEFAULT_TAKE_UP,
            drive_memory: 0.0,
            integral_limit: max_correction,
            output_limit: max_correction,
        }
    }

    /// With the drive feed-forward over `memory` [s] of driving (0 = none).
    pub fn with_drive_memory(mut self, memory: f64) -> Self {
        self.drive_memory = memory;
        self
    }

    /// With a second integral whose zero is at 1 / `ramp_time` [rad/s]
    /// (well below the PI's crossover at ~1 / tau), 0 = none.
    pub fn with_ramp(mut self, ramp_time: f64) -> Self {
        self.ki2 = if ramp_time > 0.0 {
            self.ki / ramp_time
        } else {
            0.0
        };
        self
    }
}

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Htlca {
    pub gains: HtlcaGains,
    integral: f64,
    /// The integral of `integral` (with `ki2`).
    integral2: f64,
    previous: Option<f64>,
    /// The drive feed-forward: the weighted sums of the correction's rate
    /// x speed and of speed^2 (their ratio is the slope), and the
    /// correction it has fed forward [m].
    drive_rate_speed: f64,
    drive_speed2: f64,
    drive_term: f64,
}

impl Htlca {
    pub fn new(gains: HtlcaGains) -> Self {
        Self {
            gains,
            integral: 0.0,
            integral2: 0.0,
            previous: None,
            drive_rate_speed: 0.0,
            drive_speed2: 0.0,
            drive_term: 0.0,
        }
    }

    /// The drive feed-forward's slope [m of correction per m driven, reel
    /// in positive].
    pub fn drive_slope(&self) -> f64 {
        let (v0, t0) = DRIVE_PRIOR;
        (self.drive_rate_speed / (self.drive_speed2 + v0 * v0 * t0))
            .clamp(-DRIVE_MAX_SLOPE, DRIVE_MAX_SLOPE)
    }

    /// The PID of [HTLCA Eq. 12], PID(e, dt), e = T_TDA - T_measured [N] (`target`,
    /// `measured`; a negative reading counts as 0); returns the length
    /// correction [m] (positive = pay out).
    pub fn step(&mut self, target: f64, measured: f64, dt: f64) -> f64 {
        self.step_driving(target, measured, 0.0, dt)
    }

    /// [`Htlca::step`] on a base driving at `speed` [m/s] (its wheels'),
    /// with the drive feed-forward (`HtlcaGains::drive_memory`).
    pub fn step_driving(&mut self, target: f64, measured: f64, speed: f64, dt: f64) -> f64 {
        let g = &self.gains;
        let error = target - measured.max(0.0);
        // A slack cable reads 0 however slack it is, so its error is T_TDA
        // while the EE swings free, and an integral fed all of it winds up
        // reeling in and the cable catches with all of it: on the parked
        // MCDPR with 15-40 mm placement error that became a limit cycle
        // (slack, then 10-12 N, at ~2 Hz; docs/EXPERIMENTS.md). So the
        // integral takes a reel-in error of at most a share of T_TDA; the
        // proportional term sees it all, and paying out is not bounded.
        let mut integrated = error.min(REEL_IN_INTEGRAL_SHARE * target.max(0.0));
        if g.take_up > 0.0 && measured < SLACK_SHARE * target && g.ki > 0.0 {
            integrated = integrated.max(g.take_up / g.ki);
        }
        // The integral is bounded as a length (anti-windup by clamping).
        self.integral = (self.integral + integrated * dt).clamp(
            -g.integral_limit / g.ki.max(1e-12),
            g.integral_limit / g.ki.max(1e-12),
        );
        if g.ki2 > 0.0 {
            let bound = g.integral_limit / g.ki2;
            self.integral2 = (self.integral2 + self.integral * dt).clamp(-bound, bound);
        }
        let speed = if speed.is_finite() { speed.abs() } else { 0.0 };
        if g.drive_memory > 0.0 && speed > DRIVE_MIN_SPEED && dt > 0.0 {
            // Least squares of the correction's rate (integral and
            // feed-forward, not the noisy proportional term) on the speed,
            // forgetting over the memory.
            let rate = g.ki * integrated + self.drive_slope() * speed;
            let keep = (-dt / g.drive_memory).exp();
            self.drive_rate_speed = keep * self.drive_rate_speed + rate * speed * dt;
            self.drive_speed2 = keep * self.drive_speed2 + speed * speed * dt;
            self.drive_term = (self.drive_term + self.drive_slope() * speed * dt)
                .clamp(-g.integral_limit, g.integral_limit);
        }
        let derivative = match self.previous {
            Some(p) if dt > 0.0 => (error - p) / dt,
            _ => 0.0,
        };
        self.previous = Some(error);
        let u = g.kp * error
            + g.ki * self.integral
            + g.ki2 * self.integral2
            + self.drive_term
            + g.kd * derivative;
        // Tension too low (e > 0) -> reel in -> shorter paid-out length.
        (-u).clamp(-g.output_limit, g.output_limit)
    }

    /// New gains while running, bumpless: the integral terms keep the
    /// correction they give (the stored integrals are rescaled to the new
    /// ki and ki2, within the new bound).
    pub fn retune(&mut self, gains: HtlcaGains) {
        let term = self.gains.ki * self.integral;
        let term2 = self.gains.ki2 * self.integral2;
        self.gains = gains;
        let ki = gains.ki.max(1e-12);
        self.integral = (term / ki).clamp(-gains.integral_limit / ki, gains.integral_limit / ki);
        self.integral2 = if gains.ki2 > 0.0 {
            let bound = gains.integral_limit / gains.ki2;
            (term2 / gains.ki2).clamp(-bound, bound)
        } else {
            0.0
        };
    }

    /// Goes on after a pause: the next error's rate is not taken against
    /// the one before the pause.
    pub fn resume(&mut self) {
        self.previous = None;
    }

    /// Start from this correction [m] (bumpless transfer: a loop that takes
    /// over winches already corrected by someone else), as far as the
    /// integral's bound allows.
    pub fn preset(&mut self, correction: f64) {
        let g = &self.gains;
        let ki = g.ki.max(1e-12);
        self.integral = (-correction / ki).clamp(-g.integral_limit / ki, g.integral_limit / ki);
        self.integral2 = 0.0;
        self.drive_term = 0.0;
        self.previous = None;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn retuning_keeps_the_correction_and_takes_the_new_bound() {
        let mut h = Htlca::new(HtlcaGains::for_stiffness(1000.0, 0.1, 0.01));
        for _ in 0..50 {
            h.step(2.0, 1.8, 0.002);
        }
        // The next step's correction with the error gone is the integral's.
        let mut same = h;
        let before = same.step(2.0, 2.0, 0.0);
        h.retune(HtlcaGains::for_stiffness(1000.0, 0.3, 0.01).with_ramp(2.0));
        let mut retuned = h;
        let after = retuned.step(2.0, 2.0, 0.0);
        assert!(
            before < 0.0 && (after - before).abs() < 1e-12,
            "{before} -> {after}"
        );
        // A tighter bound cuts the integral to it.
        h.retune(HtlcaGains::for_stiffness(1000.0, 0.3, 1e-4));
        assert!((h.step(2.0, 2.0, 0.0) + 1e-4).abs() < 1e-12);
    }

    #[test]
    fn drives_a_spring_to_its_target_tension() {
        // Cable of stiffness k with a 5 mm length error: T = k (l - L).
        let k = 1000.0;
        let mut c = Htlca::new(HtlcaGains::for_stiffness(k, 0.1, DEFAULT_MAX_CORRECTION));
        let (target, mut paid_out, path) = (3.0, 1.0, 1.0 + 0.003 + 0.005);
        let dt = 0.002;
        let mut t = 0.0;
        for _ in 0..1000 {
            let tension = (k * (path - (paid_out + 0.0))).max(0.0);
            let corr = c.step(target, tension, dt);
            // The loop applies the correction on top of the nominal set-point.
            paid_out = 1.0 + corr;
            t += dt;
        }
        let tension = k * (path - paid_out);
        assert!(
            (tension - target).abs() < 0.01,
            "tension {tension} after {t} s"
        );
    }

    #[test]
    fn the_drive_feed_forward_follows_slip_that_grows_with_the_distance_driven() {
        // A base drives 0.1 m out and back at 0.05 m/s (2 s legs, 0.5 s
        // stops), four times; its wheels slip 3 % toward the pull, so the
        // cable's path shortens by 3 % of the distance driven, whichever
        // way it drives. Mean tension error over the last three round
        // trips, with the feed-forward and without (the paper's PID).
        let k = 1000.0;
        let run = |memory: f64| {
            let gains =
                HtlcaGains::for_stiffness(k, 0.1, DEFAULT_MAX_CORRECTION).with_drive_memory(memory);
            let mut c = Htlca::new(gains);
            let (target, dt) = (3.0, 0.002);
            let (mut paid_out, mut driven, mut error, mut n) = (1.0, 0.0, 0.0, 0);
            for step in 0..(4.0 * 5.0 / dt) as usize {
                let t = step as f64 * dt;
                let speed = if t % 2.5 < 2.0 { 0.05 } else { 0.0 };
                driven += speed * dt;
                let path = 1.0 + 0.003 - 0.03 * driven;
                let tension = (k * (path - paid_out)).max(0.0);
                paid_out = 1.0 + c.step_driving(target, tension, speed, dt);
                if t >= 5.0 {
                    error += (target - tension).abs();
                    n += 1;
                }
            }
            (error / n as f64, c.drive_slope())
        };
        let (with, slope) = run(DEFAULT_DRIVE_MEMORY);
        let (without, _) = run(0.0);
        // The PI lags by rate x tau: 1.5 mm/s x 1000 N/m x 0.1 s = 0.15 N
        // while driving.
        assert!(without > 0.09, "{without}");
        assert!(with < 0.2 * without, "{with} vs {without}");
        // It learned the slip: 3 % reeled in per metre driven.
        assert!((slope - 0.03).abs() < 0.003, "{slope}");
        // Parked (speed 0) it is the paper's loop, step for step.
        let gains = HtlcaGains::for_stiffness(k, 0.1, DEFAULT_MAX_CORRECTION);
        let (mut a, mut b) = (Htlca::new(gains), Htlca::new(gains.with_drive_memory(5.0)));
        for i in 0..500 {
            let tension = 2.5 + 0.001 * i as f64;
            assert_eq!(
                a.step(3.0, tension, 0.002),
                b.step_driving(3.0, tension, 0.0, 0.002)
            );
        }
    }

    #[test]
    fn a_slack_cable_winds_the_integral_up_at_half_its_target() {
        let gains = HtlcaGains {
            kp: 0.0,
            ki: 1.0,
            ki2: 0.0,
            kd: 0.0,
            take_up: 0.0,
            drive_memory: 0.0,
            integral_limit: 10.0,
            output_limit: 10.0,
        };
        // Slack (reads 0, or noise below it): the integral reels in at
        // 0.5 x 3 N for 1 s; the proportional share would see all 3 N.
        let mut slack = Htlca::new(gains);
        for _ in 0..100 {
            slack.step(3.0, -0.01, 0.01);
        }
        assert!((slack.step(3.0, 0.0, 0.0) + 1.5).abs() < 1e-9);
        // Overloaded by 3 N: paid out at the full error.
        let mut tight = Htlca::new(gains);
        for _ in 0..100 {
            tight.step(3.0, 6.0, 0.01);
        }
        assert!((tight.step(3.0, 6.0, 0.0) - 3.0).abs() < 1e-9);
        // With the proportional term: a slack cable's P share is whole.
        let mut p = Htlca::new(HtlcaGains {
            kp: 0.1,
            ki: 0.0,
            ..gains
        });
        assert!((p.step(3.0, 0.0, 0.01) + 0.3).abs() < 1e-12);
    }

    #[test]
    fn anti_windup_and_output_limits() {
        let mut c = Htlca::new(HtlcaGains {
            kp: 0.0,
            ki: 1.0,
            ki2: 0.0,
            kd: 0.0,
            take_up: 0.0,
            drive_memory: 0.0,
            integral_limit: 0.01,
            output_limit: 0.005,
        });
        for _ in 0..10_000 {
            let u = c.step(100.0, 0.0, 0.01);
            assert!(u.abs() <= 0.005);
        }
        // The integral did not wind up beyond its bound: one step of opposite
        // error of the same size brings it back quickly.
        let mut steps = 0;
        while c.step(0.0, 100.0, 0.01) < 0.0 {
            steps += 1;
        }
        assert!(steps < 5, "{steps}");
    }
}
