//! Dynamixel Protocol 2.0 and the X-series control tables, sans-io: the
//! packet format (CRC-16 of ROBOTIS, byte stuffing), the registers the base
//! uses, unit conversions, and the device side of the protocol
//! ([`Device`], [`Bus`]) that the emulator serves on a pseudo-terminal.
//! The host side on a real port is the `dynamixel2` crate (nodes/hw).
//!
//! Packets: `FF FF FD 00 | id | len (LE u16) | instruction | params | crc
//! (LE u16)`, len = params + 3 (instruction and CRC); a status has
//! instruction 0x55 and an error byte first in its parameters (bit 7:
//! hardware alert, low bits: 1 result fail, 2 instruction, 3 CRC, 4 data
//! range, 5 data length, 6 data limit, 7 access). After every `FF FF FD`
//! in the body an extra `FD` is stuffed; the CRC covers the stuffed packet.

/// Instructions.
pub const PING: u8 = 0x01;
pub const READ: u8 = 0x02;
pub const WRITE: u8 = 0x03;
pub const REBOOT: u8 = 0x08;
pub const STATUS: u8 = 0x55;
pub const SYNC_READ: u8 = 0x82;
pub const SYNC_WRITE: u8 = 0x83;
pub const BROADCAST: u8 = 0xFE;

/// Status error numbers.
pub const ERR_INSTRUCTION: u8 = 2;
pub const ERR_CRC: u8 = 3;
pub const ERR_DATA_RANGE: u8 = 4;
pub const ERR_ACCESS: u8 = 7;
pub const ALERT: u8 = 0x80;

/// X-series registers (address, size).
pub mod reg {
    pub const MODEL_NUMBER: (u16, u16) = (0, 2);
    pub const FIRMWARE: (u16, u16) = (6, 1);
    pub const ID: (u16, u16) = (7, 1);
    pub const BAUD_RATE: (u16, u16) = (8, 1);
    pub const RETURN_DELAY: (u16, u16) = (9, 1);
    pub const OPERATING_MODE: (u16, u16) = (11, 1);
    pub const TORQUE_ENABLE: (u16, u16) = (64, 1);
    pub const HARDWARE_ERROR: (u16, u16) = (70, 1);
    pub const GOAL_CURRENT: (u16, u16) = (102, 2);
    pub const PROFILE_VELOCITY: (u16, u16) = (112, 4);
    pub const GOAL_POSITION: (u16, u16) = (116, 4);
    pub const PRESENT_CURRENT: (u16, u16) = (126, 2);
    pub const PRESENT_VELOCITY: (u16, u16) = (128, 4);
    pub const PRESENT_POSITION: (u16, u16) = (132, 4);
    pub const PRESENT_VOLTAGE: (u16, u16) = (144, 2);
    pub const PRESENT_TEMPERATURE: (u16, u16) = (146, 1);
    /// The block one sync read takes each period: current, velocity,
    /// position (126..136).
    pub const STATE: (u16, u16) = (126, 10);
    /// EEPROM ends here: below it, writes need torque off.
    pub const EEPROM_END: u16 = 64;
}

/// Operating modes (register 11).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Mode {
    ExtendedPosition = 4,
    CurrentBasedPosition = 5,
}

/// Hardware error status bits (register 70).
pub const HW_INPUT_VOLTAGE: u8 = 1 << 0;
pub const HW_OVERHEATING: u8 = 1 << 2;
pub const HW_ENCODER: u8 = 1 << 3;
pub const HW_ELECTRICAL_SHOCK: u8 = 1 << 4;
pub const HW_OVERLOAD: u8 = 1 << 5;

/// What the hardware error bits say, in words.
pub fn hardware_errors(bits: u8) -> Vec<&'static str> {
    [
        (HW_INPUT_VOLTAGE, "input voltage"),
        (HW_OVERHEATING, "overheating"),
        (HW_ENCODER, "motor encoder"),
        (HW_ELECTRICAL_SHOCK, "electrical shock"),
        (HW_OVERLOAD, "overload"),
    ]
    .iter()
    .filter(|(b, _)| bits & b != 0)
    .map(|(_, name)| *name)
    .collect()
}

