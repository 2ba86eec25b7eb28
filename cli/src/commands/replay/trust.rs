//! `tandem replay trust`: run the co-carry trust stage (validation, model,
//! gate, gain ramp) over a recorded vision CSV, exactly as the kernel does:
//! 1 kHz ticks for the gain ramp, the staleness check every 5th tick, and
//! each summary handled when it arrives.
//!
//! Rows are read, replayed and written one at a time (memory does not grow
//! with the input); the output appears complete or not at all.

use std::path::PathBuf;

use crate::io::{input_error, CsvInput, OutputFile};
use serde::{Deserialize, Serialize};
use tandem_hal::msg::VisionSummary;
use tandem_hal::{Duration, Instant};
use tandem_kernel::trust::{
    AngleDifference, Discriminant, FirstFrame, GateConfig, GatePolicy, ModelConfig, NullCause,
    PerformanceTerm, TrustConfig, TrustReport, TrustStage, VisionConfig,
};

/// Column documentation shown by `--help`.
pub const TRUST_COLUMNS: &str = "\
Input CSV: a header row naming the columns, then at least one data row, one
per vision summary (read and written one at a time; memory does not grow with
the input):
  stamp_ns      capture time of the frame, ns on the kernel clock
  sequence      frame sequence number (+1 per frame)
  tracked       points tracked
  inliers       points kept after outlier rejection
  moving        1 when the tracker judges the human to be moving, else 0
  flow_u        mean flow, image u, px/s (nan/inf allowed: rejected)
  flow_v        mean flow, image v, px/s
  direction     circular mean direction atan2(sum V_y, sum V_x), rad
  coherence     mean resultant length of the flow directions, [0, 1]
  arrival_ns    optional: kernel time the summary arrived (default stamp_ns)
Integers must be non-negative and in range; flow_u, flow_v, direction and
coherence may be nan/inf (the kernel's validation rejects such a summary, and
the output row says why). An empty file, a header without rows, a missing
column or a value that does not parse is an error naming the file, the
1-based line and the column (exit code 2). The output is written to a
temporary file and renamed when complete: no partial output on an error.

Output CSV, one row per input row (event=vision) plus one per staleness
timeout (event=stale):
  event         vision | stale
  time_ns       kernel time of the update
  sequence      input sequence (empty for stale)
  accepted      1 if the summary passed validation, else 0
  reject        reject reason (empty if accepted)
  moving        1 if C_H is not null (the human moves)
  performance   the performance term C~ (0 when null)
  w_d           discriminant w_d (0 or 1)
  discriminant  why w_d: continuous | reversal | first-frame | stopped | rejected | stale
  trust         T after the update, in [0, 0.5]
  gate_open     1 when the gate is open
  gate_reason   reason of the last gate change
  follow_gain   follower gain after the update, [0, 1]";

/// Performance term choice (design §7; fixed points in docs/trust.md).
#[derive(Debug, Clone, Copy, clap::ValueEnum)]
pub enum Performance {
    /// Seed 000 eq. 9 as printed: C~_H = (O/pi + 1)/2, signed, O in (-pi, pi]; jumps at +-pi.
    Intention,
    /// The symmetric term C~_H = (|O|/pi + 1)/2: continuous at +-pi (the default).
    IntentionSymmetric,
    /// The flow coherence R.
    Coherence,
}

/// What eq. 11 gives the first moving frame (no previous direction).
#[derive(Debug, Clone, Copy, clap::ValueEnum)]
pub enum FirstFrameArg {
    /// w_d = 0: the frame only sets the reference direction (trust waits one frame).
    Reference,
    /// w_d = 1: nothing contradicts it, it counts as continuous.
    Continuous,
}

/// Angle difference choice.
#[derive(Debug, Clone, Copy, clap::ValueEnum)]
pub enum Difference {
    /// Wrapped angular distance in [0, pi].
    Wrapped,
    /// Raw difference, as printed in eq. 11.
    Raw,
}

/// Gate policy choice.
#[derive(Debug, Clone, Copy, clap::ValueEnum)]
pub enum Policy {
    /// Open at T >= t_open on `confirm` updates, close at w_d = 0 or T < t_close.
    Hysteresis,
    /// Open exactly while T rises (seed 000 eq. 13-14).
    SeedStrict,
}

