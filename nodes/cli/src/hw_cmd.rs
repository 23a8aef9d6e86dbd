//! `taut hw`: the hardware's tools.
//! - `emulate dynamixel|loadcell`: a device on a pseudo-terminal, for a
//!   base node to drive without hardware (and for the tests);
//! - `loadcell tare|calibrate`: the load cells' offsets and gains, written
//!   as a params YAML overlay for the base node (`--params-file`).

use std::io::Write;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, SystemTime, UNIX_EPOCH};

use clap::Subcommand;
use taut_core::hw::dynamixel::{self, Bus, Device, Fault, reg};
use taut_core::hw::loadcell::Calibration;
use taut_core::params::Parameters;
use taut_hw::emulator::{LoadCellBoard, Serving, serve_dynamixel, serve_loadcell};
use taut_hw::loadcell::LoadCells;
use taut_hw::pty::Pty;

use crate::Failure;

/// Standard gravity [m/s^2], for a known mass's weight.
const G: f64 = 9.80665;

#[derive(Subcommand)]
pub enum HwCommand {
    /// An emulated device on a pseudo-terminal (until Ctrl-C).
    #[command(subcommand)]
    Emulate(EmulateCommand),
    /// The load cells' tare and gain, written to a params YAML.
    #[command(subcommand)]
    Loadcell(LoadcellCommand),
}

#[derive(Subcommand)]
pub enum EmulateCommand {
    /// X-series servos answering Protocol 2.0. SIGUSR1 unplugs the bus
    /// (nothing answers, the servos keep going to their goal), a second
    /// SIGUSR1 plugs it back.
    Dynamixel {
        /// A stable path to the pseudo-terminal (a symlink), e.g. /tmp/ttyDXL.
        #[arg(long)]
        link: PathBuf,
        /// The servos' ids, comma separated.
        #[arg(long, value_delimiter = ',', default_value = "1")]
        ids: Vec<u8>,
        #[arg(long, default_value = "XM430-W350")]
        model: String,
        /// Present position at power-on [counts], every servo.
        #[arg(long, default_value_t = 0)]
        position: i32,
        /// Faults: `ID:silent`, `ID:bad_crc` or `ID:hardware=BITS`.
        #[arg(long)]
        fault: Vec<String>,
        /// Each change of a goal position, as CSV `unix_time,id,goal`.
        #[arg(long)]
        goals_log: Option<PathBuf>,
        /// Every register write the servos took, as CSV
        /// `unix_time,id,register,value` (register: goal_position,
        /// torque_enable, operating_mode or the address).
        #[arg(long)]
        writes_log: Option<PathBuf>,
    },
    /// A load-cell board sending `$TLC` frames (docs/LOADCELL_PROTOCOL.md).
    Loadcell {
        #[arg(long)]
        link: PathBuf,
        /// Counts per channel, comma separated.
        #[arg(long, value_delimiter = ',', allow_hyphen_values = true)]
        raw: Vec<i32>,
        /// Uniform noise added to each count [counts].
        #[arg(long, default_value_t = 0)]
        noise: i32,
        /// Frames per second.
        #[arg(long, default_value_t = 80.0)]
        rate: f64,
        /// Garble every n-th frame's text (0: none).
        #[arg(long, default_value_t = 0)]
        garble_every: u64,
    },
}

#[derive(Subcommand)]
pub enum LoadcellCommand {
    /// With the cables unloaded: each channel's mean count is its offset.
    Tare {
        #[command(flatten)]
        port: PortArgs,
    },
    /// With a known mass hung on one cable: that channel's gain
    /// [counts/N], from the offsets already in `--out` (run tare first).
    Calibrate {
        #[command(flatten)]
        port: PortArgs,
        /// The mass hung on the cable [kg].
        #[arg(long)]
        known_mass: f64,
        /// The channel it hangs on (the base's cable order).
        #[arg(long, default_value_t = 0)]
        channel: usize,
    },
}

#[derive(clap::Args)]
pub struct PortArgs {
    #[arg(long, default_value = "/dev/ttyACM0")]
    port: PathBuf,
    #[arg(long, default_value_t = 115_200)]
    baud: u32,
    /// How long to average [s].
    #[arg(long, default_value_t = 2.0)]
    seconds: f64,
    /// The params YAML to write (read first, if it exists).
    #[arg(long)]
    out: PathBuf,
    /// The base node the overlay is for.
    #[arg(long, default_value = "/base_0/base")]
    node: String,
}

