//! The base's cable loop (length mode): takes the master's commands and turns
//! them into winch set-points. Each command's target is reached at the end
//! of its control time ([HTLCA Sect. 2.4]): from where the cables are for a
//! first command, and through the earlier targets at their due times in a
//! stream; the set-point is the paid-out length, the geometric length shortened by
//! the cable's stretch at the target tension. Bad or stale commands are
//! refused and the cables hold. With HTLCA (`with_htlca`) the set-points
//! also follow the TDA tensions (see `htlca`).

use std::collections::VecDeque;

use super::assumed_pose::{Assumed, AssumedPoses};
use super::htlca::{Htlca, HtlcaGains};
use crate::time::{Span, Stamp};

#[derive(Debug, Clone, PartialEq)]
pub struct Command {
    /// Time the master stamped it, same clock as `command`'s `now`.
    pub stamp: Stamp,
    pub sequence: u64,
    pub lengths: Vec<f64>,
    pub tensions: Vec<f64>,
    pub control_time: f64,
    /// The master's time from which a base drives its path (None: not
    /// yet; see `MasterParams::drive_settle_time`).
    pub drive_from: Option<Stamp>,
    /// Where the master had the base for these lengths, and their
    /// gradients there (None: a parked base's).
    pub assumed: Option<Assumed>,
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
    TensionOutOfRange {
        cable: usize,
        tension: f64,
        max: f64,
    },
    TooFast {
        cable: usize,
        speed: f64,
        max: f64,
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
    /// The assumed base pose or gradients: not finite, or not one per cable.
    BadAssumedPose,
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
            Self::TensionOutOfRange {
                cable,
                tension,
                max,
            } => {
                write!(
                    f,
                    "cable {cable}: target tension {tension} N is outside [0, {max}] N"
                )
            }
            Self::TooFast { cable, speed, max } => {
                write!(
                    f,
                    "cable {cable}: the move needs {speed:.3} m/s, the winch does {max} m/s"
                )
            }
            Self::Stale { age, timeout } => write!(
                f,
                "command stamp is {age:.3} s off the base's clock (timeout {timeout} s)"
            ),
            Self::OutOfOrder { sequence, last } => {
                write!(f, "command {sequence} arrived after {last}")
            }
            Self::BadControlTime(t) => write!(f, "control time {t} s is not finite or below 1 ms"),
            Self::BadAssumedPose => write!(
                f,
                "base_pose is not 3 finite values or length_gradient not 3 per cable"
            ),
        }
    }
}

/// The paid-out (unstretched) length that gives a cable of axial stiffness
/// `ea` [N] the geometric `length` at `tension`: tau = EA (l - L0) / L0.
/// `ea` = 0 means rigid.
pub fn paid_out(ea: f64, length: f64, tension: f64) -> f64 {
    if ea > 0.0 {
        ea * length / (ea + tension.max(0.0))
    } else {
        length
    }
}

/// Shortest control time accepted [s]: anything shorter is a step command.
const MIN_CONTROL_TIME: f64 = 1e-3;

/// How far past a command's due time the set-point follows the master's
/// rate [s]: a few lost commands, not a silent master (that is the
/// timeout's).
const MAX_EXTRAPOLATION: f64 = 0.1;

#[derive(Debug, Clone)]
pub struct CableLoop {
    /// Axial stiffness EA [N] of each cable for the stretch compensation
    /// (0 = rigid).
    ea: f64,
    timeout: Span,
    /// Largest target tension accepted [N] and winch speed [m/s].
    max_tension: f64,
    max_speed: f64,
    /// The length-only set-point: through the targets at their due times,
    /// then on at the master's rate; the HTLCA correction is added on top
    /// and never fed back into it.
    nominal: Vec<f64>,
    setpoint: Vec<f64>,
    /// The nominal set-points before the last step, and their rate over it
    /// [m/s]: what a winch driver plays its goal on by between commands
    /// (`setpoint_rates`). The stream's rate, not the HTLCA correction's:
    /// that one is the load cells' noise through the PI (5.5 mm/s rms
    /// on the default scenario), and played on through a 40 ms stall of
    /// the base it moved the winches by 0.2 mm, 0.2 N on those cables.
    before: Vec<f64>,
    setpoint_rate: Vec<f64>,
    /// Time passed without a step since the last (`pass_time`) [s].
    passed: f64,
    /// The loop's own time (the sum of its steps' dt and the time passed
    /// in stalls, `pass_time`) [s].
    clock: f64,
    /// Where the set-point's current segment starts (clock time, lengths):
    /// the last target passed at its due time, or where the cables were
    /// when a fresh stream began.
    from: (f64, Vec<f64>),
    /// The targets not yet due, by due time (clock time, lengths). A stream
    /// of commands, each due a control time after its stamp, is played back
    /// target by target. Restarting the interpolation of [HTLCA Sect. 2.4]
    /// from the set-point on every command made a first-order lag of one
    /// control time, which rounded every reversal of a driving base
    /// (docs/EXPERIMENTS.md).
    pending: VecDeque<(f64, Vec<f64>)>,
    /// Time constant of the playback's smoothing [s] (0 = exact).
    smoothing: f64,
    /// How far the set-point leads the stream [s]: the winch servo's lag.
    lead: f64,
    elapsed: f64,
    /// Rate of the master's targets between the last two commands [m/s]:
    /// once a target is due and no newer command has come, the set-point
    /// follows it (a late or lost command does not stop the cables while
    /// the others move on).
    rate: Vec<f64>,
    /// The last accepted command's stamp (its targets: the queue's last, or
    /// `from` once all are passed).
    last_stamp: Option<Stamp>,
    /// HTLCA works this long after a command's arrival [s] (the stream is
    /// live); past it the correction is frozen (see `command`).
    live_for: f64,
    last_sequence: Option<u64>,
    last_command_at: Option<Stamp>,
    /// Recent intervals between accepted commands [s] (newest last).
    intervals: Vec<f64>,
    pub target_tensions: Vec<f64>,
    /// HTLCA per cable (None = length-only, the paper's "W/O HTLCA").
    htlca: Option<Vec<Htlca>>,
    /// Load cell range [N]: readings above it (or NaN, or below
    /// -1 % of it) are refused; small negatives (noise at slack) read as 0.
    max_reading: f64,
    /// The correction currently applied on top of the nominal set-point [m].
    corrections: Vec<f64>,
    /// The base's wheel speed [m/s], for HTLCA's drive feed-forward.
    drive_speed: f64,
    /// The targets' assumed base poses: the set-points move by where the
    /// base is against them.
    assumed: AssumedPoses,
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
    pub fn new(initial: Vec<f64>, ea: f64, timeout: Span) -> Self {
        let n = initial.len();
        Self {
            ea,
            timeout,
            max_tension: f64::INFINITY,
            max_speed: f64::INFINITY,
            clock: 0.0,
            from: (0.0, initial.clone()),
            pending: VecDeque::new(),
            smoothing: 0.0,
            lead: 0.0,
            nominal: initial.clone(),
            before: initial.clone(),
            setpoint: initial,
            setpoint_rate: vec![0.0; n],
            passed: 0.0,
            elapsed: 0.0,
            rate: vec![0.0; n],
            last_stamp: None,
            live_for: 0.0,
            last_sequence: None,
            last_command_at: None,
            intervals: Vec::new(),
            target_tensions: vec![0.0; n],
            htlca: None,
            max_reading: f64::INFINITY,
            corrections: vec![0.0; n],
            drive_speed: 0.0,
            assumed: AssumedPoses::default(),
            refused_readings: 0,
        }
    }

