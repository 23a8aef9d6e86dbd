//! `taut`: every node and tool of the stack as a subcommand.
//!
//! Exit status: 0 success, 1 a computation failed (e.g. no convergence),
//! 2 bad input (a params or robot file with errors, bad arguments).

mod model_cmd;
mod sim_cmd;

use std::process::ExitCode;

use clap::{Parser, Subcommand};

#[derive(Parser)]
#[command(
    name = "taut",
    version,
    about = "ROS 2 stack for cable-driven parallel robots"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Robot model: inverse kinematics, tension distribution, statics.
    #[command(subcommand)]
    Model(model_cmd::ModelCommand),
    /// Physics simulator: run scenarios in-process.
    #[command(subcommand)]
    Sim(sim_cmd::SimCommand),
}

/// A failure with the exit status it maps to.
pub enum Failure {
    /// Bad input: exit 2.
    Input(String),
    /// A computation that could not finish: exit 1.
    Compute(String),
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    let result = match cli.command {
        Command::Model(cmd) => model_cmd::run(cmd),
        Command::Sim(cmd) => sim_cmd::run(cmd),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(Failure::Input(msg)) => {
            eprintln!("error: {msg}");
            ExitCode::from(2)
        }
        Err(Failure::Compute(msg)) => {
            eprintln!("error: {msg}");
            ExitCode::from(1)
        }
    }
}
