use taut_msgs::{Bool, Header, JointState};

use super::*;
use crate::node::ports::types;
use crate::sim::link::Link;
use crate::sim::params::LinkParams;

fn at(s: f64) -> Stamp {
    Stamp::from_secs(s)
}

fn endpoint(name: &str, namespace: &str) -> Endpoint {
    Endpoint {
        name: name.into(),
        namespace: namespace.into(),
    }
}

fn joints(t: f64) -> Msg {
    JointState {
        header: Header::new(t, ""),
        ..Default::default()
    }
    .into()
}

/// Writer "w" in /a; a reader on its host, one behind a 10 ms link.
fn three_nodes(link: LinkParams, qos: Qos) -> (InProcess, [usize; 3]) {
    let links = vec![Link::new(link, 7)];
    let route: Route = Box::new(|from, to| (from.name == "w" && to.name == "far").then_some(0));
    let mut t = InProcess::new(links, route);
    let w = Ports::default()
        .output("x", types::JOINT_STATE, qos)
        .output("unread", types::JOINT_STATE, qos);
    let r = Ports::default().input("/a/x", types::JOINT_STATE, qos);
    let Ok(a) = t.open(endpoint("w", "/a"), &w);
    let Ok(b) = t.open(endpoint("near", "/"), &r);
    let Ok(c) = t.open(endpoint("far", "/b"), &r);
    (t, [a, b, c])
}

fn count(t: &mut InProcess, node: usize, now: f64) -> usize {
    let mut inbox = Inbox::new(1);
    t.receive(node, at(now), &mut inbox);
    inbox.take::<JointState>(0).count()
}

#[test]
fn in_process_a_topic_reaches_each_reader_on_its_host_at_once_and_across_the_link_late() {
    let link = LinkParams {
        delay: 0.01,
        jitter: 0.0,
        loss: 0.0,
    };
    let (mut t, [a, near, far]) = three_nodes(link, Qos::Sensor);
    assert!(t.wanted(a, 0));
    assert!(!t.wanted(a, 1), "no one reads /a/unread");
    t.send(a, 0, joints(0.0), at(0.0)).unwrap();
    assert_eq!(count(&mut t, near, 0.0), 1);
    assert_eq!(count(&mut t, far, 0.009), 0);
    assert_eq!(count(&mut t, far, 0.010), 1);
    assert_eq!(count(&mut t, far, 1.0), 0, "delivered once");
}

#[test]
fn in_process_a_lossy_link_drops_a_stream_but_never_a_latched_state() {
    let all_lost = LinkParams {
        delay: 0.0,
        jitter: 0.0,
        loss: 1.0,
    };
    let (mut t, [a, _, far]) = three_nodes(all_lost.clone(), Qos::Sensor);
    for k in 0..10 {
        t.send(a, 0, joints(k as f64), at(k as f64)).unwrap();
    }
    assert_eq!(count(&mut t, far, 10.0), 0);
    assert_eq!(t.lost(), vec![10]);
    let (mut t, [a, _, far]) = three_nodes(all_lost, Qos::Latched);
    t.send(a, 0, joints(0.0), at(0.0)).unwrap();
    assert_eq!(count(&mut t, far, 0.0), 1);
}

/// The in-process transport whose first `fail` sends fail (a DDS writer
/// whose publish returned an error).
struct Failing {
    inner: InProcess,
    fail: usize,
}

impl Transport for Failing {
    type Error = std::convert::Infallible;
    fn open(&mut self, node: Endpoint, ports: &Ports) -> Result<usize, Self::Error> {
        self.inner.open(node, ports)
    }
    fn send(&mut self, node: usize, port: usize, msg: Msg, now: Stamp) -> Result<(), String> {
        if self.fail > 0 {
            self.fail -= 1;
            return Err("writer busy".into());
        }
        self.inner.send(node, port, msg, now)
    }
    fn receive(&mut self, node: usize, now: Stamp, inbox: &mut Inbox) {
        self.inner.receive(node, now, inbox)
    }
}

/// Reads `/emergency_stop` and keeps what it got, with its inbox's
/// diagnostics.
struct Listener {
    table: Ports,
    got: Vec<(f64, bool)>,
}