    /// Refuse commands whose tensions exceed `max_tension` [N] or whose move
    /// needs more than `max_speed` [m/s] of a winch.
    pub fn with_limits(mut self, max_tension: f64, max_speed: f64) -> Self {
        self.max_tension = max_tension;
        self.max_speed = max_speed;
        self
    }

    /// Plays the stream back looking `smoothing` [s] ahead through a
    /// low-pass of that time constant (0 = exactly).
    pub fn with_smoothing(mut self, smoothing: f64) -> Self {
        self.smoothing = smoothing.max(0.0);
        self
    }

    /// Leads the set-point by the winch's position servo lag [s]. A
    /// first-order servo trails a ramp by its time constant: each cable
    /// would lag its target by rate x lag, and the error flips with every
    /// reversal of a driving base. At 0.1 m/s and 10 ms that is 1 mm, 4 N
    /// on a 4000 N/m cable (docs/EXPERIMENTS.md).
    pub fn with_lead(mut self, lag: f64) -> Self {
        self.lead = lag.max(0.0);
        self
    }

    /// Turns on HTLCA with these gains; readings above `max_reading` [N]
    /// (the load cell's full scale) are refused.
    pub fn with_htlca(mut self, gains: HtlcaGains, max_reading: f64) -> Self {
        self.htlca = Some(vec![Htlca::new(gains); self.setpoint.len()]);
        self.max_reading = max_reading;
        self
    }

    /// New HTLCA gains while running (bumpless, [`Htlca::retune`]).
    pub fn retune_htlca(&mut self, gains: HtlcaGains) {
        for h in self.htlca.iter_mut().flatten() {
            h.retune(gains);
        }
    }

    /// Holds the winches at these paid-out lengths (their measured state at
    /// start-up: a base node that restarts mid-run must not drive them back
    /// to its power-on lengths). Ignored once a command was accepted.
    pub fn hold_at(&mut self, paid_out: &[f64]) {
        if self.last_sequence.is_some() || paid_out.len() != self.setpoint.len() {
            return;
        }
        for v in [&mut self.nominal, &mut self.setpoint, &mut self.before] {
            v.copy_from_slice(paid_out);
        }
        self.setpoint_rate.iter_mut().for_each(|r| *r = 0.0);
        self.from = (self.clock, paid_out.to_vec());
        self.pending.clear();
        self.assumed.clear(self.clock);
    }

    /// The base's estimate now (pose, v [m/s], w [rad/s]): the set-points
    /// move by where it is against where the master had it.
    pub fn set_base(&mut self, pose: crate::model::PlanarPose, v: f64, w: f64) {
        self.assumed.set_base(pose, v, w);
    }

    /// The base's wheel speed [m/s] from now on (0: parked or unknown).
    pub fn set_drive_speed(&mut self, speed: f64) {
        self.drive_speed = speed;
    }

    pub fn corrections(&self) -> &[f64] {
        &self.corrections
    }

    pub fn paid_out_for(&self, length: f64, tension: f64) -> f64 {
        paid_out(self.ea, length, tension)
    }

