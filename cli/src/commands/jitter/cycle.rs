//! The measured loop: a real [`tandem_kernel::Kernel`] tick on the bench HAL
//! every period, on a dedicated thread with the real-time settings of
//! [`tandem_hostio::rt`], woken by absolute-time `clock_nanosleep`.
//!
//! The thread is set up once ([`Loop::start`]) and then runs one *block* of
//! `P` periods each time it is asked ([`Loop::block`]); between blocks it
//! waits on a channel (blocked, not spinning), so cyclictest can run on the
//! same CPU at the same priority without the two disturbing each other.
//!
//! Within a block, deadlines are `t₀ + k·T` for `k = 1..=P` (`T` the
//! period, `t₀` the block's start). They never drift (each is computed
//! from `t₀`, not from the previous wake-up), and a cycle that ends after
//! the next deadline is counted as *late*: the loop then skips to the first
//! deadline still in the future (the skipped ones are counted) rather than
//! catching up with a burst. So `cycles + skipped_periods = P` exactly, per
//! block and in total.
//!
//! Per cycle: wake-up latency `L = t_wake − deadline` and execution time
//! `E = t_end − t_wake` (one `Kernel::tick`), both `CLOCK_MONOTONIC`, ns,
//! recorded into preallocated HDR histograms (3 significant digits; no
//! allocation in the loop): one pair for the block, added into the pooled
//! pair when the block ends.

use super::Percentiles;
use crate::benchhal::{bench_kernel, warm_up, BenchHal};
use hdrhistogram::Histogram;
use std::sync::mpsc::{channel, Receiver, Sender};
use std::thread::JoinHandle;
use tandem_hal::msg::KernelState;
use tandem_hostio::rt::{self, Setting};

/// Highest value the histograms track, ns (10 s); larger values saturate.
pub const HIST_MAX_NS: u64 = 10_000_000_000;

/// What the loop is asked to do.
#[derive(Debug, Clone, Copy)]
pub struct LoopConfig {
    /// Number of periods `P` of one block.
    pub periods: u64,
    /// Period `T`, ns.
    pub period_ns: u64,
    /// `SCHED_FIFO` priority.
    pub priority: i32,
    /// CPU to pin the thread to.
    pub cpu: Option<usize>,
}

/// What one block of the loop measured.
#[derive(Debug, Clone)]
pub struct BlockResult {
    /// Wake-up latency `L` of this block.
    pub wakeup: Percentiles,
    /// Tick execution time `E` of this block.
    pub exec: Percentiles,
    /// Cycles run.
    pub cycles: u64,
    /// Cycles that ended after the next deadline.
    pub late_cycles: u64,
    /// Deadlines skipped after late cycles.
    pub skipped_periods: u64,
    /// Measured ticks after which the kernel was not `Active`.
    pub ticks_not_active: u64,
    /// `CLOCK_MONOTONIC` at the block's start `t₀` and after its last tick, ns.
    pub start_ns: u64,
    /// See `start_ns`.
    pub end_ns: u64,
}

/// What the loop measured over all its blocks.
#[derive(Debug)]
pub struct LoopResult {
    /// Outcome of each real-time setting, in the order applied.
    pub settings: Vec<Setting>,
    /// Scheduling policy the thread actually ran with.
    pub policy: &'static str,
    /// Wake-up latency `L` of every block, ns.
    pub wakeup: Histogram<u64>,
    /// Tick execution time `E` of every block, ns.
    pub exec: Histogram<u64>,
    /// Kernel state after the last tick.
    pub final_state: KernelState,
}

fn new_histogram() -> anyhow::Result<Histogram<u64>> {
    Histogram::new_with_bounds(1, HIST_MAX_NS, 3).map_err(|e| anyhow::anyhow!("histogram: {e}"))
}

/// The measuring thread, between blocks.
pub struct Loop {
    run: Sender<()>,
    done: Receiver<BlockResult>,
    handle: JoinHandle<anyhow::Result<LoopResult>>,
}

