//! The initial-pose self-calibration as users run it: sensor messages
//! (cable and swivel sensor_msgs/JointState, AHRS sensor_msgs/Imu) assembled
//! into samples, the automatic pipeline of the calibration paper (equilibria
//! detected from the tension ripple, initial pose = first equilibrium,
//! measurement samples per sensor set), and the result as JSON.

pub mod calibrator;
pub mod node;
pub mod params;
pub mod pipeline;
pub mod routing;
pub mod routing_node;
pub mod samples;

pub use calibrator::{CalibrationCore, CalibrationInputs, CalibrationOutputs, Estimated};
pub use pipeline::{OnDisagreement, Pipeline, PipelineResult};
pub use samples::{Assembler, Rejected};
