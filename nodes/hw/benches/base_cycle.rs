//! The base loop's own CPU per control cycle with the Dynamixel backend
//! (issue 19's target: median at most 50 us): the goals' sync write packet,
//! the sync read's packet, the parse of the servos' status replies and of
//! one load-cell line, and the base core's step with a fresh command (the
//! worst case: at 500 Hz a 10 Hz command comes one cycle in 50). The
//! serial port's syscalls and the bus's own time are not CPU of ours; the
//! bus's time is printed from the packet sizes.
//!
//! `cargo bench -p taut_hw --bench base_cycle`

use std::hint::black_box;

use criterion::Criterion;
use taut_core::control::cable_loop::Command;
use taut_core::hw::dynamixel::{
    BROADCAST, Parsed, Parser, SYNC_READ, SYNC_WRITE, packet, period_bytes, reg, status,
};
use taut_core::hw::loadcell::{Calibration, Decoder, Frame, encode};
use taut_core::model::parse_robot;
use taut_core::node::base::{BaseCore, BaseInputs, WinchState};
use taut_core::node::fleet::{FleetOptions, fleet_params};
use taut_core::sim::parse_scenario;
use taut_core::time::{Span, Stamp};

const IDS: [u8; 2] = [11, 12];

fn base() -> BaseCore {
    let root = concat!(env!("CARGO_MANIFEST_DIR"), "/../../params/");
    let read = |p: &str| std::fs::read_to_string(format!("{root}{p}")).unwrap();
    let robot = parse_robot(&read("robots/mcdpr_4base_8cable.yaml"), "robot").unwrap();
    let sc = parse_scenario(&read("scenarios/mcdpr_parked_hold.yaml"), "scenario").unwrap();
    let opts = FleetOptions {
        htlca: true,
        ..Default::default()
    };
    fleet_params("scenario.yaml", "robot.yaml", &sc, &robot, &opts)
        .base_core(0, &robot)
        .unwrap()
}

fn main() {
    for servos in [2, 4, 8] {
        let (sent, replies) = period_bytes(servos);
        let bytes = sent + replies;
        // 10 bits per byte (start, 8 data, stop); each servo waits its
        // return delay before answering (register 9: 2 us per unit,
        // factory 250 = 500 us; set it to 0 on a winch bus).
        for baud in [1_000_000.0, 4_000_000.0] {
            let wire = bytes as f64 * 10.0 / baud * 1e3;
            println!(
                "bus budget: {servos} servos, {sent} B sent + {replies} B replies = {bytes} B; at {} Mbit/s {wire:.3} ms on the wire, +{:.3} ms with the factory return delay, of a 2 ms period",
                baud / 1e6,
                servos as f64 * 0.5
            );
        }
    }

    let mut core = base();
    let origin = core.winch_origin().to_vec();
    let cpm = 4096.0 / (2.0 * std::f64::consts::PI * 0.01);
    // The servos' replies to the sync read (current, velocity, position).
    let replies: Vec<u8> = IDS
        .iter()
        .flat_map(|&id| {
            let mut d = Vec::new();
            d.extend_from_slice(&12i16.to_le_bytes());
            d.extend_from_slice(&3i32.to_le_bytes());
            d.extend_from_slice(&0i32.to_le_bytes());
            status(id, 0, &d)
        })
        .collect();
    let line = encode(&Frame {
        sequence: 1,
        micros: 0,
        raw: vec![250_000, 260_000],
    });
    let cal = Calibration {
        offset: vec![0.0; 2],
        gain: vec![100_000.0; 2],
    };
    let mut parser = Parser::default();
    let mut decoder = Decoder::default();
    let mut setpoints = vec![0.0; 2];
    let mut now = Stamp::from_secs(1.0);
    let mut sequence = 0;
    let mut c = Criterion::default().configure_from_args().sample_size(50);
    c.bench_function("base_cycle/dynamixel_2_winches", |b| {
        b.iter(|| {
            now += Span::from_millis(2);
            sequence += 1;
            // The goals of the last step, as one sync write.
            let mut params = Vec::with_capacity(4 + 5 * IDS.len());
            params.extend_from_slice(&reg::GOAL_POSITION.0.to_le_bytes());
            params.extend_from_slice(&reg::GOAL_POSITION.1.to_le_bytes());
            for (&id, s) in IDS.iter().zip(&setpoints) {
                params.push(id);
                params.extend_from_slice(&((s * cpm).round() as i32).to_le_bytes());
            }
            black_box(packet(BROADCAST, SYNC_WRITE, &params));
            let mut read = Vec::with_capacity(6);
            read.extend_from_slice(&reg::STATE.0.to_le_bytes());
            read.extend_from_slice(&reg::STATE.1.to_le_bytes());
            read.extend_from_slice(&IDS);
            black_box(packet(BROADCAST, SYNC_READ, &read));
            let mut position = Vec::with_capacity(2);
            for p in parser.feed(black_box(&replies)) {
                if let Parsed::Packet(p) = p {
                    let d = &p.params[1..];
                    let counts = i32::from_le_bytes([d[6], d[7], d[8], d[9]]);
                    position.push(f64::from(counts) / cpm);
                }
            }
            let frame = decoder.feed(line.as_bytes()).pop().unwrap().unwrap();
            let effort = cal.tensions(&frame).unwrap();
            let state = [WinchState {
                stamp: now,
                position,
                effort,
            }];
            let command = [Command {
                stamp: now,
                sequence,
                lengths: origin.clone(),
                tensions: vec![2.5, 2.6],
                control_time: 0.1,
                drive_from: None,
                assumed: None,
            }];
            let out = core.step(
                BaseInputs {
                    commands: &command,
                    winch: &state,
                    wheel: &[],
                    imu: &[],
                    emergency_stop: None,
                    bus_lost: None,
                    plan: None,
                },
                now,
            );
            if let Some(w) = &out.winch {
                setpoints.clone_from(w);
            }
        })
    });
    c.final_summary();
    // What the cycles did: every command taken, none refused.
    let s = core.summary(now);
    println!(
        "commands received {}, rejected {}, refused readings {} {}",
        s.commands_received, s.commands_rejected, s.refused_readings, s.last_rejection
    );
    assert!(s.commands_received > 1000 && s.commands_rejected == 0 && s.refused_readings == 0);
}
