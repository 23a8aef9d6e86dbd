//! The hardware behind a base, without hardware: `taut hw emulate` serves
//! Dynamixel servos and a load-cell board on pseudo-terminals. ROBOTIS's
//! own Python SDK reads the servo emulator as the vendor does; the load
//! cells are tared and calibrated through their serial line; and a base
//! node drives both over real ports inside a DDS fleet (private network
//! namespace).

mod common;

use std::path::Path;
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use common::{in_netns, json_lines, scratch, taut_bin};
use serde_json::Value;

/// A `taut hw emulate ...` process, killed on drop unless finished.
struct Emulator(Option<Child>);

impl Emulator {
    fn start(args: &[&str], link: &Path) -> Self {
        let child = Command::new(taut_bin())
            .args(["hw", "emulate"])
            .args(args)
            .arg("--link")
            .arg(link)
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .expect("taut hw emulate");
        let until = Instant::now() + Duration::from_secs(5);
        while !link.exists() {
            assert!(Instant::now() < until, "no {}", link.display());
            std::thread::sleep(Duration::from_millis(20));
        }
        Self(Some(child))
    }

    /// SIGINT, and its JSON summary.
    fn finish(mut self) -> Value {
        let child = self.0.take().expect("running");
        let pid = child.id().to_string();
        // The shell's own kill (no procps needed).
        let killed = Command::new("sh")
            .args(["-c", &format!("kill -INT {pid}")])
            .status()
            .unwrap();
        assert!(killed.success());
        let out = child.wait_with_output().unwrap();
        assert!(
            out.status.success(),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
        serde_json::from_slice(&out.stdout).expect("a summary")
    }
}

impl Drop for Emulator {
    fn drop(&mut self) {
        if let Some(child) = &mut self.0 {
            let _ = child.kill();
            let _ = child.wait();
        }
    }
}

#[test]
fn robotis_sdk_reads_the_emulated_servos_as_the_vendor_does() {
    let Some(py) = common::python("dynamixel_sdk") else {
        return;
    };
    let dir = scratch("dxl-sdk");
    let link = dir.join("ttyDXL");
    let emu = Emulator::start(
        &[
            "dynamixel",
            "--ids",
            "1,2,3,4,5",
            "--fault",
            "3:hardware=4",
            "--fault",
            "4:bad_crc",
            "--fault",
            "5:silent",
        ],
        &link,
    );
    let out = Command::new(py)
        .arg(common::repo().join("tests/interop/dynamixel_sdk_check.py"))
        .arg(&link)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let r: Value = serde_json::from_slice(&out.stdout).unwrap();
    eprintln!("{r}");
    let ok = r["comm_success"].clone();
    // XM430-W350's model number, no error.
    assert_eq!(r["ping"]["model"], 1020);
    assert_eq!(r["ping"]["result"], ok);
    assert_eq!(r["ping"]["error"], 0);
    assert_eq!(
        (r["mode_before"].clone(), r["mode_after"].clone()),
        (3.into(), 4.into())
    );
    assert_eq!(r["voltage"], 120);
    // The EEPROM locked with the torque on: access error.
    assert_eq!(r["eeprom_with_torque"]["error"], 7);
    assert_eq!(r["write_goal"]["result"], ok);
    assert_eq!(r["goal_read"], -3000);
    assert_eq!(r["sync_write"], ok);
    assert_eq!(r["sync_read"], ok);
    assert_eq!(r["sync_positions"], serde_json::json!([1500, -2500]));
    // The alert bit with a hardware error, and the bits themselves.
    assert_eq!(r["hw_ping"]["error"], 0x80);
    assert_eq!(r["hw_bits"], 4);
    assert!(
        r["bad_crc"]["text"]
            .as_str()
            .unwrap()
            .contains("Incorrect status packet"),
        "{}",
        r["bad_crc"]
    );
    assert!(
        r["silent"]["text"]
            .as_str()
            .unwrap()
            .contains("no status packet"),
        "{}",
        r["silent"]
    );
    assert_ne!(r["sync_read_with_silent"], ok);
    let ids: Vec<u64> = r["broadcast"]["ids"]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v.as_u64().unwrap())
        .collect();
    assert!(ids.starts_with(&[1, 2, 3]) && !ids.contains(&5), "{ids:?}");
    assert_eq!(r["out_of_table"]["error"], 4);
    assert_eq!(r["reboot"]["result"], ok);
    assert_eq!(r["torque_after_reboot"], 0);
    let served = emu.finish();
    assert!(served["bad_crc"] == 0, "{served}");
}

