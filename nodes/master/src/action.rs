//! The master's `/move_to` action (taut_msgs/action/MoveTo): a goal is
//! accepted when its target pose is finite and wrench-feasible; the
//! reference then moves there within the goal's duration, with feedback, and
//! the result answers when it has arrived (or says why it was preempted).
//! The protocol bookkeeping is taut_ros's `Goals`.

use ros2_client::ActionServer;
use taut_msgs::{MoveToFeedback, MoveToGoal, MoveToResult};
use taut_ros::action::Goals;

pub type MoveToServer = ActionServer<MoveToGoal, MoveToResult, MoveToFeedback>;
pub type MoveTo = Goals<MoveToGoal, MoveToResult, MoveToFeedback>;

pub fn failed(why: &str) -> MoveToResult {
    MoveToResult {
        success: false,
        message: why.into(),
        position_error: f64::NAN,
    }
}

/// Feedback for the running goal; at progress 1 it succeeds.
pub fn progress(goals: &mut MoveTo, server: &MoveToServer, progress: f64, position_error: f64) {
    goals.feedback(server, MoveToFeedback { progress });
    if progress >= 1.0 {
        goals.succeed(
            server,
            MoveToResult {
                success: true,
                message: format!("reached within {position_error:.2e} m"),
                position_error,
            },
        );
    }
}