/// A supported model: its number and what its control table has.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Model {
    pub name: &'static str,
    pub number: u16,
    /// Present current per unit [A] (None: the model reports load, not
    /// current, and has no current-based position mode).
    pub current_unit: Option<f64>,
    /// Present velocity per unit [rad/s] (0.229 rpm).
    pub velocity_unit: f64,
    /// Encoder counts per motor revolution.
    pub counts_per_rev: f64,
}

const RPM_0229: f64 = 0.229 * std::f64::consts::TAU / 60.0;

/// The X-series models taut knows (numbers from ROBOTIS's control tables).
pub const MODELS: &[Model] = &[
    Model {
        name: "XM430-W350",
        number: 1020,
        current_unit: Some(2.69e-3),
        velocity_unit: RPM_0229,
        counts_per_rev: 4096.0,
    },
    Model {
        name: "XM430-W210",
        number: 1030,
        current_unit: Some(2.69e-3),
        velocity_unit: RPM_0229,
        counts_per_rev: 4096.0,
    },
    Model {
        name: "XM540-W270",
        number: 1120,
        current_unit: Some(2.69e-3),
        velocity_unit: RPM_0229,
        counts_per_rev: 4096.0,
    },
    Model {
        name: "XL430-W250",
        number: 1060,
        current_unit: None,
        velocity_unit: RPM_0229,
        counts_per_rev: 4096.0,
    },
];

pub fn model(name: &str) -> Option<&'static Model> {
    MODELS.iter().find(|m| m.name.eq_ignore_ascii_case(name))
}

pub fn model_by_number(number: u16) -> Option<&'static Model> {
    MODELS.iter().find(|m| m.number == number)
}

/// Baud rate register values (register 8).
pub fn baud_register(baud: u32) -> Option<u8> {
    [
        (9600, 0),
        (57600, 1),
        (115_200, 2),
        (1_000_000, 3),
        (2_000_000, 4),
        (3_000_000, 5),
        (4_000_000, 6),
        (4_500_000, 7),
    ]
    .iter()
    .find(|(b, _)| *b == baud)
    .map(|(_, r)| *r)
}

static CRC_TABLE: [u16; 256] = {
    let mut t = [0u16; 256];
    let mut i = 0;
    while i < 256 {
        let mut crc = (i as u16) << 8;
        let mut k = 0;
        while k < 8 {
            crc = if crc & 0x8000 != 0 {
                (crc << 1) ^ 0x8005
            } else {
                crc << 1
            };
            k += 1;
        }
        t[i] = crc;
        i += 1;
    }
    t
};

/// The CRC-16 of Protocol 2.0 (polynomial 0x8005, init 0, MSB first).
pub fn crc(bytes: &[u8]) -> u16 {
    bytes.iter().fold(0u16, |crc, &b| {
        (crc << 8) ^ CRC_TABLE[(((crc >> 8) as u8) ^ b) as usize]
    })
}

/// Stuffs a body (instruction and parameters): `FF FF FD` -> `FF FF FD FD`.
pub fn stuff(body: &[u8]) -> Vec<u8> {
    let mut out = Vec::with_capacity(body.len() + 4);
    for &b in body {
        out.push(b);
        let n = out.len();
        if n >= 3 && out[n - 3..] == [0xFF, 0xFF, 0xFD] {
            out.push(0xFD);
        }
    }
    out
}

/// Removes the stuffing: after `FF FF FD` a `FD` is dropped.
pub fn unstuff(body: &[u8]) -> Vec<u8> {
    let mut out = Vec::with_capacity(body.len());
    let mut i = 0;
    while i < body.len() {
        out.push(body[i]);
        let n = out.len();
        if n >= 3 && out[n - 3..] == [0xFF, 0xFF, 0xFD] && body.get(i + 1) == Some(&0xFD) {
            i += 1;
        }
        i += 1;
    }
    out
}

/// A packet with header, length, stuffed body and CRC.
pub fn packet(id: u8, instruction: u8, params: &[u8]) -> Vec<u8> {
    let mut body = vec![instruction];
    body.extend_from_slice(params);
    let body = stuff(&body);
    let len = (body.len() + 2) as u16;
    let mut p = vec![0xFF, 0xFF, 0xFD, 0x00, id];
    p.extend_from_slice(&len.to_le_bytes());
    p.extend_from_slice(&body);
    let c = crc(&p);
    p.extend_from_slice(&c.to_le_bytes());
    p
}

/// A status packet: error byte, then data.
pub fn status(id: u8, error: u8, data: &[u8]) -> Vec<u8> {
    let mut params = vec![error];
    params.extend_from_slice(data);
    packet(id, STATUS, &params)
}

