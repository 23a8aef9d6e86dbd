//! The hardware's protocols, sans-io: the Dynamixel Protocol 2.0 (packets,
//! control tables, and the servos' side that the emulator serves) and the
//! load cells' line protocol; the base's hardware parameters; and the
//! interface a base's winches present to its node, whatever drives them.
//! The ports themselves are nodes/hw's.

pub mod dynamixel;
pub mod loadcell;

use crate::error::ParamsError;
use crate::node::Diagnostic;
use crate::node::base::WinchState;
use crate::params::Reader;
use crate::time::{Span, Stamp};
use dynamixel::{MODELS, Mode, Model};

/// A base's winches as its node drives them: the simulator's topics or a
/// Dynamixel bus with its load-cell board, behind one interface, as
/// ros2_control splits a hardware interface into read and write. The time
/// is passed in (the node's clock); no implementation reads a clock.
pub trait WinchInterface {
    /// What came since the last read.
    fn read(&mut self, now: Stamp) -> WinchRead;
    /// This period's set-points [m, paid out since power-on, the base's
    /// cable order].
    fn write(&mut self, setpoints: &[f64], now: Stamp);
    /// Leaves holding (Ctrl-C, SIGTERM): the policy of the hardware's
    /// parameters.
    fn shut_down(&mut self) -> Result<(), String> {
        Ok(())
    }
    /// A managed base's stages (ROS 2's lifecycle; an unmanaged base's
    /// hardware comes up configured and active). Configure opens and
    /// checks, writing nothing (the torque as found); an error names the
    /// parameter to check.
    fn configure(&mut self) -> Result<(), String> {
        Ok(())
    }
    /// Arms the winches holding where they are (torque on, goal = present).
    fn activate(&mut self) -> Result<(), String> {
        Ok(())
    }
    /// Stops them where they are (goal = present, the torque on).
    fn deactivate(&mut self) -> Result<(), String> {
        Ok(())
    }
    /// Holds as [`WinchInterface::shut_down`] does and closes.
    fn cleanup(&mut self) -> Result<(), String> {
        self.shut_down()
    }
}

/// One [`WinchInterface::read`].
#[derive(Debug, Clone, Default, PartialEq)]
pub struct WinchRead {
    /// Winch states, oldest first (none: nothing new, or the bus is lost).
    pub states: Vec<WinchState>,
    /// The bus stopped answering (why): the base's supervisor stops it.
    pub bus_lost: Option<String>,
    /// What the hardware reports for /diagnostics.
    pub diagnostics: Vec<Diagnostic>,
}

/// What is behind a base's winches (`hardware`).
#[derive(Debug, Clone, PartialEq)]
pub enum Hardware {
    /// The simulator's topics (`winch/command`, `winch/joint_states`).
    Sim,
    /// Dynamixel servos on a serial bus and a load-cell board.
    Dynamixel {
        bus: DynamixelParams,
        load_cells: LoadCellParams,
    },
}

/// `dynamixel.*`: the winches' bus.
#[derive(Debug, Clone, PartialEq)]
pub struct DynamixelParams {
    pub port: String,
    pub baud: u32,
    /// One servo id per winch, in the base's cable order.
    pub ids: Vec<u8>,
    pub model: &'static Model,
    pub mode: Mode,
    /// +1 or -1 per winch: the sign of paid-out length per count (how the
    /// cable is wound on the drum).
    pub signs: Vec<f64>,
    /// Reboot a servo that reports a hardware error at start (else refuse
    /// to start: the error may be real).
    pub reboot_on_error: bool,
    /// How long one servo may take to answer [s].
    pub timeout: f64,
    /// How long the servos may stay silent before the bus is lost and the
    /// base stops. A shorter silence (a busy host, a noisy frame) skips
    /// those periods' state; the base holds once its last reading is older
    /// than `reading_timeout` (also 0.1 s by default). 0: the first silent
    /// read loses the bus; at most 0.5 s (the base drives on meanwhile).
    pub lost_after: Span,
    /// Torque off when the node exits (off by default: the cables keep
    /// holding the EE while the servos have power).
    pub torque_off_at_exit: bool,
}

/// `loadcell.*`: the load cells' board and calibration.
#[derive(Debug, Clone, PartialEq)]
pub struct LoadCellParams {
    pub port: String,
    pub baud: u32,
    /// Tare [counts] and gain [counts/N] per channel, the base's cable
    /// order (`taut hw loadcell tare|calibrate` write them).
    pub offset: Vec<f64>,
    pub gain: Vec<f64>,
}

