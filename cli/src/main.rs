//! `tandem`: the command-line front end of the tandem host side. Each
//! command is a file of [`tandem_cli::commands`].

use clap::{Parser, Subcommand};
use tandem_cli::commands as c;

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
    /// Run scenarios (as processes by default, or --in-process), check their criteria, write a report.
    Run(c::run::RunArgs),
    /// Replay recorded data through one kernel module, offline.
    #[command(subcommand)]
    Replay(c::replay::ReplayCommand),
    /// Measure the kernel loop's timing jitter (SCHED_FIFO, clock_nanosleep) against cyclictest, in alternating blocks.
    Jitter(c::jitter::JitterArgs),
    /// Simulated camera and tracker: publishes vision summaries (30 Hz default); --video FILE: a clip through the OpenCV node and the trust stage.
    Vision(c::vision::VisionArgs),
    /// Send the constraint sets and mode changes of a scenario file at their times.
    Planner(c::planner::PlannerArgs),
    /// Plan the robot's assisting motion: waypoints from the partner's displacements, RRT-Connect around a workspace's obstacles, minimum-jerk constraints; optionally send them.
    AssistPlan(c::assist_plan::AssistPlanArgs),
    /// Publish a moving object's ground truth (stand-in for the plant).
    TruthSim(c::truth_sim::TruthSimArgs),
    /// The kernel and the simulated plant in real time behind the iceoryx2 host link; publishes telemetry and the plant's truth.
    SimLink(c::sim_link::SimLinkArgs),
    /// Kernel-side loop without a kernel: poll the host link at 1 kHz, publish minimal telemetry, print counters.
    HostLink(c::host_link::HostLinkArgs),
    /// Print the kernel's telemetry.
    Telemetry(c::telemetry::TelemetryArgs),
    /// Test tool: publish a scripted list of malformed vision summaries.
    InjectFaults(c::inject_faults::InjectFaultsArgs),
    /// Latency of vision summaries over iceoryx2 vs UDP loopback, and the per-tick polling cost.
    IpcBench(c::ipc_bench::IpcBenchArgs),
    /// The publisher half of `ipc-bench` (spawned by it).
    #[command(hide = true)]
    IpcBenchPub(c::ipc_bench::IpcBenchPubArgs),
    /// The simulated drives and F/T sensor node on a CAN bus (a separate process).
    Plant(c::plant::PlantArgs),
    /// The kernel at 1 kHz as its own process: joint bus + F/T node + iceoryx2 host link.
    Kernel(c::kernel::KernelArgs),
    /// Worst-case bus load per control cycle of a bus configuration.
    BusLoad(c::bus_load::BusLoadArgs),
    /// Write synthetic co-manipulation demonstrations (seed 004 protocol) as CSV.
    Demos(c::demos::DemosArgs),
    /// Record a scenario's kernel session in process (every HAL call) and its telemetry.
    Record(c::record::RecordArgs),
    /// Plan the contact changes and rotations (A*) that turn an object to a goal angle; print the plan.
    ContactPlan(c::contact_plan::ContactPlanArgs),
}

fn main() -> std::process::ExitCode {
    env_logger::Builder::from_env(env_logger::Env::default().default_filter_or("info")).init();
    let cli = Cli::parse();
    let result = match cli.command {
        Command::Run(args) => c::run::run(&args),
        Command::Replay(cmd) => c::replay::run(cmd),
        Command::Jitter(args) => c::jitter::run(&args),
        Command::Vision(args) => c::vision::run(args),
        Command::Planner(args) => c::planner::run(args),
        Command::AssistPlan(args) => c::assist_plan::run(args),
        Command::TruthSim(args) => c::truth_sim::run(args),
        Command::SimLink(args) => c::sim_link::run(args),
        Command::HostLink(args) => c::host_link::run(args),
        Command::Telemetry(args) => c::telemetry::run(args),
        Command::InjectFaults(args) => c::inject_faults::run(args),
        Command::IpcBench(args) => c::ipc_bench::run(args),
        Command::IpcBenchPub(args) => c::ipc_bench::run_pub(args),
        Command::Plant(args) => c::plant::run(args),
        Command::Kernel(args) => c::kernel::run(&args),
        Command::BusLoad(args) => c::bus_load::run(args),
        Command::Demos(args) => c::demos::run(args),
        Command::Record(args) => c::record::run(&args),
        Command::ContactPlan(args) => c::contact_plan::run(args),
    };
    match result {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e:#}");
            // 1: a criterion or a run failed; 2: usage or input error (tandem_cli::io).
            std::process::ExitCode::from(tandem_cli::io::exit_code(&e))
        }
    }
}