/// A parsed packet: id, instruction and unstuffed parameters.
#[derive(Debug, Clone, PartialEq)]
pub struct Packet {
    pub id: u8,
    pub instruction: u8,
    pub params: Vec<u8>,
}

/// What the stream held where a packet should have been.
#[derive(Debug, Clone, PartialEq)]
pub enum Parsed {
    Packet(Packet),
    /// A whole packet whose CRC does not match.
    BadCrc {
        id: u8,
    },
}

/// Splits a byte stream into packets (bytes before a header are skipped).
#[derive(Debug, Clone, Default)]
pub struct Parser {
    buffer: Vec<u8>,
}

impl Parser {
    pub fn feed(&mut self, bytes: &[u8]) -> Vec<Parsed> {
        self.buffer.extend_from_slice(bytes);
        let mut out = Vec::new();
        loop {
            let Some(start) = self
                .buffer
                .windows(4)
                .position(|w| w == [0xFF, 0xFF, 0xFD, 0x00])
            else {
                // Keep a possible header's start.
                let keep = self.buffer.len().min(3);
                self.buffer.drain(..self.buffer.len() - keep);
                break;
            };
            self.buffer.drain(..start);
            if self.buffer.len() < 7 {
                break;
            }
            let len = u16::from_le_bytes([self.buffer[5], self.buffer[6]]) as usize;
            let total = 7 + len;
            if !(3..=1024).contains(&len) {
                // Not a length: resynchronise after this header.
                self.buffer.drain(..4);
                continue;
            }
            if self.buffer.len() < total {
                break;
            }
            let p: Vec<u8> = self.buffer.drain(..total).collect();
            let sent = u16::from_le_bytes([p[total - 2], p[total - 1]]);
            if crc(&p[..total - 2]) != sent {
                out.push(Parsed::BadCrc { id: p[4] });
                continue;
            }
            let body = unstuff(&p[7..total - 2]);
            out.push(Parsed::Packet(Packet {
                id: p[4],
                instruction: body[0],
                params: body[1..].to_vec(),
            }));
        }
        out
    }
}

/// Injected faults of an emulated device.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Fault {
    #[default]
    None,
    /// Never answers.
    Silent,
    /// Answers with a corrupted CRC.
    BadCrc,
    /// Reports these hardware error bits (alert set in every status).
    Hardware(u8),
}

/// One emulated X-series servo: its control table and a simple motor (the
/// position slews to the goal at the profile velocity, or 2 rev/s).
#[derive(Debug, Clone)]
pub struct Device {
    pub id: u8,
    pub model: &'static Model,
    pub table: [u8; 256],
    pub fault: Fault,
    /// The writes taken since the emulator's server last drained them
    /// (address, value little-endian): what the host did, read on the
    /// servos' side.
    pub written: Vec<(u16, u32)>,
    /// Position as a real number of counts (the table holds it rounded).
    position: f64,
}

impl Device {
    pub fn new(id: u8, model: &'static Model, position: i32) -> Self {
        let mut d = Self {
            id,
            model,
            table: [0; 256],
            fault: Fault::None,
            written: Vec::new(),
            position: position as f64,
        };
        d.set(reg::MODEL_NUMBER, model.number as u32);
        d.set(reg::FIRMWARE, 48);
        d.set(reg::ID, id as u32);
        d.set(reg::BAUD_RATE, 3);
        d.set(reg::RETURN_DELAY, 250);
        d.set(reg::OPERATING_MODE, 3);
        d.set((68, 1), 2);
        d.set(reg::PRESENT_VOLTAGE, 120);
        d.set(reg::PRESENT_TEMPERATURE, 35);
        d.set(reg::GOAL_POSITION, position as u32);
        d.set(reg::PRESENT_POSITION, position as u32);
        d
    }

    pub fn get(&self, (address, size): (u16, u16)) -> u32 {
        let a = address as usize;
        let mut b = [0u8; 4];
        b[..size as usize].copy_from_slice(&self.table[a..a + size as usize]);
        u32::from_le_bytes(b)
    }

    pub fn set(&mut self, (address, size): (u16, u16), value: u32) {
        let a = address as usize;
        self.table[a..a + size as usize].copy_from_slice(&value.to_le_bytes()[..size as usize]);
    }

