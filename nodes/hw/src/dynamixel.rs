//! The winches' Dynamixel bus on the host (Protocol 2.0).
//!
//! Start-up goes through the `dynamixel2` crate's transactions, in two
//! stages (a managed base's configure and activate): the check writes
//! nothing (ping and model, the hardware error status, an optional reboot,
//! the present positions); arming sets the operating mode, the goal to the
//! present position, torque on. Each control
//! period then sends one sync write of goal positions and one sync read of
//! present current, velocity and position (126..136), encoded and parsed by
//! `taut_core::hw::dynamixel`: dynamixel2 0.9.1 pairs sync-read replies by
//! position rather than id (one silent servo spoils the ones after it),
//! drops their errors, and misses the stuffing of `FF FF FF FD`
//! (docs/HARDWARE.md). Health (hardware error, voltage, temperature) is read
//! once a second.

use std::path::Path;
use std::time::{Duration, Instant};

use dynamixel2::Bus;
use serial2::SerialPort;
use taut_core::hw::DynamixelParams;
use taut_core::hw::dynamixel::{
    ALERT, BROADCAST, Packet, Parsed, Parser, READ, STATUS, SYNC_READ, SYNC_WRITE, hardware_errors,
    model_by_number, packet, reg,
};

/// Why the bus could not start or stopped answering. `field()` names the
/// parameter to check.
#[derive(Debug, thiserror::Error)]
pub enum BusError {
    #[error("cannot open {port}: {source}")]
    Open {
        port: String,
        source: std::io::Error,
    },
    #[error(
        "no servo answers on {port} at {baud} baud (ids {ids:?}): check the port, the baud rate (the servos' register 8) and their power"
    )]
    NoneAnswers {
        port: String,
        baud: u32,
        ids: Vec<u8>,
    },
    #[error("id {id} does not answer on {port} (ids {answering:?} do): check the id and its cable")]
    NoAnswer {
        id: u8,
        port: String,
        answering: Vec<u8>,
    },
    #[error("id {id} is a {found}, not a {expected}")]
    WrongModel {
        id: u8,
        expected: &'static str,
        found: String,
    },
    #[error(
        "id {id} reports a hardware error ({what}): check the winch, then set dynamixel.reboot_on_error: true to clear it with a reboot"
    )]
    HardwareError { id: u8, what: String },
    #[error("id {id}: {what}")]
    Servo { id: u8, what: String },
    #[error("bus: {0}")]
    Io(#[from] std::io::Error),
}

impl BusError {
    /// The parameter a start-up error is about.
    pub fn field(&self) -> &'static str {
        match self {
            Self::Open { .. } => "dynamixel.port",
            Self::NoneAnswers { .. } => "dynamixel.baud",
            Self::NoAnswer { .. } => "dynamixel.ids",
            Self::WrongModel { .. } => "dynamixel.model",
            Self::HardwareError { .. } => "dynamixel.reboot_on_error",
            Self::Servo { .. } | Self::Io(_) => "dynamixel.port",
        }
    }
}

/// One servo's state of a sync read.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ServoState {
    pub id: u8,
    /// Present position [counts] (multi-turn in extended position mode).
    pub position: i32,
    /// Present velocity [0.229 rpm].
    pub velocity: i32,
    /// Present current [model units] (load on an XL430).
    pub current: i16,
    /// The status's error byte had the alert bit: read the health.
    pub alert: bool,
}

/// One servo's health.
#[derive(Debug, Clone, PartialEq)]
pub struct Health {
    pub id: u8,
    pub hardware_error: u8,
    /// Input voltage [V] and temperature [deg C].
    pub voltage: f64,
    pub temperature: f64,
}

impl Health {
    pub fn errors(&self) -> Vec<&'static str> {
        hardware_errors(self.hardware_error)
    }
}

