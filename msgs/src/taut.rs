//! Package taut_msgs: taut's own types. `msg/*.msg` and `action/*.action` are their
//! source of truth (a test checks every struct against its file).

use serde::{Deserialize, Serialize};

use crate::*;

/// Master -> base: `msg/CableCommand.msg`.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct CableCommand {
    pub header: Header,
    pub sequence: u64,
    pub names: Vec<String>,
    pub target_lengths: Vec<f64>,
    pub target_tensions: Vec<f64>,
    pub control_time: Duration,
    pub drive_from: Time,
    pub base_pose: Vec<f64>,
    pub length_gradient: Vec<f64>,
}
ros_message!(
    CableCommand,
    "taut_msgs",
    "CableCommand",
    include_str!("../msg/CableCommand.msg"),
    [Header, Duration, Time]
);

/// `msg/CalibrationResult.msg`.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct CalibrationResult {
    pub header: Header,
    pub method: String,
    pub euler: String,
    pub zeta0: [f64; 6],
    pub l0: Vec<f64>,
    pub sigma0: Vec<f64>,
    pub chi0: f64,
    pub samples_used: u32,
    pub residual_rms_tension: f64,
    pub residual_rms_length: f64,
    pub residual_rms_swivel: f64,
    pub residual_rms_euler: f64,
    pub cost: f64,
    pub solve_time: f64,
}
ros_message!(
    CalibrationResult,
    "taut_msgs",
    "CalibrationResult",
    include_str!("../msg/CalibrationResult.msg"),
    [Header]
);

/// Goal of `action/Calibrate.action`.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct CalibrateGoal {
    pub acquire: bool,
    pub sensors: String,
}

/// Result of `action/Calibrate.action`.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct CalibrateResult {
    pub success: bool,
    pub message: String,
    pub result: CalibrationResult,
}

/// Feedback of `action/Calibrate.action`.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct CalibrateFeedback {
    pub phase: String,
    pub samples: u32,
    pub setpoints_reached: u32,
}

/// Goal of `action/CalibrateRouting.action`.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct CalibrateRoutingGoal {
    pub min_poses: u32,
}

/// Result of `action/CalibrateRouting.action`.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct CalibrateRoutingResult {
    pub success: bool,
    pub message: String,
    pub poses: u32,
    pub rank: u32,
    pub condition: f64,
    pub rms_nominal: f64,
    pub rms_calibrated: f64,
    pub names: Vec<String>,
    pub nominal: Vec<f64>,
    pub estimate: Vec<f64>,
    pub std_dev: Vec<f64>,
    pub identifiable: Vec<bool>,
    pub unidentifiable: Vec<String>,
}

/// Feedback of `action/CalibrateRouting.action`.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct CalibrateRoutingFeedback {
    pub poses: u32,
}

/// Goal of `action/MoveTo.action`.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct MoveToGoal {
    pub target: Pose,
    pub duration: f64,
}

/// Result of `action/MoveTo.action`.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct MoveToResult {
    pub success: bool,
    pub message: String,
    pub position_error: f64,
}

/// Feedback of `action/MoveTo.action`.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct MoveToFeedback {
    pub progress: f64,
}

ros_action!(
    Calibrate,
    "taut_msgs",
    "Calibrate",
    include_str!("../action/Calibrate.action"),
    CalibrateGoal,
    CalibrateResult,
    CalibrateFeedback,
    |why| CalibrateResult {
        success: false,
        message: why.into(),
        result: CalibrationResult::default(),
    }
);

ros_action!(
    CalibrateRouting,
    "taut_msgs",
    "CalibrateRouting",
    include_str!("../action/CalibrateRouting.action"),
    CalibrateRoutingGoal,
    CalibrateRoutingResult,
    CalibrateRoutingFeedback,
    |why| CalibrateRoutingResult {
        success: false,
        message: why.into(),
        ..Default::default()
    }
);

/// Goal of `action/FollowPath.action`.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct FollowPathGoal {
    pub frame_id: String,
    pub poses: Vec<Pose>,
    pub times: Vec<f64>,
    pub margin: f64,
    pub speed: f64,
    pub accel: f64,
    pub angular_speed: f64,
    pub angular_accel: f64,
    pub reconfigure: bool,
    pub floor: Vec<f64>,
    pub obstacles: Vec<f64>,
    pub hold_timeout: f64,
}

/// Result of `action/FollowPath.action`.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct FollowPathResult {
    pub success: bool,
    pub result: String,
    pub message: String,
    pub duration: f64,
    pub min_margin: f64,
    pub final_error: f64,
    pub refusal_time: f64,
    pub refusal_pose: Vec<f64>,
    pub refusal_quantity: String,
    pub refusal_cables: Vec<u32>,
    pub refusal_value: f64,
    pub refusal_limit: f64,
}

/// Feedback of `action/FollowPath.action`.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct FollowPathFeedback {
    pub time: f64,
    pub pose_index: u32,
    pub min_margin: f64,
    pub tracking_error: f64,
}

ros_action!(
    FollowPath,
    "taut_msgs",
    "FollowPath",
    include_str!("../action/FollowPath.action"),
    FollowPathGoal,
    FollowPathResult,
    FollowPathFeedback,
    |why| FollowPathResult {
        success: false,
        result: "aborted".into(),
        message: why.into(),
        final_error: f64::NAN,
        ..Default::default()
    }
);

ros_action!(
    MoveTo,
    "taut_msgs",
    "MoveTo",
    include_str!("../action/MoveTo.action"),
    MoveToGoal,
    MoveToResult,
    MoveToFeedback,
    |why| MoveToResult {
        success: false,
        message: why.into(),
        position_error: f64::NAN,
    }
);
