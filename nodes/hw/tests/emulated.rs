//! The winches' bus and the load cells' line through real serial ports:
//! taut_hw's host side (dynamixel2 for the start-up transactions, our own
//! sync read/write per period) against the emulators on pseudo-terminals.

use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use taut_core::hw::dynamixel::{self, Bus, Device, Fault, HW_OVERHEATING, Mode, reg};
use taut_core::hw::{DynamixelParams, LoadCellParams};
use taut_core::model::Winch;
use taut_core::time::{Span, Stamp};
use taut_hw::dynamixel::{BusError, Servos};
use taut_hw::emulator::{LoadCellBoard, Serving, serve_dynamixel, serve_loadcell};
use taut_hw::pty::Pty;
use taut_hw::winches::{WinchEvent, Winches};

/// Servos served on a pty by a thread.
struct Emulated {
    path: PathBuf,
    stop: Arc<AtomicBool>,
    unplugged: Arc<AtomicBool>,
    goals: Arc<Mutex<Vec<(u8, i32)>>>,
    thread: Option<JoinHandle<Bus>>,
}

impl Emulated {
    fn new(devices: Vec<Device>) -> Self {
        let pty = Pty::open(None).expect("a pty");
        let path = pty.path.clone();
        let stop = Arc::new(AtomicBool::new(false));
        let unplugged = Arc::new(AtomicBool::new(false));
        let goals = Arc::new(Mutex::new(Vec::new()));
        let (s, u, g) = (stop.clone(), unplugged.clone(), goals.clone());
        let thread = std::thread::spawn(move || {
            let mut bus = Bus::new(devices);
            let mut on_goal = |id, goal| g.lock().unwrap().push((id, goal));
            serve_dynamixel(
                &pty,
                &mut bus,
                Serving {
                    stop: &s,
                    unplugged: &u,
                    on_goal: &mut on_goal,
                },
            )
            .expect("served");
            bus
        });
        Self {
            path,
            stop,
            unplugged,
            goals,
            thread: Some(thread),
        }
    }

    fn finish(mut self) -> Bus {
        self.stop.store(true, Ordering::Relaxed);
        self.thread.take().unwrap().join().unwrap()
    }
}

fn xm430() -> &'static dynamixel::Model {
    dynamixel::model("XM430-W350").unwrap()
}

fn params(path: &std::path::Path, ids: &[u8]) -> DynamixelParams {
    DynamixelParams {
        port: path.display().to_string(),
        baud: 1_000_000,
        ids: ids.to_vec(),
        model: xm430(),
        mode: Mode::ExtendedPosition,
        signs: vec![1.0; ids.len()],
        reboot_on_error: false,
        timeout: 0.01,
        lost_after: Span::from_millis(100),
        torque_off_at_exit: false,
    }
}

#[test]
fn start_up_holds_where_the_servos_are_then_one_sync_write_and_read_per_period() {
    let mut devices = vec![
        Device::new(1, xm430(), 1000),
        Device::new(2, xm430(), -5000),
    ];
    // Found in position mode with the torque off, as after a power cycle.
    for d in &mut devices {
        d.set(reg::OPERATING_MODE, 3);
        d.set(reg::TORQUE_ENABLE, 0);
    }
    let emu = Emulated::new(devices);
    let (mut servos, zero) = Servos::open(&params(&emu.path, &[1, 2])).expect("opens");
    assert_eq!(zero, vec![1000, -5000]);
    // Nothing moved at start: no goal other than the present positions.
    assert!(
        emu.goals
            .lock()
            .unwrap()
            .iter()
            .all(|g| *g == (1, 1000) || *g == (2, -5000))
    );

    servos.write_goals(&[1100, -5100]).unwrap();
    let until = Instant::now() + Duration::from_secs(2);
    let state = loop {
        let s = servos.read_state().unwrap();
        let s: Vec<_> = s.into_iter().map(|s| s.expect("both answer")).collect();
        if s[0].position == 1100 && s[1].position == -5100 || Instant::now() > until {
            break s;
        }
        std::thread::sleep(Duration::from_millis(5));
    };
    assert_eq!((state[0].id, state[0].position), (1, 1100));
    assert_eq!((state[1].id, state[1].position), (2, -5100));
    assert!(!state[0].alert);
    let health = servos.health().unwrap();
    let h = health[0].as_ref().unwrap();
    assert_eq!(
        (h.hardware_error, h.voltage, h.temperature),
        (0, 12.0, 35.0)
    );

    // Per period: the sync write and the sync read's packet, 4 replies.
    let stats = servos.stats;
    assert!(stats.periods >= 1);
    assert_eq!(stats.missing, 0);
    let bus = emu.finish();
    for d in &bus.devices {
        assert_eq!(d.get(reg::OPERATING_MODE), Mode::ExtendedPosition as u32);
        assert_eq!(d.get(reg::TORQUE_ENABLE), 1);
    }
    assert_eq!(bus.bad_crc, 0);
}