    /// Accepts or refuses a command received at `now`.
    pub fn command(&mut self, cmd: &Command, now: Stamp) -> Result<(), Rejection> {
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
        if let Some(c) =
            (0..n).find(|&c| cmd.tensions[c] < 0.0 || cmd.tensions[c] > self.max_tension)
        {
            return Err(Rejection::TensionOutOfRange {
                cable: c,
                tension: cmd.tensions[c],
                max: self.max_tension,
            });
        }
        if !(cmd.control_time.is_finite() && cmd.control_time >= MIN_CONTROL_TIME) {
            return Err(Rejection::BadControlTime(cmd.control_time));
        }
        if cmd.assumed.as_ref().is_some_and(|a| {
            a.gradient.len() != n
                || !(a.pose.iter().chain(a.gradient.iter().flatten())).all(|v| v.is_finite())
        }) {
            return Err(Rejection::BadAssumedPose);
        }
        // Too old, or from the future (a clock off by more than the timeout).
        let age = now - cmd.stamp;
        if age.abs() > self.timeout {
            return Err(Rejection::Stale {
                age: age.secs(),
                timeout: self.timeout.secs(),
            });
        }
        // After the master was lost, a restarted master may count from 1 again.
        let new_session = self.master_lost(now);
        if let Some(last) = self
            .last_sequence
            .filter(|&l| cmd.sequence <= l && !new_session)
        {
            return Err(Rejection::OutOfOrder {
                sequence: cmd.sequence,
                last,
            });
        }
        let target: Vec<f64> = (0..n)
            .map(|c| self.paid_out_for(cmd.lengths[c], cmd.tensions[c]))
            .collect();
        // A fresh HTLCA loop takes the distance from where its winches
        // stand to the first target as its correction (below), if within
        // the correction's bound: they do not move, so it is no speed.
        let bumpless = new_session
            && self.last_sequence.is_none()
            && self.htlca.as_ref().is_some_and(|h| {
                (0..n).all(|c| (self.setpoint[c] - target[c]).abs() <= h[c].gains.output_limit)
            });
        for (c, t) in target.iter().enumerate().filter(|_| !bumpless) {
            let speed = (t - self.nominal[c]).abs() / cmd.control_time;
            if speed > self.max_speed {
                return Err(Rejection::TooFast {
                    cable: c,
                    speed,
                    max: self.max_speed,
                });
            }
        }
        let frozen = self.elapsed >= self.live_for;
        if let Some(h) = self.htlca.as_mut() {
            if bumpless {
                // A fresh loop takes over winches where they stand: a
                // restarted node's hold the last process's correction, and
                // at the fleet's start-up the master sends the plan's
                // lengths (off the measured ones by the bases' placement
                // errors) and ramps only the tensions. Bumpless, that
                // difference to the first target is its starting
                // correction.
                for c in 0..n {
                    h[c].preset(self.setpoint[c] - target[c]);
                    self.nominal[c] = target[c];
                }
            } else if frozen {
                // Back after a silence: the tension error's rate is not
                // taken across it.
                h.iter_mut().for_each(Htlca::resume);
            }
        }
        if let Some(prev) = self.last_command_at.filter(|_| !new_session) {
            if self.intervals.len() == 50 {
                self.intervals.remove(0);
            }
            self.intervals.push((now - prev).secs());
        }
        // The master's targets move at this rate (stamps of consecutive
        // commands; none across a silence).
        // The time since the command before, while streaming.
        let gap = match self.last_stamp.filter(|_| !new_session) {
            Some(stamp)
                if (cmd.stamp - stamp).secs() >= MIN_CONTROL_TIME
                    && cmd.stamp - stamp <= self.timeout =>
            {
                let (gap, max) = ((cmd.stamp - stamp).secs(), self.max_speed);
                let last = self.pending.back().map_or(&self.from.1, |(_, t)| t);
                for ((rate, new), old) in self.rate.iter_mut().zip(&target).zip(last) {
                    *rate = ((new - old) / gap).clamp(-max, max);
                }
                Some(gap)
            }
            _ => {
                self.rate.iter_mut().for_each(|r| *r = 0.0);
                None
            }
        };
        let streaming = gap.is_some();
        self.last_stamp = Some(cmd.stamp);
        // Due at stamp + control time: a command delayed by the link is
        // reached sooner, one already late is followed at its rate from
        // where it should be by now. Without a rate (the first command, or
        // after a silence) it is never reached in under half its control
        // time.
        let mut reach_in = cmd.control_time - age.secs();
        if self.rate.iter().all(|r| *r == 0.0) {
            reach_in = reach_in.max(0.5 * cmd.control_time);
        }
        self.last_sequence = Some(cmd.sequence);
        self.last_command_at = Some(now);
        // A stream's target joins the queue (superseding any due later);
        // a first command, or one after every target has passed (a
        // silence), starts from where the set-point is now.
        let due = self.clock + reach_in;
        while self.pending.back().is_some_and(|(t, _)| *t >= due) {
            self.pending.pop_back();
        }
        let restart = !streaming || self.pending.is_empty();
        if restart {
            self.pending.clear();
            self.from = (self.clock, self.nominal.clone());
        }
        self.pending.push_back((due, target));
        (self.assumed).command(due, cmd.assumed.as_ref(), restart, gap, self.clock);
        self.target_tensions.clone_from(&cmd.tensions);
        self.elapsed = 0.0;
        // [HTLCA Eq. 13] scales the correction by the remaining share of the control
        // time, so the length converges to the master's at its end. Applied
        // to every command of a stream, that share restarts at 1 on each
        // arrival: the correction would saw by one gap / t_c, and with a
        // jittery link at random (measured in docs/EXPERIMENTS.md). So the
        // correction is held while the stream goes on (the next command is
        // expected within 1.5x the longest recent gap, at least the control
        // time) and frozen once it stops: the cables hold where they are.
        // Scaling it out then (converging to the master's length) moved the
        // winches by the whole correction after the master had gone silent,
        // in one control time: cables went slack for 5-16 ms when the fleet
        // stopped (docs/EXPERIMENTS.md). Both are deviations from the paper.
        self.live_for =
            (1.5 * self.intervals.iter().copied().fold(0.0, f64::max)).max(cmd.control_time);
        Ok(())
    }

    /// True when no command arrived within the timeout: the loop holds.
    pub fn master_lost(&self, now: Stamp) -> bool {
        self.last_command_at.is_none_or(|t| now - t > self.timeout)
    }

    /// Advances by dt and returns the winch set-points (length only).
    pub fn step(&mut self, dt: f64) -> &[f64] {
        self.advance(dt);
        self.setpoint.clone_from(&self.nominal);
        self.note_rate(dt);
        &self.setpoint
    }

    /// The nominal set-points' rate over the last step [m/s], at most the
    /// winch speed: what a driver plays the goal on by until the next
    /// command comes (zero while holding; the HTLCA correction stands).
    pub fn setpoint_rates(&self) -> &[f64] {
        &self.setpoint_rate
    }

    /// The nominal set-points' rate over the step and the time passed
    /// before it (a stall's: the set-point moved over all of it, and the
    /// goal's rate over the bounded dt alone would overshoot).
    fn note_rate(&mut self, dt: f64) {
        let max = self.max_speed;
        let dt = dt + std::mem::take(&mut self.passed);
        for ((r, s), b) in self
            .setpoint_rate
            .iter_mut()
            .zip(&self.nominal)
            .zip(&self.before)
        {
            *r = if dt > 0.0 {
                ((s - b) / dt).clamp(-max, max)
            } else {
                0.0
            };
        }
    }

    /// Lets `time` [s] pass on the loop's clock without a step: the part
    /// of a stalled period its step's bounded dt leaves out (the base
    /// process starved of CPU). The targets queued are due on the master's
    /// clock, and the winches played the goal on through the stall: a
    /// clock that lost the time stepped the set-point back by it and
    /// trailed the stream for a control time after each stall (a base
    /// starved 5-40 ms every 50-350 ms, in process: the spiral's EE 1.08 /
    /// 2.42 mm off, 0.93 / 1.80 mm with the time passed alone;
    /// docs/TASKS.md).
    pub fn pass_time(&mut self, time: f64) {
        if time.is_finite() && time > 0.0 {
            self.elapsed += time;
            self.clock += time;
            self.passed += time;
        }
    }

