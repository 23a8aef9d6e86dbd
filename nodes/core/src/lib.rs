//! taut_core: the pure, deterministic maths of taut. No DDS, no files, no
//! clocks, no threads: every function maps inputs to outputs, so the same
//! code runs in tests, benchmarks, the in-process fleet and the ROS nodes.
//!
//! - [`model`]: robot description, pulley-aware kinematics, statics.
//! - [`tda`]: tension distribution (closed form, exact bounded, QP).
//! - [`control`]: the planner, the cable loop with HTLCA, paths.
//! - [`estimation`]: the bases' EKF.
//! - [`node`]: the nodes' cores (master, base, sim) and the in-process
//!   fleet that wires them.
//! - [`metrics`]: every figure of a fleet run.
//! - [`sim`]: the physics simulator standing in for the hardware.
//! - [`calibration`], [`cdsm`]: initial-pose and routing self-calibration.
//! - [`params`]: ROS 2 parameters and the typed reader of the nodes'.
//! - [`qos`]: QoS as plain data (bags, ports).
//! - [`time`]: stamps and spans in integer nanoseconds.
//! - [`task`]: a lab's paths, timed and checked before they run.
//! - [`solve`]: small nonlinear least squares used by the statics.
//! - [`yaml`]: YAML with located errors, for every params file.

pub mod calibration;
pub mod cdsm;
pub mod control;
pub mod error;
pub mod estimation;
pub mod hw;
pub mod metrics;
pub mod model;
pub mod node;
pub mod params;
pub mod qos;
pub mod sim;
pub mod solve;
pub mod task;
pub mod tda;
pub mod time;
pub mod yaml;

pub use error::{Error, ParamsError};
