//! taut_core: the pure, deterministic maths of taut. No DDS, no files, no
//! clocks, no threads: every function maps inputs to outputs, so the same
//! code runs in tests, benchmarks, the in-process fleet and the ROS nodes.
//!
//! - [`calibration`]: initial-pose self-calibration (NWLS, Schur complement).
//! - [`model`]: robot description, pulley-aware kinematics, statics.
//! - [`tda`]: tension distribution (closed form, exact bounded, QP).
//! - [`sim`]: the physics simulator standing in for the hardware.
//! - [`solve`]: small nonlinear least squares used by the statics.
//! - [`yaml`]: YAML with located errors, for every params file.

pub mod calibration;
pub mod cdsm;
pub mod control;
pub mod error;
pub mod estimation;
pub mod model;
pub mod scenario;
pub mod sim;
pub mod solve;
pub mod tda;
pub mod yaml;

pub use error::{Error, ParamsError};