    /// Advances the nominal set-point.
    fn advance(&mut self, dt: f64) {
        self.before.clone_from(&self.nominal);
        if dt.is_finite() && dt > 0.0 {
            self.elapsed += dt;
            self.clock += dt;
        }
        // Looking `smoothing` ahead through a low-pass of that time
        // constant: a corner is rounded by it and the targets' noise is
        // filtered. The low-pass below, stepped by dt, lags a ramp by
        // tau - dt, so the set-point leads by one step: the step the winch
        // takes to act on it (at 60 ms, over seeds 1-4, 11 and 21, this
        // gave 0.025 N parked against 0.028 N with no lead), and by `lead`,
        // the servo's lag (`with_lead`).
        let tau = self.smoothing;
        let look = self.clock + tau + self.lead;
        while self.pending.front().is_some_and(|(t, _)| *t <= look) {
            self.from = self.pending.pop_front().expect("a pending target");
        }
        self.assumed.pass(look);
        let (t0, from) = (self.from.0, &self.from.1);
        let past_due = (look - t0).clamp(0.0, MAX_EXTRAPOLATION);
        // Never faster than the winch: a command already late on arrival
        // must not make the set-point jump.
        let step = if self.max_speed.is_finite() {
            self.max_speed * dt.max(0.0)
        } else {
            f64::INFINITY
        };
        for c in 0..self.nominal.len() {
            let wanted = match self.pending.front() {
                Some((t1, to)) if *t1 > t0 => {
                    let s = ((look - t0) / (t1 - t0)).clamp(0.0, 1.0);
                    from[c] + (to[c] - from[c]) * s
                }
                Some((_, to)) => to[c],
                None => from[c] + self.rate[c] * past_due,
            } + self.assumed.shift(c, look, look - self.clock, past_due);
            let now = self.nominal[c];
            let wanted = if tau > 0.0 && dt > 0.0 {
                now + (wanted - now) * (dt / tau).min(1.0)
            } else {
                wanted
            };
            self.nominal[c] = now + (wanted - now).clamp(-step, step);
        }
    }

    /// Advances by dt keeping the current correction as it is: for when no
    /// valid tension reading is at hand (stale or refused).
    pub fn step_holding(&mut self, dt: f64) -> &[f64] {
        self.advance(dt);
        for c in 0..self.setpoint.len() {
            self.setpoint[c] = self.nominal[c] + self.corrections[c];
        }
        self.note_rate(dt);
        &self.setpoint
    }

    /// Advances by dt with the measured tensions: with HTLCA on, the
    /// set-point is the nominal one plus the tension correction, which
    /// works while commands stream and is frozen once they stop (see
    /// `command`). A reading that is NaN,
    /// above the load cell's range or clearly negative freezes the correction
    /// (the cables hold where they are) and is returned for a diagnostic.
    pub fn step_with_tensions(&mut self, dt: f64, measured: &[f64]) -> Result<&[f64], BadReading> {
        let stepped = self.correct(dt, measured);
        self.note_rate(dt);
        stepped.map(|()| &self.setpoint[..])
    }

