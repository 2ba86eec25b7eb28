//! `tandem replay handover`: run the hand-over trust (seed 001) over a
//! recorded cues CSV: belief, τ = z·B(s'), level, grab/recede, and the
//! episode state s0–s5, exactly as the kernel does for each cue message.
//! Rows are read, replayed and written one at a time; the output appears
//! complete or not at all.

use std::path::PathBuf;

use crate::io::{input_error, CsvInput, OutputFile};
use serde::{Deserialize, Serialize};
use tandem_hal::msg::HandoverCues;
use tandem_hal::Instant;
use tandem_kernel::trust::{HandoverConfig, HandoverEpisode, HandoverTrust};

/// Column documentation shown by `--help`.
pub const HANDOVER_COLUMNS: &str = "\
Input CSV: a header row naming the columns, then at least one data row, one
per observation (read and written one at a time; memory does not grow with the
input):
  stamp_ns           observation time, ns
  sequence           sequence number (+1 per observation)
  is_holding_object  1/0: the human holds an object
  arm_extended       1/0: the arm is extended toward the robot
  palm_downward      1/0: the palm faces downward
  held_at_end        1/0: the object is held at one end
  force              normalised grip force z in [0, 1] (outside: too low;
                     nan/inf: the kernel rejects the cues, non-finite-force)
An empty file, a header without rows, a missing column or a value that does
not parse (e.g. a negative or fractional integer) is an error naming the file,
the 1-based line and the column (exit code 2). The output is written to a
temporary file and renamed when complete: no partial output on an error.

Output CSV, one row per input row:
  stamp_ns, sequence  as read
  rejected           reject reason (empty if accepted)
  belief             B(s') = (O/pr) * (sum of the 3 pose cues) / 3 (empty if not computed)
  force              z
  tau                trust tau = z * B(s')
  level              too-low | very-low (<0.4) | low (<0.5) | high (<0.75) | very-high
  decision           grab (level high or above) | recede
  estimate           estimated state: s0 (not holding), s1 (B < 0.5), s2 (B >= 0.5)
  state              episode state s0..s5 after this observation";

/// Arguments of `tandem replay handover`.
#[derive(Debug, clap::Args)]
#[command(after_long_help = HANDOVER_COLUMNS, after_help = HANDOVER_COLUMNS)]
pub struct HandoverArgs {
    /// Cues CSV to read.
    #[arg(long)]
    pub input: PathBuf,
    /// Hand-over CSV to write.
    #[arg(long)]
    pub output: PathBuf,
    /// Observation likelihood over its normaliser, O/pr (> 0). B(s') = O/pr * sum C_i / 3
    /// is not capped (as in seed 001), so with a ratio > 1 it can exceed 1.
    #[arg(long, default_value_t = HandoverConfig::default().observation_ratio)]
    pub observation_ratio: f64,
    /// Cap B(s') at 1, reading it strictly as a probability (not in the seed).
    #[arg(long)]
    pub cap_belief: bool,
}

/// One input row.
#[derive(Debug, Clone, Deserialize)]
pub struct CuesRow {
    /// Time, ns.
    pub stamp_ns: u64,
    /// Sequence.
    pub sequence: u32,
    /// C_is_holding_object.
    pub is_holding_object: u8,
    /// C_arm_extended.
    pub arm_extended: u8,
    /// C_palm_downward.
    pub palm_downward: u8,
    /// C_held_at_end.
    pub held_at_end: u8,
    /// z.
    pub force: f64,
}

/// One output row.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct HandoverRow {
    /// Time, ns.
    pub stamp_ns: u64,
    /// Sequence.
    pub sequence: u32,
    /// Reject reason.
    pub rejected: String,
    /// B(s').
    pub belief: Option<f64>,
    /// z.
    pub force: f64,
    /// τ.
    pub tau: f64,
    /// Level name.
    pub level: String,
    /// Decision name.
    pub decision: String,
    /// Estimated state.
    pub estimate: String,
    /// Episode state.
    pub state: String,
}

/// The hand-over trust replayed one observation at a time.
pub struct HandoverReplay {
    trust: HandoverTrust,
    episode: HandoverEpisode,
}

impl HandoverReplay {
    /// The trust with `cfg` (validated).
    pub fn new(cfg: HandoverConfig) -> anyhow::Result<Self> {
        Ok(HandoverReplay {
            trust: HandoverTrust::new(cfg).map_err(|e| anyhow::anyhow!("{e}"))?,
            episode: HandoverEpisode::new(),
        })
    }

    /// One observation, exactly as the kernel handles a cue message.
    pub fn feed(&mut self, r: &CuesRow) -> HandoverRow {
        let cues = HandoverCues {
            stamp: Instant::from_nanos(r.stamp_ns),
            sequence: r.sequence,
            is_holding_object: r.is_holding_object,
            arm_extended: r.arm_extended,
            palm_downward: r.palm_downward,
            held_at_end: r.held_at_end,
            force: r.force,
        };
        let a = self.trust.update(&cues);
        let state = self.episode.step(&a);
        HandoverRow {
            stamp_ns: r.stamp_ns,
            sequence: r.sequence,
            rejected: a.rejected.map(|x| x.name().to_string()).unwrap_or_default(),
            belief: a.belief,
            force: a.force,
            tau: a.tau,
            level: a.level.name().to_string(),
            decision: a.decision.name().to_string(),
            estimate: a.estimate.name().to_string(),
            state: state.name().to_string(),
        }
    }
}

/// Run the hand-over trust over `rows` (all in memory; `tandem replay
/// handover` streams with [`HandoverReplay`]).
pub fn replay(cfg: HandoverConfig, rows: &[CuesRow]) -> anyhow::Result<Vec<HandoverRow>> {
    let mut r = HandoverReplay::new(cfg)?;
    Ok(rows.iter().map(|x| r.feed(x)).collect())
}

/// `tandem replay handover`.
pub fn run(args: &HandoverArgs) -> anyhow::Result<()> {
    let cfg = HandoverConfig {
        observation_ratio: args.observation_ratio,
        cap_belief: args.cap_belief,
    };
    let mut replay =
        HandoverReplay::new(cfg).map_err(|e| input_error(format!("--observation-ratio: {e}")))?;
    let mut input = CsvInput::open(&args.input, false)?;
    let mut out = OutputFile::create(&args.output)?;
    let mut n = 0u64;
    {
        let mut wr = csv::Writer::from_writer(&mut out);
        while let Some(r) = input.next_as::<CuesRow>()? {
            n += 1;
            wr.serialize(replay.feed(&r))?;
        }
        wr.flush()?;
    }
    out.commit()?;
    log::info!(
        "replay handover: {n} observations, wrote {}",
        args.output.display()
    );
    Ok(())
}
