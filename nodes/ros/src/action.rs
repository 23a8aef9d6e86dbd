//! ROS 2 actions, both sides. The server ([`ActionServer`]) keeps the
//! protocol's bookkeeping: goals accepted or rejected, one running at a
//! time (a new goal preempts it), feedback, results kept for late result
//! requests, and the goal status array; the work itself is the node loop's.
//! The client ([`ActionClient`]) calls an action synchronously.

use std::time::{Duration, Instant};

use ros2_client::action::{GetResultResponse, GoalId, GoalInfo, GoalStatusEnum, SendGoalResponse};
use ros2_client::action_msgs::{
    CancelGoalResponse, CancelGoalResponseEnum, GoalStatus, GoalStatusArray,
};
use ros2_client::{Message, RmwRequestId};
use taut_msgs::RosAction;

use crate::RosError;

/// An action whose goal, result and feedback DDS can carry.
pub trait Action:
    RosAction<
        Goal: Message + Clone + 'static,
        Result: Message + Clone + 'static,
        Feedback: Message + 'static,
    > + 'static
{
}

impl<A> Action for A where
    A: RosAction<
            Goal: Message + Clone + 'static,
            Result: Message + Clone + 'static,
            Feedback: Message + 'static,
        > + 'static
{
}

type Server<A> = ros2_client::ActionServer<
    <A as RosAction>::Goal,
    <A as RosAction>::Result,
    <A as RosAction>::Feedback,
>;

type Client<A> = ros2_client::ActionClient<
    <A as RosAction>::Goal,
    <A as RosAction>::Result,
    <A as RosAction>::Feedback,
>;

/// A goal request not yet accepted or rejected.
pub struct GoalRequest<G> {
    req: RmwRequestId,
    id: GoalId,
    pub goal: G,
}

struct Goal<R> {
    id: GoalId,
    accepted_at: ros2_client::builtin_interfaces::Time,
    status: GoalStatusEnum,
    result: Option<R>,
    waiting: Vec<RmwRequestId>,
}

/// The server side of action `A`.
pub struct ActionServer<A: Action> {
    server: Server<A>,
    goals: Vec<Goal<A::Result>>,
    active: Option<usize>,
    pub accepted: u64,
    pub rejected: u64,
    pub succeeded: u64,
}

impl<A: Action> ActionServer<A> {
    pub(crate) fn new(server: Server<A>) -> Self {
        Self {
            server,
            goals: Vec::new(),
            active: None,
            accepted: 0,
            rejected: 0,
            succeeded: 0,
        }
    }

    /// The next goal request, if any.
    pub fn next_goal(&self) -> Option<GoalRequest<A::Goal>> {
        match self.server.receive_goal() {
            Ok(Some((req, r))) => Some(GoalRequest {
                req,
                id: r.goal_id,
                goal: r.goal,
            }),
            _ => None,
        }
    }

    pub fn is_active(&self) -> bool {
        self.active.is_some()
    }

    pub fn reject(&mut self, request: GoalRequest<A::Goal>) {
        self.rejected += 1;
        let _ = self.server.send_goal_response(
            request.req,
            SendGoalResponse {
                accepted: false,
                stamp: ros2_client::builtin_interfaces::Time::now(),
            },
        );
    }

    /// Accepts a goal; a goal still running is preempted (aborted).
    pub fn accept(&mut self, request: GoalRequest<A::Goal>) {
        self.accepted += 1;
        let stamp = ros2_client::builtin_interfaces::Time::now();
        let _ = self.server.send_goal_response(
            request.req,
            SendGoalResponse {
                accepted: true,
                stamp,
            },
        );
        self.preempt("preempted by a new goal");
        // Keep the last 100 goals for late result requests, not every goal ever.
        if self.goals.len() >= 100 {
            self.goals.remove(0);
            self.active = self.active.and_then(|a| a.checked_sub(1));
        }
        self.goals.push(Goal {
            id: request.id,
            accepted_at: stamp,
            status: GoalStatusEnum::Executing,
            result: None,
            waiting: Vec::new(),
        });
        self.active = Some(self.goals.len() - 1);
        self.publish_statuses();
    }

    /// Aborts the running goal, if any, with the action's failure result.
    pub fn preempt(&mut self, why: &str) {
        self.abort(A::failed(why));
    }

    pub fn abort(&mut self, result: A::Result) {
        if let Some(i) = self.active.take() {
            self.finish(i, GoalStatusEnum::Aborted, result);
        }
    }

    pub fn succeed(&mut self, result: A::Result) {
        if let Some(i) = self.active.take() {
            self.succeeded += 1;
            self.finish(i, GoalStatusEnum::Succeeded, result);
        }
    }

