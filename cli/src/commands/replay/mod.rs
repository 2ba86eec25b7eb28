//! `tandem replay …`: run one kernel module over recorded data, offline.
//!
//! Each submodule implements one replay command; they read CSV, run the
//! module exactly as the kernel does, and write CSV.

use clap::Subcommand;

pub mod forest;
pub mod handover;
pub mod intention;
pub mod session;
pub mod trust;

pub mod trajectory;

/// The replay commands.
#[derive(Debug, Subcommand)]
pub enum ReplayCommand {
    /// Co-carry trust (seed 000): vision summaries in, T / w_d / gate out.
    Trust(trust::TrustArgs),
    /// Hand-over trust (seed 001): cues in, tau / level / grab-recede out.
    Handover(handover::HandoverArgs),

    /// Sample the minimum-jerk trajectory of a constraint file at 1 kHz.
    #[command(long_about = trajectory::LONG_ABOUT)]
    Trajectory(trajectory::TrajectoryArgs),

    /// Run a forest table file (RF/WRF) over a wrench CSV, write velocities.
    Forest(forest::ForestArgs),

    /// Intention (seed 003): interaction snapshots in, LSTM class
    /// probabilities, the sequence rule's class and s_h out.
    Intention(intention::IntentionArgs),

    /// Replay a recorded kernel session (`tandem record`); write or compare its telemetry.
    Session(session::SessionArgs),
}

/// Run a replay command.
pub fn run(cmd: ReplayCommand) -> anyhow::Result<()> {
    match cmd {
        ReplayCommand::Trust(a) => trust::run(&a),
        ReplayCommand::Handover(a) => handover::run(&a),

        ReplayCommand::Trajectory(args) => trajectory::run(&args),

        ReplayCommand::Forest(a) => forest::run(a),

        ReplayCommand::Intention(a) => intention::run(&a),

        ReplayCommand::Session(a) => session::run(&a),
    }
}
