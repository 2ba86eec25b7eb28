//! `tandem replay …`: run one kernel module over recorded data, offline.
//!
//! Each submodule implements one replay command; they read CSV, run the
//! module exactly as the kernel does, and write CSV.

use clap::Subcommand;

/// The replay commands.
#[derive(Debug, Subcommand)]
pub enum ReplayCommand {}

/// Run a replay command.
pub fn run(cmd: ReplayCommand) -> anyhow::Result<()> {
    match cmd {}
}
