//! `tandem replay …`: run one kernel module over recorded data, offline.
//!
//! Each submodule implements one replay command; they read CSV, run the
//! module exactly as the kernel does, and write CSV.

use clap::Subcommand;

pub mod forest;

/// The replay commands.
#[derive(Debug, Subcommand)]
pub enum ReplayCommand {
    /// Run a forest table file (RF/WRF) over a wrench CSV, write velocities.
    Forest(forest::ForestArgs),
}

/// Run a replay command.
pub fn run(cmd: ReplayCommand) -> anyhow::Result<()> {
    match cmd {
        ReplayCommand::Forest(a) => forest::run(a),
    }
}
