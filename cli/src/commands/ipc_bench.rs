//! `tandem ipc-bench`: vision-to-kernel latency over iceoryx2 and, in the
//! same run, the same transfer over a UDP loopback socket; plus the per-tick
//! cost of polling when nothing is pending.
//!
//! A child process (`tandem ipc-bench-pub`) publishes [`VisionSummary`]s
//! stamped with `CLOCK_MONOTONIC` right before sending; the parent receives
//! them through [`IoxHostLink::poll`] (with its validation) or a non-blocking
//! UDP socket (decoding and the same validation) and records `now − stamp`
//! in an HDR histogram. Two receive modes: `busy` polls continuously (the
//! transport's own latency) and `tick` polls once per 1 ms tick, as the
//! kernel does (adds the wait for the next tick, 0–1 ms).

use crate::commands::IpcArgs;
use anyhow::{bail, Context, Result};
use hdrhistogram::Histogram;
use std::net::UdpSocket;
use std::process::{Child, Command};
use tandem_hal::msg::{HostMessage, VisionSummary};
use tandem_hal::HostLink;
use tandem_hostio::link::validate::{check_vision, Limits};
use tandem_hostio::link::{
    monotonic_now, Channel, Endpoint, HostLinkConfig, IoxHostLink, IpcConfig,
};

/// Transport of a benchmark run.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum Transport {
    /// iceoryx2 shared memory.
    Iox,
    /// UDP over the loopback interface.
    Udp,
}

/// Bytes of an encoded [`VisionSummary`] (the same as its in-memory size).
pub const VISION_BYTES: usize = 56;

/// Little-endian encoding of a vision summary for the UDP comparison.
pub fn encode_vision(v: &VisionSummary) -> [u8; VISION_BYTES] {
    let mut b = [0u8; VISION_BYTES];
    let mut w = Vec::with_capacity(VISION_BYTES);
    w.extend_from_slice(&v.stamp.as_nanos().to_le_bytes());
    w.extend_from_slice(&v.sequence.to_le_bytes());
    w.extend_from_slice(&v.tracked.to_le_bytes());
    w.extend_from_slice(&v.inliers.to_le_bytes());
    w.push(v.moving);
    w.extend_from_slice(&v.reserved);
    for f in [
        v.mean_flow[0],
        v.mean_flow[1],
        v.mean_direction,
        v.coherence,
    ] {
        w.extend_from_slice(&f.to_le_bytes());
    }
    for (d, s) in b.iter_mut().zip(w.iter()) {
        *d = *s;
    }
    b
}

/// Decode [`encode_vision`]; `None` if the length is wrong.
pub fn decode_vision(b: &[u8]) -> Option<VisionSummary> {
    if b.len() != VISION_BYTES {
        return None;
    }
    let u64_at = |i: usize| {
        b.get(i..i + 8)
            .and_then(|s| s.try_into().ok())
            .map(u64::from_le_bytes)
    };
    let u32_at = |i: usize| {
        b.get(i..i + 4)
            .and_then(|s| s.try_into().ok())
            .map(u32::from_le_bytes)
    };
    let f64_at = |i: usize| u64_at(i).map(f64::from_bits);
    Some(VisionSummary {
        stamp: tandem_hal::Instant(u64_at(0)?),
        sequence: u32_at(8)?,
        tracked: u32_at(12)?,
        inliers: u32_at(16)?,
        moving: *b.get(20)?,
        reserved: [*b.get(21)?, *b.get(22)?, *b.get(23)?],
        mean_flow: [f64_at(24)?, f64_at(32)?],
        mean_direction: f64_at(40)?,
        coherence: f64_at(48)?,
    })
}

fn sample(seq: u32) -> VisionSummary {
    VisionSummary {
        stamp: monotonic_now(),
        sequence: seq,
        tracked: 40,
        inliers: 38,
        moving: 1,
        reserved: [0; 3],
        mean_flow: [-100.0, 2.0],
        mean_direction: 2.0f64.atan2(-100.0),
        coherence: 0.95,
    }
}