impl Node for Listener {
    fn name(&self) -> &str {
        "listener"
    }
    fn namespace(&self) -> &str {
        "/"
    }
    fn ports(&self) -> &Ports {
        &self.table
    }
    fn period(&self) -> Span {
        Span::from_millis(100)
    }
    fn step(&mut self, now: Stamp, inbox: &mut Inbox, _: &mut Outbox) -> Result<(), StepError> {
        let got: Vec<bool> = inbox.take::<Bool>(0).map(|b| b.data).collect();
        self.got.extend(got.into_iter().map(|b| (now.secs(), b)));
        Ok(())
    }
}

#[test]
fn a_latched_state_whose_publish_failed_goes_again_next_period_and_is_reported() {
    let mut exec = Executor::new(Failing {
        inner: InProcess::local(),
        fail: 2,
    });
    let mut stop = EstopSchedule::new(vec![(at(0.05), true)], Span::from_millis(100));
    let mut listener = Listener {
        table: Ports::default().input("/emergency_stop", types::BOOL, Qos::Latched),
        got: Vec::new(),
    };
    let Ok(s) = exec.add(&mut stop);
    let Ok(l) = exec.add(&mut listener);
    for k in 0..5 {
        let t = Stamp::ZERO + Span::from_millis(100) * k;
        exec.step(s, &mut stop, t).unwrap();
        exec.step(l, &mut listener, t).unwrap();
        if k == 1 {
            // For the node's next /diagnostics, once a second at most.
            let d = exec.pending_diagnostics(s);
            assert_eq!(d.len(), 1, "{d:?}");
            assert!(d[0].message.contains("writer busy"), "{d:?}");
        }
    }
    // Published at 0.1 (the first period after 0.05), failed there and at
    // 0.2, through at 0.3; once.
    assert_eq!(listener.got, vec![(0.3, true)]);
    assert_eq!(exec.publish_failures(s), 2);
}

#[test]
fn the_schedule_steps_each_node_at_its_period_in_ticks() {
    let mut s = Schedule::new(Span::from_nanos(500_000));
    s.add(Span::from_millis(2));
    s.add(Span::from_millis(10));
    s.add(Span::from_nanos(100_000));
    assert_eq!(s.time(3), at(0.0015));
    let due = |k| (0..40).filter(|&t| s.due(k, t)).count();
    assert_eq!((due(0), due(1), due(2)), (10, 2, 40));
    assert_eq!(resolve("/base_1", "odom"), "/base_1/odom");
    assert_eq!(resolve("/", "odom"), "/odom");
    assert_eq!(resolve("/base_1", "/tf"), "/tf");
}

/// Base 1 of the fixtures' robot on `hw`, with the default parameters.
fn base_1(hw: Box<dyn crate::hw::WinchInterface>) -> BaseNode {
    use crate::node::base::{BaseCore, BaseParams};
    let robot = crate::node::fixtures::mcdpr();
    let p = BaseParams::from_params(&crate::node::fixtures::given(&[], "/base_1/base")).unwrap();
    let core = BaseCore::new(p, &robot).unwrap();
    BaseNode::new(core, &robot, Some(hw))
}

/// Winches whose bus stops answering at `lost_at` [s].
struct Bus {
    lost_at: Stamp,
}

impl crate::hw::WinchInterface for Bus {
    fn read(&mut self, now: Stamp) -> crate::hw::WinchRead {
        crate::hw::WinchRead {
            bus_lost: (now >= self.lost_at).then(|| "no status packet".into()),
            ..Default::default()
        }
    }
    fn write(&mut self, _: &[f64], _: Stamp) {}
}