/// What the bus carried [bytes], for the budget.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct BusStats {
    pub periods: u64,
    pub sent: u64,
    pub received: u64,
    pub bad_crc: u64,
    pub missing: u64,
}

pub struct Servos {
    port: SerialPort,
    params: DynamixelParams,
    parser: Parser,
    pub stats: BusStats,
}

fn transfer_error(id: u8, e: dynamixel2::TransferError) -> BusError {
    BusError::Servo {
        id,
        what: e.to_string(),
    }
}

fn is_timeout(e: &dynamixel2::TransferError) -> bool {
    matches!(e, dynamixel2::TransferError::ReadError(dynamixel2::ReadError::Io(io))
        if io.kind() == std::io::ErrorKind::TimedOut)
}

impl Servos {
    /// Opens the bus and checks every servo, writing nothing (the torque
    /// stays as found; a reboot only with `reboot_on_error`): ping and
    /// model, hardware errors, present positions. Returns the servos and
    /// their positions; [`Servos::hold`] then arms them.
    pub fn open(params: &DynamixelParams) -> Result<(Self, Vec<i32>), BusError> {
        let port = SerialPort::open(Path::new(&params.port), params.baud).map_err(|source| {
            BusError::Open {
                port: params.port.clone(),
                source,
            }
        })?;
        let mut servos = Self {
            port,
            params: params.clone(),
            parser: Parser::default(),
            stats: BusStats::default(),
        };
        servos.port.set_read_timeout(Duration::from_millis(1))?;
        let positions = servos.check()?;
        Ok((servos, positions))
    }

    /// A dynamixel2 bus on the same port (its own descriptor and timeout).
    fn transactions(&self) -> Result<Bus<Vec<u8>, Vec<u8>>, BusError> {
        let clone = self.port.try_clone()?;
        Bus::new(clone).map_err(|e| BusError::Io(std::io::Error::other(e.to_string())))
    }

    fn check(&mut self) -> Result<Vec<i32>, BusError> {
        let p = self.params.clone();
        let mut bus = self.transactions()?;
        // Ping every id first: none answering is a port or baud problem.
        let mut answering = Vec::new();
        let mut silent = Vec::new();
        for &id in &p.ids {
            match bus.ping(id) {
                Ok(r) => answering.push((id, r.data.model)),
                Err(e) if is_timeout(&e) => silent.push(id),
                Err(e) => return Err(transfer_error(id, e)),
            }
        }
        if answering.is_empty() {
            return Err(BusError::NoneAnswers {
                port: p.port.clone(),
                baud: p.baud,
                ids: p.ids.clone(),
            });
        }
        if let Some(&id) = silent.first() {
            return Err(BusError::NoAnswer {
                id,
                port: p.port.clone(),
                answering: answering.iter().map(|a| a.0).collect(),
            });
        }
        for &(id, number) in &answering {
            if number != p.model.number {
                return Err(BusError::WrongModel {
                    id,
                    expected: p.model.name,
                    found: model_by_number(number)
                        .map_or(format!("model number {number}"), |m| m.name.to_string()),
                });
            }
        }
        for &id in &p.ids {
            let bits = bus
                .read_u8(id, reg::HARDWARE_ERROR.0)
                .map_err(|e| transfer_error(id, e))?
                .data;
            if bits != 0 {
                let what = hardware_errors(bits).join(", ");
                if !p.reboot_on_error {
                    return Err(BusError::HardwareError { id, what });
                }
                bus.reboot(id).map_err(|e| transfer_error(id, e))?;
                // The servo boots for a few hundred milliseconds.
                let until = Instant::now() + Duration::from_secs(2);
                let after = loop {
                    std::thread::sleep(Duration::from_millis(100));
                    match bus.read_u8(id, reg::HARDWARE_ERROR.0) {
                        Ok(r) => break r.data,
                        Err(e) if Instant::now() > until => return Err(transfer_error(id, e)),
                        Err(_) => {}
                    }
                };
                if after != 0 {
                    return Err(BusError::HardwareError {
                        id,
                        what: format!(
                            "{} (still after a reboot)",
                            hardware_errors(after).join(", ")
                        ),
                    });
                }
            }
        }
        p.ids
            .iter()
            .map(|&id| {
                let r = bus.read_u32(id, reg::PRESENT_POSITION.0);
                Ok(r.map_err(|e| transfer_error(id, e))?.data as i32)
            })
            .collect()
    }