#[test]
fn load_cells_are_tared_and_calibrated_through_their_serial_line() {
    let dir = scratch("loadcell-cal");
    let link = dir.join("ttyLC");
    let out = dir.join("loadcell.yaml");
    let run = |args: &[&str]| {
        let o = common::taut(args);
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        String::from_utf8_lossy(&o.stdout).into_owned()
    };
    let port = link.to_str().unwrap();
    let file = out.to_str().unwrap();
    // Unloaded: 100 000 and -20 000 counts, +-50 of noise, some frames garbled.
    let emu = Emulator::start(
        &[
            "loadcell",
            "--raw",
            "100000,-20000",
            "--noise",
            "50",
            "--garble-every",
            "7",
        ],
        &link,
    );
    run(&[
        "hw",
        "loadcell",
        "tare",
        "--port",
        port,
        "--seconds",
        "1",
        "--out",
        file,
        "--node",
        "/base_3/base",
    ]);
    emu.finish();
    // 2 kg on channel 1 at 2000 counts/N: 2 * 9.80665 * 2000 = 39 227 counts.
    let emu = Emulator::start(
        &["loadcell", "--raw", "100000,19227", "--noise", "50"],
        &link,
    );
    run(&[
        "hw",
        "loadcell",
        "calibrate",
        "--port",
        port,
        "--seconds",
        "1",
        "--known-mass",
        "2",
        "--channel",
        "1",
        "--out",
        file,
        "--node",
        "/base_3/base",
    ]);
    emu.finish();
    let yaml = std::fs::read_to_string(&out).unwrap();
    eprintln!("{yaml}");
    let params =
        taut_core::params::Parameters::load(&[(file.to_string(), yaml)], &[], "/base_3/base")
            .unwrap();
    let offset = params.f64_array_or("loadcell.offset", &[]).unwrap();
    let gain = params.f64_array_or("loadcell.gain", &[]).unwrap();
    assert!((offset[0] - 100_000.0).abs() < 10.0, "{offset:?}");
    assert!((offset[1] + 20_000.0).abs() < 10.0, "{offset:?}");
    assert_eq!(gain[0], 1.0, "channel 0 not calibrated yet");
    assert!((gain[1] / 2000.0 - 1.0).abs() < 1e-3, "{gain:?}");

    // Calibrating without a tare is refused, naming what to do.
    let emu = Emulator::start(&["loadcell", "--raw", "100000,19227"], &link);
    let none = dir.join("none.yaml");
    let o = common::taut(&[
        "hw",
        "loadcell",
        "calibrate",
        "--port",
        port,
        "--seconds",
        "0.3",
        "--known-mass",
        "1",
        "--out",
        none.to_str().unwrap(),
    ]);
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("run `taut hw loadcell tare` first"));
    emu.finish();
    let o = common::taut(&[
        "hw",
        "loadcell",
        "tare",
        "--port",
        "/dev/ttyNOPE",
        "--out",
        file,
    ]);
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("--port /dev/ttyNOPE"));
}

/// A base's hardware parameters for the emulators in `dir`.
fn hardware_args(dir: &Path) -> String {
    format!(
        "-p hardware:=dynamixel -p dynamixel.port:={d}/ttyDXL -p dynamixel.ids:=[11,12] \
         -p loadcell.port:={d}/ttyLC -p loadcell.offset:=[0.0,0.0] -p loadcell.gain:=[1000.0,1000.0]",
        d = dir.display()
    )
}

