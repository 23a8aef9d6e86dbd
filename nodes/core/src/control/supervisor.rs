//! A base's safety supervisor: it stops the base on the fleet's emergency
//! stop, on a tension above T_max or below T_min for longer than a trip
//! time, on a base tilted past a limit (its IMU), and on a lost bus.
//! Stopping means the winches hold and the drive stops; the stop latches
//! until the emergency stop is released (a trip whose cause remains trips
//! again after its time). The same code runs over the simulator and on the
//! hardware. A cable's low-tension trip is armed only once it has carried
//! T_min: a fleet starts from slack or held cables and pretensions them.

use serde::Serialize;

use crate::time::{Span, Stamp};

#[derive(Debug, Clone, PartialEq)]
pub struct SupervisorParams {
    /// Time out of [T_min, T_max] before a trip.
    pub trip_time: Span,
    /// Largest tilt of the base (roll or pitch from its IMU) [rad].
    pub tilt_limit: f64,
    /// Trip on tensions out of [T_min, T_max] (off: the e-stop, the tilt
    /// and the bus only).
    pub tension_trips: bool,
    /// Per cable, ids and bounds [N].
    pub cable_ids: Vec<u32>,
    pub t_min: Vec<f64>,
    pub t_max: Vec<f64>,
}

/// Why the base stopped.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub enum StopCause {
    EmergencyStop,
    TensionHigh {
        cable: u32,
        tension: f64,
        limit: f64,
    },
    TensionLow {
        cable: u32,
        tension: f64,
        limit: f64,
    },
    Tilt {
        angle: f64,
        limit: f64,
    },
    BusLost {
        why: String,
    },
}

impl std::fmt::Display for StopCause {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::EmergencyStop => write!(f, "emergency stop"),
            Self::TensionHigh {
                cable,
                tension,
                limit,
            } => write!(f, "cable_{cable} at {tension:.2} N, above T_max {limit} N"),
            Self::TensionLow {
                cable,
                tension,
                limit,
            } => write!(f, "cable_{cable} at {tension:.2} N, below T_min {limit} N"),
            Self::Tilt { angle, limit } => write!(
                f,
                "base tilted {:.1} deg, past {:.1} deg",
                angle.to_degrees(),
                limit.to_degrees()
            ),
            Self::BusLost { why } => write!(f, "bus lost: {why}"),
        }
    }
}

/// A stop and when it came.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Stop {
    pub at: Stamp,
    pub cause: StopCause,
    /// When it was released, if it was.
    pub released: Option<Stamp>,
}

#[derive(Debug, Clone)]
pub struct Supervisor {
    params: SupervisorParams,
    /// When each cable left the band, and whether its low trip is armed.
    out_since: Vec<Option<Stamp>>,
    armed: Vec<bool>,
    estop: bool,
    /// Every stop, the latest last (the base is stopped while its
    /// `released` is None).
    pub stops: Vec<Stop>,
}

impl Supervisor {
    pub fn new(params: SupervisorParams) -> Self {
        let n = params.cable_ids.len();
        Self {
            params,
            out_since: vec![None; n],
            armed: vec![false; n],
            estop: false,
            stops: Vec::new(),
        }
    }

    /// The cause of the stop in force, if any (the first of them).
    pub fn stopped(&self) -> Option<&StopCause> {
        self.stops
            .iter()
            .find(|s| s.released.is_none())
            .map(|s| &s.cause)
    }

    /// Records `cause`; true when it stopped the base now. A cause that
    /// comes while stopped is recorded too (once per kind), so that the
    /// summary tells everything that went wrong.
    fn stop(&mut self, cause: StopCause, now: Stamp) -> bool {
        let was_stopped = self.stopped().is_some();
        let known = self.stops.iter().any(|s| {
            s.released.is_none()
                && std::mem::discriminant(&s.cause) == std::mem::discriminant(&cause)
        });
        if !known {
            self.stops.push(Stop {
                at: now,
                cause,
                released: None,
            });
        }
        !was_stopped
    }

    /// The fleet's emergency stop (`/emergency_stop`): engaging stops the
    /// base; releasing it releases every stop in force. Returns the
    /// change: Some(true) stopped, Some(false) released.
    pub fn emergency_stop(&mut self, engaged: bool, now: Stamp) -> Option<bool> {
        let was = self.estop;
        self.estop = engaged;
        if engaged && !was {
            return self.stop(StopCause::EmergencyStop, now).then_some(true);
        }
        if !engaged && self.stopped().is_some() {
            for s in self.stops.iter_mut().filter(|s| s.released.is_none()) {
                s.released = Some(now);
            }
            self.out_since.iter_mut().for_each(|o| *o = None);
            return Some(false);
        }
        None
    }

    /// Forgets since when each cable is out of its band (a managed base's
    /// activation after a pause: those times are not the cables' now).
    pub fn rearm(&mut self) {
        self.out_since.iter_mut().for_each(|o| *o = None);
    }

