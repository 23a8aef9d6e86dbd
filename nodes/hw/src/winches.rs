//! A base's winches on hardware: the Dynamixel servos and the load-cell
//! board behind the base core's winch state and set-points, as the
//! simulator's `winch/joint_states` and `winch/command` would be.
//!
//! Lengths: a servo's paid-out length since the node started is
//! sign x (counts - counts at start) / counts per metre (the robot file's
//! `winch`); a set-point goes back the same way. A bus silent for
//! `dynamixel.lost_after` is reported once (the base's supervisor stops
//! it: the servos keep their last goal, so the winches hold) and retried
//! every half second (times are the base's clock, passed in by each read); when it answers again the servos come back holding where they
//! are, unless their positions jumped (a power loss resets the multi-turn
//! count: the lengths would be wrong, so the bus stays lost).

use taut_core::hw::loadcell::Calibration;
use taut_core::hw::{DynamixelParams, LoadCellParams, WinchInterface, WinchRead};
use taut_core::model::Winch;
use taut_core::node::base::WinchState;
use taut_core::node::{Diagnostic, Level};
use taut_core::time::{Span, Stamp};

use crate::dynamixel::{BusError, Health, Servos};
use crate::loadcell::LoadCells;

/// What the hardware reports for /diagnostics.
#[derive(Debug, Clone, PartialEq)]
pub enum WinchEvent {
    /// The bus stopped answering (why); the base stops on it.
    BusLost(String),
    /// It answers again (the base stays stopped until released).
    BusBack,
    /// Once a second: each servo's health (None: no answer).
    Health(Vec<(u8, Option<Health>)>),
    /// The load cells' board: frames refused or lost since the last report.
    LoadCells {
        frames: u64,
        refused: u64,
        lost: u64,
        last_refusal: Option<String>,
    },
}

pub struct Winches {
    servos: Option<Servos>,
    params: DynamixelParams,
    cell_params: LoadCellParams,
    /// The load cells' line (None: closed, before configure).
    load_cells: Option<LoadCells>,
    calibration: Calibration,
    counts_per_metre: f64,
    /// Counts at the first configure, per servo (empty: never configured).
    zero: Vec<i32>,
    /// The latest positions read [counts].
    last: Vec<i32>,
    lost: Option<String>,
    /// Times are the base's clock, passed in by each read: since when the
    /// servos have not answered (under `lost_after`).
    silent_since: Option<Stamp>,
    /// The next reconnection attempt (None: at the next read).
    retry_at: Option<Stamp>,
    /// The next health report (None: a second after the first read).
    health_at: Option<Stamp>,
    /// The load cells' counters at the last report.
    reported: (u64, u64, u64),
    /// A frame older than this is stale.
    max_age: Span,
    write_failed: Option<String>,
    /// The load-cell port's reads fail (reported once).
    cells_failing: bool,
}

/// A start-up failure and the parameter it names.
#[derive(Debug)]
pub struct OpenError {
    pub field: &'static str,
    pub message: String,
}

impl std::fmt::Display for OpenError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}: {}", self.field, self.message)
    }
}

fn bus_error(e: BusError) -> OpenError {
    OpenError {
        field: e.field(),
        message: e.to_string(),
    }
}

/// How long configure waits for the load cells' first good frame.
const FIRST_FRAME: std::time::Duration = std::time::Duration::from_secs(1);

impl Winches {
    /// Opens both ports, checks them and arms the servos holding where
    /// they are: an unmanaged base's start ([`Winches::configure`] then
    /// [`Winches::activate`]).
    pub fn open(
        bus: &DynamixelParams,
        load_cells: &LoadCellParams,
        winch: &Winch,
        max_age: Span,
    ) -> Result<Self, OpenError> {
        let mut w = Self::closed(bus, load_cells, winch, max_age);
        w.configure()?;
        w.activate()?;
        Ok(w)
    }

    /// The winches with both ports closed: a managed base's, until
    /// configure.
    pub fn closed(
        bus: &DynamixelParams,
        load_cells: &LoadCellParams,
        winch: &Winch,
        max_age: Span,
    ) -> Self {
        Self {
            servos: None,
            params: bus.clone(),
            cell_params: load_cells.clone(),
            load_cells: None,
            calibration: Calibration {
                offset: load_cells.offset.clone(),
                gain: load_cells.gain.clone(),
            },
            counts_per_metre: winch.counts_per_metre(),
            last: Vec::new(),
            zero: Vec::new(),
            lost: None,
            silent_since: None,
            retry_at: None,
            health_at: None,
            reported: (0, 0, 0),
            max_age,
            write_failed: None,
            cells_failing: false,
        }
    }

