//! The devices' side on a pseudo-terminal: X-series servos answering
//! Protocol 2.0 (the control tables and faults of
//! `taut_core::hw::dynamixel::Bus`), and a load-cell microcontroller
//! sending the line protocol of `taut_core::hw::loadcell`. What `taut hw
//! emulate` runs; checked against ROBOTIS's own Python SDK
//! (tests/interop/dynamixel_sdk_check.py).

use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use taut_core::hw::dynamixel::{Bus, reg};
use taut_core::hw::loadcell::{Frame, encode};

use crate::pty::Pty;

/// What an emulator did.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Served {
    pub bytes_in: u64,
    pub bytes_out: u64,
    pub bad_crc: u64,
}

/// How `serve_dynamixel` runs: until `stop`; while `unplugged`, every
/// byte is dropped unanswered (a pulled cable: the servos keep their goal
/// and keep moving to it); each change of a goal position goes to
/// `on_goal` (id, goal), and every register write to `on_write` (id,
/// address, value).
pub struct Serving<'a> {
    pub stop: &'a AtomicBool,
    pub unplugged: &'a AtomicBool,
    pub on_goal: &'a mut dyn FnMut(u8, i32),
    pub on_write: &'a mut dyn FnMut(u8, u16, u32),
}

/// Serves `bus` on `pty`; the servos move by the wall clock.
pub fn serve_dynamixel(pty: &Pty, bus: &mut Bus, serving: Serving<'_>) -> std::io::Result<Served> {
    let mut served = Served::default();
    let mut buf = [0u8; 4096];
    let mut last = Instant::now();
    let goals = |bus: &Bus| -> Vec<u32> {
        bus.devices
            .iter()
            .map(|d| d.get(reg::GOAL_POSITION))
            .collect()
    };
    while !serving.stop.load(Ordering::Relaxed) {
        let n = pty.read(&mut buf, Duration::from_millis(1))?;
        let now = Instant::now();
        bus.advance((now - last).as_secs_f64());
        last = now;
        if n == 0 || serving.unplugged.load(Ordering::Relaxed) {
            continue;
        }
        served.bytes_in += n as u64;
        let before = goals(bus);
        let reply = bus.feed(&buf[..n]);
        for (d, was) in bus.devices.iter_mut().zip(before) {
            for (address, value) in d.written.drain(..) {
                (serving.on_write)(d.id, address, value);
            }
            let goal = d.get(reg::GOAL_POSITION);
            if goal != was {
                (serving.on_goal)(d.id, goal as i32);
            }
        }
        if !reply.is_empty() {
            served.bytes_out += reply.len() as u64;
            pty.write(&reply)?;
        }
        served.bad_crc = bus.bad_crc;
    }
    Ok(served)
}

/// How an emulated load-cell board behaves.
#[derive(Debug, Clone, PartialEq)]
pub struct LoadCellBoard {
    /// Counts per channel (constant), and the noise added [counts].
    pub raw: Vec<i32>,
    pub noise: i32,
    /// Frames per second.
    pub rate: f64,
    /// Every n-th frame garbled (0: none).
    pub garble_every: u64,
}

/// Sends frames on `pty` until `stop`.
pub fn serve_loadcell(pty: &Pty, board: &LoadCellBoard, stop: &AtomicBool) -> std::io::Result<u64> {
    let start = Instant::now();
    let period = Duration::from_secs_f64(1.0 / board.rate.max(1e-3));
    let mut next = start;
    let mut sequence: u32 = 0;
    let mut buf = [0u8; 256];
    // A small deterministic dither for the noise.
    let mut seed: u64 = 0x9E37_79B9_7F4A_7C15;
    while !stop.load(Ordering::Relaxed) {
        // Whatever the host sends is read and dropped (the board has no
        // commands); the read paces the loop too.
        let wait = next.saturating_duration_since(Instant::now());
        pty.read(&mut buf, wait.min(Duration::from_millis(5)))?;
        if Instant::now() < next {
            continue;
        }
        next += period;
        sequence = sequence.wrapping_add(1);
        let raw = board
            .raw
            .iter()
            .map(|&r| {
                seed = seed.wrapping_mul(6_364_136_223_846_793_005).wrapping_add(1);
                let u = ((seed >> 33) as f64 / (1u64 << 31) as f64) * 2.0 - 1.0;
                r + (u * board.noise as f64).round() as i32
            })
            .collect();
        let micros = start.elapsed().as_micros() as u32;
        let mut line = encode(&Frame {
            sequence,
            micros,
            raw,
        })
        .into_bytes();
        if board.garble_every > 0 && (sequence as u64).is_multiple_of(board.garble_every) {
            line[6] ^= 0x04;
        }
        pty.write(&line)?;
    }
    Ok(sequence as u64)
}
