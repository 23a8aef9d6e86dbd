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
    /// Every register write (id, address, value).
    writes: Arc<Mutex<Vec<(u8, u16, u32)>>>,
    thread: Option<JoinHandle<Bus>>,
}

impl Emulated {
    fn new(devices: Vec<Device>) -> Self {
        let pty = Pty::open(None).expect("a pty");
        let path = pty.path.clone();
        let stop = Arc::new(AtomicBool::new(false));
        let unplugged = Arc::new(AtomicBool::new(false));
        let goals = Arc::new(Mutex::new(Vec::new()));
        let writes = Arc::new(Mutex::new(Vec::new()));
        let (s, u, g, w) = (
            stop.clone(),
            unplugged.clone(),
            goals.clone(),
            writes.clone(),
        );
        let thread = std::thread::spawn(move || {
            let mut bus = Bus::new(devices);
            let mut on_goal = |id, goal| g.lock().unwrap().push((id, goal));
            let mut on_write = |id, address, value| w.lock().unwrap().push((id, address, value));
            serve_dynamixel(
                &pty,
                &mut bus,
                Serving {
                    stop: &s,
                    unplugged: &u,
                    on_goal: &mut on_goal,
                    on_write: &mut on_write,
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
            writes,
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
    // The check writes nothing: the torque stays as found.
    assert_eq!(*emu.writes.lock().unwrap(), []);
    // Armed: the mode (torque off first: EEPROM), goal = present, torque on.
    assert_eq!(servos.hold().unwrap(), vec![1000, -5000]);
    let (mode, goal, torque) = (
        reg::OPERATING_MODE.0,
        reg::GOAL_POSITION.0,
        reg::TORQUE_ENABLE.0,
    );
    let x = Mode::ExtendedPosition as u32;
    assert_eq!(
        *emu.writes.lock().unwrap(),
        [
            (1, torque, 0),
            (1, mode, x),
            (1, goal, 1000),
            (1, torque, 1),
            (2, torque, 0),
            (2, mode, x),
            (2, goal, -5000i32 as u32),
            (2, torque, 1)
        ]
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

/// A load-cell board on a pty, sending until its flag.
struct Board {
    path: String,
    stop: Arc<AtomicBool>,
    thread: JoinHandle<u64>,
}

fn board(channels: usize) -> Board {
    let cells = Pty::open(None).unwrap();
    let path = cells.path.display().to_string();
    let stop = Arc::new(AtomicBool::new(false));
    let s = stop.clone();
    let thread = std::thread::spawn(move || {
        let board = LoadCellBoard {
            raw: vec![2000; channels],
            noise: 0,
            rate: 200.0,
            garble_every: 0,
        };
        serve_loadcell(&cells, &board, &s).unwrap()
    });
    Board { path, stop, thread }
}

fn cells(port: &str, channels: usize) -> LoadCellParams {
    LoadCellParams {
        port: port.to_string(),
        baud: 115_200,
        offset: vec![0.0; channels],
        gain: vec![1000.0; channels],
    }
}

#[test]
fn stale_load_cells_give_no_tension_and_a_silent_board_refuses_configure() {
    let emu = Emulated::new(vec![Device::new(1, xm430(), 0)]);
    // A board that sends nothing: configure names the load cells' port.
    let silent = Pty::open(None).unwrap();
    let max_age = Span::from_millis(100);
    let bus = params(&emu.path, &[1]);
    let lc = cells(&silent.path.display().to_string(), 1);
    let e = Winches::open(&bus, &lc, &winch(), max_age).err().unwrap();
    assert_eq!(e.field, "loadcell.port", "{e}");
    assert!(e.message.contains("no good frame of 1 load cells"), "{e}");
    assert_eq!(*emu.writes.lock().unwrap(), [], "nothing was written");

    // A board that stops: its last frame goes stale after max_age.
    let b = board(1);
    let mut winches = Winches::open(&bus, &cells(&b.path, 1), &winch(), max_age).unwrap();
    // A frame on the base's clock (configure's were on its own).
    std::thread::sleep(Duration::from_millis(20));
    let (s, _) = winches.read_events(Stamp::ZERO);
    assert!(s.expect("the servo answers").effort[0].is_finite());
    b.stop.store(true, Ordering::Relaxed);
    b.thread.join().unwrap();
    std::thread::sleep(Duration::from_millis(50));
    let (s, _) = winches.read_events(Stamp::ZERO + Span::from_millis(10));
    let (s2, _) = winches.read_events(Stamp::ZERO + Span::from_millis(200));
    assert_eq!(s.as_ref().unwrap().position, vec![0.0]);
    assert!(
        s2.expect("the servo answers").effort[0].is_nan(),
        "stale: no tension"
    );
    emu.finish();
}

/// A managed base's stages on the servos' side: configure reads and
/// writes nothing (the torque as found: here on, as a base left it),
/// activate arms (goal = present, torque on), deactivate stops them where
/// they are (goal = present only), cleanup holds and, with
/// torque_off_at_exit, turns the torque off; a second configure counts
/// from the first one's zero.
#[test]
fn the_winches_configure_writing_nothing_then_arm_stop_and_close() {
    let mut devices = vec![Device::new(1, xm430(), 700), Device::new(2, xm430(), -300)];
    for d in &mut devices {
        d.set(reg::OPERATING_MODE, Mode::ExtendedPosition as u32);
        d.set(reg::TORQUE_ENABLE, 1);
    }
    let emu = Emulated::new(devices);
    let b = board(2);
    let mut bus = params(&emu.path, &[1, 2]);
    bus.torque_off_at_exit = true;
    let (goal, torque) = (reg::GOAL_POSITION.0, reg::TORQUE_ENABLE.0);
    let taken = || std::mem::take(&mut *emu.writes.lock().unwrap());
    let mut w = Winches::closed(&bus, &cells(&b.path, 2), &winch(), Span::from_millis(100));
    let (s, _) = w.read_events(Stamp::ZERO);
    assert!(s.is_none(), "closed: nothing read");
    w.configure().unwrap();
    assert_eq!(taken(), [], "configure writes nothing");
    w.activate().unwrap();
    let want = [
        (1, goal, 700),
        (1, torque, 1),
        (2, goal, -300i32 as u32),
        (2, torque, 1),
    ];
    assert_eq!(taken(), want);
    w.write_goals(&[0.001, 0.0]);
    std::thread::sleep(Duration::from_millis(200));
    let (s, _) = w.read_events(Stamp::ZERO);
    let moved = s.expect("a state").position[0];
    assert!(moved > 0.0009, "{moved}");
    taken();
    w.deactivate().unwrap();
    let here = taken();
    assert_eq!(here.len(), 2, "{here:?}");
    assert!(
        here.iter().all(|&(_, a, _)| a == goal),
        "goals only: {here:?}"
    );
    w.close().unwrap();
    let closed = taken();
    assert_eq!(
        closed
            .iter()
            .filter(|&&(_, a, v)| a == torque && v == 0)
            .count(),
        2,
        "{closed:?}"
    );
    // Configured again: the lengths still count from the first zero.
    w.configure().unwrap();
    assert_eq!(taken(), []);
    w.activate().unwrap();
    let (s, _) = w.read_events(Stamp::ZERO);
    assert!((s.expect("a state").position[0] - moved).abs() < 1e-4);
    w.close().unwrap();
    b.stop.store(true, Ordering::Relaxed);
    b.thread.join().unwrap();
    emu.finish();
}
