//! `tandem replay session`: replay a recorded kernel session (`tandem
//! record`) on this machine and write, or compare, the telemetry stream.

use anyhow::{bail, Result};
use clap::Args;
use std::path::PathBuf;

/// Arguments of `tandem replay session`.
#[derive(Debug, Args)]
pub struct SessionArgs {
    /// Session file (`tandem record --output`).
    #[arg(long)]
    pub input: PathBuf,
    /// Write the replayed telemetry stream here.
    #[arg(long)]
    pub output: Option<PathBuf>,
    /// Compare the replayed telemetry with this stream byte for byte
    /// (`tandem record --telemetry`, or a firmware's); exit 1 on the first
    /// difference, naming the record and the byte.
    #[arg(long)]
    pub expect: Option<PathBuf>,
}

/// The index of the first differing record and byte offset, if any.
pub fn first_difference(a: &[u8], b: &[u8]) -> Option<(usize, usize)> {
    let at = a.iter().zip(b.iter()).position(|(x, y)| x != y);
    let at = match at {
        Some(i) => i,
        None if a.len() == b.len() => return None,
        None => a.len().min(b.len()),
    };
    // count the records before `at` (u16 length prefixes)
    let mut pos = 0usize;
    let mut record = 0usize;
    while pos + 2 <= at {
        let n = usize::from(u16::from_le_bytes([a[pos], a[pos + 1]]));
        if pos + 2 + n > at {
            break;
        }
        pos += 2 + n;
        record += 1;
    }
    Some((record, at))
}

/// Run the command.
pub fn run(args: &SessionArgs) -> Result<()> {
    let file = std::fs::read(&args.input)
        .map_err(|e| crate::io::input_error(format!("reading {}: {e}", args.input.display())))?;
    let telemetry = tandem_sim::record::replay(&file).map_err(|e| {
        crate::io::input_error(format!("replaying {}: {e:#}", args.input.display()))
    })?;
    if let Some(out) = &args.output {
        crate::io::write_atomic(out, &telemetry)?;
    }
    if let Some(expect) = &args.expect {
        let want = std::fs::read(expect)
            .map_err(|e| crate::io::input_error(format!("reading {}: {e}", expect.display())))?;
        if let Some((record, byte)) = first_difference(&telemetry, &want) {
            bail!(
                "telemetry differs from {} at record {record} (byte {byte}; {} vs {} bytes)",
                expect.display(),
                telemetry.len(),
                want.len()
            );
        }
        log::info!(
            "replayed telemetry identical to {} ({} bytes)",
            expect.display(),
            want.len()
        );
    }
    Ok(())
}
