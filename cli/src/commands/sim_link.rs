//! `tandem sim-link`: the real kernel and the simulated plant
//! ([`tandem_sim::inproc::Simulation`]) paced in real time at 1 kHz, with the
//! iceoryx2 host link in front of the kernel: vision, planner and operator
//! messages from other processes reach `Kernel::tick`, the kernel's
//! telemetry is published every tick, and the plant's ground truth is
//! published at 200 Hz for `tandem vision`'s simulated camera.
//!
//! Clocks: the other processes stamp with `CLOCK_MONOTONIC`; the kernel runs
//! on the plant's clock, which starts at 0 with this process and advances
//! 1 ms per tick. Stamps of messages passed to the kernel are mapped onto the
//! kernel's clock (`stamp − t₀`, t₀ the monotonic time of tick 0); the host
//! link validates them on the monotonic clock first.

use crate::commands::IpcArgs;
use anyhow::Result;
use tandem_hal::msg::{HostMessage, PlantTruth};
use tandem_hal::{Duration, HostLink, Instant};
use tandem_hostio::link::{
    monotonic_now, Channel, HostLinkConfig, IoxHostLink, IpcConfig, LinkError,
};
use tandem_kernel::{GantryConfig, KernelConfig};
use tandem_sim::inproc::Simulation;
use tandem_sim::plant::PlantParams;
use tandem_sim::scenario::default_human;

/// Run the paced simulation for `seconds`, printing one status line per second.
pub fn run_sim_link(ipc: &IpcConfig, seconds: f64, seed: u64) -> Result<()> {
    let cfg = KernelConfig {
        auto_enable: true,
        ..KernelConfig::default()
    };
    let mut sim = Simulation::new(
        cfg,
        GantryConfig::default(),
        PlantParams::default(),
        default_human(),
        seed,
    )?;
    sim.record_every = 0;
    let mut link = IoxHostLink::open(ipc, HostLinkConfig::default())?;
    let mut truth_tx = link.endpoint().sender::<PlantTruth>(Channel::Truth)?;
    let t0 = monotonic_now();
    let ticks = (seconds / tandem_kernel::TICK_PERIOD_S).round() as u64;
    let mut next = t0;
    let mut link_rejects = 0u32;
    let mut truth_seq = 0u32;
    for tick in 0..ticks {
        next = next.saturating_add(Duration::from_millis(1));
        link.begin_tick();
        for _ in 0..32 {
            match link.poll() {
                Ok(Some(m)) => sim.send(restamp(m, t0)),
                Ok(None) => break,
                Err(LinkError::Rejected { .. }) => link_rejects = link_rejects.saturating_add(1),
                Err(e) => {
                    log::warn!("sim-link: {e}");
                    break;
                }
            }
        }
        sim.step();
        let mut t = *sim.kernel.telemetry();
        t.host_rejects = t.host_rejects.saturating_add(link_rejects);
        link.publish(&t)?;
        if tick % 5 == 0 {
            let (p, v) = (sim.plant.pose(), sim.plant.velocity());
            let truth = PlantTruth {
                stamp: monotonic_now(),
                sequence: truth_seq,
                reserved: 0,
                object_pose: p,
                object_velocity: v,
                hand_position: [p[0], p[1], p[2]],
                hand_velocity: [v[0], v[1], v[2]],
            };
            truth_tx.send(&truth)?;
            truth_seq = truth_seq.wrapping_add(1);
        }
        if tick % 1000 == 999 {
            let s = link.stats();
            let last = sim.kernel.last_vision().map(|v| v.sequence);
            println!(
                "sim-link t={:.1} s state={} x={:.3} vision accepted={} kernel_last_vision_seq={} planner accepted={} rejects={} telemetry sent={}",
                sim.plant.time(),
                t.state,
                sim.plant.pose()[0],
                s.vision.accepted,
                last.map(|q| q.to_string()).unwrap_or_else(|| "-".into()),
                s.planner.accepted,
                s.rejected_total(),
                s.telemetry_sent
            );
        }
        while monotonic_now() < next {
            std::thread::sleep(core::time::Duration::from_micros(100));
        }
    }
    Ok(())
}

/// Map a message's stamp from the monotonic clock onto the kernel's clock.
fn restamp(m: HostMessage, t0: Instant) -> HostMessage {
    let map = |s: Instant| Instant(s.as_nanos().saturating_sub(t0.as_nanos()));
    match m {
        HostMessage::Vision(mut v) => {
            v.stamp = map(v.stamp);
            HostMessage::Vision(v)
        }
        HostMessage::Plan(mut p) => {
            p.stamp = map(p.stamp);
            HostMessage::Plan(p)
        }
        other => other,
    }
}

/// `tandem sim-link` arguments.
#[derive(Debug, clap::Args)]
pub struct SimLinkArgs {
    /// IPC options.
    #[command(flatten)]
    pub ipc: IpcArgs,
    /// Duration, s.
    #[arg(long, default_value_t = 10.0)]
    pub seconds: f64,
    /// Seed of the sensor noise.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
}

/// Run `tandem sim-link`.
pub fn run(args: SimLinkArgs) -> anyhow::Result<()> {
    run_sim_link(&args.ipc.config()?, args.seconds, args.seed)
}