    /// Arms the servos holding where they are: the operating mode (with the
    /// torque off: an EEPROM write), goal = present, torque on. Returns the
    /// positions.
    pub fn hold(&mut self) -> Result<Vec<i32>, BusError> {
        let mut bus = self.transactions()?;
        let p = &self.params;
        let mut positions = Vec::new();
        for &id in &p.ids {
            let e = |e| transfer_error(id, e);
            let mode = bus.read_u8(id, reg::OPERATING_MODE.0).map_err(e)?.data;
            if mode != p.mode as u8 {
                // EEPROM: writable with the torque off only.
                bus.write_u8(id, reg::TORQUE_ENABLE.0, 0).map_err(e)?;
                bus.write_u8(id, reg::OPERATING_MODE.0, p.mode as u8)
                    .map_err(e)?;
            }
            let present = bus.read_u32(id, reg::PRESENT_POSITION.0).map_err(e)?.data as i32;
            bus.write_u32(id, reg::GOAL_POSITION.0, present as u32)
                .map_err(e)?;
            bus.write_u8(id, reg::TORQUE_ENABLE.0, 1).map_err(e)?;
            positions.push(present);
        }
        Ok(positions)
    }

    /// Sends one packet of ours and collects the status of each of `ids`
    /// until all came or the deadline (`timeout` per servo).
    fn exchange(&mut self, bytes: &[u8], ids: &[u8]) -> Result<Vec<Option<Packet>>, BusError> {
        self.port.discard_input_buffer()?;
        self.port.write_all(bytes)?;
        self.stats.sent += bytes.len() as u64;
        let mut got: Vec<Option<Packet>> = vec![None; ids.len()];
        let deadline =
            Instant::now() + Duration::from_secs_f64(self.params.timeout * ids.len().max(1) as f64);
        let mut buf = [0u8; 512];
        while got.iter().any(Option::is_none) && Instant::now() < deadline {
            let n = match self.port.read(&mut buf) {
                Ok(n) => n,
                // A signal (Ctrl-C's, on the way out) is no lost bus.
                Err(e)
                    if matches!(
                        e.kind(),
                        std::io::ErrorKind::TimedOut | std::io::ErrorKind::Interrupted
                    ) =>
                {
                    continue;
                }
                Err(e) => return Err(e.into()),
            };
            if n == 0 {
                // A pty whose other side closed: nothing will come.
                std::thread::sleep(Duration::from_millis(1));
                continue;
            }
            self.stats.received += n as u64;
            for parsed in self.parser.feed(&buf[..n]) {
                match parsed {
                    Parsed::Packet(p) if p.instruction == STATUS && !p.params.is_empty() => {
                        // Matched by id, whatever the order.
                        if let Some(k) = ids.iter().position(|&i| i == p.id) {
                            got[k] = Some(p);
                        }
                    }
                    Parsed::Packet(_) => {}
                    Parsed::BadCrc { .. } => self.stats.bad_crc += 1,
                }
            }
        }
        self.stats.missing += got.iter().filter(|g| g.is_none()).count() as u64;
        Ok(got)
    }

