//! `taut master`: the master's node ([`taut_core::node::exec::MasterNode`]:
//! its core, port table and codecs) over DDS. Every base's odometry
//! (`/base_<i>/odom`) and the targets (`/ee_target`,
//! geometry_msgs/PoseStamped; the `/move_to` action, taut_msgs/action/MoveTo;
//! the `/follow_path` action, taut_msgs/action/FollowPath: a task, checked
//! whole before it moves, with feedback and a smooth stop on cancel) in, one `cable_command` per base out at `rate` Hz, with `/ee_reference`,
//! `/tf` (world -> ee), `/ee_path` (nav_msgs/Path, latched: the task's path), the robot's picture (`/robot_description`, URDF,
//! latched; `/robot_markers`, visualization_msgs/MarkerArray at 10 Hz) and
//! `/diagnostics`. What the master does, and its parameters, are the core's;
//! here only what a process adds: the live parameters and the action.

use std::time::Duration;

use taut_core::node::exec::MasterNode;
use taut_core::node::follow_path;
use taut_core::node::master::{MasterCore, MasterParams, MoveUpdate};
use taut_core::node::task_run::{PlannedTask, TaskRefusal};
use taut_msgs::{FollowPath, MoveTo, MoveToFeedback, MoveToResult};
use taut_ros::convert::{self, load_robot, pose_q};
use taut_ros::transport::{Extras, spin};
use taut_ros::util::Rate;
use taut_ros::{ActionServer, LiveParameters, RosError, RosNode, configure};

pub fn run(argv: &[String]) -> Result<(), RosError> {
    let (_, cfg) = configure(argv, "master", "/")?;
    let params = MasterParams::from_params(&cfg.params)?;
    let robot = load_robot(&params.robot)?;
    params.check_circle(&cfg.params, &robot)?;
    let period = Duration::from_secs_f64(1.0 / params.rate);
    let core = MasterCore::new(params, robot.clone())?;
    // A new circle is checked as a path before it is taken.
    let live_robot = robot.clone();
    let live = LiveParameters {
        names: MasterParams::LIVE,
        check: Box::new(move |p| {
            let params = MasterParams::from_params(p).map_err(|e| e.to_string())?;
            params
                .check_circle(p, &live_robot)
                .map_err(|e| e.to_string())
        }),
    };
    let mut ros = RosNode::with_live(cfg, Some(live))?;
    let mut extras = Process {
        move_to: ros.action_server("/move_to")?,
        follow_path: ros.action_server("/follow_path")?,
        task_duration: 0.0,
        planning: None,
    };
    let mut node = MasterNode::new(core, robot);
    let p = node.core().params();
    log::info!(
        "{} bases, {} Hz, control time {} s",
        node.robot().bases.len(),
        p.rate,
        p.control_time
    );
    let exec = spin(ros, &mut node, &mut extras, &mut Rate::new(period))?;
    let mut summary = convert::summary("master", &node.core().summary());
    summary["undecodable"] = serde_json::json!(exec.transport().ros().undecodable());
    println!("{summary}");
    taut_ros::exit_within(taut_ros::TEARDOWN_GRACE);
    Ok(())
}

/// The master process's own: parameter sets and the two actions.
struct Process {
    move_to: ActionServer<MoveTo>,
    follow_path: ActionServer<FollowPath>,
    /// The running task's checked duration [s].
    task_duration: f64,
    /// The accepted /follow_path goal's planning, on its own thread (the
    /// control loop goes on meanwhile).
    planning: Option<Planning>,
}

struct Planning {
    worker: std::thread::JoinHandle<Result<PlannedTask, TaskRefusal>>,
    /// A cancel came while it was planned: it ends canceled, nothing runs.
    canceled: bool,
}

/// How far ahead of the first reference not yet sent a task is planned to
/// start [s]: the planning's target time (a carried L plans in 0.33 s
/// here); pulled in at acceptance when the reference holds.
const PLAN_LEAD: f64 = 1.0;