pub fn run(cmd: HwCommand) -> Result<(), Failure> {
    match cmd {
        HwCommand::Emulate(EmulateCommand::Dynamixel {
            link,
            ids,
            model,
            position,
            fault,
            goals_log,
            writes_log,
        }) => {
            let logs = [goals_log.as_deref(), writes_log.as_deref()];
            emulate_dynamixel(&link, &ids, &model, position, &fault, logs)
        }
        HwCommand::Emulate(EmulateCommand::Loadcell {
            link,
            raw,
            noise,
            rate,
            garble_every,
        }) => {
            if raw.is_empty() {
                return Err(Failure::Input("--raw: give one count per channel".into()));
            }
            if !(rate.is_finite() && rate > 0.0) {
                return Err(Failure::Input(format!("--rate {rate}: must be > 0")));
            }
            let board = LoadCellBoard {
                raw,
                noise,
                rate,
                garble_every,
            };
            let pty = open_pty(&link)?;
            let stop = stop_flag()?;
            let sent = serve_loadcell(&pty, &board, &stop).map_err(io)?;
            println!("{{\"frames\": {sent}}}");
            Ok(())
        }
        HwCommand::Loadcell(LoadcellCommand::Tare { port }) => {
            let frames = collect(&port)?;
            let offset = Calibration::tare(&frames)
                .ok_or_else(|| Failure::Compute("the frames changed their channel count".into()))?;
            let (_, gain) = overlay(&port.out, &port.node, offset.len())?;
            write_overlay(&port.out, &port.node, &offset, &gain)?;
            println!(
                "tare of {} frames: offset {offset:?}; wrote {}",
                frames.len(),
                port.out.display()
            );
            Ok(())
        }
        HwCommand::Loadcell(LoadcellCommand::Calibrate {
            port,
            known_mass,
            channel,
        }) => calibrate(&port, known_mass, channel),
    }
}

fn io(e: std::io::Error) -> Failure {
    Failure::Compute(e.to_string())
}

fn open_pty(link: &Path) -> Result<Pty, Failure> {
    let pty = Pty::open(Some(link))
        .map_err(|e| Failure::Input(format!("--link {}: {e}", link.display())))?;
    eprintln!("emulating on {} -> {}", link.display(), pty.path.display());
    Ok(pty)
}

fn stop_flag() -> Result<Arc<AtomicBool>, Failure> {
    let flag = Arc::new(AtomicBool::new(false));
    for sig in [signal_hook::consts::SIGINT, signal_hook::consts::SIGTERM] {
        signal_hook::flag::register(sig, flag.clone())
            .map_err(|e| Failure::Compute(format!("signal handler: {e}")))?;
    }
    Ok(flag)
}

/// `taut hw loadcell calibrate`: channel `channel`'s gain from a known
/// mass hanging on it, into the overlay beside its tare.
fn calibrate(port: &PortArgs, known_mass: f64, channel: usize) -> Result<(), Failure> {
    if !(known_mass.is_finite() && known_mass > 0.0) {
        return Err(Failure::Input(format!(
            "--known-mass {known_mass}: must be > 0"
        )));
    }
    let frames = collect(port)?;
    let n = frames[0].raw.len();
    if channel >= n {
        return Err(Failure::Input(format!(
            "--channel {channel}: the board sends {n} channels"
        )));
    }
    let (offset, mut gain) = overlay(&port.out, &port.node, n)?;
    let offset = offset.ok_or_else(|| {
        Failure::Input(format!(
            "{}: no loadcell.offset for {}: run `taut hw loadcell tare` first",
            port.out.display(),
            port.node
        ))
    })?;
    let g = Calibration::gain(&frames, channel, offset[channel], known_mass * G)
            .ok_or_else(|| {
                Failure::Compute(format!(
                    "channel {channel} reads its tare with {known_mass} kg on it: is the mass on that cable?"
                ))
            })?;
    gain[channel] = g;
    write_overlay(&port.out, &port.node, &offset, &gain)?;
    println!(
        "channel {channel}: gain {g:.3} counts/N from {} frames; wrote {}",
        frames.len(),
        port.out.display()
    );
    Ok(())
}