    fn hardware_bits(&self) -> u8 {
        match self.fault {
            Fault::Hardware(bits) => bits,
            _ => self.get(reg::HARDWARE_ERROR) as u8,
        }
    }

    /// Advances the motor by `dt` [s].
    pub fn advance(&mut self, dt: f64) {
        let torque = self.get(reg::TORQUE_ENABLE) == 1 && self.hardware_bits() == 0;
        let goal = self.get(reg::GOAL_POSITION) as i32 as f64;
        let before = self.position;
        if torque {
            let profile = self.get(reg::PROFILE_VELOCITY) as f64 * self.model.velocity_unit;
            let speed = if profile > 0.0 {
                profile
            } else {
                2.0 * std::f64::consts::TAU
            };
            let step = speed / std::f64::consts::TAU * self.model.counts_per_rev * dt;
            self.position += (goal - self.position).clamp(-step, step);
        }
        let velocity = if dt > 0.0 {
            (self.position - before) / dt / self.model.counts_per_rev * std::f64::consts::TAU
        } else {
            0.0
        };
        self.set(reg::PRESENT_POSITION, self.position.round() as i32 as u32);
        self.set(
            reg::PRESENT_VELOCITY,
            (velocity / self.model.velocity_unit).round() as i32 as u32,
        );
        // A current that follows the position error (a P servo, 1 A per rev).
        let current = if torque {
            ((goal - self.position) / self.model.counts_per_rev / 2.69e-3).clamp(-1000.0, 1000.0)
        } else {
            0.0
        };
        self.set(reg::PRESENT_CURRENT, current.round() as i16 as u16 as u32);
    }

    fn status(&self, error: u8, data: &[u8]) -> Vec<u8> {
        let alert = if self.hardware_bits() != 0 { ALERT } else { 0 };
        let mut s = status(self.id, error | alert, data);
        if self.fault == Fault::BadCrc {
            let n = s.len();
            s[n - 1] ^= 0x5A;
        }
        s
    }

    fn read(&self, address: u16, size: u16) -> Result<Vec<u8>, u8> {
        let (a, n) = (address as usize, size as usize);
        if a + n > self.table.len() {
            return Err(ERR_DATA_RANGE);
        }
        let mut data = self.table[a..a + n].to_vec();
        // An injected hardware fault shows in its register too.
        let hw = reg::HARDWARE_ERROR.0 as usize;
        if (a..a + n).contains(&hw) {
            data[hw - a] = self.hardware_bits();
        }
        Ok(data)
    }

    fn write(&mut self, address: u16, data: &[u8]) -> Result<(), u8> {
        let a = address as usize;
        if a + data.len() > self.table.len() {
            return Err(ERR_DATA_RANGE);
        }
        if address < reg::EEPROM_END && self.get(reg::TORQUE_ENABLE) == 1 {
            return Err(ERR_ACCESS);
        }
        // Torque cannot come on while a hardware error stands.
        if address == reg::TORQUE_ENABLE.0 && data.first() == Some(&1) && self.hardware_bits() != 0
        {
            return Err(ERR_ACCESS);
        }
        self.table[a..a + data.len()].copy_from_slice(data);
        let mut v = [0u8; 4];
        let n = data.len().min(4);
        v[..n].copy_from_slice(&data[..n]);
        self.written.push((address, u32::from_le_bytes(v)));
        Ok(())
    }

    /// The reply to an instruction addressed to this device.
    fn handle(&mut self, p: &Packet) -> Option<Vec<u8>> {
        if self.fault == Fault::Silent {
            return None;
        }
        let word = |i: usize| u16::from_le_bytes([p.params[i], p.params[i + 1]]);
        let reply = match p.instruction {
            PING => {
                let mut d = (self.model.number).to_le_bytes().to_vec();
                d.push(self.get(reg::FIRMWARE) as u8);
                self.status(0, &d)
            }
            READ if p.params.len() == 4 => match self.read(word(0), word(2)) {
                Ok(d) => self.status(0, &d),
                Err(e) => self.status(e, &[]),
            },
            WRITE if p.params.len() > 2 => match self.write(word(0), &p.params[2..]) {
                Ok(()) => self.status(0, &[]),
                Err(e) => self.status(e, &[]),
            },
            REBOOT => {
                // Clears the hardware error and the torque (an injected
                // hardware fault is the hardware's: it stays).
                self.set(reg::HARDWARE_ERROR, 0);
                self.set(reg::TORQUE_ENABLE, 0);
                self.status(0, &[])
            }
            _ => self.status(ERR_INSTRUCTION, &[]),
        };
        (p.id != BROADCAST).then_some(reply)
    }
}

