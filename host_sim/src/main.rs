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
    /// The simulated drives and F/T sensor node on a CAN bus (a separate process).
    Plant(tandem_host_sim::bus::PlantArgs),
    /// The kernel at 1 kHz as its own process: joint bus + F/T node + iceoryx2 host link.
    Kernel(tandem_host_sim::session::kernel::KernelArgs),
    /// Worst-case bus load per control cycle of a bus configuration.
    BusLoad(tandem_host_sim::bus::BusLoadArgs),

    /// Write synthetic co-manipulation demonstrations (seed 004 protocol) as CSV.
    Demos {
        /// Output directory (human_1.csv … robot_5.csv).
        #[arg(long)]
        out: std::path::PathBuf,
        /// Random seed.
        #[arg(long, default_value_t = 4)]
        seed: u64,
        /// Demonstrations per follower.
        #[arg(long, default_value_t = 5)]
        count: u32,
    },
}

fn main() -> std::process::ExitCode {
    env_logger::Builder::from_env(env_logger::Env::default().default_filter_or("info")).init();
    let cli = Cli::parse();
    let result = match cli.command {
        Command::Run(args) => tandem_host_sim::run::run(&args),
        Command::Replay(cmd) => tandem_host_sim::replay::run(cmd),
        Command::Jitter(args) => tandem_host_sim::jitter::run(&args),
        Command::Ipc(cmd) => tandem_host_sim::nodes::run(cmd),
        Command::Plant(args) => tandem_host_sim::bus::run_plant(args),
        Command::Kernel(args) => tandem_host_sim::session::kernel::run(&args),
        Command::BusLoad(args) => tandem_host_sim::bus::run_bus_load(args),

        Command::Demos { out, seed, count } => tandem_host_sim::demos::write_all(&out, seed, count)
            .map(|paths| {
                for p in paths {
                    println!("{}", p.display());
                }
            }),
    };
    match result {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e:#}");
            std::process::ExitCode::FAILURE
        }
    }
}
