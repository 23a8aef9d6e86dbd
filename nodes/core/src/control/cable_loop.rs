//! The base's cable loop (length mode): takes the master's commands and turns
//! them into winch set-points. On a new command each cable moves from its
//! current set-point to the target over the command's control time (HTLCA
//! paper Sect. 2.4: the target is reached at the end of the control time);
//! the set-point is the paid-out length, the geometric length shortened by
//! the cable's stretch at the target tension. Bad or stale commands are
//! refused and the cables hold. With HTLCA (`with_htlca`) the set-points
//! also follow the TDA tensions (see `htlca`).

use super::htlca::{Htlca, HtlcaGains};

#[derive(Debug, Clone, PartialEq)]
pub struct Command {
    /// Time the master stamped it [s], same clock as `step`'s `now`.
    pub stamp: f64,
    pub sequence: u64,
    pub lengths: Vec<f64>,
    pub tensions: Vec<f64>,
    pub control_time: f64,
}

#[derive(Debug, Clone, PartialEq)]
pub enum Rejection {
    WrongSize {
        lengths: usize,
        tensions: usize,
        expected: usize,
    },
    NotFinite {
        cable: usize,
    },
    NonPositiveLength {
        cable: usize,
        length: f64,
    },
    Stale {
        age: f64,
        timeout: f64,
    },
    OutOfOrder {
        sequence: u64,
        last: u64,
    },
    BadControlTime(f64),
}

impl std::fmt::Display for Rejection {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::WrongSize {
                lengths,
                tensions,
                expected,
            } => {
                write!(
                    f,
                    "command has {lengths} lengths and {tensions} tensions for {expected} cables"
                )
            }
            Self::NotFinite { cable } => write!(f, "command for cable {cable} is not finite"),
            Self::NonPositiveLength { cable, length } => {
                write!(f, "cable {cable}: length {length} m is not positive")
            }
            Self::Stale { age, timeout } => {
                write!(f, "command is {age:.3} s old (timeout {timeout} s)")
            }
            Self::OutOfOrder { sequence, last } => {
                write!(f, "command {sequence} arrived after {last}")
            }
            Self::BadControlTime(t) => write!(f, "control time {t} s is not positive and finite"),
        }
    }
}

#[derive(Debug, Clone)]
pub struct CableLoop {
    /// Axial stiffness EA [N] of each cable for the stretch compensation
    /// (0 = rigid).
    ea: f64,
    timeout: f64,
    setpoint: Vec<f64>,
    start: Vec<f64>,
    target: Vec<f64>,
    elapsed: f64,
    duration: f64,
    last_sequence: Option<u64>,
    last_command_at: Option<f64>,
    pub target_tensions: Vec<f64>,
    /// HTLCA per cable (None = length-only, the paper's "W/O HTLCA").
    htlca: Option<Vec<Htlca>>,
    /// Load cell range [N]: readings outside it (or NaN) are refused.
    max_reading: f64,
    corrections: Vec<f64>,
    /// Tension readings refused so far (the loop then held its lengths).
    pub refused_readings: u64,
}

/// Why a tension reading was refused.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BadReading {
    pub cable: usize,
    pub value: f64,
}

impl CableLoop {
    /// `initial` = the winches' paid-out lengths at start (they hold there).
    pub fn new(initial: Vec<f64>, ea: f64, timeout: f64) -> Self {
        let n = initial.len();
        Self {
            ea,
            timeout,
            start: initial.clone(),
            target: initial.clone(),
            setpoint: initial,
            elapsed: 0.0,
            duration: 0.0,
            last_sequence: None,
            last_command_at: None,
            target_tensions: vec![0.0; n],
            htlca: None,
            max_reading: f64::INFINITY,
            corrections: vec![0.0; n],
            refused_readings: 0,
        }
    }

    /// Turns on HTLCA with these gains; readings above `max_reading` [N]
    /// (the load cell's full scale) are refused.
    pub fn with_htlca(mut self, gains: HtlcaGains, max_reading: f64) -> Self {
        self.htlca = Some(vec![Htlca::new(gains); self.setpoint.len()]);
        self.max_reading = max_reading;
        self
    }