/// Arguments of `tandem replay trust`.
#[derive(Debug, clap::Args)]
#[command(after_long_help = TRUST_COLUMNS, after_help = TRUST_COLUMNS)]
pub struct TrustArgs {
    /// Vision CSV to read.
    #[arg(long)]
    pub input: PathBuf,
    /// Trust CSV to write.
    #[arg(long)]
    pub output: PathBuf,
    /// Weight of the trust history w_h (w_h + w_p = 1).
    #[arg(long, default_value_t = ModelConfig::default().w_h)]
    pub w_h: f64,
    /// Weight of the present performance w_p.
    #[arg(long, default_value_t = ModelConfig::default().w_p)]
    pub w_p: f64,
    /// Performance term C~_H (eq. 9).
    #[arg(long, value_enum, default_value = "intention-symmetric")]
    pub performance: Performance,
    /// w_d of the first moving frame, at the start and after every stop (eq. 11).
    #[arg(long, value_enum, default_value = "reference")]
    pub first_frame: FirstFrameArg,
    /// Angle difference of eq. 11.
    #[arg(long, value_enum, default_value = "wrapped")]
    pub difference: Difference,
    /// Gate policy.
    #[arg(long, value_enum, default_value = "hysteresis")]
    pub gate: Policy,
    /// T_open of the hysteresis gate.
    #[arg(long, default_value_t = GateConfig::default().t_open)]
    pub t_open: f64,
    /// T_close of the hysteresis gate.
    #[arg(long, default_value_t = GateConfig::default().t_close)]
    pub t_close: f64,
    /// Consecutive updates with T >= T_open needed to open.
    #[arg(long, default_value_t = GateConfig::default().confirm)]
    pub confirm: u8,
    /// Staleness timeout, ms.
    #[arg(long, default_value_t = VisionConfig::default().stale_timeout.as_nanos() / 1_000_000)]
    pub stale_timeout_ms: u64,
    /// Minimum flow speed for "moving", px/s.
    #[arg(long, default_value_t = VisionConfig::default().min_speed)]
    pub min_speed: f64,
}

impl TrustArgs {
    /// The trust configuration these arguments describe (validated).
    pub fn config(&self) -> anyhow::Result<TrustConfig> {
        let cfg = TrustConfig {
            vision: VisionConfig {
                min_speed: self.min_speed,
                stale_timeout: Duration::from_millis(self.stale_timeout_ms),
                ..VisionConfig::default()
            },
            model: ModelConfig {
                w_h: self.w_h,
                w_p: self.w_p,
                performance: match self.performance {
                    Performance::Intention => PerformanceTerm::Intention,
                    Performance::IntentionSymmetric => PerformanceTerm::IntentionSymmetric,
                    Performance::Coherence => PerformanceTerm::Coherence,
                },
                difference: match self.difference {
                    Difference::Wrapped => AngleDifference::Wrapped,
                    Difference::Raw => AngleDifference::Raw,
                },
                first_frame: match self.first_frame {
                    FirstFrameArg::Reference => FirstFrame::Reference,
                    FirstFrameArg::Continuous => FirstFrame::Continuous,
                },
            },
            gate: GateConfig {
                policy: match self.gate {
                    Policy::Hysteresis => GatePolicy::Hysteresis,
                    Policy::SeedStrict => GatePolicy::SeedStrict,
                },
                t_open: self.t_open,
                t_close: self.t_close,
                confirm: self.confirm,
                ..GateConfig::default()
            },
            ..TrustConfig::default()
        };
        cfg.validate().map_err(|e| anyhow::anyhow!("{e}"))?;
        Ok(cfg)
    }
}

/// One input row.
#[derive(Debug, Clone, Deserialize)]
pub struct VisionRow {
    /// Capture time, ns.
    pub stamp_ns: u64,
    /// Sequence number.
    pub sequence: u32,
    /// Points tracked.
    pub tracked: u32,
    /// Inliers.
    pub inliers: u32,
    /// Moving flag.
    pub moving: u8,
    /// Flow u, px/s.
    pub flow_u: f64,
    /// Flow v, px/s.
    pub flow_v: f64,
    /// Mean direction, rad.
    pub direction: f64,
    /// Coherence.
    pub coherence: f64,
    /// Arrival time, ns (default: the stamp).
    #[serde(default)]
    pub arrival_ns: Option<u64>,
}

impl VisionRow {
    /// The message this row describes.
    pub fn summary(&self) -> VisionSummary {
        VisionSummary {
            stamp: Instant::from_nanos(self.stamp_ns),
            sequence: self.sequence,
            tracked: self.tracked,
            inliers: self.inliers,
            moving: self.moving,
            reserved: [0; 3],
            mean_flow: [self.flow_u, self.flow_v],
            mean_direction: self.direction,
            coherence: self.coherence,
        }
    }
}

/// One output row.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct TrustRow {
    /// vision | stale.
    pub event: String,
    /// Kernel time of the update, ns.
    pub time_ns: u64,
    /// Input sequence.
    pub sequence: Option<u32>,
    /// 1 if accepted.
    pub accepted: u8,
    /// Reject reason.
    pub reject: String,
    /// 1 if C_H is not null.
    pub moving: u8,
    /// C~.
    pub performance: f64,
    /// w_d.
    pub w_d: u8,
    /// Why w_d.
    pub discriminant: String,
    /// T.
    pub trust: f64,
    /// Gate open.
    pub gate_open: u8,
    /// Last gate reason.
    pub gate_reason: String,
    /// Follower gain.
    pub follow_gain: f64,
}