#[test]
fn a_wrong_id_model_port_or_a_hardware_error_refuses_to_start_naming_the_parameter() {
    let emu = Emulated::new(vec![Device::new(1, xm430(), 0)]);
    let e = Servos::open(&params(&emu.path, &[1, 7])).err().unwrap();
    assert!(matches!(e, BusError::NoAnswer { id: 7, .. }), "{e}");
    assert_eq!(e.field(), "dynamixel.ids");

    let mut p = params(&emu.path, &[1]);
    p.model = dynamixel::model("XM540-W270").unwrap();
    let e = Servos::open(&p).err().unwrap();
    assert_eq!(e.field(), "dynamixel.model");
    assert!(
        e.to_string().contains("is a XM430-W350, not a XM540-W270"),
        "{e}"
    );

    let e = Servos::open(&params(&emu.path, &[9])).err().unwrap();
    assert_eq!(e.field(), "dynamixel.baud", "{e}");

    let e = Servos::open(&params(std::path::Path::new("/dev/ttyNOPE"), &[1]))
        .err()
        .unwrap();
    assert_eq!(e.field(), "dynamixel.port");
    assert!(emu.goals.lock().unwrap().is_empty(), "nothing was written");
    emu.finish();

    let mut hot = Device::new(1, xm430(), 0);
    hot.fault = Fault::Hardware(HW_OVERHEATING);
    let emu = Emulated::new(vec![hot]);
    let e = Servos::open(&params(&emu.path, &[1])).err().unwrap();
    assert_eq!(e.field(), "dynamixel.reboot_on_error", "{e}");
    assert!(e.to_string().contains("overheating"), "{e}");
    // A reboot does not clear an error that is still there.
    let mut p = params(&emu.path, &[1]);
    p.reboot_on_error = true;
    let e = Servos::open(&p).err().unwrap();
    assert!(e.to_string().contains("still after a reboot"), "{e}");
    assert!(emu.goals.lock().unwrap().is_empty(), "nothing was written");
    emu.finish();
}

#[test]
fn a_servo_answering_with_bad_crcs_refuses_to_start_naming_it() {
    let mut bad = Device::new(2, xm430(), 0);
    bad.fault = Fault::BadCrc;
    let emu = Emulated::new(vec![Device::new(1, xm430(), 0), bad]);
    let e = Servos::open(&params(&emu.path, &[1, 2])).err().unwrap();
    assert!(e.to_string().contains("id 2"), "{e}");
    assert!(emu.goals.lock().unwrap().is_empty(), "nothing was written");
    emu.finish();
}

fn winch() -> Winch {
    Winch {
        drum_radius: 0.01,
        counts_per_rev: 4096.0,
    }
}