    /// Takes the cancel requests that came: true if the running goal is to
    /// stop (it goes to CANCELING; the node ends it with [`Self::canceled`]
    /// once stopped). One goal runs at a time, so a request cancels that
    /// one (ros2-client does not show a request's goal id); with none
    /// running it is answered GOAL_TERMINATED.
    pub fn cancel_requested(&mut self) -> bool {
        let mut cancel = false;
        while let Ok(Some((req, _))) = self.server.receive_cancel_request() {
            let running = self
                .active
                .filter(|&i| self.goals[i].status == GoalStatusEnum::Executing);
            let response = match running {
                Some(i) => {
                    cancel = true;
                    self.goals[i].status = GoalStatusEnum::Canceling;
                    CancelGoalResponse {
                        return_code: CancelGoalResponseEnum::None,
                        goals_canceling: vec![GoalInfo {
                            goal_id: self.goals[i].id,
                            stamp: self.goals[i].accepted_at,
                        }],
                    }
                }
                None => CancelGoalResponse {
                    return_code: CancelGoalResponseEnum::GoalTerminated,
                    goals_canceling: Vec::new(),
                },
            };
            let _ = self.server.send_cancel_response(req, response);
        }
        if cancel {
            self.publish_statuses();
        }
        cancel
    }

    /// Ends the running goal as CANCELED with `result`.
    pub fn canceled(&mut self, result: A::Result) {
        if let Some(i) = self.active.take() {
            self.finish(i, GoalStatusEnum::Canceled, result);
        }
    }

    pub fn feedback(&self, feedback: A::Feedback) {
        if let Some(i) = self.active {
            let _ = self.server.send_feedback(self.goals[i].id, feedback);
        }
    }

    fn finish(&mut self, i: usize, status: GoalStatusEnum, result: A::Result) {
        let g = &mut self.goals[i];
        g.status = status;
        for req in g.waiting.drain(..) {
            let _ = self.server.send_result(
                req,
                GetResultResponse {
                    status,
                    result: result.clone(),
                },
            );
        }
        g.result = Some(result);
        self.publish_statuses();
    }

    /// Answers result requests (at once for finished goals, else when done).
    pub fn serve(&mut self) {
        while let Ok(Some((req, r))) = self.server.receive_result_request() {
            match self.goals.iter_mut().find(|g| g.id == r.goal_id) {
                Some(g) => match &g.result {
                    Some(res) => {
                        let _ = self.server.send_result(
                            req,
                            GetResultResponse {
                                status: g.status,
                                result: res.clone(),
                            },
                        );
                    }
                    None => g.waiting.push(req),
                },
                None => {
                    let _ = self.server.send_result(
                        req,
                        GetResultResponse {
                            status: GoalStatusEnum::Unknown,
                            result: A::failed("unknown goal"),
                        },
                    );
                }
            }
        }
    }

    fn publish_statuses(&self) {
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
        let _ = self
            .server
            .send_goal_statuses(GoalStatusArray { status_list });
    }
}

/// How a called goal ended.
#[derive(Debug, Clone, PartialEq)]
pub enum CallOutcome<R> {
    Rejected,
    /// The goal's final status (`Succeeded`, `Aborted`, ...) and result.
    Done {
        status: String,
        result: R,
    },
}

/// The client side of action `A`.
pub struct ActionClient<A: Action> {
    client: Client<A>,
    name: String,
}

impl<A: Action> ActionClient<A> {
    pub(crate) fn new(client: Client<A>, name: String) -> Self {
        Self { client, name }
    }

    /// Sends `goal` (again until a server answers), then waits for its
    /// result, handing each feedback to `feedback`; `cancel_after` the
    /// goal's acceptance, asks the server to cancel it.
    pub fn call(
        &self,
        goal: A::Goal,
        timeout: Duration,
        cancel_after: Option<Duration>,
        mut feedback: impl FnMut(A::Feedback),
    ) -> Result<CallOutcome<A::Result>, RosError> {
        let started = Instant::now();
        let expired = || started.elapsed() > timeout;
        let name = &self.name;
        let (goal_id, accepted) = 'send: loop {
            let (req, id) = self
                .client
                .send_goal(goal.clone())
                .map_err(|e| RosError::Dds(format!("{name}: send goal: {e:?}")))?;
            let resend = Instant::now() + Duration::from_millis(500);
            while Instant::now() < resend {
                if let Ok(Some(resp)) = self.client.receive_goal_response(req) {
                    break 'send (id, resp.accepted);
                }
                std::thread::sleep(Duration::from_millis(2));
            }
            if expired() {
                return Err(RosError::Timeout(format!("no {name} server answered")));
            }
        };
        if !accepted {
            return Ok(CallOutcome::Rejected);
        }
        let req = self
            .client
            .request_result(goal_id)
            .map_err(|e| RosError::Dds(format!("{name}: request result: {e:?}")))?;
        let mut cancel_at = cancel_after.map(|d| Instant::now() + d);
        loop {
            if let Some(at) = cancel_at.filter(|&at| Instant::now() >= at) {
                log::debug!("{name}: cancel asked {:?} late", at.elapsed());
                self.client
                    .cancel_goal(goal_id)
                    .map_err(|e| RosError::Dds(format!("{name}: cancel: {e:?}")))?;
                cancel_at = None;
            }
            while let Ok(Some(f)) = self.client.receive_feedback(goal_id) {
                feedback(f);
            }
            if let Ok(Some((status, result))) = self.client.receive_result(req) {
                return Ok(CallOutcome::Done {
                    status: format!("{status:?}"),
                    result,
                });
            }
            if expired() {
                return Err(RosError::Timeout(format!(
                    "{name}: no result within {} s",
                    timeout.as_secs_f64()
                )));
            }
            std::thread::sleep(Duration::from_millis(5));
        }
    }
}