    /// One period's sync write of goal positions [counts], in id order.
    pub fn write_goals(&mut self, goals: &[i32]) -> Result<(), BusError> {
        let mut params = Vec::with_capacity(4 + 5 * goals.len());
        params.extend_from_slice(&reg::GOAL_POSITION.0.to_le_bytes());
        params.extend_from_slice(&reg::GOAL_POSITION.1.to_le_bytes());
        for (&id, &g) in self.params.ids.iter().zip(goals) {
            params.push(id);
            params.extend_from_slice(&g.to_le_bytes());
        }
        let bytes = packet(BROADCAST, SYNC_WRITE, &params);
        self.port.write_all(&bytes)?;
        self.stats.sent += bytes.len() as u64;
        Ok(())
    }

    /// One period's sync read of current, velocity and position. A servo
    /// that did not answer (or answered with an error) is None.
    pub fn read_state(&mut self) -> Result<Vec<Option<ServoState>>, BusError> {
        self.stats.periods += 1;
        let ids = self.params.ids.clone();
        let mut params = Vec::with_capacity(4 + ids.len());
        params.extend_from_slice(&reg::STATE.0.to_le_bytes());
        params.extend_from_slice(&reg::STATE.1.to_le_bytes());
        params.extend_from_slice(&ids);
        let got = self.exchange(&packet(BROADCAST, SYNC_READ, &params), &ids)?;
        Ok(got
            .into_iter()
            .map(|p| {
                let p = p?;
                let (error, d) = (p.params[0], &p.params[1..]);
                if error & !ALERT != 0 || d.len() != 10 {
                    return None;
                }
                Some(ServoState {
                    id: p.id,
                    current: i16::from_le_bytes([d[0], d[1]]),
                    velocity: i32::from_le_bytes([d[2], d[3], d[4], d[5]]),
                    position: i32::from_le_bytes([d[6], d[7], d[8], d[9]]),
                    alert: error & ALERT != 0,
                })
            })
            .collect())
    }

    /// Each servo's hardware error, voltage and temperature (None: no
    /// answer).
    pub fn health(&mut self) -> Result<Vec<Option<Health>>, BusError> {
        let ids = self.params.ids.clone();
        let mut out = Vec::new();
        for id in ids {
            let read = |a: (u16, u16)| {
                let mut p = a.0.to_le_bytes().to_vec();
                p.extend_from_slice(&a.1.to_le_bytes());
                packet(id, READ, &p)
            };
            let hw = self.exchange(&read(reg::HARDWARE_ERROR), &[id])?.remove(0);
            // Voltage (144, 2 bytes) and temperature (146, 1) in one read.
            let vt = self
                .exchange(&read((reg::PRESENT_VOLTAGE.0, 3)), &[id])?
                .remove(0);
            out.push(match (hw, vt) {
                (Some(h), Some(v)) if h.params.len() == 2 && v.params.len() == 4 => Some(Health {
                    id,
                    hardware_error: h.params[1],
                    voltage: u16::from_le_bytes([v.params[1], v.params[2]]) as f64 * 0.1,
                    temperature: v.params[3] as f64,
                }),
                _ => None,
            });
        }
        Ok(out)
    }

    /// Goal = present, the torque as it is: the winches stop where they
    /// are (a managed base's deactivate).
    pub fn stop_here(&mut self) -> Result<(), BusError> {
        self.stop_and(false)
    }

    /// At exit: the goals stay where the servos are; torque off only if
    /// `torque_off_at_exit` (the EE would drop).
    pub fn shut_down(&mut self) -> Result<(), BusError> {
        self.stop_and(self.params.torque_off_at_exit)
    }

    fn stop_and(&mut self, torque_off: bool) -> Result<(), BusError> {
        let mut bus = self.transactions()?;
        for &id in &self.params.ids.clone() {
            let e = |e| transfer_error(id, e);
            let present = bus.read_u32(id, reg::PRESENT_POSITION.0).map_err(e)?.data;
            bus.write_u32(id, reg::GOAL_POSITION.0, present)
                .map_err(e)?;
            if torque_off {
                bus.write_u8(id, reg::TORQUE_ENABLE.0, 0).map_err(e)?;
            }
        }
        Ok(())
    }
}
