//! `tandem jitter`: the timing jitter of the kernel loop on Linux, against
//! the machine's own floor measured by `cyclictest`.
//!
//! The loop ([`cycle`]) runs a real [`tandem_kernel::Kernel`] tick on the
//! deterministic bench HAL ([`crate::benchhal`]) every period `T`, on a
//! dedicated thread set up the way a deployment does it ([`tandem_hostio::rt`]):
//! `SCHED_FIFO`, `mlockall`, prefaulted stack, optional CPU affinity,
//! `/dev/cpu_dma_latency` = 0, absolute-time `clock_nanosleep`. Each cycle
//! records
//!
//! - the **wake-up latency** `L = t_wake − deadline`: what the OS adds
//!   before the kernel can start (the jitter of the loop's start time);
//! - the **execution time** `E = t_end − t_wake` of one `Kernel::tick`.
//!
//! Unless `--no-cyclictest`, [`cyclictest`] measures the same `L` for an
//! empty loop with the same priority, period and affinity: the machine's
//! floor. The ratio `L_tandem / L_cyclictest` at each percentile is
//! therefore tandem's own overhead on wake-up (≈ 1 means the loop wakes as
//! well as the machine allows). The two cannot run at the same time (the
//! same CPU at the same priority would disturb each other), and on a shared
//! machine two windows of the same loop differ by more than the loop does,
//! so the run is cut into `--blocks` blocks of `--block-seconds`: in each
//! block the loop runs its share and cyclictest its own, one right after
//! the other, the loop first in odd-numbered blocks (1, 3, …) and
//! cyclictest first in even-numbered ones, so a steady drift in the
//! machine's load falls on both alike. The report gives the percentiles
//! and ratio pooled over all blocks, and the ratio of every block with its
//! median and min–max across blocks: the spread says how much of a ratio
//! is the window rather than the loop.
//!
//! Without real-time privileges every refused setting is printed with its
//! reason, the run goes on, and the report says the figures are not
//! real-time figures.

pub mod cycle;
pub mod cyclictest;

use clap::Args;
use hdrhistogram::Histogram;
use serde::Serialize;
use std::fmt::Write as _;
use std::path::PathBuf;

/// Options of `tandem jitter`.
#[derive(Debug, Clone, Args)]
pub struct JitterArgs {
    /// Number of blocks. Each block runs the kernel loop for --block-seconds
    /// and cyclictest for as many periods, one after the other: the loop
    /// first in odd blocks (1, 3, …), cyclictest first in even ones.
    #[arg(long, default_value_t = 10, value_parser = clap::value_parser!(u32).range(1..=100_000))]
    pub blocks: u32,
    /// Duration of each of the two measurements in a block, s (rounded to
    /// whole periods). The loop and cyclictest each run
    /// --blocks × --block-seconds in total.
    #[arg(long, default_value_t = 1.0)]
    pub block_seconds: f64,
    /// Loop period, µs.
    #[arg(long, default_value_t = 1000, value_parser = clap::value_parser!(u64).range(20..=1_000_000))]
    pub period_us: u64,
    /// SCHED_FIFO priority of the measuring thread (and of cyclictest).
    #[arg(long, default_value_t = 80, value_parser = clap::value_parser!(i32).range(1..=99))]
    pub priority: i32,
    /// Pin the measuring thread (and cyclictest) to this CPU.
    #[arg(long)]
    pub cpu: Option<usize>,
    /// Do not run cyclictest (the loop still runs in blocks).
    #[arg(long)]
    pub no_cyclictest: bool,
    /// Write the figures as JSON to this file (pooled and per block).
    #[arg(long)]
    pub json: Option<PathBuf>,
}