/// The publisher side (child process).
pub fn run_bench_publisher(
    ipc: &IpcConfig,
    transport: Transport,
    port: u16,
    count: u32,
    period_us: u64,
) -> Result<()> {
    let period = core::time::Duration::from_micros(period_us);
    match transport {
        Transport::Iox => {
            let endpoint = Endpoint::open(ipc, "tandem-bench-pub")?;
            let mut tx = endpoint.sender::<VisionSummary>(Channel::Vision)?;
            let t0 = monotonic_now();
            while tx.service().subscribers() == 0 {
                if monotonic_now().saturating_since(t0).as_secs_f64() > 10.0 {
                    bail!("no subscriber");
                }
                std::thread::sleep(core::time::Duration::from_millis(1));
            }
            std::thread::sleep(core::time::Duration::from_millis(20));
            for seq in 0..count {
                tx.send(&sample(seq))?;
                std::thread::sleep(period);
            }
        }
        Transport::Udp => {
            let sock = UdpSocket::bind("127.0.0.1:0")?;
            sock.connect(("127.0.0.1", port))?;
            std::thread::sleep(core::time::Duration::from_millis(20));
            for seq in 0..count {
                sock.send(&encode_vision(&sample(seq)))?;
                std::thread::sleep(period);
            }
        }
    }
    Ok(())
}

/// Receive mode.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Mode {
    /// Poll continuously.
    Busy,
    /// Poll once per 1 ms tick.
    Tick,
}

/// Result of one run.
#[derive(Debug, Clone)]
pub struct LatencyRun {
    /// Transport.
    pub transport: Transport,
    /// Receive mode.
    pub mode: Mode,
    /// Latencies, ns.
    pub hist: Histogram<u64>,
    /// Messages sent but not received.
    pub lost: u64,
}

fn spawn_publisher(
    ipc: &IpcConfig,
    transport: Transport,
    port: u16,
    count: u32,
    period_us: u64,
) -> Result<Child> {
    let exe = std::env::current_exe().context("locating the tandem binary")?;
    let t = match transport {
        Transport::Iox => "iox",
        Transport::Udp => "udp",
    };
    Command::new(exe)
        .args([
            "ipc-bench-pub",
            "--instance",
            ipc.instance(),
            "--transport",
            t,
            "--port",
            &port.to_string(),
        ])
        .args([
            "--count",
            &count.to_string(),
            "--period-us",
            &period_us.to_string(),
        ])
        .spawn()
        .context("spawning the benchmark publisher")
}

fn run_latency(
    ipc: &IpcConfig,
    link: &mut IoxHostLink,
    transport: Transport,
    mode: Mode,
    count: u32,
    warmup: u32,
    period_us: u64,
) -> Result<LatencyRun> {
    let mut hist = Histogram::<u64>::new_with_bounds(1, 10_000_000_000, 3)?;
    let sock = UdpSocket::bind("127.0.0.1:0")?;
    sock.set_nonblocking(true)?;
    let port = sock.local_addr()?.port();
    let total = count + warmup;
    let mut child = spawn_publisher(ipc, transport, port, total, period_us)?;
    let limits = Limits::default();
    let deadline =
        monotonic_now().as_secs_f64() + 20.0 + f64::from(total) * period_us as f64 * 2e-6;
    let mut received = 0u64;
    let mut buf = [0u8; 256];
    let mut next_tick = monotonic_now();
    let mut child_done: Option<tandem_hal::Instant> = None;
    let mut iterations = 0u64;
    let record = |v: &VisionSummary, hist: &mut Histogram<u64>| {
        let lat = monotonic_now().saturating_since(v.stamp).as_nanos().max(1);
        if v.sequence >= warmup {
            let _ = hist.record(lat);
        }
    };
    loop {
        if mode == Mode::Tick {
            next_tick = next_tick.saturating_add(tandem_hal::Duration::from_millis(1));
            while monotonic_now() < next_tick {
                std::thread::sleep(core::time::Duration::from_micros(50));
            }
        }
        match transport {
            Transport::Iox => loop {
                link.begin_tick();
                match link.poll() {
                    Ok(Some(HostMessage::Vision(v))) => {
                        record(&v, &mut hist);
                        received += 1;
                    }
                    Ok(Some(_)) => {}
                    Ok(None) => break,
                    Err(e) => {
                        log::debug!("bench: {e}");
                        break;
                    }
                }
            },
            Transport::Udp => loop {
                match sock.recv(&mut buf) {
                    Ok(n) => {
                        if let Some(v) = buf.get(..n).and_then(decode_vision) {
                            if check_vision(&v, &limits).is_ok() {
                                record(&v, &mut hist);
                                received += 1;
                            }
                        }
                    }
                    Err(e) if e.kind() == std::io::ErrorKind::WouldBlock => break,
                    Err(e) => return Err(e.into()),
                }
            },
        }
        if received >= u64::from(total) || monotonic_now().as_secs_f64() > deadline {
            break;
        }
        // Once the publisher has exited, drain for 100 ms more, then stop.
        match child_done {
            Some(t) if monotonic_now().saturating_since(t).as_secs_f64() > 0.1 => break,
            Some(_) => {}
            None => {
                iterations += 1;
                if iterations.is_multiple_of(1024) && child.try_wait()?.is_some() {
                    child_done = Some(monotonic_now());
                }
            }
        }
    }
    let _ = child.wait();
    Ok(LatencyRun {
        transport,
        mode,
        hist,
        lost: u64::from(total).saturating_sub(received),
    })
}

