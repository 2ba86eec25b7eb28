//! The host processes that talk to the kernel over the host link, and their
//! command-line front ends:
//!
//! - `tandem vision`: the **simulated** camera and tracker ([`camera`], [`vision`]);
//! - `tandem planner --scenario FILE`: scripted plans and mode changes ([`planner`]);
//! - `tandem truth-sim`: a closed-form moving object's ground truth ([`truth`]);
//! - `tandem host-link`, `tandem telemetry`, `tandem inject-faults` ([`tools`]);
//! - `tandem sim-link`: the real kernel and plant in real time behind the host link ([`simlink`]);
//! - `tandem ipc-bench`: iceoryx2 vs UDP loopback latency and poll cost ([`bench`]).

pub mod bench;
pub mod camera;
pub mod planner;
pub mod simlink;
pub mod tools;
pub mod truth;
pub mod vision;

use crate::link::config::default_instance;
use crate::link::IpcConfig;
use anyhow::Result;
use clap::{Args, Subcommand};
use std::path::PathBuf;

/// Options every host process shares.
#[derive(Debug, Clone, Args)]
pub struct IpcArgs {
    /// Instance name: services are `tandem/<instance>/…` [env: TANDEM_INSTANCE, default "default"].
    #[arg(long)]
    pub instance: Option<String>,
    /// An iceoryx2 config file to use instead of the built-in configuration [env: TANDEM_IOX2_CONFIG].
    #[arg(long)]
    pub iox2_config: Option<PathBuf>,
}

impl IpcArgs {
    /// The IPC configuration these options select.
    pub fn config(&self) -> Result<IpcConfig> {
        let instance = self.instance.clone().unwrap_or_else(default_instance);
        match &self.iox2_config {
            Some(p) => IpcConfig::from_file(&instance, p),
            None => IpcConfig::new(&instance),
        }
    }
}

/// The host-process subcommands.
#[derive(Debug, Subcommand)]
pub enum IpcCommand {
    /// Simulated camera and tracker: publishes vision summaries (30 Hz default).
    Vision {
        /// IPC options.
        #[command(flatten)]
        ipc: IpcArgs,
        /// TOML file with `rate_hz`, `truth_timeout`, `[camera]`, `[tracker]` (all optional).
        #[arg(long)]
        config: Option<PathBuf>,
        /// Frame rate, Hz (overrides the file).
        #[arg(long)]
        rate: Option<f64>,
        /// Pixel noise σ, px (overrides the file).
        #[arg(long)]
        noise_px: Option<f64>,
        /// Probability a point is not tracked (overrides the file).
        #[arg(long)]
        drop_prob: Option<f64>,
        /// Probability a point is an outlier (overrides the file).
        #[arg(long)]
        outlier_prob: Option<f64>,
        /// Use a built-in motion instead of the truth channel.
        #[arg(long, value_enum)]
        builtin_motion: Option<truth::MotionKind>,
        /// Random seed.
        #[arg(long, default_value_t = 1)]
        seed: u64,
        /// Stop after this many seconds.
        #[arg(long)]
        duration: Option<f64>,
        /// Use the camera (`[vision]`) and seed of a session's scenario (see `host_sim::session`).
        #[command(flatten)]
        session: crate::session::SessionArgs,
    },
    /// Send the constraint sets and mode changes of a scenario file at their times.
    Planner {
        /// IPC options.
        #[command(flatten)]
        ipc: IpcArgs,
        /// The planner scenario (TOML, see `host_sim::nodes::planner`).
        #[arg(long, required_unless_present = "session")]
        scenario: Option<PathBuf>,
        /// Instead: send a session scenario's `[[events]]` on the kernel's clock (see `host_sim::session::planner`).
        #[command(flatten)]
        session: crate::session::SessionArgs,
        /// Exit this many seconds after the last step (default: run until killed).
        #[arg(long)]
        linger: Option<f64>,
    },
    /// Publish a moving object's ground truth (stand-in for the plant).
    TruthSim {
        /// IPC options.
        #[command(flatten)]
        ipc: IpcArgs,
        /// Motion.
        #[arg(long, value_enum, default_value = "sweep")]
        motion: truth::MotionKind,
        /// Speed (line, m/s) or amplitude (sweep, circle, m).
        #[arg(long, default_value_t = 0.15)]
        magnitude: f64,
        /// Period of sweep and circle, s.
        #[arg(long, default_value_t = 6.0)]
        period: f64,
        /// Heading of line and sweep, degrees from world +x.
        #[arg(long, default_value_t = 180.0)]
        heading_deg: f64,
        /// Publication rate, Hz.
        #[arg(long, default_value_t = 200.0)]
        rate: f64,
        /// Stop after this many seconds.
        #[arg(long)]
        duration: Option<f64>,
    },
    /// The kernel and the simulated plant in real time behind the iceoryx2 host link; publishes telemetry and the plant's truth.
    SimLink {
        /// IPC options.
        #[command(flatten)]
        ipc: IpcArgs,
        /// Duration, s.
        #[arg(long, default_value_t = 10.0)]
        seconds: f64,
        /// Seed of the sensor noise.
        #[arg(long, default_value_t = 1)]
        seed: u64,
    },
    /// Kernel-side loop without a kernel: poll the host link at 1 kHz, publish minimal telemetry, print counters.
    HostLink {
        /// IPC options.
        #[command(flatten)]
        ipc: IpcArgs,
        /// Stop after this many seconds.
        #[arg(long)]
        duration: Option<f64>,
    },
    /// Print the kernel's telemetry.
    Telemetry {
        /// IPC options.
        #[command(flatten)]
        ipc: IpcArgs,
        /// Exit successfully after this many samples.
        #[arg(long)]
        count: Option<u64>,
        /// Fail when nothing arrives for this long, s.
        #[arg(long, default_value_t = 5.0)]
        timeout: f64,
        /// Print every n-th sample.
        #[arg(long, default_value_t = 1)]
        every: u64,
    },
    /// Test tool: publish a scripted list of malformed vision summaries.
    InjectFaults {
        /// IPC options.
        #[command(flatten)]
        ipc: IpcArgs,
        /// Wait this long for a subscriber, s.
        #[arg(long, default_value_t = 10.0)]
        wait: f64,
    },
    /// Latency of vision summaries over iceoryx2 vs UDP loopback, and the per-tick polling cost.
    IpcBench {
        /// Messages per busy-poll run.
        #[arg(long, default_value_t = 20_000)]
        count: u32,
        /// Messages per 1 kHz-tick run.
        #[arg(long, default_value_t = 2_000)]
        tick_count: u32,
        /// Publisher period in the busy-poll runs, µs.
        #[arg(long, default_value_t = 250)]
        period_us: u64,
    },
    /// The publisher half of `ipc-bench` (spawned by it).
    #[command(hide = true)]
    IpcBenchPub {
        /// IPC options.
        #[command(flatten)]
        ipc: IpcArgs,
        /// Transport.
        #[arg(long, value_enum)]
        transport: bench::Transport,
        /// UDP port of the receiver.
        #[arg(long, default_value_t = 0)]
        port: u16,
        /// Messages.
        #[arg(long)]
        count: u32,
        /// Period, µs.
        #[arg(long)]
        period_us: u64,
    },
}