    pub fn corrections(&self) -> &[f64] {
        &self.corrections
    }

    pub fn paid_out_for(&self, length: f64, tension: f64) -> f64 {
        if self.ea > 0.0 {
            self.ea * length / (self.ea + tension.max(0.0))
        } else {
            length
        }
    }

    /// Accepts or refuses a command received at `now`.
    pub fn command(&mut self, cmd: &Command, now: f64) -> Result<(), Rejection> {
        let n = self.setpoint.len();
        if cmd.lengths.len() != n || cmd.tensions.len() != n {
            return Err(Rejection::WrongSize {
                lengths: cmd.lengths.len(),
                tensions: cmd.tensions.len(),
                expected: n,
            });
        }
        if let Some(c) =
            (0..n).find(|&c| !(cmd.lengths[c].is_finite() && cmd.tensions[c].is_finite()))
        {
            return Err(Rejection::NotFinite { cable: c });
        }
        if let Some(c) = (0..n).find(|&c| cmd.lengths[c] <= 0.0) {
            return Err(Rejection::NonPositiveLength {
                cable: c,
                length: cmd.lengths[c],
            });
        }
        if !(cmd.control_time.is_finite() && cmd.control_time > 0.0) {
            return Err(Rejection::BadControlTime(cmd.control_time));
        }
        let age = now - cmd.stamp;
        if age > self.timeout {
            return Err(Rejection::Stale {
                age,
                timeout: self.timeout,
            });
        }
        if let Some(last) = self.last_sequence.filter(|&l| cmd.sequence <= l) {
            return Err(Rejection::OutOfOrder {
                sequence: cmd.sequence,
                last,
            });
        }
        self.last_sequence = Some(cmd.sequence);
        self.last_command_at = Some(now);
        self.start.clone_from(&self.setpoint);
        for c in 0..n {
            self.target[c] = self.paid_out_for(cmd.lengths[c], cmd.tensions[c]);
        }
        self.target_tensions.clone_from(&cmd.tensions);
        self.elapsed = 0.0;
        self.duration = cmd.control_time;
        Ok(())
    }

    /// True when no command arrived within the timeout: the loop holds.
    pub fn master_lost(&self, now: f64) -> bool {
        self.last_command_at.is_none_or(|t| now - t > self.timeout)
    }

    /// Advances by dt and returns the winch set-points (length only).
    pub fn step(&mut self, dt: f64) -> &[f64] {
        self.advance(dt);
        &self.setpoint
    }

    fn advance(&mut self, dt: f64) -> f64 {
        self.elapsed += dt;
        let u = if self.duration > 0.0 {
            (self.elapsed / self.duration).min(1.0)
        } else {
            1.0
        };
        for c in 0..self.setpoint.len() {
            self.setpoint[c] = self.start[c] + (self.target[c] - self.start[c]) * u;
        }
        u
    }

    /// Advances by dt with the measured tensions: with HTLCA on, the
    /// set-points get the tension correction scaled by the remaining share of
    /// the control time (Eq. 13). A reading that is NaN, negative or above
    /// the load cell's range makes the loop fall back to length hold for this
    /// step (and forget the PID history); it is returned for a diagnostic.
    pub fn step_with_tensions(&mut self, dt: f64, measured: &[f64]) -> Result<&[f64], BadReading> {
        let u = self.advance(dt);
        let max = self.max_reading;
        let Some(htlca) = self.htlca.as_mut() else {
            return Ok(&self.setpoint);
        };
        if self.last_sequence.is_none() {
            return Ok(&self.setpoint);
        }
        let n = self.setpoint.len();
        if let Some(c) = (0..n).find(|&c| {
            measured
                .get(c)
                .is_none_or(|t| !t.is_finite() || *t < 0.0 || *t > max)
        }) {
            self.refused_readings += 1;
            htlca.iter_mut().for_each(Htlca::reset);
            self.corrections.iter_mut().for_each(|x| *x = 0.0);
            return Err(BadReading {
                cable: c,
                value: measured.get(c).copied().unwrap_or(f64::NAN),
            });
        }
        let remaining = 1.0 - u;
        for c in 0..n {
            let corr = htlca[c].step(self.target_tensions[c] - measured[c], dt);
            self.corrections[c] = corr * remaining;
            self.setpoint[c] += self.corrections[c];
        }
        Ok(&self.setpoint)
    }

