//! `tandem kernel`: the kernel as its own process, at 1 kHz, behind a HAL
//! made of the real parts — the way it runs on a robot's computer.
//!
//! - Clock: `CLOCK_MONOTONIC` (the clock the host processes stamp with, so
//!   vision and plan stamps need no mapping).
//! - Joints and F/T sensor: [`CanJointBus`] and [`CanForceTorque`] on the
//!   joint bus (`--bus`: vcan0 / any SocketCAN interface, or `shm:NAME`).
//!   Start-up waits for every heartbeat, starts the nodes (NMT) and runs the
//!   CiA 402 enable sequence before the first tick.
//! - Host link: [`IoxHostLink`] (vision, planner, operator in; telemetry out).
//!
//! The loop sleeps to absolute deadlines (`clock_nanosleep`, `TIMER_ABSTIME`)
//! under SCHED_FIFO when permitted. A late tick is counted by the kernel and
//! never caught up: the next deadline is the first slot of the 1 ms grid
//! at least half a period after the late tick, so the drives always have
//! time to answer its SYNC before the feedback deadline. After the
//! scenario's duration the kernel disables (Active → Ready, the drives
//! hold), runs 20 more ticks so the drives see it, writes its record and
//! exits 0. On SIGTERM, SIGINT or SIGHUP (`tandem run` interrupted, or its
//! death: the kernel's `PR_SET_PDEATHSIG`) it makes a protective stop
//! instead: Fault with reason `stop-requested`, the drives told to
//! quick-stop, the loop back to normal scheduling (no SCHED_FIFO once
//! stopping); 20 more ticks, the record (its end line names the signal),
//! exit 0. A bus fault is not an error of the process: the kernel goes to
//! Fault with its reason, the drives are told to quick-stop, and the record
//! shows it.

use crate::commands::IpcArgs;
use crate::session::record::{KernelLine, Recorder};
use crate::session::SessionArgs;
use anyhow::bail;
use anyhow::{Context, Result};
use std::path::PathBuf;
use std::time::Duration;
use tandem_hal::msg::Telemetry;
use tandem_hal::msg::{KernelState, OperatorCode};
use tandem_hal::Parts;
use tandem_hostio::bus::ft::CanForceTorque;
use tandem_hostio::bus::joint_bus::{CanJointBus, JointBusConfig};
use tandem_hostio::bus::{BusChoice, BusPort};
use tandem_hostio::link::{HostLinkConfig, IoxHostLink, MonotonicClock};
use tandem_kernel::{Kernel, Kinematics, TICK_PERIOD_NS};

/// `tandem kernel` arguments.
#[derive(Debug, clap::Args)]
pub struct KernelArgs {
    /// Joint bus: `auto` (vcan0 if it exists, else shared memory), an
    /// interface name (`vcan0`, `can0`), or `shm:NAME`.
    #[arg(long, default_value = "auto")]
    pub bus: String,
    /// IPC options.
    #[command(flatten)]
    pub ipc: IpcArgs,
    /// The scenario whose kernel settings to use (default: the default scenario's).
    #[command(flatten)]
    pub session: SessionArgs,
    /// Write the record (JSON lines, see [`crate::session::record`]) here.
    #[arg(long)]
    pub record: Option<PathBuf>,
    /// Run this long, s (default: the scenario's duration).
    #[arg(long)]
    pub seconds: Option<f64>,
    /// SCHED_FIFO priority of the loop (0 = normal scheduling).
    #[arg(long, default_value_t = 60)]
    pub rt_priority: i32,
    /// Time allowed for heartbeats, NMT start and the enable sequence, s.
    #[arg(long, default_value_t = 20.0)]
    pub start_timeout: f64,
    /// K: consecutive missed feedback deadlines that fault a joint.
    #[arg(long, default_value_t = 3)]
    pub deadline_misses: u32,
    /// Tolerate stalls of the host of up to this many ms: K, the kernel's
    /// own feedback-miss limit and the F/T sensor's timeout become at least
    /// this many ticks. 0 keeps the
    /// real-time settings. A shared, non-real-time host stalls even
    /// SCHED_FIFO processes for milliseconds (see `tandem jitter`).
    #[arg(long, default_value_t = 0)]
    pub stall_tolerance_ms: u32,
}