/// Emulated servos on one bus.
#[derive(Debug, Clone, Default)]
pub struct Bus {
    pub devices: Vec<Device>,
    parser: Parser,
    /// Instructions refused for their CRC (the servos stay silent).
    pub bad_crc: u64,
}

impl Bus {
    pub fn new(devices: Vec<Device>) -> Self {
        Self {
            devices,
            ..Default::default()
        }
    }

    pub fn device_mut(&mut self, id: u8) -> Option<&mut Device> {
        self.devices.iter_mut().find(|d| d.id == id)
    }

    pub fn advance(&mut self, dt: f64) {
        for d in &mut self.devices {
            d.advance(dt);
        }
    }

    /// Bytes from the host in, the servos' replies out.
    pub fn feed(&mut self, bytes: &[u8]) -> Vec<u8> {
        let mut out = Vec::new();
        for parsed in self.parser.feed(bytes) {
            match parsed {
                Parsed::BadCrc { .. } => self.bad_crc += 1,
                Parsed::Packet(p) => out.extend(self.handle(&p)),
            }
        }
        out
    }

    fn handle(&mut self, p: &Packet) -> Vec<u8> {
        match p.instruction {
            SYNC_READ if p.id == BROADCAST && p.params.len() >= 4 => {
                let address = u16::from_le_bytes([p.params[0], p.params[1]]);
                let size = u16::from_le_bytes([p.params[2], p.params[3]]);
                // Each listed servo answers in the list's order.
                let mut out = Vec::new();
                for &id in &p.params[4..] {
                    let Some(d) = self.device_mut(id).filter(|d| d.fault != Fault::Silent) else {
                        continue;
                    };
                    let reply = match d.read(address, size) {
                        Ok(data) => d.status(0, &data),
                        Err(e) => d.status(e, &[]),
                    };
                    out.extend(reply);
                }
                out
            }
            SYNC_WRITE if p.id == BROADCAST && p.params.len() >= 4 => {
                let address = u16::from_le_bytes([p.params[0], p.params[1]]);
                let size = u16::from_le_bytes([p.params[2], p.params[3]]) as usize;
                for chunk in p.params[4..].chunks(size + 1) {
                    if chunk.len() == size + 1
                        && let Some(d) = self
                            .device_mut(chunk[0])
                            .filter(|d| d.fault != Fault::Silent)
                    {
                        let _ = d.write(address, &chunk[1..]);
                    }
                }
                Vec::new()
            }
            _ if p.id == BROADCAST => self
                .devices
                .iter_mut()
                .flat_map(|d| {
                    let mut direct = p.clone();
                    direct.id = d.id;
                    // A broadcast ping is answered by each; others are not.
                    if p.instruction == PING {
                        d.handle(&direct).unwrap_or_default()
                    } else {
                        d.handle(&direct);
                        Vec::new()
                    }
                })
                .collect(),
            _ => self
                .device_mut(p.id)
                .and_then(|d| d.handle(p))
                .unwrap_or_default(),
        }
    }
}