/// Percentiles of one histogram, ns.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Percentiles {
    /// Number of samples.
    pub samples: u64,
    /// Smallest sample.
    pub min_ns: u64,
    /// Mean.
    pub mean_ns: f64,
    /// Median.
    pub p50_ns: u64,
    /// 99th percentile.
    pub p99_ns: u64,
    /// 99.9th percentile.
    pub p99_9_ns: u64,
    /// Largest sample.
    pub max_ns: u64,
}

impl Percentiles {
    /// From a histogram; `exact_max` (when known) replaces its max if larger.
    pub fn of(h: &Histogram<u64>, exact_max: Option<u64>) -> Self {
        let max = h.max().max(exact_max.unwrap_or(0));
        Self {
            samples: h.len(),
            min_ns: h.min(),
            mean_ns: h.mean(),
            p50_ns: h.value_at_quantile(0.5).min(max),
            p99_ns: h.value_at_quantile(0.99).min(max),
            p99_9_ns: h.value_at_quantile(0.999).min(max),
            max_ns: max,
        }
    }
}

/// Ratio tandem / cyclictest at each percentile.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Ratio {
    /// At p50.
    pub p50: f64,
    /// At p99.
    pub p99: f64,
    /// At p99.9.
    pub p99_9: f64,
    /// At the maximum.
    pub max: f64,
}

fn ratio(a: u64, b: u64) -> f64 {
    if b == 0 {
        f64::INFINITY
    } else {
        a as f64 / b as f64
    }
}

impl Ratio {
    fn of(t: &Percentiles, c: &Percentiles) -> Self {
        Self {
            p50: ratio(t.p50_ns, c.p50_ns),
            p99: ratio(t.p99_ns, c.p99_ns),
            p99_9: ratio(t.p99_9_ns, c.p99_9_ns),
            max: ratio(t.max_ns, c.max_ns),
        }
    }
}

/// Median and range of one percentile's ratio across blocks.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Spread {
    /// Median of the per-block ratios (mean of the middle two for an even count).
    pub median: f64,
    /// Smallest per-block ratio.
    pub min: f64,
    /// Largest per-block ratio.
    pub max: f64,
}

impl Spread {
    /// Of a non-empty list; `None` when empty.
    pub fn of(values: &[f64]) -> Option<Self> {
        let mut v = values.to_vec();
        v.sort_by(f64::total_cmp);
        let n = v.len();
        let median = match n {
            0 => return None,
            _ if n % 2 == 1 => v[n / 2],
            _ => 0.5 * (v[n / 2 - 1] + v[n / 2]),
        };
        Some(Self {
            median,
            min: v[0],
            max: v[n - 1],
        })
    }
}

/// Spread of the per-block ratios at each percentile.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct RatioSpread {
    /// Number of blocks with both measurements.
    pub blocks: usize,
    /// At p50.
    pub p50: Spread,
    /// At p99.
    pub p99: Spread,
    /// At p99.9.
    pub p99_9: Spread,
    /// At the maximum.
    pub max: Spread,
}

impl RatioSpread {
    fn of(ratios: &[Ratio]) -> Option<Self> {
        let col = |f: fn(&Ratio) -> f64| Spread::of(&ratios.iter().map(f).collect::<Vec<_>>());
        Some(Self {
            blocks: ratios.len(),
            p50: col(|r| r.p50)?,
            p99: col(|r| r.p99)?,
            p99_9: col(|r| r.p99_9)?,
            max: col(|r| r.max)?,
        })
    }
}

/// The tandem loop's figures, pooled over all blocks.
#[derive(Debug, Clone, Serialize)]
pub struct TandemFigures {
    /// Scheduling policy the thread ran with.
    pub policy: String,
    /// Wake-up latency.
    pub wakeup_latency: Percentiles,
    /// Tick execution time.
    pub tick_execution: Percentiles,
    /// Cycles run.
    pub cycles: u64,
    /// Periods in the run (all blocks).
    pub periods: u64,
    /// Cycles that ended after the next deadline.
    pub late_cycles: u64,
    /// Deadlines skipped after late cycles.
    pub skipped_periods: u64,
    /// Measured ticks after which the kernel was not Active.
    pub ticks_not_active: u64,
    /// Kernel state after the last tick.
    pub final_state: String,
}