impl Loop {
    /// Start the thread (real-time settings, kernel warm-up, memory locked);
    /// it then waits for [`Loop::block`].
    pub fn start(cfg: LoopConfig) -> anyhow::Result<Self> {
        let (run, runs) = channel();
        let (dones, done) = channel();
        let handle = std::thread::Builder::new()
            .name("tandem-rt".into())
            .stack_size(4 * rt::PREFAULT_BYTES)
            .spawn(move || run_on_this_thread(cfg, runs, dones))?;
        Ok(Self { run, done, handle })
    }

    /// Run one block of `P` periods and wait for its figures. `None`: the
    /// thread has stopped, [`Loop::finish`] says why.
    pub fn block(&self) -> Option<BlockResult> {
        self.run.send(()).ok()?;
        self.done.recv().ok()
    }

    /// Stop the thread and return the pooled figures.
    pub fn finish(self) -> anyhow::Result<LoopResult> {
        drop(self.run);
        self.handle
            .join()
            .map_err(|_| anyhow::anyhow!("the measuring thread panicked"))?
    }
}

fn run_on_this_thread(
    cfg: LoopConfig,
    runs: Receiver<()>,
    dones: Sender<BlockResult>,
) -> anyhow::Result<LoopResult> {
    let mut settings = vec![
        rt::set_affinity(cfg.cpu),
        rt::set_fifo(cfg.priority),
        rt::set_timer_slack(),
    ];

    // Everything the loop touches is allocated before memory is locked.
    let mut wakeup = new_histogram()?;
    let mut exec = new_histogram()?;
    let mut block_wakeup = new_histogram()?;
    let mut block_exec = new_histogram()?;
    let mut kernel = bench_kernel();
    let mut hal = BenchHal::default();
    warm_up(&mut kernel, &mut hal);

    let (dma, dma_file) = rt::hold_cpu_dma_latency();
    settings.push(dma);
    settings.push(rt::lock_memory());
    settings.push(rt::prefault_stack());
    let policy = rt::current_policy();

    let period = cfg.period_ns.max(1);
    let mut final_state = kernel.state();

    while runs.recv().is_ok() {
        let mut cycles = 0u64;
        let mut late_cycles = 0u64;
        let mut skipped_periods = 0u64;
        let mut ticks_not_active = 0u64;
        let t0 = rt::now_ns();
        let mut k = 1u64;
        let mut done = t0;
        while k <= cfg.periods {
            let deadline = t0 + k * period;
            rt::sleep_until_ns(deadline);
            let woke = rt::now_ns();
            let report = kernel.tick(&mut hal);
            done = rt::now_ns();
            cycles += 1;
            block_wakeup.saturating_record(woke.saturating_sub(deadline));
            block_exec.saturating_record(done.saturating_sub(woke));
            final_state = report.state;
            if report.state != KernelState::Active {
                ticks_not_active += 1;
            }
            // Next deadline: the first boundary after `done`, never a burst.
            let next = k + 1;
            let first_future = (done.saturating_sub(t0) / period) + 1;
            if first_future > next {
                late_cycles += 1;
                let resume = first_future.min(cfg.periods + 1);
                skipped_periods += resume - next;
                k = resume;
            } else {
                k = next;
            }
        }
        let block = BlockResult {
            wakeup: Percentiles::of(&block_wakeup, None),
            exec: Percentiles::of(&block_exec, None),
            cycles,
            late_cycles,
            skipped_periods,
            ticks_not_active,
            start_ns: t0,
            end_ns: done,
        };
        // Same bounds: adding never resizes.
        wakeup
            .add(&block_wakeup)
            .map_err(|e| anyhow::anyhow!("histogram: {e:?}"))?;
        exec.add(&block_exec)
            .map_err(|e| anyhow::anyhow!("histogram: {e:?}"))?;
        block_wakeup.reset();
        block_exec.reset();
        if dones.send(block).is_err() {
            break;
        }
    }

    rt::unlock_memory();
    drop(dma_file);
    Ok(LoopResult {
        settings,
        policy,
        wakeup,
        exec,
        final_state,
    })
}
