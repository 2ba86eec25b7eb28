//! `tandem record`: record a scenario's kernel session in process — every
//! HAL call's result, tick by tick, behind the kernel's configuration
//! (`tandem_kernel::record`) — and the telemetry the kernel published, for
//! the bit-identical replay on the host (`tandem replay session`) and on a
//! microcontroller in QEMU (`firmware/`, `cargo xtask firmware`).

use anyhow::{Context, Result};
use clap::Args;
use std::path::PathBuf;
use tandem_sim::scenario::Scenario;

/// Arguments of `tandem record`.
#[derive(Debug, Args)]
pub struct RecordArgs {
    /// Scenario file (TOML) to run in process.
    pub scenario: PathBuf,
    /// The variant to record (`[[variants]] name`), for a scenario that has them.
    #[arg(long)]
    pub variant: Option<String>,
    /// Ticks to record (1 ms each), from the start; at most the scenario's duration.
    #[arg(long, default_value_t = 3000)]
    pub ticks: u64,
    /// Session file to write (header + events).
    #[arg(long)]
    pub output: PathBuf,
    /// Telemetry stream to write: every published record, u16 length + postcard bytes.
    #[arg(long)]
    pub telemetry: PathBuf,
}

/// Run the command.
pub fn run(args: &RecordArgs) -> Result<()> {
    if args.ticks == 0 || args.ticks > 600_000 {
        return Err(crate::io::input_error(format!(
            "--ticks must be in 1..=600000 (got {})",
            args.ticks
        )));
    }
    let base = Scenario::load(&args.scenario).map_err(crate::io::input_error)?;
    let mut runs = base.expand();
    let s = match (&args.variant, runs.len()) {
        (None, 1) => runs.remove(0).1,
        (None, _) => {
            return Err(crate::io::input_error(format!(
                "{} has variants; choose one with --variant ({})",
                args.scenario.display(),
                runs.iter()
                    .filter_map(|(n, _)| n.clone())
                    .collect::<Vec<_>>()
                    .join(", ")
            )))
        }
        (Some(v), _) => match runs.into_iter().find(|(n, _)| n.as_deref() == Some(v)) {
            Some((_, s)) => s,
            None => {
                return Err(crate::io::input_error(format!(
                    "{}: no variant `{v}`",
                    args.scenario.display()
                )))
            }
        },
    };
    let (session, telemetry) = tandem_sim::scenario::run::record(&s, args.ticks)
        .with_context(|| format!("recording {}", args.scenario.display()))?;
    crate::io::write_atomic(&args.output, &session)?;
    crate::io::write_atomic(&args.telemetry, &telemetry)?;
    log::info!(
        "recorded {} ticks of `{}`: {} bytes of session, {} bytes of telemetry",
        args.ticks.min((s.duration * 1000.0).round() as u64),
        s.name,
        session.len(),
        telemetry.len()
    );
    Ok(())
}