/// cyclictest's figures, pooled over all blocks.
#[derive(Debug, Clone, Serialize)]
pub struct CyclictestFigures {
    /// The command line of one block.
    pub command: String,
    /// Wake-up latency (max from the summary lines when larger).
    pub wakeup_latency: Percentiles,
    /// Sum of the cycles in cyclictest's summary lines (None if one was missing).
    pub cycles_reported: Option<u64>,
}

/// The loop's share of one block.
#[derive(Debug, Clone, Serialize)]
pub struct BlockTandem {
    /// Start and end, s after the run's start (`CLOCK_MONOTONIC`).
    pub start_s: f64,
    /// See `start_s`.
    pub end_s: f64,
    /// Wake-up latency.
    pub wakeup_latency: Percentiles,
    /// Tick execution time.
    pub tick_execution: Percentiles,
    /// Cycles run.
    pub cycles: u64,
    /// Cycles that ended after the next deadline.
    pub late_cycles: u64,
    /// Deadlines skipped after late cycles.
    pub skipped_periods: u64,
    /// Measured ticks after which the kernel was not Active.
    pub ticks_not_active: u64,
}

/// cyclictest's share of one block.
#[derive(Debug, Clone, Serialize)]
pub struct BlockCyclictest {
    /// Start and end of the cyclictest process, s after the run's start.
    pub start_s: f64,
    /// See `start_s`.
    pub end_s: f64,
    /// Wake-up latency (max from its summary line when larger).
    pub wakeup_latency: Percentiles,
    /// Cycles in its summary line.
    pub cycles_reported: Option<u64>,
}

/// One block: the loop and cyclictest, one right after the other.
#[derive(Debug, Clone, Serialize)]
pub struct Block {
    /// 1-based block number.
    pub block: u32,
    /// Which ran first: `"tandem"` (odd blocks) or `"cyclictest"` (even blocks).
    pub first: &'static str,
    /// The loop.
    pub tandem: BlockTandem,
    /// cyclictest, when it ran in this block.
    pub cyclictest: Option<BlockCyclictest>,
    /// Wake-up latency ratio tandem / cyclictest in this block.
    pub ratio: Option<Ratio>,
}

/// Everything `tandem jitter` measured (the `--json` document).
#[derive(Debug, Clone, Serialize)]
pub struct JitterReport {
    /// Number of blocks.
    pub blocks: u32,
    /// Seconds of each measurement in a block.
    pub block_seconds: f64,
    /// Seconds per measurement in total (blocks × block seconds).
    pub seconds: f64,
    /// Periods per block.
    pub periods_per_block: u64,
    /// Period, µs.
    pub period_us: u64,
    /// Requested priority.
    pub priority: i32,
    /// Requested CPU.
    pub cpu: Option<usize>,
    /// Online CPUs.
    pub cpus: usize,
    /// Linux release and version string (`/proc/sys/kernel/{osrelease,version}`).
    pub linux: String,
    /// True when every essential real-time setting was applied.
    pub realtime: bool,
    /// Outcome of each real-time setting.
    pub settings: Vec<tandem_hostio::rt::Setting>,
    /// 1-, 5-, 15-minute load averages before the run.
    pub load_before: Option<[f64; 3]>,
    /// Load averages after the run.
    pub load_after: Option<[f64; 3]>,
    /// Machine busy/steal share during the tandem loop's blocks.
    pub cpu_during_tandem: Option<CpuShare>,
    /// Machine busy/steal share during cyclictest's blocks.
    pub cpu_during_cyclictest: Option<CpuShare>,
    /// The tandem loop, all blocks.
    pub tandem: TandemFigures,
    /// cyclictest, all blocks, when it ran in every block.
    pub cyclictest: Option<CyclictestFigures>,
    /// Why cyclictest did not run or failed.
    pub cyclictest_error: Option<String>,
    /// Wake-up latency ratio tandem / cyclictest, pooled over all blocks.
    pub ratio: Option<Ratio>,
    /// Median and min–max of the per-block ratios.
    pub ratio_spread: Option<RatioSpread>,
    /// Every block, in the order run.
    pub block_figures: Vec<Block>,
}