    pub fn setpoints(&self) -> &[f64] {
        &self.setpoint
    }

    pub fn last_sequence(&self) -> Option<u64> {
        self.last_sequence
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn cmd(seq: u64, stamp: f64, lengths: Vec<f64>) -> Command {
        let n = lengths.len();
        Command {
            stamp,
            sequence: seq,
            lengths,
            tensions: vec![2.0; n],
            control_time: 0.1,
        }
    }

    #[test]
    fn moves_to_the_target_over_the_control_time() {
        let mut l = CableLoop::new(vec![1.0, 1.0], 0.0, 0.5);
        l.command(&cmd(1, 0.0, vec![1.1, 0.9]), 0.0).unwrap();
        let half = l.step(0.05).to_vec();
        assert!((half[0] - 1.05).abs() < 1e-12 && (half[1] - 0.95).abs() < 1e-12);
        let end = l.step(0.1).to_vec();
        assert_eq!(end, vec![1.1, 0.9]);
    }

    #[test]
    fn stretch_compensation() {
        let l = CableLoop::new(vec![1.0], 1000.0, 0.5);
        assert!((l.paid_out_for(1.0, 10.0) - 1000.0 / 1010.0).abs() < 1e-12);
    }

    #[test]
    fn htlca_corrects_and_bad_readings_fall_back_to_length_hold() {
        let gains = HtlcaGains::for_stiffness(1000.0, 0.1);
        let mut l = CableLoop::new(vec![1.0], 0.0, 0.5).with_htlca(gains, 49.0);
        let c = Command {
            stamp: 0.0,
            sequence: 1,
            lengths: vec![1.0],
            tensions: vec![3.0],
            control_time: 1.0,
        };
        l.command(&c, 0.0).unwrap();
        // Tighter than the TDA tension: the cable is paid out.
        let sp = l.step_with_tensions(0.002, &[5.0]).unwrap()[0];
        assert!(sp > 1.0, "{sp}");
        for bad in [f64::NAN, -1.0, 60.0] {
            let e = l.step_with_tensions(0.002, &[bad]).unwrap_err();
            assert_eq!(e.cable, 0);
            assert_eq!(l.setpoints(), &[1.0], "length hold on {bad}");
        }
        assert_eq!(l.refused_readings, 3);
    }

    #[test]
    fn bad_commands_never_move_the_cables() {
        let mut l = CableLoop::new(vec![1.0, 1.0], 0.0, 0.2);
        let bad = [
            cmd(1, 0.0, vec![f64::NAN, 1.0]),
            cmd(1, 0.0, vec![1.0]),
            cmd(1, 0.0, vec![-1.0, 1.0]),
            cmd(1, -1.0, vec![1.2, 1.2]),
        ];
        for c in &bad {
            assert!(l.command(c, 0.0).is_err(), "{c:?}");
        }
        assert!(matches!(
            l.command(&bad[3], 0.0),
            Err(Rejection::Stale { .. })
        ));
        for _ in 0..100 {
            assert_eq!(l.step(0.01), &[1.0, 1.0]);
        }
        assert!(l.master_lost(1.0));
        l.command(&cmd(5, 1.0, vec![1.2, 1.2]), 1.0).unwrap();
        assert!(matches!(
            l.command(&cmd(4, 1.0, vec![1.2, 1.2]), 1.0),
            Err(Rejection::OutOfOrder { .. })
        ));
        assert!(!l.master_lost(1.1));
    }
}