impl Hardware {
    /// Reads `hardware`, `dynamixel.*` and `loadcell.*` (declared whatever
    /// the backend, so a hardware file can be switched to `sim` as is).
    /// The per-winch lists go by `dynamixel.ids`; that it gives one id per
    /// cable of the base is `BaseCore::new`'s check (it knows the robot).
    pub fn read(r: &Reader) -> Result<Self, ParamsError> {
        let kind = r.choice("hardware", "sim", &[("sim", false), ("dynamixel", true)])?;
        let port = r.string("dynamixel.port", "/dev/ttyUSB0")?;
        let baud = r.i64("dynamixel.baud", 1_000_000)?;
        let ids = r.integers("dynamixel.ids", &[])?;
        let model_name = r.string("dynamixel.model", "XM430-W350")?;
        let mode = r.choice(
            "dynamixel.mode",
            "extended_position",
            &[
                ("extended_position", Mode::ExtendedPosition),
                ("current_based_position", Mode::CurrentBasedPosition),
            ],
        )?;
        let signs = r.list("dynamixel.signs", &[])?;
        let reboot_on_error = r.bool("dynamixel.reboot_on_error", false)?;
        let timeout = r.f64_in("dynamixel.timeout", 0.01, 1e-4, 1.0)?;
        let lost_after = r.span_in("dynamixel.lost_after", 0.1, 0.0, 0.5)?;
        let torque_off_at_exit = r.bool("dynamixel.torque_off_at_exit", false)?;
        let lc_port = r.string("loadcell.port", "/dev/ttyACM0")?;
        let lc_baud = r.i64_in("loadcell.baud", 115_200, 1200, 4_000_000)?;
        let offset = r.list("loadcell.offset", &[])?;
        let gain = r.list("loadcell.gain", &[])?;
        if !kind {
            return Ok(Self::Sim);
        }
        let baud = u32::try_from(baud)
            .ok()
            .filter(|b| dynamixel::baud_register(*b).is_some())
            .ok_or_else(|| {
                r.error(
                    "dynamixel.baud",
                    format!(
                        "{baud} is not a Dynamixel X baud rate (9600, 57600, 115200, 1000000, 2000000, 3000000, 4000000, 4500000)"
                    ),
                )
            })?;
        let model = dynamixel::model(&model_name).ok_or_else(|| {
            let known: Vec<&str> = MODELS.iter().map(|m| m.name).collect();
            r.error(
                "dynamixel.model",
                format!("unknown model `{model_name}` (known: {})", known.join(", ")),
            )
        })?;
        if mode == Mode::CurrentBasedPosition && model.current_unit.is_none() {
            return Err(r.error(
                "dynamixel.mode",
                format!(
                    "{} has no current sensing: current_based_position needs an XM",
                    model.name
                ),
            ));
        }
        let n = ids.len();
        let mut seen = Vec::new();
        for &id in &ids {
            if !(0..=252).contains(&id) || seen.contains(&id) {
                return Err(r.error(
                    "dynamixel.ids",
                    format!("ids are distinct, in 0..=252 (got {ids:?})"),
                ));
            }
            seen.push(id);
        }
        let signs = if signs.is_empty() {
            vec![1.0; n]
        } else {
            signs
        };
        if signs.len() != n || signs.iter().any(|s| s.abs() != 1.0) {
            return Err(r.error(
                "dynamixel.signs",
                format!("one +1 or -1 per winch ({n}), got {signs:?}"),
            ));
        }
        let per_channel = |name: &str, v: &[f64], positive: bool| {
            if v.len() != n || v.iter().any(|x| !x.is_finite() || (positive && *x == 0.0)) {
                Err(r.error(
                    name,
                    format!(
                        "one {} number per load cell, as many as dynamixel.ids ({n}), got {v:?}: run `taut hw loadcell calibrate`",
                        if positive { "non-zero" } else { "finite" }
                    ),
                ))
            } else {
                Ok(())
            }
        };
        per_channel("loadcell.offset", &offset, false)?;
        per_channel("loadcell.gain", &gain, true)?;
        Ok(Self::Dynamixel {
            bus: DynamixelParams {
                port,
                baud,
                ids: ids.iter().map(|&i| i as u8).collect(),
                model,
                mode,
                signs,
                reboot_on_error,
                timeout,
                lost_after,
                torque_off_at_exit,
            },
            load_cells: LoadCellParams {
                port: lc_port,
                baud: lc_baud as u32,
                offset,
                gain,
            },
        })
    }
}
