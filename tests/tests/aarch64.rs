//! The aarch64 build (launch-scripts/build-aarch64, what runs on a base's
//! Jetson) under qemu-user, talking DDS with an x86-64 master in a private
//! network namespace. Skipped, with the reason, where the cross-built binary
//! or a qemu-user that can run DDS (8 or newer: 7.2 lacks IP_MULTICAST_IF)
//! is absent; .ci/run installs both.

mod common;

use std::path::PathBuf;
use std::process::Command;

use common::{in_netns, json_lines, repo};

/// The build tests/run-all made (`TAUT_AARCH64_BINARY`; empty: it could
/// not build one), else the newest of the profiles' builds.
fn cross_binary() -> Option<PathBuf> {
    if let Ok(path) = std::env::var("TAUT_AARCH64_BINARY") {
        return Some(PathBuf::from(path)).filter(|p| p.is_file());
    }
    ["cross-test", "debug", "release"]
        .iter()
        .map(|p| repo().join(format!("target/aarch64-unknown-linux-gnu/{p}/taut")))
        .filter_map(|p| Some((p.metadata().ok()?.modified().ok()?, p)))
        .max()
        .map(|(_, p)| p)
}

/// qemu-aarch64's major version, if it is installed.
fn qemu_major() -> Option<u32> {
    let out = Command::new("qemu-aarch64")
        .arg("--version")
        .output()
        .ok()?;
    let text = String::from_utf8_lossy(&out.stdout).to_string();
    let version = text.split_whitespace().nth(2)?;
    version.split('.').next()?.parse().ok()
}

#[test]
fn the_aarch64_base_node_under_qemu_takes_commands_from_an_x86_master() {
    let Some(binary) = cross_binary() else {
        common::cannot_run(
            "no aarch64 build of taut (launch-scripts/build-aarch64 --profile cross-test makes one)",
        );
        return;
    };
    match qemu_major() {
        None => {
            common::cannot_run("qemu-aarch64 is not installed (Debian: qemu-user)");
            return;
        }
        Some(v) if v < 8 => {
            common::cannot_run(&format!(
                "qemu-aarch64 {v} cannot run DDS (no IP_MULTICAST_IF); bookworm-backports has 10"
            ));
            return;
        }
        Some(_) => {}
    }
    // It is an AArch64 ELF (e_machine 0xB7), not the host's binary.
    let head = std::fs::read(&binary).unwrap();
    assert_eq!(&head[..4], b"\x7fELF");
    assert_eq!(u16::from_le_bytes([head[18], head[19]]), 0xB7);

    let d = common::scratch("aarch64");
    let script = format!(
        "export QEMU_LD_PREFIX=/usr/aarch64-linux-gnu\n\
         qemu-aarch64 {bin} base --ros-args -r __ns:=/base_2 -p base_id:=2 -p robot:=params/robots/mcdpr_4base_8cable.yaml > {d}/base.json 2> {d}/base.err &\nb=$!\n\
         $TAUT master > /dev/null 2>&1 &\nm=$!\nsleep 3\n\
         $TAUT param dump /base_2/base --json --timeout 10\necho \"{{\\\"dump_rc\\\": $?}}\"\nsleep 1\n\
         kill -TERM $m $b\nwait $m $b\ncat {d}/base.json",
        bin = binary.display(),
        d = d.display()
    );
    let Some(out) = in_netns(&script, &[]) else {
        return;
    };
    let lines = json_lines(&out);
    let err = std::fs::read_to_string(d.join("base.err")).unwrap_or_default();
    // x86-64 -> aarch64: the master's commands.
    let base = lines
        .iter()
        .find(|l| l["node"] == "/base_2/base")
        .unwrap_or_else(|| panic!("no summary from the aarch64 base: {lines:?}\n{err}"));
    eprintln!("{base}");
    // The master commands at 100 Hz for the few seconds both run (after
    // discovery and qemu's start): CI's quiet machine passed > 150; qemu with
    // both cores loaded received 113.
    assert!(base["commands_received"].as_u64().unwrap() > 50, "{base}");
    assert_eq!(base["commands_rejected"], 0, "{base}");
    // aarch64 -> x86-64: its parameter services answer.
    let dump = lines
        .iter()
        .find(|l| l.get("base_id").is_some())
        .unwrap_or_else(|| panic!("no parameters from the aarch64 base: {lines:?}"));
    assert_eq!(dump["base_id"], 2);
    assert!(lines.iter().any(|l| l["dump_rc"] == 0));
    let _ = std::fs::remove_dir_all(&d);
}