/// The base's latch as a node: its own trip (the bus lost at 0.1 s) says
/// `true` on `/emergency_stop` once, the operator's release at 0.5 s makes
/// it say `false` once, and nothing else is said.
#[test]
fn a_base_node_says_its_own_trip_on_the_fleet_stop_once_and_takes_it_back_at_the_release() {
    let mut base = base_1(Box::new(Bus { lost_at: at(0.1) }));
    let mut operator = EstopSchedule::new(vec![(at(0.5), false)], Span::from_millis(10));
    let mut listener = Listener {
        table: Ports::default().input("/emergency_stop", types::BOOL, Qos::Latched),
        got: Vec::new(),
    };
    let mut exec = Executor::new(InProcess::local());
    let (Ok(o), Ok(b), Ok(l)) = (
        exec.add(&mut operator),
        exec.add(&mut base),
        exec.add(&mut listener),
    );
    for k in 0..100 {
        let t = Stamp::ZERO + Span::from_millis(10) * k;
        exec.step(o, &mut operator, t).unwrap();
        exec.step(b, &mut base, t).unwrap();
        exec.step(l, &mut listener, t).unwrap();
    }
    let said: Vec<bool> = listener.got.iter().map(|&(_, v)| v).collect();
    // The base's true (its trip), the operator's false, the base's false.
    assert_eq!(said, [true, false, false], "{:?}", listener.got);
    let trip = listener.got[0].0;
    assert!((0.1..0.12).contains(&trip), "tripped at {trip} s");
    assert!(listener.got[1].0 >= 0.5 && listener.got[2].0 >= 0.5);
    assert!(!base.core().outputs().raised_stop);
}

/// Winches that always read the same: paid out 1.0 and 1.2 m, 2 and 3 N
/// (inside the robot's band).
struct Still;

impl crate::hw::WinchInterface for Still {
    fn read(&mut self, now: Stamp) -> crate::hw::WinchRead {
        crate::hw::WinchRead {
            states: vec![crate::node::base::WinchState {
                stamp: now,
                position: vec![1.0, 1.2],
                effort: vec![2.0, 3.0],
            }],
            ..Default::default()
        }
    }
    fn write(&mut self, _: &[f64], _: Stamp) {}
}

/// Keeps every `/joint_states` it gets.
struct Drums {
    table: Ports,
    got: Vec<(f64, JointState)>,
}

impl Node for Drums {
    fn name(&self) -> &str {
        "robot_state_publisher"
    }
    fn namespace(&self) -> &str {
        "/"
    }
    fn ports(&self) -> &Ports {
        &self.table
    }
    fn period(&self) -> Span {
        Span::from_millis(10)
    }
    fn step(&mut self, now: Stamp, inbox: &mut Inbox, _: &mut Outbox) -> Result<(), StepError> {
        let got: Vec<JointState> = inbox.take::<JointState>(0).collect();
        self.got.extend(got.into_iter().map(|j| (now.secs(), j)));
        Ok(())
    }
}

/// A base shows its drums as the URDF's joints on `/joint_states` at 50 Hz:
/// angle = paid-out length / drum radius (10 mm in the robot file), effort
/// = tension x radius, named as the URDF names them.
#[test]
fn a_base_node_shows_its_drums_as_joints_at_50_hz() {
    let mut base = base_1(Box::new(Still));
    assert_eq!(base.core().drum_radius(), Some(0.01));
    let mut rsp = Drums {
        table: Ports::default().input("/joint_states", types::JOINT_STATE, Qos::Command),
        got: Vec::new(),
    };
    let mut exec = Executor::new(InProcess::local());
    let (Ok(b), Ok(r)) = (exec.add(&mut base), exec.add(&mut rsp));
    for k in 0..500 {
        let t = Stamp::ZERO + Span::from_millis(2) * k;
        exec.step(b, &mut base, t).unwrap();
        if k % 5 == 0 {
            exec.step(r, &mut rsp, t).unwrap();
        }
    }
    // 1 s: 50 messages, 20 ms apart.
    assert!((49..=50).contains(&rsp.got.len()), "{}", rsp.got.len());
    let j = &rsp.got.last().unwrap().1;
    assert_eq!(j.name, ["drum_1", "drum_2"]);
    assert!((j.position[0] - 100.0).abs() < 1e-9 && (j.position[1] - 120.0).abs() < 1e-9);
    assert!((j.effort[0] - 0.02).abs() < 1e-12 && (j.effort[1] - 0.03).abs() < 1e-12);
    let stamp = |j: &JointState| crate::node::codec::stamp(&j.header.stamp).secs();
    let gaps: Vec<f64> = rsp
        .got
        .windows(2)
        .map(|w| stamp(&w[1].1) - stamp(&w[0].1))
        .collect();
    assert!(gaps.iter().all(|g| (g - 0.02).abs() < 1e-9), "{gaps:?}");
}