impl Process {
    /// /follow_path goals and cancels. A goal that is a task the master can
    /// take now is accepted at once and planned off the control loop; its
    /// plan, or its refusal (the goal then aborted with it as the result),
    /// comes when the planning is done. A goal that comes while another is
    /// planned or runs is rejected (accepting would end the other's goal);
    /// refused at once with none running, it is accepted and aborted with
    /// the refusal (a rejection carries no reason).
    fn tasks(&mut self, core: &mut MasterCore, t: taut_core::time::Stamp) {
        let cancel = self.follow_path.cancel_requested();
        if let Some(p) = self.planning.as_mut() {
            p.canceled |= cancel;
        } else if cancel && core.cancel_task(t) {
            log::info!("task canceled: stopping along its path");
        }
        if self
            .planning
            .as_ref()
            .is_some_and(|p| p.worker.is_finished())
        {
            let Planning { worker, canceled } = self.planning.take().expect("checked");
            let planned = worker
                .join()
                .unwrap_or_else(|_| Err(TaskRefusal::BadGoal("its planning panicked".into())));
            if canceled {
                log::info!("task canceled before it started");
                self.follow_path
                    .canceled(follow_path::canceled_before_start());
            } else {
                match core.accept_task(planned, t) {
                    Ok(outcome) => self.started(&outcome),
                    Err(r) => {
                        log::warn!("/follow_path goal refused: {r}");
                        self.follow_path.abort(follow_path::refused(&r));
                    }
                }
            }
        }
        while let Some(request) = self.follow_path.next_goal() {
            if self.planning.is_some() {
                log::warn!("/follow_path goal rejected: another is being planned");
                self.follow_path.reject(request);
                continue;
            }
            let asked = follow_path::task(&request.goal)
                .map_err(TaskRefusal::BadGoal)
                .and_then(|task| core.prepare_task(&task, t, PLAN_LEAD));
            match asked {
                Ok(prepared) => {
                    self.follow_path.accept(request);
                    let worker = std::thread::spawn(move || prepared.plan());
                    self.planning = Some(Planning {
                        worker,
                        canceled: false,
                    });
                }
                Err(r) if self.follow_path.is_active() => {
                    log::warn!("/follow_path goal rejected: {r}");
                    self.follow_path.reject(request);
                }
                Err(r) => {
                    log::warn!("/follow_path goal refused: {r}");
                    self.follow_path.accept(request);
                    self.follow_path.abort(follow_path::refused(&r));
                }
            }
        }
    }

    fn started(&mut self, outcome: &taut_core::task::Outcome) {
        log::info!(
            "task accepted: {:.2} s, least margin {:.3} N",
            outcome.duration,
            outcome.report.min_margin
        );
        self.task_duration = outcome.duration;
    }
}

impl Extras<MasterNode> for Process {
    fn before(
        &mut self,
        node: &mut MasterNode,
        ros: &mut RosNode,
        t: taut_core::time::Stamp,
    ) -> Result<(), RosError> {
        retune(ros, node.core_mut(), t);
        self.tasks(node.core_mut(), t);
        // Goals first: an accepted move starts in this period.
        while let Some(request) = self.move_to.next_goal() {
            let goal = &request.goal;
            match node
                .core_mut()
                .request_move(&pose_q(&goal.target), goal.duration, t)?
            {
                Ok(()) => self.move_to.accept(request),
                Err(_) => self.move_to.reject(request),
            }
        }
        Ok(())
    }

    fn after(&mut self, node: &mut MasterNode, _: taut_core::time::Stamp) {
        match &node.core().outputs().move_update {
            Some(MoveUpdate::Progress(progress)) => self.move_to.feedback(MoveToFeedback {
                progress: *progress,
            }),
            Some(MoveUpdate::Succeeded { position_error }) => {
                self.move_to.feedback(MoveToFeedback { progress: 1.0 });
                self.move_to.succeed(MoveToResult {
                    success: true,
                    message: format!("reached within {position_error:.2e} m"),
                    position_error: *position_error,
                });
            }
            Some(MoveUpdate::Aborted(why)) => self.move_to.preempt(why),
            None => {}
        }
        self.move_to.serve();
        if let Some(u) = &node.core().outputs().task_update {
            if let Some(f) = follow_path::feedback(u) {
                self.follow_path.feedback(f);
            }
            match follow_path::finished(u, self.task_duration) {
                Some(r) if r.result == "canceled" => self.follow_path.canceled(r),
                Some(r) if r.success => self.follow_path.succeed(r),
                Some(r) => self.follow_path.abort(r),
                None => {}
            }
        }
        self.follow_path.serve();
    }
}

/// Takes a parameter set the node accepted since the last period.
fn retune(node: &RosNode, core: &mut MasterCore, t: taut_core::time::Stamp) {
    let Some(p) = node.parameter_changes() else {
        return;
    };
    match MasterParams::from_params(&p) {
        Ok(p) => {
            core.set_live(&p, t);
            log::info!(
                "circle centre {:?} radius {} m period {} s, move time {} s",
                p.circle.centre,
                p.circle.radius,
                p.circle.period,
                p.move_time
            );
        }
        Err(e) => log::error!("parameters refused after the check: {e}"),
    }
}
