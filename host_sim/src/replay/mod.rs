//! `tandem replay …`: run one kernel module over recorded data, offline.
//!
//! Each submodule implements one replay command; they read CSV, run the
//! module exactly as the kernel does, and write CSV.

use clap::Subcommand;

pub mod trajectory;

/// The replay commands.
#[derive(Debug, Subcommand)]
pub enum ReplayCommand {
    /// Sample the minimum-jerk trajectory of a constraint file at 1 kHz.
    #[command(long_about = trajectory::LONG_ABOUT)]
    Trajectory(trajectory::TrajectoryArgs),
}

/// Run a replay command.
pub fn run(cmd: ReplayCommand) -> anyhow::Result<()> {
    match cmd {
        ReplayCommand::Trajectory(args) => trajectory::run(&args),
    }
}