#[test]
fn a_wrong_port_id_or_model_stops_the_base_naming_the_parameter() {
    let dir = scratch("base-hw-refusals");
    let emu = Emulator::start(&["dynamixel", "--ids", "11,12"], &dir.join("ttyDXL"));
    let lc = Emulator::start(&["loadcell", "--raw", "2500,2500"], &dir.join("ttyLC"));
    let base = format!(
        "$TAUT base --ros-args -r __ns:=/base_1 -p robot:=params/robots/mcdpr_4base_8cable.yaml -p base_id:=1 {}",
        hardware_args(&dir)
    );
    let script = format!(
        r#"
cd {repo}
{base} -p dynamixel.ids:=[11,13]; echo "exit=$?"
{base} -p dynamixel.model:=XM540-W270; echo "exit=$?"
{base} -p dynamixel.port:=/dev/ttyNOPE; echo "exit=$?"
{base} -p dynamixel.ids:=[11] -p loadcell.offset:=[0.0] -p loadcell.gain:=[1000.0]; echo "exit=$?"
{base} -p loadcell.port:=/dev/ttyNOPE; echo "exit=$?"
$TAUT base --ros-args -r __ns:=/base_1 --params-file params/hardware/base_dynamixel.yaml -p robot:=params/robots/mcdpr_4base_8cable.yaml -p base_id:=1; echo "exit=$?"
"#,
        repo = common::repo().display()
    );
    let Some(out) = in_netns(&script, &[]) else {
        return;
    };
    let stdout = String::from_utf8_lossy(&out.stdout);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(stdout.matches("exit=2").count(), 6, "{stdout}\n{stderr}");
    let lines: Vec<&str> = stderr.lines().filter(|l| l.starts_with("error")).collect();
    assert_eq!(lines.len(), 6, "{stderr}");
    // The template is valid as it stands: only its port is not on this machine.
    assert!(
        lines[5].starts_with("error: params/hardware/base_dynamixel.yaml:")
            && lines[5].contains("dynamixel.port: cannot open /dev/taut-dxl"),
        "{}",
        lines[5]
    );
    for (line, field) in lines.iter().zip([
        "dynamixel.ids",
        "dynamixel.model",
        "dynamixel.port",
        "dynamixel.ids",
        "loadcell.port",
    ]) {
        assert!(
            line.contains("--ros-args -p") && line.contains(field),
            "{line}"
        );
    }
    assert!(lines[0].contains("id 13 does not answer"), "{}", lines[0]);
    assert!(
        lines[3].contains("this base has 2 cables, got 1 ids"),
        "{}",
        lines[3]
    );
    // Nothing moved: no goal was written by any of them.
    let served = emu.finish();
    lc.finish();
    assert!(
        served["bytes_in"].as_u64().unwrap() > 0,
        "they talked to it"
    );
}