/// How busy the machine was during some measurements, from the aggregate
/// `cpu` line of `/proc/stat` (all CPUs, all processes).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct CpuShare {
    /// Fraction of CPU time not idle (user, system, irq, steal, …), 0..=1.
    pub busy: f64,
    /// Fraction of CPU time stolen by the hypervisor, 0..=1.
    pub steal: f64,
}

/// `/proc/stat` jiffies: (total, idle + iowait, steal).
fn cpu_times() -> Option<(u64, u64, u64)> {
    let s = std::fs::read_to_string("/proc/stat").ok()?;
    let line = s.lines().next()?.strip_prefix("cpu ")?;
    let v: Vec<u64> = line
        .split_whitespace()
        .filter_map(|x| x.parse().ok())
        .collect();
    // user nice system idle iowait irq softirq steal (guest is inside user)
    let total: u64 = v.iter().take(8).sum();
    Some((total, v.get(3)? + v.get(4)?, *v.get(7)?))
}

/// `/proc/stat` jiffies summed over the intervals of one kind of measurement.
#[derive(Debug, Default, Clone, Copy)]
struct CpuAcc {
    total: u64,
    idle: u64,
    steal: u64,
    /// False once an interval could not be read.
    ok: bool,
    any: bool,
}

impl CpuAcc {
    fn add(&mut self, before: Option<(u64, u64, u64)>) {
        let first = !self.any;
        self.any = true;
        match (before, cpu_times()) {
            (Some((t0, i0, s0)), Some((t1, i1, s1))) => {
                self.ok = self.ok || first;
                self.total += t1.saturating_sub(t0);
                self.idle += i1.saturating_sub(i0);
                self.steal += s1.saturating_sub(s0);
            }
            _ => self.ok = false,
        }
    }

    fn share(&self) -> Option<CpuShare> {
        if !(self.any && self.ok) || self.total == 0 {
            return None;
        }
        let dt = self.total as f64;
        Some(CpuShare {
            busy: 1.0 - self.idle as f64 / dt,
            steal: self.steal as f64 / dt,
        })
    }
}

fn load_average() -> Option<[f64; 3]> {
    let s = std::fs::read_to_string("/proc/loadavg").ok()?;
    let mut it = s.split_whitespace().map(|v| v.parse::<f64>().ok());
    Some([it.next()??, it.next()??, it.next()??])
}

fn linux() -> String {
    let read = |p: &str| {
        std::fs::read_to_string(p)
            .map(|s| s.trim().to_string())
            .unwrap_or_default()
    };
    format!(
        "{} {}",
        read("/proc/sys/kernel/osrelease"),
        read("/proc/sys/kernel/version")
    )
}

/// Number of periods in `seconds` at `period_us` (at least 1).
pub fn periods(seconds: f64, period_us: u64) -> u64 {
    ((seconds * 1e6 / period_us as f64).round() as u64).max(1)
}

/// Which measurement runs first in 1-based block `b`.
pub fn tandem_first(b: u32) -> bool {
    b % 2 == 1
}

/// cyclictest's runs, pooled.
struct CyclictestPool {
    wakeup: Histogram<u64>,
    max: u64,
    cycles: Option<u64>,
    command: String,
}

