//! `tandem replay …`: run one kernel module over recorded data, offline.
//!
//! Each submodule implements one replay command; they read CSV, run the
//! module exactly as the kernel does, and write CSV.

use clap::Subcommand;

pub mod handover;
pub mod trust;

/// The replay commands.
#[derive(Debug, Subcommand)]
pub enum ReplayCommand {
    /// Co-carry trust (seed 000): vision summaries in, T / w_d / gate out.
    Trust(trust::TrustArgs),
    /// Hand-over trust (seed 001): cues in, tau / level / grab-recede out.
    Handover(handover::HandoverArgs),
}

/// Run a replay command.
pub fn run(cmd: ReplayCommand) -> anyhow::Result<()> {
    match cmd {
        ReplayCommand::Trust(a) => trust::run(&a),
        ReplayCommand::Handover(a) => handover::run(&a),
    }
}