fn discriminant_name(d: Discriminant) -> &'static str {
    match d {
        Discriminant::Continuous => "continuous",
        Discriminant::Reversal => "reversal",
        Discriminant::FirstFrame => "first-frame",
        Discriminant::Null(NullCause::Stopped) => "stopped",
        Discriminant::Null(NullCause::Rejected(_)) => "rejected",
        Discriminant::Null(NullCause::Stale) => "stale",
        _ => "other",
    }
}

fn row(
    event: &str,
    time_ns: u64,
    sequence: Option<u32>,
    r: &TrustReport,
    stage: &TrustStage,
) -> TrustRow {
    let reject = match r.update.discriminant {
        Discriminant::Null(NullCause::Rejected(reason)) => reason.name().to_string(),
        _ => String::new(),
    };
    TrustRow {
        event: event.to_string(),
        time_ns,
        sequence,
        accepted: r.sample.is_some() as u8,
        reject,
        moving: matches!(
            r.update.discriminant,
            Discriminant::Continuous | Discriminant::Reversal | Discriminant::FirstFrame
        ) as u8,
        performance: r.update.performance,
        w_d: r.update.w_d() as u8,
        discriminant: discriminant_name(r.update.discriminant).to_string(),
        trust: r.update.trust,
        gate_open: r.gate.open as u8,
        gate_reason: r.gate.reason.name().to_string(),
        follow_gain: stage.gate().follow_gain(),
    }
}

/// Ticks stepped at most across one gap between rows (longer gaps jump).
const MAX_GAP_TICKS: u64 = 20_000;

/// The trust stage replayed one summary at a time, exactly as the kernel
/// runs it (memory does not grow with the input).
pub struct TrustReplay {
    stage: TrustStage,
    now: Option<u64>,
    tick_count: u64,
}

impl TrustReplay {
    /// A stage with `cfg` (validated).
    pub fn new(cfg: TrustConfig) -> anyhow::Result<Self> {
        Ok(TrustReplay {
            stage: TrustStage::new(cfg).map_err(|e| anyhow::anyhow!("{e}"))?,
            now: None,
            tick_count: 0,
        })
    }

    /// Run the kernel's ticks up to the row's arrival, then hand it the
    /// summary; every update (stale timeouts, then the summary's) goes to `emit`.
    pub fn feed(
        &mut self,
        r: &VisionRow,
        mut emit: impl FnMut(TrustRow) -> anyhow::Result<()>,
    ) -> anyhow::Result<()> {
        let tick = tandem_kernel::TICK_PERIOD_NS;
        let arrival = r.arrival_ns.unwrap_or(r.stamp_ns);
        let mut t = self.now.unwrap_or(arrival);
        // Kernel ticks up to the arrival: ramp every tick, staleness every 5th.
        let mut steps = 0;
        while t.saturating_add(tick) <= arrival && steps < MAX_GAP_TICKS {
            t += tick;
            self.tick_count += 1;
            steps += 1;
            if self
                .tick_count
                .is_multiple_of(u64::from(tandem_kernel::SLOW_DIVIDER))
            {
                if let Some(rep) = self.stage.poll(Instant::from_nanos(t)) {
                    emit(row("stale", t, None, &rep, &self.stage))?;
                }
            }
            self.stage.step();
        }
        t = t.max(arrival);
        if let Some(rep) = self.stage.poll(Instant::from_nanos(t)) {
            emit(row("stale", t, None, &rep, &self.stage))?;
        }
        self.now = Some(t);
        let rep = self.stage.on_vision(&r.summary(), Instant::from_nanos(t));
        emit(row("vision", t, Some(r.sequence), &rep, &self.stage))
    }
}

/// Run the trust stage over `rows` (all in memory; `tandem replay trust`
/// streams with [`TrustReplay`]).
pub fn replay(cfg: TrustConfig, rows: &[VisionRow]) -> anyhow::Result<Vec<TrustRow>> {
    let mut r = TrustReplay::new(cfg)?;
    let mut out = Vec::with_capacity(rows.len());
    for row in rows {
        r.feed(row, |x| {
            out.push(x);
            Ok(())
        })?;
    }
    Ok(out)
}

/// `tandem replay trust`.
pub fn run(args: &TrustArgs) -> anyhow::Result<()> {
    let cfg = args.config().map_err(input_error)?;
    let mut input = CsvInput::open(&args.input, false)?;
    let mut replay = TrustReplay::new(cfg)?;
    let mut out = OutputFile::create(&args.output)?;
    let (mut n, mut rejected, mut opened) = (0u64, 0u64, 0u64);
    {
        let mut wr = csv::Writer::from_writer(&mut out);
        while let Some(r) = input.next_as::<VisionRow>()? {
            n += 1;
            replay.feed(&r, |row| {
                rejected += u64::from(row.event == "vision" && row.accepted == 0);
                opened += u64::from(row.gate_open == 1);
                wr.serialize(&row)?;
                Ok(())
            })?;
        }
        wr.flush()?;
    }
    out.commit()?;
    log::info!(
        "replay trust: {n} summaries, {rejected} rejected, gate open after {opened} updates, wrote {}",
        args.output.display()
    );
    Ok(())
}
