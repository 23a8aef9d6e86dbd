//! EE reference trajectories.

/// A horizontal circle at fixed orientation, entered smoothly: the angular
/// speed ramps up with a 5th-degree polynomial over `ramp` seconds so the
/// reference starts at rest.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Circle {
    pub centre: [f64; 3],
    pub radius: f64,
    /// Seconds per revolution.
    pub period: f64,
    pub ramp: f64,
    /// Roll, pitch, yaw held constant.
    pub orientation: [f64; 3],
}

/// s(u) = 10u^3 - 15u^4 + 6u^5: rest-to-rest, zero velocity and acceleration at both ends.
pub fn quintic(u: f64) -> f64 {
    let u = u.clamp(0.0, 1.0);
    u * u * u * (10.0 - 15.0 * u + 6.0 * u * u)
}

impl Circle {
    /// Pose [x, y, z, roll, pitch, yaw] at time t >= 0. It starts at the
    /// centre; radius and angular speed grow with the quintic ramp.
    pub fn pose(&self, t: f64) -> [f64; 6] {
        let w = std::f64::consts::TAU / self.period;
        // Phase with the speed ramp: integral of w * s'(t/ramp) over time.
        let phase = if t < self.ramp {
            // The angular speed is w s(u): the phase is w ramp times the
            // integral of s, (10/4)u^4 - (15/5)u^5 + (6/6)u^6.
            let u = t / self.ramp;
            w * self.ramp * (2.5 * u.powi(4) - 3.0 * u.powi(5) + u.powi(6))
        } else {
            w * (self.ramp * 0.5 + (t - self.ramp))
        };
        let r = self.radius * quintic(t / self.ramp.max(1e-9));
        let [cx, cy, cz] = self.centre;
        let [a, b, c] = self.orientation;
        [cx + r * phase.cos(), cy + r * phase.sin(), cz, a, b, c]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn starts_at_rest_at_the_centre_and_reaches_the_radius() {
        let c = Circle {
            centre: [0.0, 0.0, 0.5],
            radius: 0.1,
            period: 10.0,
            ramp: 2.0,
            orientation: [0.0; 3],
        };
        assert_eq!(c.pose(0.0)[..3], [0.0, 0.0, 0.5]);
        let p = c.pose(7.0);
        assert!(((p[0].powi(2) + p[1].powi(2)).sqrt() - 0.1).abs() < 1e-12);
        // Continuous phase at the end of the ramp.
        let (a, b) = (c.pose(2.0 - 1e-7), c.pose(2.0 + 1e-7));
        assert!((a[0] - b[0]).abs() < 1e-7 && (a[1] - b[1]).abs() < 1e-7);
        assert_eq!(quintic(0.5), 0.5);
    }
}