/// Keeps every `/diagnostics` status it gets: (time, name, level).
struct Statuses {
    table: Ports,
    got: Vec<(f64, String, u8)>,
}

impl Node for Statuses {
    fn name(&self) -> &str {
        "aggregator"
    }
    fn namespace(&self) -> &str {
        "/"
    }
    fn ports(&self) -> &Ports {
        &self.table
    }
    fn period(&self) -> Span {
        Span::from_millis(10)
    }
    fn step(&mut self, now: Stamp, inbox: &mut Inbox, _: &mut Outbox) -> Result<(), StepError> {
        for a in inbox.take::<taut_msgs::DiagnosticArray>(0) {
            let t = crate::node::codec::stamp(&a.header.stamp).secs();
            self.got
                .extend(a.status.into_iter().map(|s| (t, s.name, s.level)));
        }
        let _ = now;
        Ok(())
    }
}

/// A base's heartbeat: its supervisor, its link to the master and each
/// winch under `taut/base_1/...`, once a second from its first step, with
/// nothing happening; the master silent is a WARN, the winches OK.
#[test]
fn a_base_node_reports_its_status_once_a_second() {
    let mut base = base_1(Box::new(Still));
    let mut agg = Statuses {
        table: Ports::default().input("/diagnostics", types::DIAGNOSTICS, Qos::Command),
        got: Vec::new(),
    };
    let mut exec = Executor::new(InProcess::local());
    let (Ok(b), Ok(a)) = (exec.add(&mut base), exec.add(&mut agg));
    for k in 0..1750 {
        let t = Stamp::ZERO + Span::from_millis(2) * k;
        exec.step(b, &mut base, t).unwrap();
        if k % 5 == 0 {
            exec.step(a, &mut agg, t).unwrap();
        }
    }
    let at = |name: &str| -> Vec<(f64, u8)> {
        agg.got
            .iter()
            .filter(|s| s.1 == name)
            .map(|s| (s.0, s.2))
            .collect()
    };
    // 3.5 s: at 0, 1, 2 and 3 s.
    let times: Vec<f64> = at("taut/base_1/supervisor").iter().map(|s| s.0).collect();
    assert_eq!(times, [0.0, 1.0, 2.0, 3.0], "{:?}", agg.got);
    let (ok, warn) = (
        taut_msgs::DiagnosticStatus::OK,
        taut_msgs::DiagnosticStatus::WARN,
    );
    assert!(at("taut/base_1/supervisor").iter().all(|s| s.1 == ok));
    assert!(at("taut/base_1/master").iter().all(|s| s.1 == warn));
    for c in ["cable_1", "cable_2"] {
        let w = at(&format!("taut/base_1/winches/{c}"));
        assert_eq!(w.len(), 4, "{c}");
        // The first beat is before any winch state (ERROR); then OK (the
        // still winches read 2 and 3 N, inside the band).
        assert!(w[1..].iter().all(|s| s.1 == ok), "{c}: {w:?}");
    }
    assert!(agg.got.iter().all(|s| s.1.starts_with("taut/base_1/")));
}

/// Counts its periods and its lifecycle hooks; says `true` on /flag at
/// start (a latched state, as a description is).
struct Managed {
    table: Ports,
    steps: usize,
    hooks: Vec<crate::node::lifecycle::Hook>,
}

impl Node for Managed {
    fn name(&self) -> &str {
        "managed"
    }
    fn namespace(&self) -> &str {
        "/"
    }
    fn ports(&self) -> &Ports {
        &self.table
    }
    fn period(&self) -> Span {
        Span::from_millis(10)
    }
    fn start(&mut self, _: Stamp, out: &mut Outbox) {
        out.publish(0, Bool { data: true });
    }
    fn step(&mut self, _: Stamp, _: &mut Inbox, _: &mut Outbox) -> Result<(), StepError> {
        self.steps += 1;
        Ok(())
    }
    fn transition(
        &mut self,
        hook: crate::node::lifecycle::Hook,
        _: Stamp,
        _: &mut Outbox,
    ) -> crate::node::lifecycle::Outcome {
        self.hooks.push(hook);
        crate::node::lifecycle::Outcome::Success
    }
}

