//! `tandem host-link`: the kernel side of the host link without a kernel —
//! polls at 1 kHz (the link's fair round robin, one budget per channel and
//! tick), publishes minimal telemetry and prints the counters once per
//! second and when it stops: the totals line, then a `counters` line with every channel's
//! accepted/rejected/lost/late counts and the non-zero rejections per reason.

use crate::commands::IpcArgs;
use anyhow::Result;
use tandem_hal::msg::{HostMessage, Telemetry, TELEMETRY_VERSION};
use tandem_hal::{HostLink, Instant};
use tandem_hostio::link::{monotonic_now, HostLinkConfig, IoxHostLink, IpcConfig};

/// A stand-alone kernel-side loop: open the host link, poll it every 1 ms,
/// publish a minimal telemetry sample per tick, print the counters once per
/// second and once more when it stops, after `duration` seconds or at a
/// signal (SIGINT, SIGTERM).
pub fn run_host_link_loop(ipc: &IpcConfig, duration: Option<f64>) -> Result<()> {
    let mut link = IoxHostLink::open(ipc, HostLinkConfig::default())?;
    let start = monotonic_now();
    let mut tick = 0u64;
    let mut mode = 0u8;
    let mut last_print = start;
    let mut rejects = 0u32;
    let mut last = Telemetry::default();
    loop {
        if link
            .endpoint()
            .node()
            .wait(core::time::Duration::from_millis(1))
            .is_err()
        {
            break;
        }
        let now = monotonic_now();
        if duration.is_some_and(|d| now.saturating_since(start).as_secs_f64() >= d) {
            break;
        }
        link.begin_tick();
        loop {
            match link.poll() {
                Ok(Some(HostMessage::Plan(p))) if p.mode != 255 => mode = p.mode,
                Ok(Some(_)) => {}
                Ok(None) => break,
                Err(tandem_hostio::link::LinkError::Rejected { .. }) => {
                    rejects = rejects.saturating_add(1)
                }
                Err(e) => {
                    log::warn!("host link: {e}");
                    break;
                }
            }
        }
        let t = Telemetry {
            version: TELEMETRY_VERSION,
            tick,
            stamp: now,
            mode,
            host_rejects: rejects,
            ..Telemetry::default()
        };
        link.publish(&t)?;
        last = t;
        tick += 1;
        if now.saturating_since(last_print).as_secs_f64() >= 1.0 {
            last_print = now;
            print_counters(&link, now, tick, &t);
        }
    }
    // The final counts, whatever ended the loop (the duration or a signal).
    print_counters(&link, monotonic_now(), tick, &last);
    Ok(())
}

/// The totals line and the `counters` line of [`crate::counters::line`]
/// (the link's counts filled into `t`).
fn print_counters(link: &IoxHostLink, now: Instant, tick: u64, t: &Telemetry) {
    let s = link.stats();
    let age = |c: Option<Instant>| {
        c.map(|a| format!("{:.0}", now.saturating_since(a).as_secs_f64() * 1e3))
            .unwrap_or_else(|| "-".into())
    };
    println!(
        "host-link tick={tick} vision={}/{} (age {} ms) planner={}/{} operator={}/{} handover={}/{} telemetry sent={} dropped={}",
        s.vision.accepted,
        s.vision.rejected_total(),
        age(s.vision.last_accepted),
        s.planner.accepted,
        s.planner.rejected_total(),
        s.operator.accepted,
        s.operator.rejected_total(),
        s.handover.accepted,
        s.handover.rejected_total(),
        s.telemetry_sent,
        s.telemetry_dropped
    );
    let mut counted = *t;
    link.fill_counters(&mut counted);
    println!("counters tick={tick} {}", crate::counters::line(&counted));
}

/// `tandem host-link` arguments.
#[derive(Debug, clap::Args)]
pub struct HostLinkArgs {
    /// IPC options.
    #[command(flatten)]
    pub ipc: IpcArgs,
    /// Stop after this many seconds.
    #[arg(long)]
    pub duration: Option<f64>,
}

/// Run `tandem host-link`.
pub fn run(args: HostLinkArgs) -> Result<()> {
    run_host_link_loop(&args.ipc.config()?, args.duration)
}
