//! `tandem`: the command-line front end of the tandem host side.

use clap::{Parser, Subcommand};

#[derive(Debug, Parser)]
#[command(
    name = "tandem",
    version,
    about = "tandem: physical human-robot collaboration kernel, host side"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// Run a co-carry session with the simulated plant and print a summary.
    Run(tandem_host_sim::run::RunArgs),
    /// Replay recorded data through one kernel module, offline.
    #[command(subcommand)]
    Replay(tandem_host_sim::replay::ReplayCommand),
    /// Measure the kernel loop's timing jitter (SCHED_FIFO, clock_nanosleep) against cyclictest.
    Jitter(tandem_host_sim::jitter::JitterArgs),
    /// Host processes over iceoryx2 (vision, planner, truth-sim, host-link, telemetry, ipc-bench).
    #[command(flatten)]
    Ipc(tandem_host_sim::nodes::IpcCommand),
}

fn main() -> std::process::ExitCode {
    env_logger::Builder::from_env(env_logger::Env::default().default_filter_or("info")).init();
    let cli = Cli::parse();
    let result = match cli.command {
        Command::Run(args) => tandem_host_sim::run::run(&args),
        Command::Replay(cmd) => tandem_host_sim::replay::run(cmd),
        Command::Jitter(args) => tandem_host_sim::jitter::run(&args),
        Command::Ipc(cmd) => tandem_host_sim::nodes::run(cmd),
    };
    match result {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e:#}");
            std::process::ExitCode::FAILURE
        }
    }
}