#[test]
fn a_base_drives_emulated_winches_in_the_fleet_holds_on_a_pulled_bus_and_on_the_stop() {
    let dir = scratch("base-hw-fleet");
    let goals_log = dir.join("goals.csv");
    let script = format!(
        r#"
cd {dir}
ln -sfn {repo}/params params
robot=params/robots/mcdpr_4base_8cable.yaml
$TAUT hw emulate dynamixel --link {dir}/ttyDXL --ids 11,12 --goals-log {log} > dxl.out 2> dxl.err &
dxl=$!
# 2.5 N on each cable at 1000 counts/N.
$TAUT hw emulate loadcell --link {dir}/ttyLC --raw 2500,2500 --noise 20 > lc.out 2> lc.err &
lc=$!
sleep 0.5
$TAUT sim --ros-args -p scenario:=params/scenarios/mcdpr_exact_geometry.yaml > sim.out &
pids=($!)
# The simulator holds base 1's winches (they are the emulated servos
# now), so the simulated cables of the others leave their band as the EE
# moves: their tension trips are off in this rehearsal.
for b in 2 3 4; do
  $TAUT base --ros-args -r __ns:=/base_$b -p robot:=$robot -p base_id:=$b -p cable_ea:=1000.0 -p home_pose:=[0.0,0.0,0.5,0.0,0.0,0.0] -p safety.tension_trips:=false > base_$b.out &
  pids+=($!)
done
$TAUT base --ros-args -r __ns:=/base_1 -p robot:=$robot -p base_id:=1 -p cable_ea:=1000.0 -p home_pose:=[0.0,0.0,0.5,0.0,0.0,0.0] -p htlca:=false {hw} > base_1.out &
pids+=($!)
$TAUT bag record --output bag /base_1/cable_command /base_1/cable_state /diagnostics > bag.out 2>&1 &
bag=$!
sleep 1.5
echo "{{\"master_at\": $(date +%s.%N)}}"
$TAUT master --ros-args -p robot:=$robot -p circle.centre:=[0.0,0.0,0.5] -p circle.radius:=0.03 -p circle.period:=4.0 > master.out &
pids+=($!)
sleep 4
echo "{{\"stop_at\": $(date +%s.%N)}}"
$TAUT estop --linger 0.5
sleep 1.5
echo "{{\"release_at\": $(date +%s.%N)}}"
$TAUT estop --release --linger 0.5
sleep 1.5
echo "{{\"unplug_at\": $(date +%s.%N)}}"
kill -USR1 $dxl
sleep 1
kill -USR1 $dxl
echo "{{\"plug_at\": $(date +%s.%N)}}"
sleep 1.5
$TAUT estop --release --linger 0.5
sleep 1.5
kill -INT ${{pids[@]}}
wait ${{pids[@]}}
kill -INT $bag; wait $bag
kill -INT $dxl $lc; wait $dxl $lc
cat base_1.out base_2.out master.out dxl.out
"#,
        dir = dir.display(),
        repo = common::repo().display(),
        log = goals_log.display(),
        hw = hardware_args(&dir),
    );
    let Some(out) = in_netns(&script, &[]) else {
        return;
    };
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let docs = json_lines(&out);
    let at = |k: &str| {
        docs.iter()
            .find_map(|d| d[k].as_f64())
            .unwrap_or_else(|| panic!("no {k}"))
    };
    let (master_at, stop_at, release_at, unplug_at, plug_at) = (
        at("master_at"),
        at("stop_at"),
        at("release_at"),
        at("unplug_at"),
        at("plug_at"),
    );
    let base = docs
        .iter()
        .find(|d| d["node"] == "/base_1/base")
        .unwrap_or_else(|| panic!("no base_1 summary: {docs:?}"));
    eprintln!("{base}");
    // The fleet's stop; then the pulled bus, which this base raises to
    // the fleet (its own stop comes back to it); both released.
    let stops = base["stops"].as_array().unwrap();
    let causes: Vec<String> = stops.iter().map(|s| s["cause"].to_string()).collect();
    assert_eq!(causes.len(), 3, "{causes:?}");
    assert!(causes[0].contains("EmergencyStop"), "{causes:?}");
    assert!(causes[1].contains("BusLost") && causes[1].contains("no answer from ids [11, 12]"));
    assert!(causes[2].contains("EmergencyStop"), "{causes:?}");
    assert!(stops.iter().all(|s| s["released"].is_number()), "{stops:?}");
    let other = docs
        .iter()
        .find(|d| d["node"] == "/base_2/base")
        .expect("base_2's summary");
    let theirs: Vec<&Value> = other["stops"].as_array().unwrap().iter().collect();
    assert_eq!(theirs.len(), 2, "base_2 stopped on both: {theirs:?}");
    assert!(
        theirs
            .iter()
            .all(|s| s["cause"] == "EmergencyStop" && s["released"].is_number())
    );
    assert_eq!(base["stopped_at_end"], false);
    assert_eq!(base["commands_rejected"], 0, "{base}");
    assert!(base["commands_ignored"].as_u64().unwrap() > 50, "{base}");

    // The goals log: unix time, id, goal.
    let goals: Vec<(f64, u8, i32)> = common::csv_rows(&goals_log)
        .into_iter()
        .map(|v| {
            (
                v[0].parse().unwrap(),
                v[1].parse().unwrap(),
                v[2].parse().unwrap(),
            )
        })
        .collect();
    // Nothing moves before the first command: the start holds the
    // servos where they are (goal = present, 0), and no goal changes
    // until a command came.
    let first_command = base["first_command_at"].as_f64().unwrap();
    assert!(first_command > master_at, "{first_command} {master_at}");
    let first_change = goals.iter().find(|g| g.2 != 0).expect("the winches moved");
    assert!(
        first_change.0 > first_command,
        "{first_change:?} before {first_command}"
    );
    // The circle moves the winches.
    let moving: Vec<i32> = goals
        .iter()
        .filter(|g| g.0 > master_at + 2.0 && g.0 < stop_at && g.1 == 11)
        .map(|g| g.2)
        .collect();
    let span = moving.iter().max().unwrap() - moving.iter().min().unwrap();
    assert!(span > 100, "goal span {span} counts while the EE circles");
    // While stopped (0.3 s for the stop to arrive), no goal changes.
    let during = |a: f64, b: f64, id: u8| -> Vec<i32> {
        goals
            .iter()
            .filter(|g| g.0 > a && g.0 < b && g.1 == id)
            .map(|g| g.2)
            .collect()
    };
    for id in [11, 12] {
        let held = during(stop_at + 0.3, release_at, id);
        assert!(
            held.windows(2).all(|w| w[0] == w[1]),
            "servo {id} moved during the stop: {held:?}"
        );
        let unplugged = during(unplug_at + 0.3, plug_at, id);
        assert!(unplugged.is_empty(), "goals reached an unplugged bus");
    }

    // Present positions become cable_state lengths: the bag's cable_state
    // follows the commands (length-only on this base) within the servos'
    // slew, while the master drives.
    let messages = taut_bag::Bag::open(dir.join("bag"))
        .expect("the bag")
        .messages()
        .unwrap();
    let on = |topic: &'static str| messages.iter().filter(move |m| m.channel.topic == topic);
    let state: Vec<(f64, Vec<f64>)> = on("/base_1/cable_state")
        .map(|m| {
            let j: taut_msgs::JointState = taut_bag::cdr::decode(&m.data).unwrap();
            (j.header.stamp.seconds(), j.position)
        })
        .collect();
    // The command's length as the winch pays it out (at its target
    // tension) and as the base reports it back (at the 2.5 N the load
    // cells read): L (EA + 2.5) / (EA + T).
    let ea = 1000.0;
    let command: Vec<(f64, f64)> = on("/base_1/cable_command")
        .map(|m| {
            let c: taut_msgs::CableCommand = taut_bag::cdr::decode(&m.data).unwrap();
            let (l, t) = (c.target_lengths[0], c.target_tensions[0]);
            (c.header.stamp.seconds(), l * (ea + 2.5) / (ea + t))
        })
        .collect();
    assert!(
        state.len() > 100 && command.len() > 100,
        "{} {}",
        state.len(),
        command.len()
    );
    // The state follows the command after the interpolation and the slew:
    // the best lag's median error.
    let median_at = |lag: f64| {
        let mut e: Vec<f64> = command
            .iter()
            .filter(|(t, _)| *t > master_at + 2.0 && *t < stop_at - 0.6)
            .filter_map(|(t, c)| {
                let s = state.iter().find(|(ts, _)| *ts >= t + lag)?;
                Some((s.1[0] - c).abs())
            })
            .collect();
        e.sort_by(f64::total_cmp);
        (e[e.len() / 2], e.len())
    };
    let (lag, (median, n)) = (0..25)
        .map(|k| k as f64 * 0.02)
        .map(|lag| (lag, median_at(lag)))
        .min_by(|a, b| a.1.0.total_cmp(&b.1.0))
        .unwrap();
    eprintln!("cable_state vs command: median {median:.6} m at lag {lag:.2} s over {n}");
    assert!(
        n > 50 && median < 5e-4 && lag < 0.4,
        "median {median} m at lag {lag} s"
    );
    let served = docs.last().unwrap();
    assert_eq!(served["unplugs"], 1, "{served}");
}