/// The kernel's HAL in the session: monotonic clock, CAN joints and F/T
/// sensor, iceoryx2 host link.
pub type BusHal = Parts<
    MonotonicClock,
    CanForceTorque<Box<dyn BusPort>>,
    CanJointBus<Box<dyn BusPort>>,
    IoxHostLink,
>;

/// Run `tandem kernel`.
pub fn run(args: &KernelArgs) -> Result<()> {
    let scenario = match args.session.load()? {
        Some(s) => s,
        None => tandem_sim::scenario::Scenario::from_toml(
            tandem_sim::scenario::DEFAULT_SCENARIO,
            "default scenario",
        )?,
    };
    let seconds = args.seconds.unwrap_or(scenario.duration);
    anyhow::ensure!(
        seconds.is_finite() && seconds > 0.0,
        "--seconds must be positive"
    );
    let mut cfg = tandem_sim::scenario::run::kernel_config(&scenario)?;
    let stall = args.stall_tolerance_ms;
    cfg.force.timeout_ticks = cfg.force.timeout_ticks.max(stall);
    cfg.bus.feedback_misses = cfg.bus.feedback_misses.max(stall);
    let robot = scenario.robot()?;
    let mut kernel = robot
        .kernel(cfg)
        .map_err(|e| anyhow::anyhow!("kernel config: {e}"))?;
    if let Some(f) = tandem_sim::forest_model::follower(cfg.follower)
        .map_err(|e| anyhow::anyhow!("default forest: {e:?}"))?
    {
        kernel.set_forest_follower(Some(f));
    }
    // A [task] scenario: the intention network every candidate runs (the
    // working memory itself runs in `tandem planner --session`).
    if let Some(n) = scenario
        .task
        .as_ref()
        .map(|t| t.network())
        .transpose()?
        .flatten()
    {
        kernel.set_intention_network(n);
    }
    tandem_sim::with_kernel!(&mut kernel, k => serve(k, args, &scenario, &cfg, seconds))
}