/// Run one host-process subcommand.
pub fn run(cmd: IpcCommand) -> Result<()> {
    match cmd {
        IpcCommand::Vision {
            ipc,
            config,
            rate,
            noise_px,
            drop_prob,
            outlier_prob,
            builtin_motion,
            seed,
            duration,
            session,
        } => {
            let scenario = session.load()?;
            let mut seed = seed;
            let mut cfg = match (config, &scenario) {
                (Some(p), _) => toml::from_str(&std::fs::read_to_string(&p)?)?,
                (None, Some(s)) => {
                    // The in-process camera's seed, so both runs see alike noise.
                    seed = s.seed ^ 0x5eed_c0de;
                    s.vision.ok_or_else(|| {
                        anyhow::anyhow!("scenario `{}` has no [vision] section", s.name)
                    })?
                }
                (None, None) => vision::VisionConfig::default(),
            };
            if let Some(r) = rate {
                cfg.rate_hz = r;
            }
            if let Some(n) = noise_px {
                cfg.camera.noise_px = n;
            }
            if let Some(d) = drop_prob {
                cfg.camera.drop_prob = d;
            }
            if let Some(o) = outlier_prob {
                cfg.camera.outlier_prob = o;
            }
            let source = match builtin_motion {
                Some(kind) => vision::TruthSource::Builtin(truth::Motion {
                    kind,
                    heading: core::f64::consts::PI,
                    ..truth::Motion::default()
                }),
                None => vision::TruthSource::Service,
            };
            vision::run_vision(&ipc.config()?, &cfg, source, seed, duration)
        }
        IpcCommand::Planner {
            ipc,
            scenario,
            session,
            linger,
        } => match (session.load()?, scenario) {
            (Some(s), _) => crate::session::planner::run(&ipc.config()?, &s, linger),
            (None, Some(p)) => {
                planner::run_planner(&ipc.config()?, &planner::Scenario::load(&p)?, linger)
            }
            (None, None) => anyhow::bail!("planner: give --scenario or --session"),
        },
        IpcCommand::TruthSim {
            ipc,
            motion,
            magnitude,
            period,
            heading_deg,
            rate,
            duration,
        } => {
            anyhow::ensure!(
                magnitude.is_finite()
                    && period.is_finite()
                    && period > 0.0
                    && heading_deg.is_finite(),
                "motion parameters must be finite, period > 0"
            );
            let m = truth::Motion {
                kind: motion,
                magnitude,
                period,
                heading: heading_deg.to_radians(),
                ..truth::Motion::default()
            };
            truth::run_truth_sim(&ipc.config()?, m, rate, duration)
        }
        IpcCommand::SimLink { ipc, seconds, seed } => {
            simlink::run_sim_link(&ipc.config()?, seconds, seed)
        }
        IpcCommand::HostLink { ipc, duration } => {
            tools::run_host_link_loop(&ipc.config()?, duration)
        }
        IpcCommand::Telemetry {
            ipc,
            count,
            timeout,
            every,
        } => tools::run_telemetry_viewer(&ipc.config()?, count, timeout, every),
        IpcCommand::InjectFaults { ipc, wait } => {
            tools::run_inject_vision_faults(&ipc.config()?, wait)
        }
        IpcCommand::IpcBench {
            count,
            tick_count,
            period_us,
        } => bench::run_ipc_bench(count, tick_count, period_us),
        IpcCommand::IpcBenchPub {
            ipc,
            transport,
            port,
            count,
            period_us,
        } => bench::run_bench_publisher(&ipc.config()?, transport, port, count, period_us),
    }
}