/// A managed node in the executor: unconfigured and inactive it neither
/// steps nor publishes; its start publishes go out at activation; a
/// transition not available is refused and changes nothing.
#[test]
fn a_managed_node_runs_only_while_active() {
    use crate::node::lifecycle::{ACTIVE, FINALIZED, Hook, INACTIVE};
    let mut node = Managed {
        table: Ports::default().output("/flag", types::BOOL, Qos::Latched),
        steps: 0,
        hooks: Vec::new(),
    };
    let mut listener = Listener {
        table: Ports::default().input("/flag", types::BOOL, Qos::Latched),
        got: Vec::new(),
    };
    let mut exec = Executor::new(InProcess::local());
    let (Ok(n), Ok(l)) = (exec.add(&mut node), exec.add(&mut listener));
    exec.manage(n);
    exec.start(n, &mut node, at(0.0));
    let mut run = |exec: &mut Executor<InProcess>, node: &mut Managed, from: usize| {
        for k in from..from + 10 {
            let t = at(k as f64 * 0.01);
            exec.step(n, node, t).unwrap();
            exec.step(l, &mut listener, t).unwrap();
        }
    };
    run(&mut exec, &mut node, 0);
    assert_eq!(node.steps, 0);
    assert!(exec.change_state(n, &mut node, 3, "", at(0.1)).is_err());
    let (ok, changes) = exec.change_state(n, &mut node, 1, "", at(0.1)).unwrap();
    assert!(ok == crate::node::lifecycle::Outcome::Success && changes.len() == 2);
    assert_eq!(exec.lifecycle(n).unwrap().state(), INACTIVE);
    run(&mut exec, &mut node, 10);
    assert_eq!(node.steps, 0, "inactive: no step");
    exec.change_state(n, &mut node, 0, "activate", at(0.2))
        .unwrap();
    assert_eq!(exec.lifecycle(n).unwrap().state(), ACTIVE);
    run(&mut exec, &mut node, 20);
    assert_eq!(node.steps, 10);
    exec.change_state(n, &mut node, 0, "shutdown", at(0.3))
        .unwrap();
    assert_eq!(exec.lifecycle(n).unwrap().state(), FINALIZED);
    run(&mut exec, &mut node, 30);
    assert_eq!(node.steps, 10);
    assert_eq!(
        node.hooks,
        [Hook::Configure, Hook::Activate, Hook::Shutdown]
    );
    // The start publish: once, at activation (0.2 s), none before.
    assert_eq!(listener.got.len(), 1, "{:?}", listener.got);
    assert!(listener.got[0].0 >= 0.2);
}

/// Winches that read as [`Still`] and record what the base asked of them.
struct Staged {
    calls: std::rc::Rc<std::cell::RefCell<Vec<&'static str>>>,
    /// Configure fails the first time (a servo with the wrong model).
    refuse_once: bool,
}

impl crate::hw::WinchInterface for Staged {
    fn read(&mut self, now: Stamp) -> crate::hw::WinchRead {
        self.calls.borrow_mut().push("read");
        Still.read(now)
    }
    fn write(&mut self, _: &[f64], _: Stamp) {
        self.calls.borrow_mut().push("write");
    }
    fn configure(&mut self) -> Result<(), String> {
        self.calls.borrow_mut().push("configure");
        if std::mem::take(&mut self.refuse_once) {
            return Err("dynamixel.model: id 11 is a XM540-W270, not a XM430-W350".into());
        }
        Ok(())
    }
    fn activate(&mut self) -> Result<(), String> {
        self.calls.borrow_mut().push("activate");
        Ok(())
    }
    fn deactivate(&mut self) -> Result<(), String> {
        self.calls.borrow_mut().push("deactivate");
        Ok(())
    }
    fn cleanup(&mut self) -> Result<(), String> {
        self.calls.borrow_mut().push("cleanup");
        Ok(())
    }
}