    fn correct(&mut self, dt: f64, measured: &[f64]) -> Result<(), BadReading> {
        self.advance(dt);
        let n = self.setpoint.len();
        let max = self.max_reading;
        let floor = -0.01 * max;
        let commanded = self.last_sequence.is_some();
        let Some(htlca) = self.htlca.as_mut().filter(|_| commanded) else {
            self.setpoint.clone_from(&self.nominal);
            return Ok(());
        };
        if let Some(c) = (0..n).find(|&c| {
            measured
                .get(c)
                .is_none_or(|t| !t.is_finite() || *t < floor || *t > max)
        }) {
            self.refused_readings += 1;
            for k in 0..n {
                self.setpoint[k] = self.nominal[k] + self.corrections[k];
            }
            return Err(BadReading {
                cable: c,
                value: measured.get(c).copied().unwrap_or(f64::NAN),
            });
        }
        // HTLCA works while the stream is live; once it stops the target
        // tensions are stale and the correction stays as it is (the
        // integral too, for when commands resume).
        let live = self.elapsed < self.live_for && dt > 0.0;
        for c in 0..n {
            if live {
                self.corrections[c] = htlca[c].step_driving(
                    self.target_tensions[c],
                    measured[c],
                    self.drive_speed,
                    dt,
                );
            }
            self.setpoint[c] = self.nominal[c] + self.corrections[c];
        }
        Ok(())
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

    fn at(s: f64) -> Stamp {
        Stamp::from_secs(s)
    }

    /// One cable held at 1 m, HTLCA on for a 1000 N/m cable.
    fn htlca_loop() -> CableLoop {
        let gains =
            HtlcaGains::for_stiffness(1000.0, 0.1, super::super::htlca::DEFAULT_MAX_CORRECTION);
        CableLoop::new(vec![1.0], 0.0, Span::from_secs(0.5)).with_htlca(gains, 49.0)
    }

    /// A one-cable command: `length` at 3 N.
    fn one(seq: u64, stamp: f64, length: f64, control_time: f64) -> Command {
        Command {
            stamp: at(stamp),
            sequence: seq,
            lengths: vec![length],
            tensions: vec![3.0],
            control_time,
            drive_from: None,
            assumed: None,
        }
    }

    fn cmd(seq: u64, stamp: f64, lengths: Vec<f64>) -> Command {
        let n = lengths.len();
        Command {
            stamp: at(stamp),
            sequence: seq,
            lengths,
            tensions: vec![2.0; n],
            control_time: 0.1,
            drive_from: None,
            assumed: None,
        }
    }

    /// A base driving away from its cable's anchor at 50 mm/s (the length
    /// grows as it does, dL/dx = 1), blocked at 1 s: the master, not yet
    /// aware, streams the lengths of a base that drives on. With the
    /// assumed poses the set-point stays where the base stands (within
    /// 0.3 mm from 40 ms after the stall); without, it runs 10 mm on by
    /// 1.2 s.
    #[test]
    fn a_blocked_base_keeps_its_lengths_where_it_stands() {
        let (speed, dt) = (0.05, 0.002);
        let run = |assumed: bool| {
            let mut l = CableLoop::new(vec![1.0], 0.0, Span::from_secs(0.5)).with_smoothing(0.02);
            let (mut worst, mut at_end) = (0.0f64, 0.0);
            for k in 0..600 {
                let t = k as f64 * dt;
                let (x, v) = if t < 1.0 {
                    (speed * t, speed)
                } else {
                    (speed, 0.0)
                };
                l.set_base(crate::model::PlanarPose::new(x, 0.0, 0.0), v, 0.0);
                if k % 5 == 0 {
                    let due = speed * (t + 0.1);
                    let c = Command {
                        stamp: at(t),
                        sequence: k as u64 / 5 + 1,
                        lengths: vec![1.0 + due],
                        tensions: vec![0.0],
                        control_time: 0.1,
                        drive_from: None,
                        assumed: assumed.then(|| Assumed {
                            pose: [due, 0.0, 0.0],
                            gradient: vec![[1.0, 0.0, 0.0]],
                        }),
                    };
                    l.command(&c, at(t)).unwrap();
                }
                let sp = l.step(dt)[0];
                if t > 1.04 {
                    worst = worst.max((sp - (1.0 + x)).abs());
                }
                at_end = sp;
            }
            (worst, at_end)
        };
        let (with, end) = run(true);
        assert!(with < 3e-4, "{with}");
        assert!((end - 1.05).abs() < 1e-4, "{end}");
        let (without, _) = run(false);
        assert!(without > 9e-3, "{without}");
        // A gradient for another number of cables, or not finite, is refused.
        let mut l = CableLoop::new(vec![1.0], 0.0, Span::from_secs(0.5));
        let mut bad = one(1, 0.0, 1.0, 0.1);
        bad.assumed = Some(Assumed {
            pose: [0.0, f64::NAN, 0.0],
            gradient: vec![[1.0, 0.0, 0.0]],
        });
        assert_eq!(l.command(&bad, at(0.0)), Err(Rejection::BadAssumedPose));
        bad.assumed = Some(Assumed {
            pose: [0.0; 3],
            gradient: vec![],
        });
        assert_eq!(l.command(&bad, at(0.0)), Err(Rejection::BadAssumedPose));
    }

    /// The set-points' rate over each step: the move's 1 m/s and -1 m/s
    /// (0.1 m over 0.1 s), zero once there and after `hold_at`.
    #[test]
    fn the_set_points_rate_is_their_move_over_the_step() {
        let mut l = CableLoop::new(vec![1.0, 1.0], 0.0, Span::from_secs(0.5));
        l.command(&cmd(1, 0.0, vec![1.1, 0.9]), at(0.0)).unwrap();
        assert_eq!(l.setpoint_rates(), &[0.0, 0.0]);
        l.step(0.01);
        let r = l.setpoint_rates().to_vec();
        assert!(
            (r[0] - 1.0).abs() < 1e-9 && (r[1] + 1.0).abs() < 1e-9,
            "{r:?}"
        );
        l.step(0.2);
        l.step(0.01);
        assert_eq!(l.setpoint_rates(), &[0.0, 0.0]);
        let mut fresh = CableLoop::new(vec![1.0, 1.0], 0.0, Span::from_secs(0.5));
        fresh.step(0.01);
        fresh.hold_at(&[1.2, 0.8]);
        assert_eq!(fresh.setpoint_rates(), &[0.0, 0.0]);
        fresh.step(0.01);
        assert_eq!(fresh.setpoint_rates(), &[0.0, 0.0]);
    }

    #[test]
    fn moves_to_the_target_over_the_control_time() {
        let mut l = CableLoop::new(vec![1.0, 1.0], 0.0, Span::from_secs(0.5));
        l.command(&cmd(1, 0.0, vec![1.1, 0.9]), at(0.0)).unwrap();
        let half = l.step(0.05).to_vec();
        assert!((half[0] - 1.05).abs() < 1e-12 && (half[1] - 0.95).abs() < 1e-12);
        let end = l.step(0.1).to_vec();
        assert_eq!(end, vec![1.1, 0.9]);
    }

    #[test]
    fn a_stream_is_played_back_through_its_targets_due_times() {
        // A base that drives out and back: the cable's length L(t) ramps
        // at 20 mm/s and reverses at 1 s. The master streams at 100 Hz,
        // each command due 0.1 s after its stamp (L then).
        let path = |t: f64| 1.0 + 0.02 * t.min(2.0 - t);
        let run = |smoothing: f64, lag: f64| {
            let mut l = CableLoop::new(vec![path(0.1)], 0.0, Span::from_secs(0.5))
                .with_smoothing(smoothing)
                .with_lead(lag);
            let (dt, mut worst_corner, mut worst_ramp) = (0.002, 0.0f64, 0.0f64);
            for k in 0..1000 {
                let t = k as f64 * dt;
                if k % 5 == 0 {
                    let c = Command {
                        stamp: at(t),
                        sequence: k as u64 / 5 + 1,
                        lengths: vec![path(t + 0.1)],
                        tensions: vec![0.0],
                        control_time: 0.1,
                        drive_from: None,
                        assumed: None,
                    };
                    l.command(&c, at(t)).unwrap();
                }
                // With smoothing the set-point leads by one step, and by
                // the servo's lag.
                let lead = if smoothing > 0.0 { 2.0 * dt } else { dt } + lag;
                let error = (l.step(dt)[0] - path(t + lead)).abs();
                if t > 0.5 {
                    if (t - 1.0).abs() < 0.5 {
                        worst_corner = worst_corner.max(error);
                    } else {
                        worst_ramp = worst_ramp.max(error);
                    }
                }
            }
            (worst_corner, worst_ramp)
        };
        // Exactly on the path, corner and all.
        let (corner, ramp) = run(0.0, 0.0);
        assert!(corner < 1e-9 && ramp < 1e-9, "{corner} {ramp}");
        // Ahead by a 10 ms servo lag, corner and all.
        let (corner, ramp) = run(0.0, 0.01);
        assert!(corner < 1e-9 && ramp < 1e-9, "{corner} {ramp}");
        // Smoothed over 60 ms: no lag on the ramps, the corner rounded by
        // the rate's change x the time constant / e (0.9 mm; restarting on
        // every command rounded it by a control time: 1.5 mm).
        let (corner, ramp) = run(0.06, 0.0);
        assert!(ramp < 1e-6, "{ramp}");
        assert!(corner < 0.4 * 0.04 * 0.06, "{corner}");
        let (_, ramp) = run(0.02, 0.01);
        assert!(ramp < 1e-6, "{ramp}");
    }

    /// A ramp streamed at 100 Hz to a loop stepped at 500 Hz that stalls
    /// 40 ms every 0.2 s (its process starved of CPU), stepped then with
    /// its dt bounded to 10 ms as the base does: with the rest of each
    /// stall passed on its clock the set-point stays on the stream; without,
    /// it steps back by the 30 ms lost and trails the queued targets by as
    /// much for a control time.
    #[test]
    fn a_stalled_loop_stays_on_the_stream() {
        let path = |t: f64| 1.0 + 0.02 * t;
        let run = |pass: bool| {
            let mut l = CableLoop::new(vec![path(0.1)], 0.0, Span::from_secs(0.5));
            let (mut t, mut last, mut next_cmd, mut seq) = (0.0f64, 0.0, 0.0, 0);
            let (mut worst, mut sum, mut n) = (0.0f64, 0.0, 0);
            while t < 2.0 {
                // Commands stamped when sent; a stalled base takes the
                // newest on waking.
                if t >= next_cmd {
                    let stamp = (t * 100.0).floor() / 100.0;
                    seq += 1;
                    l.command(&one(seq, stamp, path(stamp + 0.1), 0.1), at(t))
                        .unwrap();
                    next_cmd = stamp + 0.01;
                }
                let elapsed: f64 = t - last;
                let dt = elapsed.min(0.01);
                if pass {
                    l.pass_time(elapsed - dt);
                }
                let sp = l.step(dt)[0];
                if t > 0.5 {
                    let e = (sp - path(t + 0.002)).abs();
                    worst = worst.max(e);
                    sum += e;
                    n += 1;
                }
                last = t;
                let in_period = t % 0.2;
                t += if (0.1..0.102).contains(&in_period) {
                    0.04
                } else {
                    0.002
                };
            }
            (worst, sum / n as f64)
        };
        // Off by the step's lead at most, but for the stall's own jump
        // (20 mm/s x 40 ms): 0.11 mm on average.
        let (worst, mean) = run(true);
        assert!(
            worst < 1e-6 + 0.02 * 0.04 && mean < 0.15e-3,
            "{worst} {mean}"
        );
        // 30 ms lost, 0.6 mm behind after each stall: 0.36 mm on average.
        let (_, mean) = run(false);
        assert!(mean > 0.3e-3, "{mean}");
    }

    /// With HTLCA the set-points move by the correction too, but what a
    /// driver plays the goal on by is the stream's rate: the correction is
    /// the load cells' noise through the PI.
    #[test]
    fn the_rate_played_on_is_the_streams_not_the_corrections() {
        let mut l = htlca_loop();
        let mut noise = 0.0f64;
        for k in 0..100u64 {
            let t = k as f64 * 0.01;
            l.command(&one(k + 1, t, 1.0 + 0.01 * (t + 0.1), 0.1), at(t))
                .unwrap();
            for j in 0..5 {
                // Readings 0.3 N either side of the target, flipping.
                noise = if (k * 5 + j) % 2 == 0 { 0.3 } else { -0.3 };
                let before = l.setpoints()[0];
                let sp = l.step_with_tensions(0.002, &[3.0 + noise]).unwrap()[0];
                if k > 20 {
                    let rate = l.setpoint_rates()[0];
                    assert!((rate - 0.01).abs() < 1e-9, "{rate}");
                    // The set-point itself does jitter with the correction.
                    assert!(((sp - before) / 0.002 - 0.01).abs() > 1e-4);
                }
            }
        }
        assert!(noise != 0.0);
    }

    #[test]
    fn a_stream_resumed_after_a_silence_starts_from_the_set_point() {
        // 0.3 s without commands (under the 0.5 s timeout), then a target
        // 2 mm on: the set-point goes there over the control time from
        // where it stands, not from the last target's due time (0.3 s
        // back, which would jump it most of the way).
        let mut l = CableLoop::new(vec![1.0], 0.0, Span::from_secs(0.5));
        for k in 0..50u64 {
            let t = k as f64 * 0.01;
            l.command(&one(k + 1, t, 1.0, 0.1), at(t)).unwrap();
            for _ in 0..5 {
                l.step(0.002);
            }
        }
        for _ in 0..150 {
            l.step(0.002);
        }
        l.command(&one(51, 0.8, 1.002, 0.1), at(0.8)).unwrap();
        let first = l.step(0.002)[0];
        assert!(first - 1.0 < 0.002 * 0.002 / 0.05, "{first}");
    }

    #[test]
    fn a_restarted_loop_holds_the_measured_lengths_until_commanded() {
        let mut l = CableLoop::new(vec![1.0, 1.0], 0.0, Span::from_secs(0.5));
        l.hold_at(&[1.04, 0.97]);
        assert_eq!(l.step(0.01), &[1.04, 0.97]);
        // The first command moves from there, within the speed limit.
        l.command(&cmd(1, 0.0, vec![1.05, 0.97]), at(0.0)).unwrap();
        let half = l.step(0.05).to_vec();
        assert!((half[0] - 1.045).abs() < 1e-12 && (half[1] - 0.97).abs() < 1e-12);
        // Once commanded, a late hold_at changes nothing.
        l.hold_at(&[2.0, 2.0]);
        assert!((l.step(0.05)[0] - 1.05).abs() < 1e-12);
    }

    #[test]
    fn stretch_compensation() {
        let l = CableLoop::new(vec![1.0], 1000.0, Span::from_secs(0.5));
        assert!((l.paid_out_for(1.0, 10.0) - 1000.0 / 1010.0).abs() < 1e-12);
    }

    #[test]
    fn htlca_corrects_and_bad_readings_fall_back_to_length_hold() {
        let mut l = htlca_loop();
        l.command(&one(1, 0.0, 1.0, 1.0), at(0.0)).unwrap();
        // Tighter than the TDA tension: the cable is paid out.
        let sp = l.step_with_tensions(0.002, &[5.0]).unwrap()[0];
        assert!(sp > 1.0, "{sp}");
        let held = l.setpoints()[0];
        for bad in [f64::NAN, -1.0, 60.0] {
            let e = l.step_with_tensions(0.002, &[bad]).unwrap_err();
            assert_eq!(e.cable, 0);
            assert_eq!(l.setpoints(), &[held], "holds where it is on {bad}");
        }
        assert_eq!(l.refused_readings, 3);
        // Noise just below zero at a slack cable is a reading of 0 N.
        assert!(l.step_with_tensions(0.002, &[-0.1]).is_ok());
    }

    #[test]
    fn streamed_commands_keep_the_correction_out_of_the_nominal_path() {
        // Commands every half control time (as the master streams them): the
        // set-point is the nominal interpolation plus the scaled correction,
        // and the nominal path reaches the target exactly.
        let mut l = htlca_loop();
        for seq in 1..=50u64 {
            let t = seq as f64 * 0.01;
            l.command(&one(seq, t, 1.0, 0.02), at(t)).unwrap();
            for _ in 0..5 {
                l.step_with_tensions(0.002, &[3.5]).unwrap();
            }
            assert!(
                (l.nominal[0] - 1.0).abs() < 1e-12,
                "nominal drifted to {}",
                l.nominal[0]
            );
        }
        // The correction pays out (too tight) and stays bounded.
        let corr = l.corrections()[0];
        assert!(corr > 0.0 && corr < 0.03, "{corr}");
        assert!((l.setpoints()[0] - (1.0 + corr)).abs() < 1e-12);
    }

    #[test]
    fn late_commands_are_reached_on_time_at_the_masters_rate() {
        // The master plans a ramp L(t) = 1 + 0.01 t for each command's due
        // time (stamp + control time); the link delivers 50 ms late, more
        // than the 20 ms control time: the set-point is L(now) all the same.
        let ramp = |t: f64| 1.0 + 0.01 * t;
        let mut l = CableLoop::new(vec![ramp(0.02)], 0.0, Span::from_secs(0.5));
        let (delay, dt) = (0.05, 0.002);
        let mut now = delay;
        for seq in 0..50u64 {
            let stamp = seq as f64 * 0.01;
            l.command(
                &one(seq + 1, stamp, ramp(stamp + 0.02), 0.02),
                at(stamp + delay),
            )
            .unwrap();
            for _ in 0..5 {
                let sp = l.step(dt)[0];
                now += dt;
                if seq >= 2 {
                    assert!((sp - ramp(now)).abs() < 1e-12, "{sp} vs {}", ramp(now));
                }
            }
        }
        // The first command (no rate yet) is not a step: it takes half its
        // control time.
        let mut first = CableLoop::new(vec![1.0], 0.0, Span::from_secs(0.5));
        first.command(&one(1, 0.0, 1.002, 0.02), at(0.05)).unwrap();
        assert!((first.step(0.005)[0] - 1.001).abs() < 1e-12);
    }

    #[test]
    fn a_stream_holds_the_correction_and_its_end_freezes_it() {
        // A cable 0.5 N too tight, commands every 10 ms arriving with
        // +-4 ms of jitter: the correction grows smoothly (no saw tooth at the
        // arrivals); when the commands stop the cable holds where it is.
        let mut l = htlca_loop();
        let jitter = [0.004, -0.003, 0.0, 0.002, -0.004, 0.001];
        let dt = 0.002;
        let mut now = 0.0;
        let mut previous: Option<f64> = None;
        for seq in 0..100u64 {
            let stamp = seq as f64 * 0.01;
            let arrival = stamp + 0.01 + jitter[seq as usize % jitter.len()];
            while now + 1e-9 < arrival {
                let sp = l.step_with_tensions(dt, &[3.5]).unwrap()[0];
                if let Some(p) = previous.filter(|_| seq > 2) {
                    // Pays out steadily: never a step back.
                    assert!(sp >= p - 1e-12, "step back at {now}: {p} -> {sp}");
                }
                previous = Some(sp);
                now += dt;
            }
            l.command(&one(seq + 1, stamp, 1.0, 0.1), at(now)).unwrap();
        }
        // The stream ends: within the control time (longer than 1.5x the
        // longest gap) HTLCA still works, then the set-point stays put
        // though the cable is still too tight.
        for _ in 0..(0.1 / dt) as usize - 1 {
            l.step_with_tensions(dt, &[3.5]).unwrap();
        }
        let held = l.setpoints()[0];
        assert!(held > 1.0 + 1e-4, "{held}");
        for _ in 0..500 {
            assert_eq!(l.step_with_tensions(dt, &[3.5]).unwrap()[0], held);
        }
    }

    #[test]
    fn a_restarted_htlca_loop_takes_over_the_winches_bumplessly() {
        // The winches stand 5 mm past the master's target (the previous
        // process's correction): the first set-point stays there, and HTLCA
        // works on from it instead of dropping it.
        let mut l = htlca_loop();
        l.hold_at(&[1.005]);
        l.command(&one(1, 0.0, 1.0, 0.1), at(0.0)).unwrap();
        // At its target tension: the correction is what it was.
        let first = l.step_with_tensions(0.002, &[3.0]).unwrap()[0];
        assert!((first - 1.005).abs() < 1e-9, "{first}");
        assert!((l.corrections()[0] - 0.005).abs() < 1e-9);
    }

    #[test]
    fn a_fresh_htlca_loop_takes_a_first_target_beyond_the_winch_speed_bumplessly() {
        // Start-up: the plan's length is 30 mm off where the winch stands,
        // 0.3 m/s in one control time for a 0.2 m/s winch. With HTLCA the
        // winch stays and the 30 mm is the correction; length-only refuses.
        let gains = HtlcaGains::for_stiffness(1000.0, 0.1, 0.08);
        let fresh = || CableLoop::new(vec![1.03], 0.0, Span::from_secs(0.5)).with_limits(10.0, 0.2);
        let mut l = fresh().with_htlca(gains, 49.0);
        l.command(&one(1, 0.0, 1.0, 0.1), at(0.0)).unwrap();
        let first = l.step_with_tensions(0.002, &[3.0]).unwrap()[0];
        assert!((first - 1.03).abs() < 1e-9, "{first}");
        assert!(matches!(
            fresh().command(&one(1, 0.0, 1.0, 0.1), at(0.0)),
            Err(Rejection::TooFast { .. })
        ));
        // Past the correction's bound (100 mm against 80 mm) the winch
        // would have to move: the speed limit applies again.
        let mut far = CableLoop::new(vec![1.1], 0.0, Span::from_secs(0.5))
            .with_limits(10.0, 0.2)
            .with_htlca(gains, 49.0);
        assert!(matches!(
            far.command(&one(1, 0.0, 1.0, 0.1), at(0.0)),
            Err(Rejection::TooFast { .. })
        ));
    }

    #[test]
    fn a_late_command_never_moves_a_cable_faster_than_its_winch() {
        // 0.2 m/s winch; a command 0.15 s old (past its 0.1 s control time)
        // whose target is 1.9 cm away: the set-point slews at 0.2 m/s.
        let mut l = CableLoop::new(vec![1.0], 0.0, Span::from_secs(0.5)).with_limits(10.0, 0.2);
        let c = |seq: u64, stamp: f64, length: f64| one(seq, stamp, length, 0.1);
        l.command(&c(1, 0.0, 1.0), at(0.0)).unwrap();
        l.step(0.01);
        l.command(&c(2, 0.0105, 1.019), at(0.16)).unwrap();
        let mut last = l.setpoints()[0];
        for _ in 0..200 {
            let sp = l.step(0.002)[0];
            assert!((sp - last).abs() <= 0.2 * 0.002 + 1e-12, "{last} -> {sp}");
            last = sp;
        }
    }

    #[test]
    fn a_stream_that_resumes_goes_on_from_the_held_correction() {
        let mut l = htlca_loop();
        let c = |seq: u64, t: f64| one(seq, t, 1.0, 0.1);
        for seq in 0..100u64 {
            l.command(&c(seq + 1, seq as f64 * 0.01), at(seq as f64 * 0.01))
                .unwrap();
            for _ in 0..5 {
                l.step_with_tensions(0.002, &[3.5]).unwrap();
            }
        }
        let built = l.corrections()[0];
        assert!(built > 1e-4, "{built}");
        // 0.2 s without commands: frozen after the control time.
        for _ in 0..100 {
            l.step_with_tensions(0.002, &[3.5]).unwrap();
        }
        let held = l.corrections()[0];
        assert!(held >= built, "{held} vs {built}");
        // Commands again: no step, and HTLCA pays out on from there (the
        // cable is still too tight).
        l.command(&c(101, 1.2), at(1.2)).unwrap();
        let first = l.step_with_tensions(0.002, &[3.5]).unwrap()[0] - 1.0;
        assert!(
            first > held && first - held < 0.01 * held,
            "{first} vs {held}"
        );
        for k in 0..25u64 {
            l.command(
                &c(102 + k, 1.21 + 0.01 * k as f64),
                at(1.21 + 0.01 * k as f64),
            )
            .unwrap();
            for _ in 0..5 {
                l.step_with_tensions(0.002, &[3.5]).unwrap();
            }
        }
        assert!(
            l.corrections()[0] > held,
            "{} vs {held}",
            l.corrections()[0]
        );
    }

    #[test]
    fn commands_outside_the_winch_and_tension_limits_are_refused() {
        let mut l = CableLoop::new(vec![1.0], 0.0, Span::from_secs(0.2)).with_limits(5.0, 0.5);
        let base = one(1, 0.0, 1.001, 0.02);
        let with = |f: fn(&mut Command)| {
            let mut c = base.clone();
            f(&mut c);
            c
        };
        let too_much = with(|c| c.tensions = vec![1e9]);
        assert_eq!(
            l.command(&too_much, at(0.0)),
            Err(Rejection::TensionOutOfRange {
                cable: 0,
                tension: 1e9,
                max: 5.0
            })
        );
        let negative = with(|c| c.tensions = vec![-1.0]);
        assert!(matches!(
            l.command(&negative, at(0.0)),
            Err(Rejection::TensionOutOfRange { tension: -1.0, .. })
        ));
        // 0.499 m in 20 ms is 25 m/s for a 0.5 m/s winch.
        let fast = with(|c| c.lengths = vec![1.5]);
        assert!(matches!(
            l.command(&fast, at(0.0)),
            Err(Rejection::TooFast { cable: 0, max: 0.5, speed }) if (speed - 25.0).abs() < 1e-9
        ));
        let instant = with(|c| c.control_time = 1e-9);
        assert_eq!(
            l.command(&instant, at(0.0)),
            Err(Rejection::BadControlTime(1e-9))
        );
        let future = with(|c| c.stamp = at(5.0));
        assert_eq!(
            l.command(&future, at(0.0)),
            Err(Rejection::Stale {
                age: -5.0,
                timeout: 0.2
            })
        );
        assert_eq!(l.step(0.1), &[1.0]);
        l.command(&base, at(0.0)).unwrap();
        // A restarted master (sequence from 1 again) is accepted once the old one is lost.
        assert!(
            l.command(
                &Command {
                    stamp: at(1.0),
                    ..base.clone()
                },
                at(1.0)
            )
            .is_ok()
        );
    }

    #[test]
    fn bad_commands_never_move_the_cables() {
        let mut l = CableLoop::new(vec![1.0, 1.0], 0.0, Span::from_secs(0.2));
        let bad = [
            (
                cmd(1, 0.0, vec![f64::NAN, 1.0]),
                Rejection::NotFinite { cable: 0 },
            ),
            (
                cmd(1, 0.0, vec![1.0]),
                Rejection::WrongSize {
                    lengths: 1,
                    tensions: 1,
                    expected: 2,
                },
            ),
            (
                cmd(1, 0.0, vec![-1.0, 1.0]),
                Rejection::NonPositiveLength {
                    cable: 0,
                    length: -1.0,
                },
            ),
            (
                cmd(1, -1.0, vec![1.2, 1.2]),
                Rejection::Stale {
                    age: 1.0,
                    timeout: 0.2,
                },
            ),
        ];
        for (c, why) in &bad {
            assert_eq!(l.command(c, at(0.0)).as_ref(), Err(why), "{c:?}");
        }
        for _ in 0..100 {
            assert_eq!(l.step(0.01), &[1.0, 1.0]);
        }
        assert!(l.master_lost(at(1.0)));
        l.command(&cmd(5, 1.0, vec![1.2, 1.2]), at(1.0)).unwrap();
        assert!(matches!(
            l.command(&cmd(4, 1.0, vec![1.2, 1.2]), at(1.0)),
            Err(Rejection::OutOfOrder { .. })
        ));
        assert!(!l.master_lost(at(1.1)));
    }
}
