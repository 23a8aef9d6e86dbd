//! The master's `/move_to` action (taut_msgs/action/MoveTo): a goal is
//! accepted when its target pose is finite and wrench-feasible; the
//! reference then moves there within the goal's duration, with feedback, and
//! the result answers when it has arrived (or says why it was preempted).

use ros2_client::action::{GoalId, GoalInfo, GoalStatusEnum, SendGoalResponse};
use ros2_client::action_msgs::{GoalStatus, GoalStatusArray};
use ros2_client::{ActionServer, RmwRequestId};
use taut_msgs::{MoveToFeedback, MoveToGoal, MoveToResult};

pub type MoveToServer = ActionServer<MoveToGoal, MoveToResult, MoveToFeedback>;

struct Goal {
    id: GoalId,
    accepted_at: ros2_client::builtin_interfaces::Time,
    status: GoalStatusEnum,
    result: Option<MoveToResult>,
    waiting: Vec<RmwRequestId>,
}

/// Bookkeeping of goals, results and statuses; the motion itself is the
/// master loop's.
#[derive(Default)]
pub struct MoveTo {
    goals: Vec<Goal>,
    active: Option<usize>,
    pub accepted: u64,
    pub rejected: u64,
    pub succeeded: u64,
}

impl MoveTo {
    /// Takes the next goal request, if any: (request id, goal id, goal).
    pub fn next_request(server: &MoveToServer) -> Option<(RmwRequestId, GoalId, MoveToGoal)> {
        match server.receive_goal() {
            Ok(Some((req, r))) => Some((req, r.goal_id, r.goal)),
            _ => None,
        }
    }

    pub fn reject(&mut self, server: &MoveToServer, req: RmwRequestId) {
        self.rejected += 1;
        let _ = server.send_goal_response(
            req,
            SendGoalResponse {
                accepted: false,
                stamp: ros2_client::builtin_interfaces::Time::now(),
            },
        );
    }

    /// Accepts a goal; a goal still running is preempted (aborted).
    pub fn accept(&mut self, server: &MoveToServer, req: RmwRequestId, id: GoalId) {
        self.accepted += 1;
        let stamp = ros2_client::builtin_interfaces::Time::now();
        let _ = server.send_goal_response(
            req,
            SendGoalResponse {
                accepted: true,
                stamp,
            },
        );
        self.preempt(server, "preempted by a new target");
        // Keep the last 100 goals for late result requests, not every goal ever.
        if self.goals.len() >= 100 {
            self.goals.remove(0);
        }
        self.goals.push(Goal {
            id,
            accepted_at: stamp,
            status: GoalStatusEnum::Executing,
            result: None,
            waiting: Vec::new(),
        });
        self.active = Some(self.goals.len() - 1);
        self.publish_statuses(server);
    }

    /// Aborts the running goal, if any (a new target from any source).
    pub fn preempt(&mut self, server: &MoveToServer, why: &str) {
        if let Some(i) = self.active.take() {
            self.finish(
                server,
                i,
                GoalStatusEnum::Aborted,
                MoveToResult {
                    success: false,
                    message: why.into(),
                    position_error: f64::NAN,
                },
            );
        }
    }

    fn finish(
        &mut self,
        server: &MoveToServer,
        i: usize,
        status: GoalStatusEnum,
        result: MoveToResult,
    ) {
        let g = &mut self.goals[i];
        g.status = status;
        for req in g.waiting.drain(..) {
            let _ = server.send_result(
                req,
                ros2_client::action::GetResultResponse {
                    status,
                    result: result.clone(),
                },
            );
        }
        g.result = Some(result);
        self.publish_statuses(server);
    }

    /// Feedback for the running goal; at progress 1 it succeeds.
    pub fn progress(&mut self, server: &MoveToServer, progress: f64, position_error: f64) {
        let Some(i) = self.active else { return };
        let _ = server.send_feedback(self.goals[i].id, MoveToFeedback { progress });
        if progress >= 1.0 {
            self.active = None;
            self.succeeded += 1;
            let msg = format!("reached within {position_error:.2e} m");
            self.finish(
                server,
                i,
                GoalStatusEnum::Succeeded,
                MoveToResult {
                    success: true,
                    message: msg,
                    position_error,
                },
            );
        }
    }

    /// Answers result requests (at once for finished goals, else when done).
    pub fn serve_results(&mut self, server: &MoveToServer) {
        while let Ok(Some((req, r))) = server.receive_result_request() {
            match self.goals.iter_mut().find(|g| g.id == r.goal_id) {
                Some(g) => match &g.result {
                    Some(res) => {
                        let _ = server.send_result(
                            req,
                            ros2_client::action::GetResultResponse {
                                status: g.status,
                                result: res.clone(),
                            },
                        );
                    }
                    None => g.waiting.push(req),
                },
                None => {
                    let result = MoveToResult {
                        success: false,
                        message: "unknown goal".into(),
                        position_error: f64::NAN,
                    };
                    let _ = server.send_result(
                        req,
                        ros2_client::action::GetResultResponse {
                            status: GoalStatusEnum::Unknown,
                            result,
                        },
                    );
                }
            }
        }
    }

    fn publish_statuses(&self, server: &MoveToServer) {
        let status_list = self
            .goals
            .iter()
            .map(|g| GoalStatus {
                goal_info: GoalInfo {
                    goal_id: g.id,
                    stamp: g.accepted_at,
                },
                status: g.status,
            })
            .collect();
        let _ = server.send_goal_statuses(GoalStatusArray { status_list });
    }
}