    /// The load cells' readings [N]; true when they stopped the base now.
    pub fn tensions(&mut self, tensions: &[f64], now: Stamp) -> bool {
        let p = &self.params;
        if !p.tension_trips {
            return false;
        }
        let mut cause = None;
        for (k, &t) in tensions.iter().enumerate().take(p.t_min.len()) {
            if !t.is_finite() {
                continue;
            }
            if t >= p.t_min[k] {
                self.armed[k] = true;
            }
            let high = t > p.t_max[k];
            let low = self.armed[k] && t < p.t_min[k];
            if !(high || low) {
                self.out_since[k] = None;
                continue;
            }
            let since = *self.out_since[k].get_or_insert(now);
            if now - since >= p.trip_time && cause.is_none() {
                cause = Some(if high {
                    StopCause::TensionHigh {
                        cable: p.cable_ids[k],
                        tension: t,
                        limit: p.t_max[k],
                    }
                } else {
                    StopCause::TensionLow {
                        cable: p.cable_ids[k],
                        tension: t,
                        limit: p.t_min[k],
                    }
                });
            }
        }
        cause.is_some_and(|c| self.stop(c, now))
    }

    /// The base's orientation (IMU, quaternion x, y, z, w).
    pub fn orientation(&mut self, q: [f64; 4], now: Stamp) -> bool {
        let [x, y, z, w] = q;
        if !q.iter().all(|v| v.is_finite()) || x * x + y * y + z * z + w * w < 1e-12 {
            return false;
        }
        // The tilt: the angle between the base's z axis and the world's.
        let n = (x * x + y * y + z * z + w * w).sqrt();
        let (x, y) = (x / n, y / n);
        let cos_tilt = 1.0 - 2.0 * (x * x + y * y);
        let angle = cos_tilt.clamp(-1.0, 1.0).acos();
        let limit = self.params.tilt_limit;
        angle > limit && self.stop(StopCause::Tilt { angle, limit }, now)
    }

    /// The winches' bus stopped answering.
    pub fn bus_lost(&mut self, why: &str, now: Stamp) -> bool {
        self.stop(
            StopCause::BusLost {
                why: why.to_string(),
            },
            now,
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn at(s: f64) -> Stamp {
        Stamp::from_secs(s)
    }

    fn supervisor() -> Supervisor {
        Supervisor::new(SupervisorParams {
            trip_time: Span::from_secs(0.1),
            tilt_limit: 0.2,
            tension_trips: true,
            cable_ids: vec![3, 4],
            t_min: vec![0.5, 0.5],
            t_max: vec![5.0, 5.0],
        })
    }

    #[test]
    fn trips_latch_until_released_and_start_up_does_not_trip() {
        let mut s = supervisor();
        // Start-up: slack cables (0 N) for a second, then pretensioned.
        for k in 0..100 {
            assert!(!s.tensions(&[0.0, 0.01], at(k as f64 * 0.01)));
        }
        assert!(!s.tensions(&[2.0, 2.0], at(1.0)));
        // Cable 4 goes slack: it trips after the trip time, not before.
        assert!(!s.tensions(&[2.0, 0.1], at(1.01)));
        assert!(!s.tensions(&[2.0, 0.1], at(1.10)));
        assert!(s.tensions(&[2.0, 0.1], at(1.12)));
        assert!(matches!(
            s.stopped(),
            Some(StopCause::TensionLow { cable: 4, .. })
        ));
        // Latched: good tensions do not release it, the e-stop's release does.
        assert!(!s.tensions(&[2.0, 2.0], at(2.0)));
        assert!(s.stopped().is_some());
        assert_eq!(s.emergency_stop(false, at(2.5)), Some(false));
        assert_eq!(s.stopped(), None);
        // Over T_max: a spike shorter than the trip time is no trip.
        assert!(!s.tensions(&[6.0, 2.0], at(3.0)));
        assert!(!s.tensions(&[2.0, 2.0], at(3.05)));
        assert!(!s.tensions(&[6.0, 2.0], at(3.1)));
        assert!(s.tensions(&[6.0, 2.0], at(3.2)));
        assert_eq!(s.stops.len(), 2);
    }

    #[test]
    fn the_emergency_stop_tilt_and_bus_stop_the_base() {
        let mut s = supervisor();
        assert_eq!(s.emergency_stop(true, at(1.0)), Some(true));
        assert_eq!(s.stopped(), Some(&StopCause::EmergencyStop));
        assert_eq!(s.emergency_stop(true, at(1.5)), None);
        assert_eq!(s.emergency_stop(false, at(2.0)), Some(false));
        // 10 deg of roll: no trip at an 11.5 deg limit; 15 deg trips.
        let roll = |a: f64| [(0.5 * a).sin(), 0.0, 0.0, (0.5 * a).cos()];
        assert!(!s.orientation(roll(0.17), at(3.0)));
        assert!(s.orientation(roll(0.26), at(3.1)));
        assert!(matches!(s.stopped(), Some(StopCause::Tilt { .. })));
        s.emergency_stop(true, at(4.0));
        s.emergency_stop(false, at(4.1));
        assert!(s.bus_lost("no answer from id 2", at(5.0)));
        assert!(s.stopped().unwrap().to_string().contains("id 2"));
    }
}