/// The host's side of the bytes the base sends each period, for the bus's
/// budget: a sync write of 4-byte goals and a sync read of `STATE`.
pub fn period_bytes(servos: usize) -> (usize, usize) {
    let ids: Vec<u8> = (1..=servos as u8).collect();
    let mut write = vec![0x74, 0x00, 0x04, 0x00];
    for &id in &ids {
        write.push(id);
        write.extend_from_slice(&[0x00, 0x08, 0x00, 0x00]);
    }
    let mut read = vec![0x7E, 0x00, 0x0A, 0x00];
    read.extend_from_slice(&ids);
    let sent =
        packet(BROADCAST, SYNC_WRITE, &write).len() + packet(BROADCAST, SYNC_READ, &read).len();
    let replies = servos * status(1, 0, &[0; 10]).len();
    (sent, replies)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn packets_match_the_e_manual() {
        // Ping of id 1 [ROBOTIS e-manual, Protocol 2.0]: CRC 0x4E19.
        assert_eq!(
            packet(1, PING, &[]),
            vec![0xFF, 0xFF, 0xFD, 0x00, 0x01, 0x03, 0x00, 0x01, 0x19, 0x4E]
        );
        // Its sync write example: goal position 150 to id 1, 170 to id 2.
        assert_eq!(
            packet(
                BROADCAST,
                SYNC_WRITE,
                &[
                    0x74, 0x00, 0x04, 0x00, 0x01, 0x96, 0x00, 0x00, 0x00, 0x02, 0xAA, 0x00, 0x00,
                    0x00
                ]
            ),
            vec![
                0xFF, 0xFF, 0xFD, 0x00, 0xFE, 0x11, 0x00, 0x83, 0x74, 0x00, 0x04, 0x00, 0x01, 0x96,
                0x00, 0x00, 0x00, 0x02, 0xAA, 0x00, 0x00, 0x00, 0x82, 0x87
            ]
        );
    }

    #[test]
    fn stuffing_round_trips_where_the_pattern_repeats() {
        // FF FF FF FD: the case a byte-by-byte reset misses.
        for body in [
            vec![0x55, 0x00, 0xFF, 0xFF, 0xFF, 0xFD, 0x08],
            vec![0xFF, 0xFF, 0xFD],
            vec![0xFF, 0xFF, 0xFD, 0xFD],
            vec![0x01, 0x02],
        ] {
            let s = stuff(&body);
            assert_eq!(unstuff(&s), body, "{s:02X?}");
            assert!(
                !s.windows(4).any(|w| w == [0xFF, 0xFF, 0xFD, 0x00]),
                "{s:02X?}"
            );
        }
        assert_eq!(
            stuff(&[0xFF, 0xFF, 0xFF, 0xFD]),
            vec![0xFF, 0xFF, 0xFF, 0xFD, 0xFD]
        );
    }

    #[test]
    fn an_emulated_bus_answers_sync_reads_in_order_and_keeps_faults() {
        let m = model("XM430-W350").unwrap();
        let mut bus = Bus {
            devices: vec![
                Device::new(1, m, 1000),
                Device::new(2, m, 2000),
                Device::new(3, m, 3000),
            ],
            ..Default::default()
        };
        bus.device_mut(2).unwrap().fault = Fault::Silent;
        // Torque on, a goal, a second of motion.
        for id in [1, 3] {
            bus.feed(&packet(id, WRITE, &[64, 0, 1]));
        }
        bus.feed(&packet(
            BROADCAST,
            SYNC_WRITE,
            &[116, 0, 4, 0, 1, 0xE8, 0x07, 0, 0, 3, 0xB8, 0x0B, 0, 0],
        ));
        bus.advance(1.0);
        let reply = bus.feed(&packet(BROADCAST, SYNC_READ, &[132, 0, 4, 0, 1, 2, 3]));
        let mut p = Parser::default();
        let got: Vec<(u8, i32)> = p
            .feed(&reply)
            .into_iter()
            .map(|x| match x {
                Parsed::Packet(s) => (s.id, i32::from_le_bytes(s.params[1..5].try_into().unwrap())),
                other => panic!("{other:?}"),
            })
            .collect();
        assert_eq!(got, vec![(1, 2024), (3, 3000)]);
        // EEPROM with torque on: access error; a hardware fault raises the
        // alert bit and keeps the torque off.
        let r = p.feed(&bus.feed(&packet(1, WRITE, &[11, 0, 4])));
        assert!(matches!(&r[..], [Parsed::Packet(s)] if s.params[0] == ERR_ACCESS));
        bus.device_mut(3).unwrap().fault = Fault::Hardware(HW_OVERLOAD);
        let r = p.feed(&bus.feed(&packet(3, PING, &[])));
        assert!(
            matches!(&r[..], [Parsed::Packet(s)] if s.params[0] == ALERT && s.params[1..3] == [0xFC, 0x03])
        );
        assert_eq!(
            hardware_errors(HW_OVERLOAD | HW_OVERHEATING),
            ["overheating", "overload"]
        );
        bus.device_mut(1).unwrap().fault = Fault::BadCrc;
        assert!(matches!(
            &p.feed(&bus.feed(&packet(1, PING, &[])))[..],
            [Parsed::BadCrc { id: 1 }]
        ));
    }

    #[test]
    fn the_period_budget() {
        // Four servos: 34 + 18 bytes sent, 4 x 21 bytes of replies.
        assert_eq!(period_bytes(4), (52, 84));
    }
}
