//! launch-scripts/deploy: the install script lays out /opt/taut, /etc/taut
//! and the systemd units; the units pass `systemd-analyze verify`; and the
//! units' own command lines, with the installed params and environment
//! files, bring up a master and a base on two hosts of a simulated LAN.

mod common;

use std::path::Path;
use std::process::Command;

use common::{in_netns, json_lines, repo, scratch};

/// `VAR=value` lines of an environment file.
fn env_file(path: &Path) -> Vec<(String, String)> {
    std::fs::read_to_string(path)
        .unwrap()
        .lines()
        .map(str::trim)
        .filter(|l| !l.is_empty() && !l.starts_with('#'))
        .map(|l| {
            let (k, v) = l.split_once('=').unwrap_or_else(|| panic!("{l}"));
            (k.to_string(), v.to_string())
        })
        .collect()
}

/// A unit's `Key=` value, with the installed tree standing in for `/`.
fn unit_value(unit: &Path, key: &str, root: &Path, instance: &str) -> String {
    let text = std::fs::read_to_string(unit).unwrap();
    let line = text
        .lines()
        .find_map(|l| l.strip_prefix(&format!("{key}=")))
        .unwrap_or_else(|| panic!("{}: no {key}", unit.display()));
    let r = root.display().to_string();
    line.replace("%i", instance)
        .replace("/opt/taut", &format!("{r}/opt/taut"))
        .replace("/etc/taut", &format!("{r}/etc/taut"))
}

#[test]
fn the_installed_units_start_a_master_and_a_base_on_two_hosts() {
    let dir = scratch("deploy");
    let root = dir.join("root");
    let install = |args: &[&str]| {
        let out = Command::new(repo().join("launch-scripts/deploy/install"))
            .args(["--binary", common::taut_bin().to_str().unwrap(), "--root"])
            .arg(&root)
            .args(args)
            .output()
            .unwrap();
        assert!(
            out.status.success(),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
        String::from_utf8_lossy(&out.stdout).to_string()
    };
    install(&["master", "base", "2", "recorder"]);
    let units = root.join("etc/systemd/system");
    for f in [
        "opt/taut/bin/taut",
        "opt/taut/params/robots/mcdpr_4base_8cable.yaml",
        "etc/taut/fleet.env",
        "etc/taut/master.yaml",
        "etc/taut/base_2.yaml",
        "etc/systemd/system/taut-master.service",
        "etc/systemd/system/taut-base@.service",
        "etc/systemd/system/taut-recorder.service",
    ] {
        assert!(root.join(f).exists(), "{f} not installed");
    }
    // A second install keeps the user's configuration.
    let edited = "# edited on this base\n/**:\n  ros__parameters:\n    robot: params/robots/mcdpr_4base_8cable.yaml\n    cable_ea: 1000.0\n";
    std::fs::write(root.join("etc/taut/base_2.yaml"), edited).unwrap();
    let again = install(&["base", "2"]);
    assert!(again.contains("keeping"), "{again}");
    assert_eq!(
        std::fs::read_to_string(root.join("etc/taut/base_2.yaml")).unwrap(),
        edited
    );
    std::fs::copy(
        repo().join("launch-scripts/deploy/etc/base.yaml"),
        root.join("etc/taut/base_2.yaml"),
    )
    .unwrap();
    // Bad input: a role without its base id.
    let out = Command::new(repo().join("launch-scripts/deploy/install"))
        .args(["--root", "/nonexistent", "base"])
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("base needs the base's id"));

    // systemd's own check of the units, pointed at the installed tree.
    let verify_dir = dir.join("verify");
    std::fs::create_dir_all(&verify_dir).unwrap();
    let r = root.display().to_string();
    for name in [
        "taut-master.service",
        "taut-base@.service",
        "taut-recorder.service",
    ] {
        let text = std::fs::read_to_string(units.join(name))
            .unwrap()
            .replace("/opt/taut", &format!("{r}/opt/taut"))
            .replace("/etc/taut", &format!("{r}/etc/taut"));
        std::fs::write(verify_dir.join(name), text).unwrap();
    }
    let names = [
        "taut-master.service",
        "taut-base@.service",
        "taut-recorder.service",
    ];
    match Command::new("systemd-analyze")
        .arg("verify")
        .args(names.map(|n| verify_dir.join(n)))
        .output()
    {
        Err(_) => common::cannot_run("systemd-analyze verify: systemd-analyze is not installed"),
        Ok(out) => {
            let err = String::from_utf8_lossy(&out.stderr);
            assert!(out.status.success() && err.trim().is_empty(), "{err}");
        }
    }

    // The units' command lines, as systemd would run them.
    if in_netns("true", &[]).is_none() {
        return;
    }
    let env: String = env_file(&root.join("etc/taut/fleet.env"))
        .iter()
        .map(|(k, v)| format!("export {k}={v}\n"))
        .collect();
    assert!(env.contains("ROS_DOMAIN_ID=42") && env.contains("TAUT_NETWORKS=eth0"));
    let master = unit_value(&units.join("taut-master.service"), "ExecStart", &root, "2");
    let base = unit_value(&units.join("taut-base@.service"), "ExecStart", &root, "2");
    let workdir = unit_value(
        &units.join("taut-base@.service"),
        "WorkingDirectory",
        &root,
        "2",
    );
    let lan = repo().join("launch-scripts/lan-host");
    let script = format!(
        "{env}mkdir -p {d}/lan\nexport TAUT_LAN_DIR={d}/lan\n\
         ip link add taut-lan type bridge mcast_snooping 0\nip link set taut-lan up\n\
         cd {workdir}\n\
         {lan} base_2 {base} > {d}/base.json 2> {d}/base.err &\nb=$!\n\
         {lan} master {master} > {d}/master.json 2> {d}/master.err &\nm=$!\n\
         sleep 4\nkill -TERM $m $b\nwait $m $b\ncat {d}/base.json {d}/master.json",
        d = dir.display(),
        lan = lan.display(),
    );
    let out = in_netns(&script, &[]).unwrap();
    let lines = json_lines(&out);
    let base = lines
        .iter()
        .find(|l| l["node"] == "/base_2/base")
        .unwrap_or_else(|| {
            panic!(
                "no base summary: {lines:?} {}",
                std::fs::read_to_string(dir.join("base.err")).unwrap_or_default()
            )
        });
    let master = lines
        .iter()
        .find(|l| l["node"] == "master")
        .unwrap_or_else(|| panic!("no master summary: {lines:?}"));
    // Over the LAN, on domain 42: the base got the master's 100 Hz stream.
    let received = base["commands_received"].as_u64().unwrap();
    assert!(received > 150, "{base}");
    assert_eq!(base["commands_rejected"], 0, "{base}");
    assert!(
        master["commands_sent"].as_u64().unwrap() >= received,
        "{master}"
    );
    let _ = std::fs::remove_dir_all(&dir);
}
