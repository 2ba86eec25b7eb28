//! `tandem telemetry`: prints the kernel's telemetry as it arrives.

use crate::commands::IpcArgs;
use anyhow::{bail, Result};
use tandem_hal::msg::Telemetry;
use tandem_hostio::link::{monotonic_now, Channel, Endpoint, IpcConfig};

/// Print telemetry as it arrives; stop after `count` samples (success) or
/// when nothing arrived for `timeout` seconds (failure).
pub fn run_telemetry_viewer(
    ipc: &IpcConfig,
    count: Option<u64>,
    timeout: f64,
    every: u64,
    counters: bool,
) -> Result<()> {
    let endpoint = Endpoint::open(ipc, "tandem-telemetry-viewer")?;
    let rx = endpoint.receiver::<Telemetry>(Channel::Telemetry)?;
    let mut got = 0u64;
    let mut last = monotonic_now();
    let every = every.max(1);
    while endpoint
        .node()
        .wait(core::time::Duration::from_millis(1))
        .is_ok()
    {
        while let Some(r) = rx.receive()? {
            if tandem_hostio::link::validate::check_header::<Telemetry>(&r.header).is_err() {
                log::warn!("telemetry with a foreign header ignored: {:?}", r.header);
                continue;
            }
            let t = r.payload;
            if got.is_multiple_of(every) {
                println!(
                    "telemetry tick={} stamp_ns={} state={} mode={} host_rejects={} trust={:.4} gate={}",
                    t.tick,
                    t.stamp.as_nanos(),
                    t.state,
                    t.mode,
                    t.host_rejects,
                    t.trust,
                    t.gate_open
                );
                if counters {
                    println!("counters tick={} {}", t.tick, crate::counters::line(&t));
                }
            }
            got += 1;
            last = monotonic_now();
            if count.is_some_and(|c| got >= c) {
                return Ok(());
            }
        }
        if monotonic_now().saturating_since(last).as_secs_f64() > timeout {
            bail!("no telemetry for {timeout} s (received {got})");
        }
    }
    Ok(())
}

/// `tandem telemetry` arguments.
#[derive(Debug, clap::Args)]
pub struct TelemetryArgs {
    /// IPC options.
    #[command(flatten)]
    pub ipc: IpcArgs,
    /// Exit successfully after this many samples.
    #[arg(long)]
    pub count: Option<u64>,
    /// Fail when nothing arrives for this long, s.
    #[arg(long, default_value_t = 5.0)]
    pub timeout: f64,
    /// Print every n-th sample.
    #[arg(long, default_value_t = 1)]
    pub every: u64,
    /// After each printed sample, a `counters tick=N name=value …` line: the
    /// kernel's error counts, the gate's stale periods, per host-link channel
    /// accepted/rejected/lost/late, and the non-zero rejections per reason
    /// (host link and kernel vision validation).
    #[arg(long)]
    pub counters: bool,
}

/// Run `tandem telemetry`.
pub fn run(args: TelemetryArgs) -> Result<()> {
    run_telemetry_viewer(
        &args.ipc.config()?,
        args.count,
        args.timeout,
        args.every,
        args.counters,
    )
}