/// The kernel's life on the bus, for whichever robot: start-up, the 1 kHz
/// loop, the end.
fn serve<K: Kinematics<J>, const J: usize>(
    kernel: &mut Kernel<K, J>,
    args: &KernelArgs,
    scenario: &tandem_sim::scenario::Scenario,
    cfg: &tandem_kernel::KernelConfig,
    seconds: f64,
) -> Result<()> {
    let stall = args.stall_tolerance_ms;
    let choice = BusChoice::resolve(&args.bus);
    println!(
        "tandem kernel: scenario {} ({}, {J} joints) on bus {choice}",
        scenario.name,
        scenario.robot.kind.name()
    );
    if stall > 0 {
        println!(
            "tandem kernel: tolerating host stalls up to {stall} ms (bus K = {}, kernel feedback misses {}, F/T timeout {} ticks); not the real-time settings",
            args.deadline_misses.max(stall),
            cfg.bus.feedback_misses,
            cfg.force.timeout_ticks
        );
    }
    let jcfg = JointBusConfig {
        joints: J,
        deadline_misses: args.deadline_misses.max(stall).max(1),
        start_timeout: Duration::from_secs_f64(args.start_timeout.max(0.1)),
        // The kernel reads the F/T node too: commission it with the drives.
        commission_ft: true,
        ..JointBusConfig::default()
    };
    let mut joints = CanJointBus::new(choice.open()?, jcfg)?;
    let sensor = CanForceTorque::new(choice.open()?, jcfg.heartbeat_timeout);
    let ipc = args.ipc.config()?;
    let host = IoxHostLink::open(&ipc, HostLinkConfig::default())
        .context("opening the host link (iceoryx2)")?;
    // After the iceoryx2 node (which installs its own handler): ours chains to it.
    let stop = crate::session::lifetime::stop_signal(crate::session::EXIT_GRACE)?;
    let rt = tandem_hostio::rt::set_fifo(args.rt_priority).applied;
    let _ = tandem_hostio::rt::set_timer_slack();
    println!(
        "tandem kernel: SCHED_FIFO {}",
        if rt {
            "on"
        } else {
            "not permitted, normal scheduling"
        }
    );
    joints
        .start()
        .map_err(|e| anyhow::anyhow!("joint bus start-up: {e}"))?;
    println!("tandem kernel: drives enabled, loop starts");
    let mut hal = BusHal {
        clock: MonotonicClock,
        sensor,
        joints,
        host,
    };
    let mut out = Output::spawn(args.record.as_deref())?;
    let locked = tandem_hostio::rt::lock_memory();
    let _ = tandem_hostio::rt::prefault_stack();
    println!("tandem kernel: {}: {}", locked.name, locked.detail);
    let every = scenario.record_every.max(1);
    let n = (seconds / tandem_kernel::TICK_PERIOD_S).round() as u64;
    let period = TICK_PERIOD_NS;
    let t0 = tandem_hostio::rt::now_ns();
    let mut slot = 0u64;
    let mut last_state = kernel.state();
    let mut tick = 0u64;
    let mut disable_left: Option<u32> = None;
    // Every tick's execution time, for the report's histogram (allocated
    // here; recording a value does not allocate).
    let mut exec_hist = hdrhistogram::Histogram::<u64>::new_with_bounds(1, 1_000_000_000, 3)
        .map_err(|e| anyhow::anyhow!("tick histogram: {e}"))?;
    let mut stopped_by: Option<i32> = None;
    loop {
        tandem_hostio::rt::sleep_until_ns(t0 + slot * period);
        let start = tandem_hostio::rt::now_ns();
        // SYNCs sent before this tick: the plant's state after the last of
        // them is what this tick reads (the record's pairing key).
        let sync = hal.joints.counters().cycles;
        if disable_left.is_none() {
            if let Some(sig) = stop.signal() {
                // Interrupted: a protective stop, and no real-time priority
                // for a process that is ending.
                kernel.protective_stop();
                if rt {
                    let _ = tandem_hostio::rt::set_normal();
                }
                stopped_by = Some(sig);
                disable_left = Some(20);
            } else if tick >= n {
                kernel.operator(OperatorCode::Disable, None);
                disable_left = Some(20);
            }
        }
        kernel.tick(&mut hal);
        exec_hist.saturating_record(u64::from(kernel.telemetry().exec_ns).max(1));
        let state = kernel.state();
        if state != last_state {
            let tr = kernel.last_transition();
            // Rare: formatting and the bus's fault text are fine here.
            let mut text = format!("{} -> {}  ({})", tr.from.name(), tr.to.name(), tr.reason);
            if state == KernelState::Fault {
                if let Some(f) = hal.joints.fault() {
                    text.push_str(&format!("; joint bus: {f}"));
                }
            }
            out.send(Out::Transition { tick, text });
            last_state = state;
        }
        if disable_left.is_none() {
            if tick.is_multiple_of(every) {
                // As published: with the host link's counters filled in.
                let mut telemetry = *kernel.telemetry();
                hal.host.fill_counters(&mut telemetry);
                out.send(Out::Tick {
                    mono_ns: start,
                    sync,
                    telemetry,
                });
            }
            if tick % 1000 == 999 {
                out.send(Out::Progress {
                    tick,
                    telemetry: *kernel.telemetry(),
                });
            }
        }
        match disable_left.as_mut() {
            Some(0) => break,
            Some(k) => *k -= 1,
            None => {}
        }
        tick += 1;
        // Never catch up: the next slot of the grid that leaves the drives
        // at least half a period to answer this tick's SYNC.
        let now = tandem_hostio::rt::now_ns();
        slot = (slot + 1).max((now.saturating_sub(t0) + period / 2) / period + 1);
    }
    let c = *kernel.counters();
    let t = kernel.telemetry();
    out.send(Out::End(
        KernelLine::End {
            ticks: tick,
            late_ticks: t.late_ticks,
            missed_ticks: t.missed_ticks,
            exec_max_ns: t.exec_max_ns,
            bus: format!(
                "{:?}; fault: {:?}",
                hal.joints.counters(),
                hal.joints.fault()
            ),
            ft: format!("{:?}", hal.sensor.counters()),
            link: format!("{:?}", hal.host.stats()),
            exec_histogram: exec_hist
                .iter_recorded()
                .map(|v| (v.value_iterated_to(), v.count_at_value()))
                .collect(),
            counters: {
                let mut bus = serde_json::json!(hal.joints.counters());
                bus["fault"] = hal
                    .joints
                    .fault()
                    .map_or("none".into(), |f| f.to_string())
                    .into();
                // The telemetry's counters as named counts (the link's
                // filled in, as in every published sample).
                let mut named = *t;
                hal.host.fill_counters(&mut named);
                serde_json::json!({
                    "kernel": c,
                    "joint bus": bus,
                    "F/T sensor": hal.sensor.counters(),
                    "host link": hal.host.stats(),
                    "telemetry": crate::counters::json(&named),
                })
            },
            stopped_by: stopped_by.map(crate::session::lifetime::signal_name),
        },
        format!(
            "tandem kernel: stopped{} after {tick} ticks in {}; late {} missed {}; {c:?}",
            stopped_by.map_or(String::new(), |s| format!(
                " by {} (protective stop)",
                crate::session::lifetime::signal_name(s)
            )),
            kernel.state().name(),
            t.late_ticks,
            t.missed_ticks
        ),
    ));
    let dropped = out.finish()?;
    if dropped > 0 {
        bail!("the record dropped {dropped} lines (its writer fell behind)");
    }
    Ok(())
}

