//! `tandem replay intention`: run an LSTM intention table (seed 003,
//! design §12) over interaction snapshots, exactly as the kernel does.
//!
//! Input: a CSV with a header naming (at least) `sequence, d_p, d_h, force`
//! (`#` lines are comments): `sequence` a label, d_p the angle between the
//! human force and the planned motion (rad, 0 to π), d_h the distance from
//! the end effector to the candidate trajectory (m, ≥ 0), force ‖F‖ (N,
//! ≥ 0). The network's state and the sequence rule start afresh whenever
//! `sequence` changes. Output, one row per input row: `sequence, step` (0
//! at the first row of a sequence), the class probabilities `p_c, p_dc,
//! p_o, p_do` (Concorde, Deviation Concorde, Opposite, Deviation Opposite;
//! shortest round-trip decimal of the kernel's `f64`), `class` (the class
//! the sequence rule assigns after the row: `c`, `dc`, `o`, `do`, or empty)
//! and `s_h`, the human score the contention uses.
//!
//! Rows are read, run and written one at a time. The output appears
//! complete or not at all. An empty input, a missing column, a value that
//! is not a finite number or is out of its range, and a malformed table file
//! are errors naming the file, the 1-based line and the column (exit 2).

use crate::io::{input_error, CsvInput, OutputFile};
use anyhow::Result;
use clap::Args;
use std::io::Write;
use std::path::PathBuf;
use tandem_kernel::intention::{
    human_score, Network, SequenceRule, SequenceState, Snapshot, State,
};

/// Arguments of `tandem replay intention`.
#[derive(Debug, Args)]
pub struct IntentionArgs {
    /// LSTM table file (format TDLS v1, `tools/intention` export).
    #[arg(long)]
    pub weights: PathBuf,
    /// Input CSV: a header naming sequence,d_p,d_h,force (other columns
    /// ignored, `#` lines are comments), at least one data row.
    #[arg(long)]
    pub input: PathBuf,
    /// Output CSV (sequence,step,p_c,p_dc,p_o,p_do,class,s_h); written only
    /// when every row succeeded.
    #[arg(long)]
    pub output: PathBuf,
    /// λ of the sequence rule: the confidence a class must exceed.
    #[arg(long, default_value_t = 0.5)]
    pub lambda: f64,
    /// Δ of the sequence rule: the window, in steps (a class needs Δ + 1
    /// consecutive steps above λ).
    #[arg(long, default_value_t = 40)]
    pub delta: u16,
}

/// Run the command.
pub fn run(args: &IntentionArgs) -> Result<()> {
    let rule = SequenceRule {
        lambda: args.lambda,
        delta: args.delta,
    };
    rule.validate()
        .map_err(|e| input_error(format!("--lambda: {}", e.problem)))?;
    let bytes = std::fs::read(&args.weights).map_err(|e| {
        input_error(format!(
            "reading LSTM table {}: {e}",
            args.weights.display()
        ))
    })?;
    let net = Network::from_bytes(&bytes).map_err(|e| {
        input_error(format!(
            "reading LSTM table {}: {e}",
            args.weights.display()
        ))
    })?;
    let mut csv = CsvInput::open(&args.input, true)?;
    let cols = [
        csv.column("sequence")?,
        csv.column("d_p")?,
        csv.column("d_h")?,
        csv.column("force")?,
    ];
    let mut out = OutputFile::create(&args.output)?;
    writeln!(out, "sequence,step,p_c,p_dc,p_o,p_do,class,s_h")?;
    let mut state = State::new();
    let mut seq_state = SequenceState::new();
    let mut current: Option<String> = None;
    let mut step = 0u64;
    while let Some(row) = csv.next_row()? {
        let label = row.get(cols[0]).unwrap_or("").to_string();
        let [angle, distance, force] = [cols[1], cols[2], cols[3]].map(|c| csv.finite(c));
        let (angle, distance, force) = (angle?, distance?, force?);
        let here = |col: &str, what: &str| {
            input_error(format!(
                "reading {} line {}, column `{col}`: {what}",
                args.input.display(),
                csv.line()
            ))
        };
        if !(0.0..=std::f64::consts::PI).contains(&angle) {
            return Err(here("d_p", &format!("{angle} is outside [0, π]")));
        }
        if distance < 0.0 {
            return Err(here("d_h", &format!("{distance} is negative")));
        }
        if force < 0.0 {
            return Err(here("force", &format!("{force} is negative")));
        }
        if current.as_deref() != Some(label.as_str()) {
            state.reset();
            seq_state.reset();
            step = 0;
            current = Some(label.clone());
        }
        let snap = Snapshot {
            angle,
            distance,
            force,
        };
        let Some(y) = net.step(&mut state, &snap) else {
            return Err(here("d_p", "not a finite snapshot"));
        };
        let class = seq_state.update(&rule, &y);
        writeln!(
            out,
            "{label},{step},{},{},{},{},{},{}",
            y[0],
            y[1],
            y[2],
            y[3],
            class.map_or("", |c| c.name()),
            human_score(&y, class)
        )?;
        step += 1;
    }
    out.commit()
}