/// Per-call cost in ns of `f`, from `batches` batches of `per` calls:
/// (minimum batch, median batch). The median is robust to preemption on a
/// shared machine; the minimum is the cost when nothing interferes.
fn per_call_ns(batches: usize, per: u32, mut f: impl FnMut()) -> (f64, f64) {
    let mut v: Vec<f64> = (0..batches)
        .map(|_| {
            let t0 = monotonic_now();
            for _ in 0..per {
                f();
            }
            monotonic_now().saturating_since(t0).as_nanos() as f64 / f64::from(per)
        })
        .collect();
    v.sort_by(f64::total_cmp);
    (
        v.first().copied().unwrap_or(f64::NAN),
        v.get(v.len() / 2).copied().unwrap_or(f64::NAN),
    )
}

fn empty_poll_cost(link: &mut IoxHostLink) -> (f64, f64) {
    per_call_ns(400, 500, || {
        let _ = std::hint::black_box(link.poll());
    })
}

fn empty_udp_cost() -> Result<(f64, f64)> {
    let sock = UdpSocket::bind("127.0.0.1:0")?;
    sock.set_nonblocking(true)?;
    let mut buf = [0u8; 256];
    Ok(per_call_ns(400, 500, || {
        let _ = std::hint::black_box(sock.recv(&mut buf));
    }))
}

