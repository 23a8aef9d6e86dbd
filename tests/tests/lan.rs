//! The fleet as on separate machines of one LAN (launch-scripts/sim-fleet
//! --network lan): master, sim and every base in a network namespace of
//! its own, joined by veth pairs on a bridge, DDS restricted to each host's
//! eth0. All of it inside the test's private namespace.

mod common;

use std::sync::Mutex;

use common::{in_netns, json_lines, scratch};
use serde_json::Value;

static FLEET: Mutex<()> = Mutex::new(());

fn f(v: &Value) -> f64 {
    v.as_f64().unwrap_or_else(|| panic!("not a number: {v}"))
}

/// Runs `script` in a private namespace with sim-fleet's environment set
/// (the namespace is made, the binary built); returns its JSON lines.
fn run(script: &str, dir: &std::path::Path) -> Vec<Value> {
    let env = format!(
        "export TAUT_IN_NETNS=1 TAUT_BIN=$TAUT TAUT_LAN_DIR={}\n{script}",
        dir.join("lan").display()
    );
    let out = in_netns(&env, &[]).expect("namespaces");
    let lines = json_lines(&out);
    assert!(
        !lines.is_empty(),
        "no output: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    lines
}

fn fleet(lines: &[Value]) -> &Value {
    lines
        .iter()
        .find(|l| l.get("cables").is_some())
        .unwrap_or_else(|| panic!("no fleet summary in {lines:?}"))
}

fn mean_tension_error(s: &Value) -> f64 {
    let c = s["cables"].as_array().unwrap();
    c.iter().map(|c| f(&c["tension_error_mean"])).sum::<f64>() / c.len() as f64
}

fn max_tension(s: &Value) -> f64 {
    s["cables"]
        .as_array()
        .unwrap()
        .iter()
        .map(|c| f(&c["tension_max"]))
        .fold(0.0, f64::max)
}

fn time_file(dir: &std::path::Path, name: &str) -> f64 {
    std::fs::read_to_string(dir.join(name))
        .unwrap()
        .trim()
        .parse()
        .unwrap()
}

const FLEET_CMD: &str = "launch-scripts/sim-fleet --radius 0.05 --period 20";

#[test]
fn on_separate_hosts_the_fleet_behaves_as_on_one_and_survives_a_link_cut_and_a_restart() {
    let _one = FLEET.lock().unwrap_or_else(|e| e.into_inner());
    if in_netns("true", &[]).is_none() {
        return;
    }
    let dir = scratch("lan");
    let single = run(
        &format!("{FLEET_CMD} --duration 12 --network isolated"),
        &dir,
    );
    let lan = run(&format!("{FLEET_CMD} --duration 12 --network lan"), &dir);
    let (single, lan) = (fleet(&single), fleet(&lan));
    // Within 10 %, or within the run-to-run spread of one host against
    // itself where the figure is that small (since the fleet pretensions
    // at start, the mean tension error is 0.043-0.052 N and the EE's
    // tracking 2.9-4.5 mm from one run to the next, 13 runs of one host or
    // the LAN on two machines: 10 % of them is under that spread; the
    // tracking's mean depends on how much of the 12 s the start-up took).
    for (name, a, b, floor) in [
        (
            "mean tension error",
            mean_tension_error(single),
            mean_tension_error(lan),
            0.01,
        ),
        ("max tension", max_tension(single), max_tension(lan), 0.0),
        (
            "EE tracking error",
            f(&single["ee_tracking_error"]["mean"]),
            f(&lan["ee_tracking_error"]["mean"]),
            0.002,
        ),
    ] {
        eprintln!("{name}: one host {a:.5}, LAN {b:.5}");
        assert!(
            (b - a).abs() <= (0.1 * a).max(floor),
            "{name}: one host {a}, LAN {b}"
        );
    }
    for s in [single, lan] {
        assert_eq!(s["messages_lost"], 0, "{s}");
        assert!(
            s["cables"]
                .as_array()
                .unwrap()
                .iter()
                .all(|c| f(&c["slack_time"]) == 0.0),
            "{s}"
        );
    }

    // Cut base 2's link for a second at 6 s; kill base 3 (SIGKILL) at 9 s:
    // both while the EE circles (the master holds home for 2 s after its
    // first command, then ramps the circle up over 2 s; a base lost during
    // the ramp's 4.7 cm/s is noticed 0.2 s later, after 9 mm of motion
    // against its held cables: docs/EXPERIMENTS.md).
    let d = dir.display();
    let faults = run(
        &format!(
            "mkdir -p {d}/lan\n{FLEET_CMD} --network lan --restart --duration 14 > {d}/fleet.json &\nf=$!\n\
             sleep 6\ndate +%s.%N > {d}/cut\nip link set l-base_2 down\nsleep 1\n\
             ip link set l-base_2 up\ndate +%s.%N > {d}/restored\nsleep 2\n\
             kill -KILL $(cat {d}/lan/base_3.pid)\ndate +%s.%N > {d}/killed\nwait $f\ncat {d}/fleet.json"
        ),
        &dir,
    );
    let s = fleet(&faults);
    let (cut, restored, killed) = (
        time_file(&dir, "cut"),
        time_file(&dir, "restored"),
        time_file(&dir, "killed"),
    );
    // The master saw base 2 go and come back, and resumed commanding it
    // within 2 s of the link's return (the target), here within a few ticks.
    let lost: Vec<&Value> = s["bases_lost"]
        .as_array()
        .unwrap()
        .iter()
        .filter(|e| e["base"] == 2 && f(&e["from"]) > cut)
        .collect();
    assert_eq!(lost.len(), 1, "{}", s["bases_lost"]);
    assert!(f(&lost[0]["from"]) > cut && f(&lost[0]["from"]) < cut + 0.5);
    let back = f(&lost[0]["to"]) - restored;
    eprintln!("master: base 2 back {back:.3} s after the link");
    assert!(back < 2.0, "base 2 back after {back} s");
    let b2 = &s["nodes"]["base_2"];
    let intervals: Vec<&Value> = b2["master_lost_intervals"]
        .as_array()
        .unwrap()
        .iter()
        .filter(|i| f(&i[0]) > cut)
        .collect();
    assert_eq!(intervals.len(), 1, "{b2}");
    let resumed = f(&intervals[0][1]) - restored;
    eprintln!("base 2: commands again {resumed:.3} s after the link");
    assert!(resumed < 2.0, "base 2 commanded again after {resumed} s");
    // Base 3 came back by itself (--restart) and was commanded again.
    let restarts = s["restarts"]["base_3"].as_array().unwrap();
    assert_eq!(restarts.len(), 1, "{}", s["restarts"]);
    let b3 = &s["nodes"]["base_3"];
    let rejoined = f(&b3["first_command_at"]) - killed;
    eprintln!("base 3: commanded {rejoined:.3} s after it was killed");
    assert!(
        rejoined < 2.0,
        "base 3 commanded {rejoined} s after the kill"
    );
    assert!(b3["commands_received"].as_u64().unwrap() > 300, "{b3}");
    // Held through both: no cable below T_min (the bases freeze their
    // HTLCA corrections while the master is silent; scaling them out let
    // cables go slack for 5-25 ms here); no tension far above the
    // undisturbed run's. (The winch goals are best effort: a cut leaves no
    // backlog to arrive stale after it, as the reliable stream did; the
    // sim's refusal of stale goals is `taut_core::node::sim`'s unit test.)
    let cables = s["cables"].as_array().unwrap();
    eprintln!(
        "faults: lowest tension {:.3} N, slack {:.3} s in all",
        cables
            .iter()
            .map(|c| f(&c["tension_min"]))
            .fold(f64::INFINITY, f64::min),
        cables.iter().map(|c| f(&c["slack_time"])).sum::<f64>()
    );
    for c in cables {
        assert_eq!(f(&c["slack_time"]), 0.0, "{c}");
        assert!(f(&c["tension_max"]) < 1.5 * max_tension(single), "{c}");
    }
    assert_eq!(
        s["nodes"]["master"]["bases_lost_at_end"],
        serde_json::json!([])
    );
    let _ = std::fs::remove_dir_all(&dir);
}

/// TAUT_NETWORKS by interface name or address: a node bound to lo is
/// invisible from another host; bound to eth0 (by name or by its address,
/// 10.77.0.2: the hosts file fixes the sim's place) it answers.
#[test]
fn dds_is_restricted_to_the_networks_named_in_taut_networks() {
    let _one = FLEET.lock().unwrap_or_else(|e| e.into_inner());
    if in_netns("true", &[]).is_none() {
        return;
    }
    let dir = scratch("lan-networks");
    let d = dir.display();
    let script = format!(
        "mkdir -p {d}/lan\nprintf 'sim\\nprobe\\n' > {d}/lan/hosts\nip link add taut-lan type bridge mcast_snooping 0\nip link set taut-lan up\n\
         export TAUT_LAN_BRIDGE=taut-lan\n\
         for nets in lo eth0 10.77.0.2; do\n\
           LAN_HOST_NETWORKS=$nets launch-scripts/lan-host sim $TAUT sim > /dev/null 2>&1 &\nsim=$!\n\
           launch-scripts/lan-host probe $TAUT param dump /sim --json --timeout 4 > {d}/dump 2> /dev/null\n\
           echo \"{{\\\"nets\\\": \\\"$nets\\\", \\\"rc\\\": $?, \\\"params\\\": $(cat {d}/dump | head -c 2000 | grep . || echo null)}}\"\n\
           kill -TERM $sim; wait $sim\n\
         done"
    );
    let lines = run(&script, &dir);
    let by = |nets: &str| {
        lines
            .iter()
            .find(|l| l["nets"] == nets)
            .unwrap_or_else(|| panic!("{nets}: {lines:?}"))
    };
    assert_ne!(
        by("lo")["rc"],
        0,
        "a node bound to lo answered over the LAN"
    );
    for nets in ["eth0", "10.77.0.2"] {
        let l = by(nets);
        assert_eq!(l["rc"], 0, "{l}");
        assert!(l["params"]["scenario"].is_string(), "{l}");
    }
    let _ = std::fs::remove_dir_all(&dir);
}