/// The servos of `--ids` (`--model`, at `--position`) with `--fault`s.
fn emulated_bus(ids: &[u8], model: &str, position: i32, faults: &[String]) -> Result<Bus, Failure> {
    let names = || {
        dynamixel::MODELS
            .iter()
            .map(|m| m.name)
            .collect::<Vec<_>>()
            .join(", ")
    };
    let model = dynamixel::model(model)
        .ok_or_else(|| Failure::Input(format!("--model {model}: not one of {}", names())))?;
    if ids.is_empty() || ids.iter().any(|&i| i > 252) {
        return Err(Failure::Input(format!("--ids {ids:?}: 0..=252")));
    }
    let mut bus = Bus::new(
        ids.iter()
            .map(|&id| Device::new(id, model, position))
            .collect(),
    );
    for f in faults {
        let bad = || {
            Failure::Input(format!(
                "--fault {f}: ID:silent, ID:bad_crc or ID:hardware=BITS"
            ))
        };
        let (id, kind) = f.split_once(':').ok_or_else(bad)?;
        let id: u8 = id.parse().map_err(|_| bad())?;
        let fault = match kind {
            "silent" => Fault::Silent,
            "bad_crc" => Fault::BadCrc,
            k => Fault::Hardware(
                k.strip_prefix("hardware=")
                    .and_then(|b| b.parse().ok())
                    .ok_or_else(bad)?,
            ),
        };
        bus.device_mut(id)
            .ok_or_else(|| Failure::Input(format!("--fault {f}: no servo {id} in --ids")))?
            .fault = fault;
    }
    Ok(bus)
}

fn emulate_dynamixel(
    link: &Path,
    ids: &[u8],
    model: &str,
    position: i32,
    faults: &[String],
    [goals_log, writes_log]: [Option<&Path>; 2],
) -> Result<(), Failure> {
    let mut bus = emulated_bus(ids, model, position, faults)?;
    let mut log = csv_log(goals_log, "--goals-log", "unix_time,id,goal")?;
    let mut writes = csv_log(writes_log, "--writes-log", "unix_time,id,register,value")?;
    let pty = open_pty(link)?;
    let stop = stop_flag()?;
    let unplugged = Arc::new(AtomicBool::new(false));
    let toggles = Arc::new(std::sync::atomic::AtomicU32::new(0));
    {
        // A thread turns SIGUSR1 into unplug / plug back.
        let (unplugged, toggles) = (unplugged.clone(), toggles.clone());
        let mut signals = signal_hook::iterator::Signals::new([signal_hook::consts::SIGUSR1])
            .map_err(|e| Failure::Compute(format!("signal handler: {e}")))?;
        std::thread::spawn(move || {
            for _ in signals.forever() {
                let was = unplugged.fetch_xor(true, Ordering::Relaxed);
                toggles.fetch_add(1, Ordering::Relaxed);
                eprintln!("{}", if was { "plugged back" } else { "unplugged" });
            }
        });
    }
    let mut on_goal = |id: u8, goal: i32| {
        if let Some(l) = &mut log {
            // Flushed per line: a test reads it while we run.
            let _ = writeln!(l, "{:.6},{id},{goal}", unix_time()).and_then(|_| l.flush());
        }
    };
    let mut on_write = |id: u8, address: u16, value: u32| {
        if let Some(l) = &mut writes {
            let (t, write) = (unix_time(), register_write(address, value));
            let _ = writeln!(l, "{t:.6},{id},{write}").and_then(|_| l.flush());
        }
    };
    let served = serve_dynamixel(
        &pty,
        &mut bus,
        Serving {
            stop: &stop,
            unplugged: &unplugged,
            on_goal: &mut on_goal,
            on_write: &mut on_write,
        },
    )
    .map_err(io)?;
    println!(
        "{{\"bytes_in\": {}, \"bytes_out\": {}, \"bad_crc\": {}, \"unplugs\": {}}}",
        served.bytes_in,
        served.bytes_out,
        served.bad_crc,
        toggles.load(Ordering::Relaxed).div_ceil(2)
    );
    Ok(())
}

