//! Server-side bookkeeping of a ROS 2 action: goals accepted or rejected,
//! one running at a time (a new goal preempts it), feedback, results kept
//! for late result requests, and the goal status array. The work itself is
//! the node loop's; this only answers the protocol.

use ros2_client::action::{GoalId, GoalInfo, GoalStatusEnum, SendGoalResponse};
use ros2_client::action_msgs::{GoalStatus, GoalStatusArray};
use ros2_client::{ActionServer, Message, RmwRequestId};

struct Goal<R> {
    id: GoalId,
    accepted_at: ros2_client::builtin_interfaces::Time,
    status: GoalStatusEnum,
    result: Option<R>,
    waiting: Vec<RmwRequestId>,
}

pub struct Goals<G: Message + Clone, R: Message + Clone, F: Message> {
    goals: Vec<Goal<R>>,
    active: Option<usize>,
    /// The result sent for goals that end without doing their work.
    failure: fn(&str) -> R,
    pub accepted: u64,
    pub rejected: u64,
    pub succeeded: u64,
    _types: std::marker::PhantomData<(G, F)>,
}

impl<G, R, F> Goals<G, R, F>
where
    G: Message + Clone + 'static,
    R: Message + Clone + 'static,
    F: Message + 'static,
{
    pub fn new(failure: fn(&str) -> R) -> Self {
        Self {
            goals: Vec::new(),
            active: None,
            failure,
            accepted: 0,
            rejected: 0,
            succeeded: 0,
            _types: std::marker::PhantomData,
        }
    }

    /// The next goal request, if any: (request id, goal id, goal).
    pub fn next_request(server: &ActionServer<G, R, F>) -> Option<(RmwRequestId, GoalId, G)> {
        match server.receive_goal() {
            Ok(Some((req, r))) => Some((req, r.goal_id, r.goal)),
            _ => None,
        }
    }

    pub fn is_active(&self) -> bool {
        self.active.is_some()
    }

    pub fn reject(&mut self, server: &ActionServer<G, R, F>, req: RmwRequestId) {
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
    pub fn accept(&mut self, server: &ActionServer<G, R, F>, req: RmwRequestId, id: GoalId) {
        self.accepted += 1;
        let stamp = ros2_client::builtin_interfaces::Time::now();
        let _ = server.send_goal_response(
            req,
            SendGoalResponse {
                accepted: true,
                stamp,
            },
        );
        self.preempt(server, "preempted by a new goal");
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

    /// Aborts the running goal, if any.
    pub fn preempt(&mut self, server: &ActionServer<G, R, F>, why: &str) {
        let result = (self.failure)(why);
        self.abort(server, result);
    }

    pub fn abort(&mut self, server: &ActionServer<G, R, F>, result: R) {
        if let Some(i) = self.active.take() {
            self.finish(server, i, GoalStatusEnum::Aborted, result);
        }
    }

    pub fn succeed(&mut self, server: &ActionServer<G, R, F>, result: R) {
        if let Some(i) = self.active.take() {
            self.succeeded += 1;
            self.finish(server, i, GoalStatusEnum::Succeeded, result);
        }
    }

    pub fn feedback(&self, server: &ActionServer<G, R, F>, feedback: F) {
        if let Some(i) = self.active {
            let _ = server.send_feedback(self.goals[i].id, feedback);
        }
    }

    fn finish(
        &mut self,
        server: &ActionServer<G, R, F>,
        i: usize,
        status: GoalStatusEnum,
        result: R,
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

    /// Answers result requests (at once for finished goals, else when done).
    pub fn serve_results(&mut self, server: &ActionServer<G, R, F>) {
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
                    let _ = server.send_result(
                        req,
                        ros2_client::action::GetResultResponse {
                            status: GoalStatusEnum::Unknown,
                            result: (self.failure)("unknown goal"),
                        },
                    );
                }
            }
        }
    }

    fn publish_statuses(&self, server: &ActionServer<G, R, F>) {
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