/// What the loop hands to the output thread: plain values, no allocation
/// on the loop's side except on a state transition (rare).
enum Out {
    Tick {
        mono_ns: u64,
        sync: u64,
        telemetry: Telemetry,
    },
    Progress {
        tick: u64,
        telemetry: Telemetry,
    },
    Transition {
        tick: u64,
        text: String,
    },
    End(KernelLine, String),
}

/// The output thread: formats progress lines for stdout and writes the
/// record, so the 1 kHz loop never waits for a pipe or the file system.
struct Output {
    rec: Recorder<Out>,
}

impl Output {
    fn spawn(record: Option<&std::path::Path>) -> Result<Self> {
        let file = match record {
            Some(p) => Some(crate::session::record::LineWriter::create(p)?),
            None => None,
        };
        let rec = Recorder::spawn_with(
            1 << 16,
            file,
            |file, m: Out| -> Result<()> {
                let line = match m {
                    Out::Tick {
                        mono_ns,
                        sync,
                        telemetry,
                    } => Some(KernelLine::Tick {
                        mono_ns,
                        sync,
                        telemetry: Box::new(telemetry),
                    }),
                    Out::Progress { tick, telemetry: t } => {
                        println!(
                            "progress t={:.1} state={} trust={:.2} x={:.3} y={:.3} late={} missed={}",
                            (tick + 1) as f64 * tandem_kernel::TICK_PERIOD_S,
                            KernelState::from_code(t.state).map_or("?", |s| s.name()),
                            t.trust,
                            t.x_meas[0],
                            t.x_meas[1],
                            t.late_ticks,
                            t.missed_ticks
                        );
                        if let Some(f) = file.as_mut() {
                            f.flush()?;
                        }
                        None
                    }
                    Out::Transition { tick, text } => {
                        let t = tick as f64 * tandem_kernel::TICK_PERIOD_S;
                        println!("transition t={t:.3} {text}");
                        Some(KernelLine::Transition { t, text })
                    }
                    Out::End(line, summary) => {
                        println!("{summary}");
                        Some(line)
                    }
                };
                match (line, file.as_mut()) {
                    (Some(l), Some(f)) => f.write(&l),
                    _ => Ok(()),
                }
            },
            |file| file.as_mut().map_or(Ok(()), |f| f.flush()),
        )?;
        Ok(Output { rec })
    }

    fn send(&mut self, m: Out) {
        self.rec.send(m);
    }

    fn finish(self) -> Result<u64> {
        self.rec.finish()
    }
}