/// Run the measurement; the report is also returned for the caller.
pub fn measure(args: &JitterArgs) -> anyhow::Result<JitterReport> {
    let total = args.block_seconds * f64::from(args.blocks);
    if !(args.block_seconds.is_finite() && args.block_seconds > 0.0 && total <= 86_400.0) {
        anyhow::bail!(
            "--block-seconds: must be a finite number > 0 with --blocks × --block-seconds ≤ 86400, got {} × {}",
            args.blocks,
            args.block_seconds
        );
    }
    let cfg = cycle::LoopConfig {
        periods: periods(args.block_seconds, args.period_us),
        period_ns: args.period_us * 1000,
        priority: args.priority,
        cpu: args.cpu,
    };
    let load_before = load_average();
    eprintln!(
        "tandem jitter: {} blocks of {} periods of {} µs, the kernel loop{} …",
        args.blocks,
        cfg.periods,
        args.period_us,
        if args.no_cyclictest {
            ""
        } else {
            " and cyclictest alternating"
        }
    );
    let epoch = tandem_hostio::rt::now_ns();
    let since = |ns: u64| ns.saturating_sub(epoch) as f64 * 1e-9;
    let mut cpu_t = CpuAcc::default();
    let mut cpu_c = CpuAcc::default();
    let mut cyclictest_error = args
        .no_cyclictest
        .then(|| "not run (--no-cyclictest)".to_string());
    let mut pool: Option<CyclictestPool> = None;
    let mut blocks = Vec::with_capacity(args.blocks as usize);
    let lp = cycle::Loop::start(cfg)?;

    let mut run_cyclictest = |b: u32| -> Option<BlockCyclictest> {
        if cyclictest_error.is_some() {
            return None;
        }
        let t = cpu_times();
        let start = tandem_hostio::rt::now_ns();
        let result = cyclictest::run(&cfg);
        let end = tandem_hostio::rt::now_ns();
        cpu_c.add(t);
        let c = match result {
            Ok(c) => c,
            Err(e) => {
                cyclictest_error = Some(format!("block {b}: {e}"));
                pool = None;
                return None;
            }
        };
        let p = pool.get_or_insert_with(|| CyclictestPool {
            wakeup: Histogram::new_from(&c.wakeup),
            max: 0,
            cycles: Some(0),
            command: c.command.clone(),
        });
        if p.wakeup.add(&c.wakeup).is_err() {
            cyclictest_error = Some(format!(
                "block {b}: cyclictest histogram could not be pooled"
            ));
            pool = None;
            return None;
        }
        p.max = p.max.max(c.max_reported_ns.unwrap_or(0));
        p.cycles = p.cycles.zip(c.cycles_reported).map(|(a, b)| a + b);
        Some(BlockCyclictest {
            start_s: since(start),
            end_s: since(end),
            wakeup_latency: Percentiles::of(&c.wakeup, c.max_reported_ns),
            cycles_reported: c.cycles_reported,
        })
    };

    let mut failed = false;
    for b in 1..=args.blocks {
        let first = tandem_first(b);
        let mut ct = None;
        if !first {
            ct = run_cyclictest(b);
        }
        let t = cpu_times();
        let Some(lb) = lp.block() else {
            failed = true;
            break;
        };
        cpu_t.add(t);
        if first {
            ct = run_cyclictest(b);
        }
        let ratio = ct
            .as_ref()
            .map(|c| Ratio::of(&lb.wakeup, &c.wakeup_latency));
        blocks.push(Block {
            block: b,
            first: if first { "tandem" } else { "cyclictest" },
            tandem: BlockTandem {
                start_s: since(lb.start_ns),
                end_s: since(lb.end_ns),
                wakeup_latency: lb.wakeup,
                tick_execution: lb.exec,
                cycles: lb.cycles,
                late_cycles: lb.late_cycles,
                skipped_periods: lb.skipped_periods,
                ticks_not_active: lb.ticks_not_active,
            },
            cyclictest: ct,
            ratio,
        });
    }
    let lr = lp.finish()?;
    if failed {
        anyhow::bail!("the measuring thread stopped before the last block");
    }
    let realtime = lr
        .settings
        .iter()
        .filter(|s| s.essential)
        .all(|s| s.applied);
    let sum = |f: fn(&Block) -> u64| blocks.iter().map(f).sum::<u64>();
    let tandem = TandemFigures {
        policy: lr.policy.to_string(),
        wakeup_latency: Percentiles::of(&lr.wakeup, None),
        tick_execution: Percentiles::of(&lr.exec, None),
        cycles: sum(|b| b.tandem.cycles),
        periods: cfg.periods * u64::from(args.blocks),
        late_cycles: sum(|b| b.tandem.late_cycles),
        skipped_periods: sum(|b| b.tandem.skipped_periods),
        ticks_not_active: sum(|b| b.tandem.ticks_not_active),
        final_state: format!("{:?}", lr.final_state),
    };
    let cyclictest = pool.map(|p| CyclictestFigures {
        wakeup_latency: Percentiles::of(&p.wakeup, Some(p.max)),
        command: p.command,
        cycles_reported: p.cycles,
    });
    let ratio = cyclictest
        .as_ref()
        .map(|c| Ratio::of(&tandem.wakeup_latency, &c.wakeup_latency));
    let ratio_spread = if cyclictest.is_some() {
        RatioSpread::of(&blocks.iter().filter_map(|b| b.ratio).collect::<Vec<_>>())
    } else {
        None
    };
    Ok(JitterReport {
        blocks: args.blocks,
        block_seconds: args.block_seconds,
        seconds: total,
        periods_per_block: cfg.periods,
        period_us: args.period_us,
        priority: args.priority,
        cpu: args.cpu,
        cpus: std::thread::available_parallelism()
            .map(|n| n.get())
            .unwrap_or(1),
        linux: linux(),
        realtime,
        settings: lr.settings,
        load_before,
        load_after: load_average(),
        cpu_during_tandem: cpu_t.share(),
        cpu_during_cyclictest: cpu_c.share(),
        tandem,
        cyclictest,
        cyclictest_error,
        ratio,
        ratio_spread,
        block_figures: blocks,
    })
}