/// A managed base on hardware: a configure that fails goes through
/// errorprocessing (the bus closed) to unconfigured, saying why on
/// /diagnostics; nothing is read or written before activate; activate
/// arms the winches before the first write; deactivate stops the drive
/// (a zero twist) and the winches, and nothing more is written.
#[test]
fn a_managed_base_reaches_its_hardware_only_through_its_transitions() {
    use crate::node::lifecycle::{ACTIVE, INACTIVE, Outcome, UNCONFIGURED};
    use taut_msgs::{DiagnosticArray, Twist};
    let calls = std::rc::Rc::new(std::cell::RefCell::new(Vec::new()));
    let hw = Staged {
        calls: calls.clone(),
        refuse_once: true,
    };
    let mut base = base_1(Box::new(hw));
    let mut exec = Executor::new(InProcess::local());
    let Ok(b) = exec.add(&mut base);
    let mut drive = Twists {
        table: Ports::default()
            .input("/base_1/cmd_vel", types::TWIST, Qos::Command)
            .input("/diagnostics", types::DIAGNOSTICS, Qos::Command),
        twists: Vec::new(),
        said: Vec::new(),
    };
    let Ok(d) = exec.add(&mut drive);
    exec.manage(b);
    let mut t = 0.0;
    let mut run = |exec: &mut Executor<InProcess>, base: &mut BaseNode, drive: &mut Twists| {
        for _ in 0..20 {
            t += 0.01;
            exec.step(b, base, at(t)).unwrap();
            exec.step(d, drive, at(t)).unwrap();
        }
        t
    };
    let state = |exec: &Executor<InProcess>| exec.lifecycle(b).unwrap().state();
    let now = run(&mut exec, &mut base, &mut drive);
    let (outcome, _) = exec.change_state(b, &mut base, 1, "", at(now)).unwrap();
    assert!(matches!(outcome, Outcome::Error(ref why) if why.contains("dynamixel.model")));
    assert_eq!(state(&exec), UNCONFIGURED);
    run(&mut exec, &mut base, &mut drive);
    assert!(
        drive
            .said
            .iter()
            .any(|m| m.contains("Configure failed: dynamixel.model")),
        "{:?}",
        drive.said
    );
    assert_eq!(*calls.borrow(), ["configure", "cleanup"]);
    calls.borrow_mut().clear();
    let now = run(&mut exec, &mut base, &mut drive);
    exec.change_state(b, &mut base, 1, "", at(now)).unwrap();
    assert_eq!(state(&exec), INACTIVE);
    let now = run(&mut exec, &mut base, &mut drive);
    assert_eq!(
        *calls.borrow(),
        ["configure"],
        "inactive: nothing read or written"
    );
    exec.change_state(b, &mut base, 3, "", at(now)).unwrap();
    assert_eq!(state(&exec), ACTIVE);
    let now = run(&mut exec, &mut base, &mut drive);
    let c = calls.borrow().clone();
    assert_eq!(c[..3], ["configure", "activate", "read"], "{c:?}");
    assert!(c.iter().filter(|&&c| c == "write").count() >= 19, "{c:?}");
    let twists = drive.twists.len();
    exec.change_state(b, &mut base, 4, "", at(now)).unwrap();
    calls.borrow_mut().clear();
    run(&mut exec, &mut base, &mut drive);
    assert_eq!(
        *calls.borrow(),
        [] as [&str; 0],
        "deactivated: nothing more"
    );
    let last = drive.twists.last().unwrap();
    assert_eq!((last.linear.x, last.angular.z), (0.0, 0.0));
    assert_eq!(drive.twists.len(), twists + 1, "one twist at deactivate");
    exec.change_state(b, &mut base, 2, "", at(now)).unwrap();
    assert_eq!(*calls.borrow(), ["cleanup"]);

    /// The drive's twists and the words of /diagnostics.
    struct Twists {
        table: Ports,
        twists: Vec<Twist>,
        said: Vec<String>,
    }
    impl Node for Twists {
        fn name(&self) -> &str {
            "drive"
        }
        fn namespace(&self) -> &str {
            "/"
        }
        fn ports(&self) -> &Ports {
            &self.table
        }
        fn period(&self) -> Span {
            Span::from_millis(10)
        }
        fn step(&mut self, _: Stamp, inbox: &mut Inbox, _: &mut Outbox) -> Result<(), StepError> {
            self.twists.extend(inbox.take::<Twist>(0));
            let said = inbox.take::<DiagnosticArray>(1).flat_map(|a| a.status);
            self.said.extend(said.map(|s| s.message));
            Ok(())
        }
    }
}