    /// Opens both ports and checks them, writing nothing to the servos (the
    /// torque stays as found): ping, model, error bits, present positions,
    /// and a good frame of every load cell within a second. The lengths
    /// count from the first configure's positions; a later one (after a
    /// cleanup) that finds them half a drum turn away refuses (the servos
    /// lost power: their multi-turn count restarted).
    pub fn configure(&mut self) -> Result<(), OpenError> {
        let (servos, positions) = Servos::open(&self.params).map_err(bus_error)?;
        let port = &self.cell_params.port;
        let mut cells = LoadCells::open(std::path::Path::new(port), self.cell_params.baud)
            .map_err(|e| OpenError {
                field: "loadcell.port",
                message: format!("cannot open {port}: {e}"),
            })?;
        let start = std::time::Instant::now();
        let at =
            |s: std::time::Instant| Stamp::ZERO + Span::from_nanos(s.elapsed().as_nanos() as i64);
        while cells
            .tensions(&self.calibration, self.max_age, at(start))
            .is_none()
        {
            if start.elapsed() > FIRST_FRAME {
                return Err(OpenError {
                    field: "loadcell.port",
                    message: format!(
                        "no good frame of {} load cells on {port} in {} s{}: check the board, its baud rate and loadcell.offset's size",
                        self.calibration.offset.len(),
                        FIRST_FRAME.as_secs_f64(),
                        cells
                            .last_refusal
                            .as_ref()
                            .map_or(String::new(), |r| format!(" (last line refused: {r})"))
                    ),
                });
            }
            cells.poll(at(start)).map_err(|e| OpenError {
                field: "loadcell.port",
                message: format!("reading {port}: {e}"),
            })?;
            std::thread::sleep(std::time::Duration::from_millis(2));
        }
        // The frames were stamped on configure's clock: the base's reads
        // start afresh.
        cells.latest = None;
        if self.zero.is_empty() {
            self.zero.clone_from(&positions);
        } else if jumped(&positions, &self.last) {
            return Err(OpenError {
                field: "dynamixel.port",
                message: format!(
                    "the servos are at other positions ({positions:?}, were {:?}): they lost power; restart the base node",
                    self.last
                ),
            });
        }
        self.last = positions;
        self.servos = Some(servos);
        self.load_cells = Some(cells);
        self.lost = None;
        Ok(())
    }

    /// Arms the servos holding where they are (the operating mode, goal =
    /// present, torque on).
    pub fn activate(&mut self) -> Result<(), OpenError> {
        let servos = self.servos.as_mut().ok_or_else(|| OpenError {
            field: "dynamixel.port",
            message: "not configured".into(),
        })?;
        self.last = servos.hold().map_err(bus_error)?;
        self.silent_since = None;
        self.health_at = None;
        Ok(())
    }

    /// Stops the winches where they are (goal = present, torque on).
    pub fn deactivate(&mut self) -> Result<(), String> {
        match self.servos.as_mut() {
            Some(s) => s.stop_here().map_err(|e| e.to_string()),
            None => Ok(()),
        }
    }

    /// Holds (torque as `dynamixel.torque_off_at_exit`) and closes both
    /// ports.
    pub fn close(&mut self) -> Result<(), String> {
        let held = self.shut_down();
        self.servos = None;
        self.load_cells = None;
        held
    }

    fn lose(&mut self, why: String, now: Stamp, events: &mut Vec<WinchEvent>) {
        self.servos = None;
        self.silent_since = None;
        if self.lost.is_none() {
            events.push(WinchEvent::BusLost(why.clone()));
        }
        self.lost = Some(why);
        self.retry_at = Some(now + RETRY);
    }