fn us(ns: u64) -> String {
    format!("{:.1}", ns as f64 / 1000.0)
}

fn load(l: Option<[f64; 3]>) -> String {
    l.map(|[a, b, c]| format!("{a:.2} {b:.2} {c:.2}"))
        .unwrap_or_else(|| "unknown".into())
}

/// The printed report.
pub fn render(r: &JitterReport) -> String {
    let mut s = String::new();
    let cpu = r.cpu.map(|c| c.to_string()).unwrap_or_else(|| "any".into());
    let what = if r.cyclictest_error.as_deref() == Some("not run (--no-cyclictest)") {
        "the kernel loop only"
    } else {
        "the kernel loop and cyclictest alternating"
    };
    let _ = writeln!(
        s,
        "tandem jitter: {} blocks × {} s ({} s per measurement), {what}; period {} µs ({} periods per block), priority {}, CPU {}",
        r.blocks, r.block_seconds, r.seconds, r.period_us, r.periods_per_block, r.priority, cpu
    );
    let _ = writeln!(s, "machine: {} CPUs, Linux {}", r.cpus, r.linux);
    let _ = writeln!(
        s,
        "load average (1, 5, 15 min): before {}, after {}",
        load(r.load_before),
        load(r.load_after)
    );
    let share = |c: Option<CpuShare>| {
        c.map(|c| {
            format!(
                "{:.0} % busy, {:.1} % steal",
                100.0 * c.busy,
                100.0 * c.steal
            )
        })
        .unwrap_or_else(|| "not measured".into())
    };
    let _ = writeln!(
        s,
        "all CPUs during the tandem loop: {}; during cyclictest: {}",
        share(r.cpu_during_tandem),
        share(r.cpu_during_cyclictest)
    );
    let _ = writeln!(s);
    let _ = writeln!(s, "real-time settings of the measuring thread:");
    for st in &r.settings {
        let tag = if st.applied {
            "applied"
        } else if st.detail == "not requested" {
            "-"
        } else {
            "REFUSED"
        };
        let _ = writeln!(s, "  {tag:<8} {}: {}", st.name, st.detail);
    }
    let _ = writeln!(s, "  policy in the loop: {}", r.tandem.policy);
    if r.realtime {
        let _ = writeln!(s, "real-time: yes (SCHED_FIFO and locked memory applied)");
    } else {
        let refused: Vec<&str> = r
            .settings
            .iter()
            .filter(|x| x.essential && !x.applied)
            .map(|x| x.name.as_str())
            .collect();
        let _ = writeln!(
            s,
            "real-time: NO — {} could not be applied; these are NOT real-time figures (an ordinary time-shared thread)",
            refused.join(", ")
        );
    }
    let _ = writeln!(s);
    let _ = writeln!(
        s,
        "{:<28}{:>10}{:>10}{:>10}{:>10}{:>10}",
        "wake-up latency, µs", "p50", "p99", "p99.9", "max", "samples"
    );
    let row = |s: &mut String, name: &str, p: &Percentiles| {
        let _ = writeln!(
            s,
            "{:<28}{:>10}{:>10}{:>10}{:>10}{:>10}",
            name,
            us(p.p50_ns),
            us(p.p99_ns),
            us(p.p99_9_ns),
            us(p.max_ns),
            p.samples
        );
    };
    let f2 = |x: f64| format!("{x:.2}");
    // Pooled rows in the 10-wide columns of the table above them; the
    // per-block table is 13 wide for its `min–max` ranges.
    let ratio_row = |s: &mut String, name: &str, q: &Ratio, w: usize| {
        let _ = writeln!(
            s,
            "{:<28}{:>w$}{:>w$}{:>w$}{:>w$}",
            name,
            f2(q.p50),
            f2(q.p99),
            f2(q.p99_9),
            f2(q.max)
        );
    };
    row(&mut s, "  tandem, all blocks", &r.tandem.wakeup_latency);
    match (&r.cyclictest, &r.ratio) {
        (Some(c), Some(q)) => {
            row(&mut s, "  cyclictest, all blocks", &c.wakeup_latency);
            ratio_row(&mut s, "  ratio tandem/cyclictest", q, 10);
        }
        _ => {
            let _ = writeln!(
                s,
                "  cyclictest: {}",
                r.cyclictest_error.as_deref().unwrap_or("not run")
            );
        }
    }
    if let Some(sp) = &r.ratio_spread {
        let _ = writeln!(s);
        let _ = writeln!(
            s,
            "{:<28}{:>13}{:>13}{:>13}{:>13}",
            "ratio per block", "p50", "p99", "p99.9", "max"
        );
        for b in &r.block_figures {
            if let Some(q) = &b.ratio {
                let name = format!("  block {} ({} first)", b.block, b.first);
                ratio_row(&mut s, &name, q, 13);
            }
        }
        let _ = writeln!(
            s,
            "{:<28}{:>13}{:>13}{:>13}{:>13}",
            format!("  median of {} blocks", sp.blocks),
            f2(sp.p50.median),
            f2(sp.p99.median),
            f2(sp.p99_9.median),
            f2(sp.max.median)
        );
        let range = |x: &Spread| format!("{:.2}–{:.2}", x.min, x.max);
        let _ = writeln!(
            s,
            "{:<28}{:>13}{:>13}{:>13}{:>13}",
            "  min–max",
            range(&sp.p50),
            range(&sp.p99),
            range(&sp.p99_9),
            range(&sp.max)
        );
    }
    let _ = writeln!(s);
    let _ = writeln!(
        s,
        "{:<28}{:>10}{:>10}{:>10}{:>10}{:>10}",
        "tick execution time, µs", "p50", "p99", "p99.9", "max", "samples"
    );
    row(&mut s, "  tandem, all blocks", &r.tandem.tick_execution);
    let _ = writeln!(s);
    let _ = writeln!(
        s,
        "cycles: {} of {} periods; late cycles (ended after the next deadline): {}; skipped periods: {}",
        r.tandem.cycles, r.tandem.periods, r.tandem.late_cycles, r.tandem.skipped_periods
    );
    if let Some(c) = &r.cyclictest {
        let _ = writeln!(s, "cyclictest (each block): {}", c.command);
    }
    let _ = writeln!(
        s,
        "kernel: final state {}, {} measured ticks not Active",
        r.tandem.final_state, r.tandem.ticks_not_active
    );
    if !r.realtime {
        let _ = writeln!(s, "(NOT real-time figures: see the refused settings above)");
    }
    s
}

