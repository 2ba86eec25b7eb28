//! Small processes around the host link: a telemetry viewer, a fault
//! injector for tests, and a stand-alone kernel-side loop.

use crate::link::{
    monotonic_now, Channel, Endpoint, HostLinkConfig, IoxHostLink, IpcConfig, WireHeader,
};
use anyhow::{bail, Result};
use tandem_hal::msg::{HostMessage, Telemetry, VisionSummary, TELEMETRY_VERSION};
use tandem_hal::{Duration, HostLink, Instant};

/// Print telemetry as it arrives; stop after `count` samples (success) or
/// when nothing arrived for `timeout` seconds (failure).
pub fn run_telemetry_viewer(
    ipc: &IpcConfig,
    count: Option<u64>,
    timeout: f64,
    every: u64,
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
            if crate::link::validate::check_header::<Telemetry>(&r.header).is_err() {
                log::warn!("telemetry with a foreign header ignored: {:?}", r.header);
                continue;
            }
            let t = r.payload;
            if got % every == 0 {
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

/// The scripted faults of [`run_inject_vision_faults`]: a label, a header
/// and a summary, sent 5 ms apart.
pub fn vision_fault_script(base: Instant) -> Vec<(&'static str, WireHeader, VisionSummary)> {
    let good = |seq: u32, ms: u64| VisionSummary {
        stamp: base.saturating_add(Duration::from_millis(ms)),
        sequence: seq,
        tracked: 40,
        inliers: 38,
        moving: 1,
        reserved: [0; 3],
        mean_flow: [-100.0, 2.0],
        mean_direction: 2.0f64.atan2(-100.0),
        coherence: 0.95,
    };
    let h = WireHeader::of::<VisionSummary>();
    let with = |seq, ms, f: fn(&mut VisionSummary)| {
        let mut v = good(seq, ms);
        f(&mut v);
        v
    };
    let mut bad_header = h;
    bad_header.layout += 1;
    vec![
        ("good", h, good(0, 1)),
        ("good", h, good(1, 2)),
        (
            "non-finite flow",
            h,
            with(2, 3, |v| v.mean_flow[0] = f64::NAN),
        ),
        ("direction 4 rad", h, with(3, 4, |v| v.mean_direction = 4.0)),
        ("inliers > tracked", h, with(4, 5, |v| v.inliers = 41)),
        ("duplicate sequence", h, good(4, 6)),
        ("stamp backwards", h, good(5, 0)),
        ("layout mismatch", bad_header, good(6, 7)),
        ("good", h, good(6, 8)),
        ("sequence gap", h, good(9, 9)),
        ("good", h, good(10, 10)),
        (
            "non-zero padding",
            h,
            with(11, 11, |v| v.reserved = [1, 0, 0]),
        ),
        ("stamp in future", h, good(12, 5_000)),
        ("good", h, good(13, 12)),
    ]
}

/// Publish [`vision_fault_script`] once a subscriber is attached.
pub fn run_inject_vision_faults(ipc: &IpcConfig, wait_s: f64) -> Result<()> {
    let endpoint = Endpoint::open(ipc, "tandem-inject")?;
    let mut tx = endpoint.sender::<VisionSummary>(Channel::Vision)?;
    let start = monotonic_now();
    while tx.service().subscribers() == 0 {
        if monotonic_now().saturating_since(start).as_secs_f64() > wait_s {
            bail!(
                "no subscriber on {} after {wait_s} s",
                ipc.service_path(Channel::Vision)
            );
        }
        std::thread::sleep(core::time::Duration::from_millis(5));
    }
    // Stamps a little in the past, so that "now + 5 s" is in the future and
    // the rest are recent.
    let base = monotonic_now();
    for (label, header, v) in vision_fault_script(base) {
        std::thread::sleep(core::time::Duration::from_millis(5));
        tx.send_with_header(header, &v)?;
        println!("inject: sent {label} (sequence {})", v.sequence);
    }
    std::thread::sleep(core::time::Duration::from_millis(50));
    Ok(())
}

/// A stand-alone kernel-side loop: open the host link, poll it every 1 ms,
/// publish a minimal telemetry sample per tick, print the counters once per
/// second, for `duration` seconds (or until a signal).
pub fn run_host_link_loop(ipc: &IpcConfig, duration: Option<f64>) -> Result<()> {
    let mut link = IoxHostLink::open(ipc, HostLinkConfig::default())?;
    let start = monotonic_now();
    let mut tick = 0u64;
    let mut mode = 0u8;
    let mut last_print = start;
    let mut rejects = 0u32;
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
        loop {
            match link.poll() {
                Ok(Some(HostMessage::Plan(p))) if p.mode != 255 => mode = p.mode,
                Ok(Some(_)) => {}
                Ok(None) => break,
                Err(crate::link::LinkError::Rejected { .. }) => rejects = rejects.saturating_add(1),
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
        tick += 1;
        if now.saturating_since(last_print).as_secs_f64() >= 1.0 {
            last_print = now;
            let s = link.stats();
            let age = |c: Option<Instant>| {
                c.map(|a| format!("{:.0}", now.saturating_since(a).as_secs_f64() * 1e3))
                    .unwrap_or_else(|| "-".into())
            };
            println!(
                "host-link tick={tick} vision={}/{} (age {} ms) planner={}/{} operator={}/{} telemetry sent={} dropped={}",
                s.vision.accepted,
                s.vision.rejected_total(),
                age(s.vision.last_accepted),
                s.planner.accepted,
                s.planner.rejected_total(),
                s.operator.accepted,
                s.operator.rejected_total(),
                s.telemetry_sent,
                s.telemetry_dropped
            );
        }
    }
    Ok(())
}
