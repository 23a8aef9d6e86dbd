//! Controllers and planners as plain structs that are given dt and never read
//! a clock: the master's planner (trajectory -> IK + TDA -> per-base
//! commands) and the base's cable loop (commands -> winch set-points).

pub mod assumed_pose;
pub mod cable_loop;
pub mod ee_feedback;
pub mod friction;
pub mod htlca;
pub mod path;
pub mod planner;
pub mod supervisor;
pub mod trajectory;