/// Run the whole benchmark and print a Markdown report.
pub fn run_ipc_bench(count: u32, tick_count: u32, period_us: u64) -> Result<()> {
    let instance = format!("bench-{}", std::process::id());
    let ipc = IpcConfig::new(&instance)?;
    let mut link = IoxHostLink::open(&ipc, HostLinkConfig::default())?;
    let (iox_min, iox_empty) = empty_poll_cost(&mut link);
    let (udp_min, udp_empty) = empty_udp_cost()?;
    let warmup = 200;
    let mut runs = Vec::new();
    for (mode, n, p) in [
        (Mode::Busy, count, period_us),
        (Mode::Tick, tick_count, 1_370),
    ] {
        for t in [Transport::Iox, Transport::Udp] {
            runs.push(run_latency(&ipc, &mut link, t, mode, n, warmup, p)?);
        }
    }
    let us = |ns: u64| ns as f64 / 1e3;
    println!(
        "## ipc-bench ({} CPUs online)\n",
        std::thread::available_parallelism()
            .map(|n| n.get())
            .unwrap_or(0)
    );
    println!("Per-tick cost of polling with nothing pending (400 batches of 500 calls):\n");
    println!("| what | median batch, ns/call | best batch, ns/call |\n| --- | ---: | ---: |");
    println!("| `IoxHostLink::poll()` (3 subscribers: operator, planner, vision) | {iox_empty:.0} | {iox_min:.0} |");
    println!("| UDP `recv` on a non-blocking socket (1 socket, `WouldBlock`) | {udp_empty:.0} | {udp_min:.0} |\n");
    println!(
        "Vision-to-kernel latency, publisher stamp to validated message in the receiver (µs):\n"
    );
    println!("| transport | receive | n | lost | median | p99 | p99.9 | max |\n| --- | --- | ---: | ---: | ---: | ---: | ---: | ---: |");
    for r in &runs {
        let h = &r.hist;
        println!(
            "| {:?} | {} | {} | {} | {:.1} | {:.1} | {:.1} | {:.1} |",
            r.transport,
            match r.mode {
                Mode::Busy => "busy poll",
                Mode::Tick => "1 kHz tick",
            },
            h.len(),
            r.lost,
            us(h.value_at_quantile(0.5)),
            us(h.value_at_quantile(0.99)),
            us(h.value_at_quantile(0.999)),
            us(h.max())
        );
    }
    let median = |t: Transport, m: Mode| {
        runs.iter()
            .find(|r| r.transport == t && r.mode == m)
            .map(|r| r.hist.value_at_quantile(0.5) as f64)
            .unwrap_or(f64::NAN)
    };
    println!(
        "\nRatio UDP / iceoryx2: median latency (busy poll) {:.1}×, p99 {:.1}×; empty poll {:.1}×",
        median(Transport::Udp, Mode::Busy) / median(Transport::Iox, Mode::Busy),
        runs.iter()
            .find(|r| r.transport == Transport::Udp && r.mode == Mode::Busy)
            .map(|r| r.hist.value_at_quantile(0.99) as f64)
            .unwrap_or(f64::NAN)
            / runs
                .iter()
                .find(|r| r.transport == Transport::Iox && r.mode == Mode::Busy)
                .map(|r| r.hist.value_at_quantile(0.99) as f64)
                .unwrap_or(f64::NAN),
        udp_empty / iox_empty
    );
    Ok(())
}

/// `tandem ipc-bench` arguments.
#[derive(Debug, clap::Args)]
pub struct IpcBenchArgs {
    /// Messages per busy-poll run.
    #[arg(long, default_value_t = 20_000)]
    pub count: u32,
    /// Messages per 1 kHz-tick run.
    #[arg(long, default_value_t = 2_000)]
    pub tick_count: u32,
    /// Publisher period in the busy-poll runs, µs.
    #[arg(long, default_value_t = 250)]
    pub period_us: u64,
}

/// `tandem ipc-bench-pub` arguments (the publisher half, spawned by `ipc-bench`).
#[derive(Debug, clap::Args)]
pub struct IpcBenchPubArgs {
    /// IPC options.
    #[command(flatten)]
    pub ipc: IpcArgs,
    /// Transport.
    #[arg(long, value_enum)]
    pub transport: Transport,
    /// UDP port of the receiver.
    #[arg(long, default_value_t = 0)]
    pub port: u16,
    /// Messages.
    #[arg(long)]
    pub count: u32,
    /// Period, µs.
    #[arg(long)]
    pub period_us: u64,
}

/// Run `tandem ipc-bench`.
pub fn run(args: IpcBenchArgs) -> Result<()> {
    run_ipc_bench(args.count, args.tick_count, args.period_us)
}

/// Run `tandem ipc-bench-pub`.
pub fn run_pub(args: IpcBenchPubArgs) -> Result<()> {
    run_bench_publisher(
        &args.ipc.config()?,
        args.transport,
        args.port,
        args.count,
        args.period_us,
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn udp_encoding_round_trips() {
        let v = sample(42);
        let b = encode_vision(&v);
        assert_eq!(decode_vision(&b), Some(v));
        assert_eq!(decode_vision(&b[..55]), None);
        assert_eq!(core::mem::size_of::<VisionSummary>(), VISION_BYTES);
    }
}