    /// This period's winch state at `now` (the base's clock, its
    /// stamp), or None while the bus is lost; and what to report.
    pub fn read_events(&mut self, now: Stamp) -> (Option<WinchState>, Vec<WinchEvent>) {
        let mut events = Vec::new();
        if !self.poll_cells(now, &mut events) {
            // Closed: not configured (a managed base reads only when active).
            return (None, events);
        }
        if let Some(why) = self.write_failed.take() {
            self.lose(why, now, &mut events);
        }
        if self.servos.is_none() && self.retry_at.is_none_or(|at| now >= at) {
            self.try_reconnect(now, &mut events);
        }
        let Some(servos) = self.servos.as_mut() else {
            return (None, events);
        };
        // Silence counts from the period of the first unanswered read.
        let states = match servos.read_state() {
            Ok(s) => s,
            Err(e) => {
                self.lose(e.to_string(), now, &mut events);
                return (None, events);
            }
        };
        let silent: Vec<u8> = self
            .params
            .ids
            .iter()
            .zip(&states)
            .filter(|(_, s)| s.is_none())
            .map(|(id, _)| *id)
            .collect();
        if !silent.is_empty() {
            let since = *self.silent_since.get_or_insert(now);
            if now - since >= self.params.lost_after {
                self.lose(
                    format!("no answer from ids {silent:?} on {}", self.params.port),
                    now,
                    &mut events,
                );
            }
            return (None, events);
        }
        self.silent_since = None;
        let alert = states.iter().flatten().any(|s| s.alert);
        self.last = states.iter().flatten().map(|s| s.position).collect();
        let health_at = *self.health_at.get_or_insert(now + HEALTH_PERIOD);
        if alert || now >= health_at {
            self.health_at = Some(now + HEALTH_PERIOD);
            self.report_health(now, &mut events);
        }
        let position = (0..self.zero.len())
            .map(|k| {
                self.params.signs[k] * f64::from(self.last[k] - self.zero[k])
                    / self.counts_per_metre
            })
            .collect();
        let effort = self
            .load_cells
            .as_ref()
            .and_then(|c| c.tensions(&self.calibration, self.max_age, now))
            // No fresh frame: not a number, which the base refuses (its
            // loop holds) and counts.
            .unwrap_or_else(|| vec![f64::NAN; self.zero.len()]);
        (
            Some(WinchState {
                stamp: now,
                position,
                effort,
            }),
            events,
        )
    }

    /// What the load cells sent by `now`; false while their port is closed.
    /// A failing port is reported once (its tensions go stale: the base
    /// holds), and again after it recovered and failed anew.
    fn poll_cells(&mut self, now: Stamp, events: &mut Vec<WinchEvent>) -> bool {
        let Some(cells) = self.load_cells.as_mut() else {
            return false;
        };
        match cells.poll(now) {
            Err(e) if !self.cells_failing => {
                self.cells_failing = true;
                events.push(WinchEvent::LoadCells {
                    frames: 0,
                    refused: 0,
                    lost: 0,
                    last_refusal: Some(format!("load-cell port: {e}")),
                });
            }
            Err(_) => {}
            Ok(_) => self.cells_failing = false,
        }
        true
    }

    fn report_health(&mut self, now: Stamp, events: &mut Vec<WinchEvent>) {
        let Some(servos) = self.servos.as_mut() else {
            return;
        };
        match servos.health() {
            Ok(h) => events.push(WinchEvent::Health(
                self.params.ids.iter().copied().zip(h).collect(),
            )),
            Err(e) => self.lose(e.to_string(), now, events),
        }
        let Some(cells) = self.load_cells.as_ref() else {
            return;
        };
        let counts = cells.stats();
        let (f, r, l) = self.reported;
        if counts.1 > r || counts.2 > l {
            events.push(WinchEvent::LoadCells {
                frames: counts.0 - f,
                refused: counts.1 - r,
                lost: counts.2 - l,
                last_refusal: cells.last_refusal.as_ref().map(|r| r.to_string()),
            });
        }
        self.reported = counts;
    }

    fn try_reconnect(&mut self, now: Stamp, events: &mut Vec<WinchEvent>) {
        let s = match Servos::open(&self.params).and_then(|(mut s, positions)| {
            s.hold()?;
            Ok((s, positions))
        }) {
            Ok((s, positions)) => {
                if jumped(&positions, &self.last) {
                    self.lost = Some(format!(
                        "the servos came back at other positions ({positions:?}, were {:?}): they lost power; restart the base node",
                        self.last
                    ));
                    self.retry_at = Some(now + RETRY * 10);
                    return;
                }
                s
            }
            Err(e) => {
                self.retry_at = Some(now + RETRY);
                if let Some(l) = &mut self.lost
                    && !matches!(e, BusError::NoneAnswers { .. } | BusError::Open { .. })
                {
                    *l = e.to_string();
                }
                return;
            }
        };
        self.servos = Some(s);
        self.lost = None;
        events.push(WinchEvent::BusBack);
    }