#[test]
fn the_winches_read_lengths_and_tensions_hold_on_a_pulled_bus_and_come_back() {
    let emu = Emulated::new(vec![
        Device::new(1, xm430(), 500),
        Device::new(2, xm430(), 0),
    ]);
    let cells = Pty::open(None).unwrap();
    let cell_path = cells.path.clone();
    let stop = Arc::new(AtomicBool::new(false));
    let s = stop.clone();
    let board = std::thread::spawn(move || {
        let board = LoadCellBoard {
            // 2 N and 3 N at 1000 counts/N over a 50 000 tare.
            raw: vec![52_000, 53_000],
            noise: 0,
            rate: 200.0,
            garble_every: 0,
        };
        serve_loadcell(&cells, &board, &s).unwrap()
    });
    let mut bus = params(&emu.path, &[1, 2]);
    bus.signs = vec![1.0, -1.0];
    bus.lost_after = Span::from_millis(300);
    let lc = LoadCellParams {
        port: cell_path.display().to_string(),
        baud: 115_200,
        offset: vec![50_000.0; 2],
        gain: vec![1000.0; 2],
    };
    let w = winch();
    let mut winches = Winches::open(&bus, &lc, &w, Span::from_millis(100)).expect("opens");
    let cpm = w.counts_per_metre();

    // The base's clock, passed in: 10 ms a period, whatever the machine's
    // load (the bus's timing is the reads' times, not the wall clock's).
    let clock = std::cell::Cell::new(Stamp::ZERO);
    let period = || {
        clock.set(clock.get() + Span::from_millis(10));
        clock.get()
    };

    // Paid out 10 mm on winch 0, 20 mm on winch 1 (wound the other way).
    let target = [0.010, 0.020];
    let until = Instant::now() + Duration::from_secs(3);
    let state = loop {
        winches.write_goals(&target);
        std::thread::sleep(Duration::from_millis(5));
        let (s, _) = winches.read_events(period());
        let there = s.as_ref().is_some_and(|s| {
            (s.position[0] - target[0]).abs() < 1.0 / cpm
                && (s.position[1] - target[1]).abs() < 1.0 / cpm
                && s.effort.iter().all(|e| e.is_finite())
        });
        if there || Instant::now() > until {
            break s.expect("a state");
        }
    };
    assert!((state.position[0] - 0.010).abs() <= 1.0 / cpm, "{state:?}");
    assert!((state.position[1] - 0.020).abs() <= 1.0 / cpm, "{state:?}");
    assert!((state.effort[0] - 2.0).abs() < 1e-9 && (state.effort[1] - 3.0).abs() < 1e-9);
    let last = *emu.goals.lock().unwrap().last().unwrap();
    assert_eq!(last, (2, (-0.020 * cpm).round() as i32));

    // Silent for 29 periods, less than lost_after (0.3 s): no state those
    // periods, no loss.
    emu.unplugged.store(true, Ordering::Relaxed);
    for _ in 0..29 {
        let (s, e) = winches.read_events(period());
        assert!(s.is_none(), "{s:?}");
        assert!(e.is_empty(), "{e:?}");
    }
    emu.unplugged.store(false, Ordering::Relaxed);
    let (s, e) = winches.read_events(period());
    assert!(s.is_some() && e.is_empty(), "{s:?} {e:?}");

    // Pulled: one BusLost at the read 0.3 s after the first silent one, no
    // state, and the servos keep their goal.
    emu.unplugged.store(true, Ordering::Relaxed);
    let written = emu.goals.lock().unwrap().len();
    let mut events = Vec::new();
    let (mut silent_from, mut lost_at) = (None, None);
    for _ in 0..100 {
        let t = period();
        winches.write_goals(&[0.5, 0.5]);
        let (s, e) = winches.read_events(t);
        assert!(s.is_none());
        silent_from.get_or_insert(t);
        if lost_at.is_none() && !e.is_empty() {
            lost_at = Some(t);
        }
        events.extend(e);
    }
    let lost = events
        .iter()
        .filter(|e| matches!(e, WinchEvent::BusLost(_)))
        .count();
    assert_eq!(lost, 1, "{events:?}");
    let after = lost_at.unwrap() - silent_from.unwrap();
    assert_eq!(after, Span::from_millis(300), "lost after {after}");
    assert_eq!(
        emu.goals.lock().unwrap().len(),
        written,
        "no goal while unplugged"
    );

    // Plugged back: BusBack at the first read a retry period (0.5 s) after
    // the last attempt, holding where it is.
    emu.unplugged.store(false, Ordering::Relaxed);
    let plugged = clock.get();
    let mut back = None;
    for _ in 0..100 {
        let t = period();
        let (_, e) = winches.read_events(t);
        if e.contains(&WinchEvent::BusBack) {
            back = Some(t);
            break;
        }
    }
    let back = back.expect("the bus came back") - plugged;
    assert!(
        back > Span::ZERO && back <= Span::from_millis(500),
        "back after {back}"
    );
    let (s, _) = winches.read_events(period());
    let s = s.expect("reads again");
    assert!((s.position[0] - 0.010).abs() <= 1.0 / cpm, "{s:?}");
    winches.shut_down().unwrap();
    let bus = emu.finish();
    // Torque stays on at exit (the EE hangs on its cables).
    assert!(bus.devices.iter().all(|d| d.get(reg::TORQUE_ENABLE) == 1));
    stop.store(true, Ordering::Relaxed);
    assert!(board.join().unwrap() > 0);
}

#[test]
fn stale_load_cells_give_no_tension() {
    let emu = Emulated::new(vec![Device::new(1, xm430(), 0)]);
    // A board that sends nothing.
    let cells = Pty::open(None).unwrap();
    let lc = LoadCellParams {
        port: cells.path.display().to_string(),
        baud: 115_200,
        offset: vec![0.0],
        gain: vec![1.0],
    };
    let mut winches = Winches::open(
        &params(&emu.path, &[1]),
        &lc,
        &winch(),
        Span::from_millis(100),
    )
    .unwrap();
    let (s, _) = winches.read_events(Stamp::ZERO);
    let s = s.expect("the servo answers");
    assert_eq!(s.position, vec![0.0]);
    assert!(s.effort[0].is_nan(), "no frame: no tension");
    emu.finish();
}
