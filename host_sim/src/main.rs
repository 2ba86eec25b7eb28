//! `tandem`: the command-line front end of the tandem host side.

use clap::{Parser, Subcommand};

#[derive(Debug, Parser)]
#[command(name = "tandem", version, about = "tandem: physical human-robot collaboration kernel, host side")]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// Replay recorded data through one kernel module, offline.
    #[command(subcommand)]
    Replay(tandem_host_sim::replay::ReplayCommand),
    /// Host processes over iceoryx2 (vision, planner, truth-sim, host-link, telemetry, ipc-bench).
    #[command(flatten)]
    Ipc(tandem_host_sim::nodes::IpcCommand),
}

fn main() -> std::process::ExitCode {
    env_logger::Builder::from_env(env_logger::Env::default().default_filter_or("info")).init();
    let cli = Cli::parse();
    let result = match cli.command {
        Command::Replay(cmd) => tandem_host_sim::replay::run(cmd),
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