    /// The base's set-points [m, paid out since the start] as goals.
    pub fn write_goals(&mut self, setpoints: &[f64]) {
        let Some(servos) = self.servos.as_mut() else {
            return;
        };
        let goals: Vec<i32> = (0..self.zero.len())
            .map(|k| {
                let metres = setpoints[k];
                self.zero[k]
                    + (self.params.signs[k] * metres * self.counts_per_metre).round() as i32
            })
            .collect();
        if let Err(e) = servos.write_goals(&goals) {
            // Reported by the next read.
            self.write_failed = Some(e.to_string());
        }
    }

    /// Holds and leaves (the torque policy of `dynamixel.torque_off_at_exit`).
    pub fn shut_down(&mut self) -> Result<(), String> {
        match self.servos.as_mut() {
            Some(s) => s.shut_down().map_err(|e| e.to_string()),
            None => Ok(()),
        }
    }
}

/// A jump of half a drum turn: the servos lost their count.
fn jumped(positions: &[i32], last: &[i32]) -> bool {
    positions
        .iter()
        .zip(last)
        .any(|(p, l)| (p - l).abs() > 2048)
}

impl WinchEvent {
    /// What goes to /diagnostics.
    pub fn diagnostics(&self) -> Vec<Diagnostic> {
        match self {
            Self::BusLost(why) => vec![Diagnostic::new(
                Level::Error,
                format!(
                    "winch bus lost: {why}: the servos keep their last goal (the winches hold); retrying"
                ),
            )],
            Self::BusBack => vec![Diagnostic::new(
                Level::Warn,
                "winch bus answers again: the servos hold where they are until the stop is released",
            )],
            Self::Health(servos) => servos
                .iter()
                .map(|(id, h)| match h {
                    None => Diagnostic::new(
                        Level::Warn,
                        format!("servo {id}: no answer to the health read"),
                    ),
                    Some(h) => {
                        let errors = h.errors();
                        let (level, message) = if !errors.is_empty() {
                            (
                                Level::Error,
                                format!("servo {id}: hardware error: {}", errors.join(", ")),
                            )
                        } else if h.temperature >= HOT {
                            (
                                Level::Warn,
                                format!("servo {id}: hot ({} C)", h.temperature),
                            )
                        } else {
                            (Level::Ok, format!("servo {id}: ok"))
                        };
                        Diagnostic::new(level, message)
                            .with("voltage_v", format!("{:.1}", h.voltage))
                            .with("temperature_c", h.temperature)
                            .with("hardware_error", h.hardware_error)
                    }
                })
                .collect(),
            Self::LoadCells {
                frames,
                refused,
                lost,
                last_refusal,
            } => vec![
                Diagnostic::new(
                    Level::Warn,
                    format!(
                        "load cells: {refused} lines refused, {lost} frames lost ({frames} good){}",
                        last_refusal
                            .as_ref()
                            .map_or(String::new(), |r| format!("; last: {r}"))
                    ),
                )
                .with("refused", refused)
                .with("lost", lost),
            ],
        }
    }
}

/// A servo this hot is reported [deg C] (X-series shut down at 80).
const HOT: f64 = 70.0;

/// A lost bus is tried again this often.
const RETRY: Span = Span::from_millis(500);

/// The servos' health is read this often, and at once on an alert.
const HEALTH_PERIOD: Span = Span::from_millis(1000);

impl WinchInterface for Winches {
    fn read(&mut self, now: Stamp) -> WinchRead {
        let (state, events) = self.read_events(now);
        WinchRead {
            states: state.into_iter().collect(),
            bus_lost: events.iter().find_map(|e| match e {
                WinchEvent::BusLost(why) => Some(why.clone()),
                _ => None,
            }),
            diagnostics: events.iter().flat_map(WinchEvent::diagnostics).collect(),
        }
    }

    fn write(&mut self, setpoints: &[f64], _now: Stamp) {
        self.write_goals(setpoints);
    }

    fn shut_down(&mut self) -> Result<(), String> {
        Winches::shut_down(self)
    }

    fn configure(&mut self) -> Result<(), String> {
        Winches::configure(self).map_err(|e| e.to_string())
    }

    fn activate(&mut self) -> Result<(), String> {
        Winches::activate(self).map_err(|e| e.to_string())
    }

    fn deactivate(&mut self) -> Result<(), String> {
        Winches::deactivate(self)
    }

    fn cleanup(&mut self) -> Result<(), String> {
        self.close()
    }
}