/// `register,value` of a write for `--writes-log`: the registers a base
/// writes by name, a goal signed (multi-turn counts).
fn register_write(address: u16, value: u32) -> String {
    match address {
        a if a == reg::GOAL_POSITION.0 => format!("goal_position,{}", value as i32),
        a if a == reg::TORQUE_ENABLE.0 => format!("torque_enable,{value}"),
        a if a == reg::OPERATING_MODE.0 => format!("operating_mode,{value}"),
        a => format!("{a},{value}"),
    }
}

/// A CSV log with its header (None: not asked for).
fn csv_log(
    path: Option<&Path>,
    flag: &str,
    header: &str,
) -> Result<Option<std::io::BufWriter<std::fs::File>>, Failure> {
    let Some(p) = path else {
        return Ok(None);
    };
    let file = std::fs::File::create(p)
        .map_err(|e| Failure::Input(format!("{flag} {}: {e}", p.display())))?;
    let mut l = std::io::BufWriter::new(file);
    writeln!(l, "{header}")
        .and_then(|_| l.flush())
        .map_err(io)?;
    Ok(Some(l))
}

fn unix_time() -> f64 {
    SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .unwrap_or(Duration::ZERO)
        .as_secs_f64()
}

fn collect(port: &PortArgs) -> Result<Vec<taut_core::hw::loadcell::Frame>, Failure> {
    if !(port.seconds.is_finite() && port.seconds > 0.0) {
        return Err(Failure::Input(format!(
            "--seconds {}: must be > 0",
            port.seconds
        )));
    }
    let mut cells = LoadCells::open(&port.port, port.baud)
        .map_err(|e| Failure::Input(format!("--port {}: {e}", port.port.display())))?;
    let frames = cells
        .collect(Duration::from_secs_f64(port.seconds))
        .map_err(|e| Failure::Compute(format!("--port {}: {e}", port.port.display())))?;
    if frames.is_empty() {
        let (_, refused, _) = cells.stats();
        return Err(Failure::Compute(format!(
            "--port {}: no good frame in {} s ({refused} refused{}): check the board, its baud ({})",
            port.port.display(),
            port.seconds,
            cells
                .last_refusal
                .as_ref()
                .map(|r| format!(", last: {r}"))
                .unwrap_or_default(),
            port.baud
        )));
    }
    Ok(frames)
}

/// The overlay's offsets (if any) and gains (1 count/N where none yet).
fn overlay(out: &Path, node: &str, n: usize) -> Result<(Option<Vec<f64>>, Vec<f64>), Failure> {
    if !out.exists() {
        return Ok((None, vec![1.0; n]));
    }
    let text = std::fs::read_to_string(out)
        .map_err(|e| Failure::Input(format!("{}: {e}", out.display())))?;
    let p = Parameters::load(&[(out.display().to_string(), text)], &[], node)
        .map_err(|e| Failure::Input(e.to_string()))?;
    let read = |name: &str| -> Result<Option<Vec<f64>>, Failure> {
        if p.get(name).is_none() {
            return Ok(None);
        }
        let v = p
            .f64_array_or(name, &[])
            .map_err(|e| Failure::Input(e.to_string()))?;
        if v.len() != n {
            return Err(Failure::Input(
                p.error(
                    name,
                    format!("{} values, the board sends {n} channels", v.len()),
                )
                .to_string(),
            ));
        }
        Ok(Some(v))
    };
    Ok((
        read("loadcell.offset")?,
        read("loadcell.gain")?.unwrap_or(vec![1.0; n]),
    ))
}

fn write_overlay(out: &Path, node: &str, offset: &[f64], gain: &[f64]) -> Result<(), Failure> {
    let list = |v: &[f64]| {
        v.iter()
            .map(|x| format!("{x:?}"))
            .collect::<Vec<_>>()
            .join(", ")
    };
    let text = format!(
        "# Load-cell calibration (taut hw loadcell): T = (raw - offset) / gain [N].\n\
         {node}:\n  ros__parameters:\n    loadcell:\n      offset: [{}]\n      gain: [{}]\n",
        list(offset),
        list(gain)
    );
    std::fs::write(out, text).map_err(|e| Failure::Input(format!("{}: {e}", out.display())))
}