/// `tandem jitter`: measure, print, and write `--json`.
pub fn run(args: &JitterArgs) -> anyhow::Result<()> {
    let report = measure(args)?;
    print!("{}", render(&report));
    if let Some(path) = &args.json {
        let text = serde_json::to_string_pretty(&report)?;
        crate::io::write_atomic(path, format!("{text}\n").as_bytes())?;
        println!("figures written to {}", path.display());
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn periods_round() {
        assert_eq!(periods(1.0, 1000), 1000);
        assert_eq!(periods(0.0001, 1000), 1);
        assert_eq!(periods(2.5, 500), 5000);
    }

    #[test]
    fn percentiles_of_a_known_histogram() {
        let mut h = Histogram::<u64>::new_with_bounds(1, cycle::HIST_MAX_NS, 3).unwrap();
        for v in 1..=1000u64 {
            h.record(v * 1000).unwrap();
        }
        let p = Percentiles::of(&h, None);
        assert_eq!(p.samples, 1000);
        // 3 significant digits: within 0.1 % of the exact order statistic.
        let close = |a: u64, b: u64| (a as f64 - b as f64).abs() <= 1e-3 * b as f64;
        assert!(close(p.p50_ns, 500_000), "{p:?}");
        assert!(close(p.p99_ns, 990_000), "{p:?}");
        assert!(close(p.p99_9_ns, 999_000), "{p:?}");
        assert!(close(p.max_ns, 1_000_000), "{p:?}");
        assert_eq!(Percentiles::of(&h, Some(5_000_000)).max_ns, 5_000_000);
    }

    #[test]
    fn spread_is_median_and_range() {
        assert_eq!(Spread::of(&[]), None);
        let s = Spread::of(&[3.0, 1.0, 2.0]).unwrap();
        assert_eq!((s.median, s.min, s.max), (2.0, 1.0, 3.0));
        let s = Spread::of(&[4.0, 1.0, 2.0, 8.0]).unwrap();
        assert_eq!((s.median, s.min, s.max), (3.0, 1.0, 8.0));
        let s = Spread::of(&[1.0, f64::INFINITY]).unwrap();
        assert_eq!((s.min, s.max), (1.0, f64::INFINITY));
    }

    #[test]
    fn order_alternates() {
        let firsts: Vec<bool> = (1..=4).map(tandem_first).collect();
        assert_eq!(firsts, [true, false, true, false]);
    }

    #[test]
    fn ratio_divides() {
        let a = Percentiles {
            samples: 1,
            min_ns: 1,
            mean_ns: 1.0,
            p50_ns: 20,
            p99_ns: 30,
            p99_9_ns: 40,
            max_ns: 50,
        };
        let b = Percentiles {
            p50_ns: 10,
            p99_ns: 30,
            p99_9_ns: 80,
            max_ns: 0,
            ..a
        };
        let r = Ratio::of(&a, &b);
        assert_eq!((r.p50, r.p99, r.p99_9), (2.0, 1.0, 0.5));
        assert!(r.max.is_infinite());
    }
}
