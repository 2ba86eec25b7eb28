//! `tandem vision`: the **simulated** camera and tracker as a process. It
//! reads the plant's ground truth (the truth channel, or a built-in motion),
//! renders a frame at the configured rate (30 Hz by default) with
//! [`tandem_sim::camera`], and publishes one [`tandem_hal::msg::VisionSummary`] per frame.
//!
//! With `[vision] source = "pixels"` in the session's scenario the frames
//! are instead rendered from the truth and tracked by the OpenCV node,
//! `tools/vision/node.py --poses`, a child of this process
//! ([`tandem_sim::pixel_camera`]); the summaries it answers are published
//! here. A frame slot that comes while the node is still busy is skipped.
//!
//! When no truth arrives for `truth_timeout` the node publishes nothing, so
//! the kernel's trust module sees the vision go stale — exactly what a
//! crashed camera would look like.

use super::truth_sim::Motion;
use crate::commands::IpcArgs;
use anyhow::Result;
use rand::rngs::StdRng;
use rand::SeedableRng;
use std::path::PathBuf;
use tandem_hal::msg::PlantTruth;
use tandem_hostio::link::{monotonic_now, Channel, Endpoint, IpcConfig};
use tandem_sim::camera::{extrapolate, summarise, SimCamera, TruthHistory, VisionConfig};

/// Where the vision node gets the object's motion.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum TruthSource {
    /// The truth channel (the plant simulation or `tandem truth-sim`).
    Service,
    /// A built-in closed-form motion (no other process needed).
    Builtin(Motion),
}

/// The nice value of the pixel camera's processes (when permitted).
pub const PIXEL_NICE: i32 = -10;

/// The pixel camera of a session: the plant's start `[x, y]`, the
/// renderer's seed and the folder for the sample frames.
#[derive(Debug, Clone)]
pub struct PixelSession {
    /// The plant's start `[x, y]` (m).
    pub start: [f64; 2],
    /// The renderer's seed.
    pub seed: u64,
    /// Where the node writes its sample frames.
    pub frames: Option<PathBuf>,
}

/// Run the vision node until `duration` (if any) or a termination signal.
pub fn run_vision(
    ipc: &IpcConfig,
    config: &VisionConfig,
    source: TruthSource,
    seed: u64,
    duration: Option<f64>,
    pixels: Option<&PixelSession>,
) -> Result<()> {
    config.validate()?;
    let mut pixel_camera = match (config.source, pixels) {
        (tandem_sim::pixel_camera::VisionSource::Pixels, Some(p)) => {
            Some(tandem_sim::pixel_camera::PixelCamera::spawn(
                config,
                p.start,
                p.seed,
                p.frames.as_deref(),
            )?)
        }
        (tandem_sim::pixel_camera::VisionSource::Pixels, None) => anyhow::bail!(
            "source = \"pixels\" needs --session FILE (the plant's start and the scenario's seed)"
        ),
        _ => None,
    };
    if let Some(cam) = &pixel_camera {
        // The frames must keep up in real time on a loaded machine: the
        // node and this process get a larger share of the CPU (nice −10)
        // when permitted, as the kernel gets SCHED_FIFO.
        for pid in [0, cam.pid()] {
            let s = tandem_hostio::rt::set_nice(pid, PIXEL_NICE);
            if !s.applied {
                eprintln!("vision (pixels): {} refused: {}", s.name, s.detail);
            }
        }
    }
    let endpoint = Endpoint::open(ipc, "tandem-vision")?;
    // After the iceoryx2 node (which installs its own handler): ours chains to it.
    let stop = crate::session::stop_flag()?;
    let truth_rx = match source {
        TruthSource::Service => Some(endpoint.receiver::<PlantTruth>(Channel::Truth)?),
        TruthSource::Builtin(_) => None,
    };
    let mut sender = endpoint.sender::<tandem_hal::msg::VisionSummary>(Channel::Vision)?;
    let mut camera = SimCamera::new(config.camera, &config.tracker, StdRng::seed_from_u64(seed))?;
    let dt = 1.0 / config.rate_hz;
    let period = core::time::Duration::from_secs_f64(dt);
    let start = monotonic_now();
    let mut history = TruthHistory::new();
    let mut seq = 0u32;
    log::info!(
        "vision (simulated camera): publishing on {} at {} Hz",
        ipc.service_path(Channel::Vision),
        config.rate_hz
    );
    let mut next = start;
    // The pixel camera's figures, logged at the end: summaries sent, frame
    // slots skipped while the node was busy, the longest gap between two
    // summaries (s).
    let (mut sent, mut skipped, mut max_gap, mut last_sent) = (0u64, 0u64, 0.0f64, None);
    loop {
        // Fixed-rate schedule: frame k is due at start + k·Δt. A late frame
        // is never caught up (a camera does not deliver frames in bursts,
        // and a burst would give the trust gate extra confirmations): the
        // next frame is the next slot after now.
        let p = period.as_nanos() as u64;
        next = next.saturating_add(tandem_hal::Duration::from_nanos(p));
        let late = monotonic_now().saturating_since(next).as_nanos();
        if late > 0 {
            next = next.saturating_add(tandem_hal::Duration::from_nanos((late / p + 1) * p));
            skipped += late / p + 1;
        }
        let wait = next.saturating_since(monotonic_now());
        if endpoint
            .node()
            .wait(core::time::Duration::from_nanos(wait.as_nanos()))
            .is_err()
            || stop.load(std::sync::atomic::Ordering::Relaxed)
        {
            break;
        }
        let now = monotonic_now();
        if let Some(d) = duration {
            if now.saturating_since(start).as_secs_f64() >= d {
                break;
            }
        }
        // The frame shows the scene at its exposure instant, the slot `next`
        // of the camera's clock, however late this process woke: a busy
        // host delays a camera's frames, it does not move its exposures
        // (irregular exposures of a shake would give the trust gate
        // confirmations that the shake does not).
        let exposure = next;
        let (pose, vel) = match (&truth_rx, source) {
            (Some(rx), _) => {
                while let Some(r) = rx.receive()? {
                    if tandem_hostio::link::validate::check_header::<PlantTruth>(&r.header).is_ok()
                        && r.payload
                            .object_pose
                            .iter()
                            .chain(r.payload.object_velocity.iter())
                            .chain(r.payload.hand_position.iter())
                            .chain(r.payload.hand_velocity.iter())
                            .all(|v| v.is_finite())
                    {
                        history.push(r.payload);
                    }
                }
                match history.latest() {
                    Some(t)
                        if exposure.saturating_since(t.stamp).as_secs_f64()
                            <= config.truth_timeout =>
                    {
                        match history.at(exposure) {
                            Some(pv) => pv,
                            None => continue,
                        }
                    }
                    _ => continue,
                }
            }
            (None, TruthSource::Builtin(m)) => {
                extrapolate(&m.truth(start, exposure, seq), exposure)
            }
            (None, TruthSource::Service) => continue,
        };
        if let Some(cam) = pixel_camera.as_mut() {
            // The node answers with the summary of the flow into this frame
            // (none for the first); the stamp is the frame's time.
            match cam.frame(exposure, [pose[0], pose[1], pose[3]]) {
                Ok(Some(msg)) => {
                    sender.send(&msg)?;
                    let t = monotonic_now();
                    if let Some(l) = last_sent {
                        max_gap = max_gap.max(t.saturating_since(l).as_secs_f64());
                    }
                    last_sent = Some(t);
                    sent += 1;
                }
                Ok(None) => {}
                // A stop signal reached the node too (the session's group).
                Err(_) if stop.load(std::sync::atomic::Ordering::Relaxed) => break,
                Err(e) => return Err(e),
            }
            continue;
        }
        let frame = camera.observe(&pose, &vel, dt);
        let summary = summarise(&frame.flows, &config.tracker);
        sender.send(&summary.to_message(exposure, seq))?;
        seq = seq.wrapping_add(1);
    }
    if let Some(cam) = &pixel_camera {
        let mut ms = cam.process_ms.clone();
        ms.sort_by(f64::total_cmp);
        let q = |f: f64| {
            ms.get(((ms.len() as f64 - 1.0) * f).round() as usize)
                .copied()
                .unwrap_or(f64::NAN)
        };
        // To the vision log of a session (whose children log warnings only).
        eprintln!(
            "vision (pixels): {sent} summaries, {skipped} frame slots skipped while the node was busy, \
             longest gap {:.0} ms; node frame-to-summary {:.1} ms median, {:.1} ms p95",
            max_gap * 1e3,
            q(0.5),
            q(0.95)
        );
    }
    Ok(())
}

/// `tandem vision` arguments.
#[derive(Debug, clap::Args)]
pub struct VisionArgs {
    /// IPC options.
    #[command(flatten)]
    pub ipc: IpcArgs,
    /// TOML file with `rate_hz`, `truth_timeout`, `[camera]`, `[tracker]` (all optional).
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Frame rate, Hz (overrides the file).
    #[arg(long)]
    pub rate: Option<f64>,
    /// Pixel noise σ, px (overrides the file).
    #[arg(long)]
    pub noise_px: Option<f64>,
    /// Probability a point is not tracked (overrides the file).
    #[arg(long)]
    pub drop_prob: Option<f64>,
    /// Probability a point is an outlier (overrides the file).
    #[arg(long)]
    pub outlier_prob: Option<f64>,
    /// Use a built-in motion instead of the truth channel.
    #[arg(long, value_enum)]
    pub builtin_motion: Option<crate::commands::truth_sim::MotionKind>,
    /// Random seed.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Stop after this many seconds.
    #[arg(long)]
    pub duration: Option<f64>,
    /// Use the camera (`[vision]`) and seed of a session's scenario (see [`crate::session`]).
    #[command(flatten)]
    pub session: crate::session::SessionArgs,
    /// Instead of the simulated camera: run this video file through the
    /// OpenCV vision node (`--node`) and the kernel's trust stage, print one
    /// line per summary (with --instance, also publish the summaries).
    #[arg(long)]
    pub video: Option<PathBuf>,
    /// --video: the Python interpreter (default `.venv/bin/python`).
    #[arg(long, requires = "video")]
    pub python: Option<PathBuf>,
    /// --video: the vision node script (default `tools/vision/node.py`).
    #[arg(long, requires = "video")]
    pub node: Option<PathBuf>,
    /// --video: process frames as fast as possible instead of at the file's rate.
    #[arg(long, requires = "video")]
    pub fast: bool,
    /// With a scenario of `[vision] source = "pixels"`: write the node's
    /// sample frames (tracked points and flow arrows) to this folder.
    #[arg(long, requires = "session")]
    pub frames: Option<PathBuf>,
}

/// Run `tandem vision`.
pub fn run(args: VisionArgs) -> Result<()> {
    let VisionArgs {
        ipc,
        config,
        rate,
        noise_px,
        drop_prob,
        outlier_prob,
        builtin_motion,
        seed,
        duration,
        session,
        video,
        python,
        node,
        fast,
        frames,
    } = args;
    if let Some(v) = video {
        return super::vision_video::run_video(
            &v,
            &python.unwrap_or_else(super::vision_video::default_python),
            &node.unwrap_or_else(super::vision_video::default_node),
            fast,
            ipc.instance.as_deref(),
        );
    }
    let scenario = session.load()?;
    let pixels = scenario.as_ref().map(|s| PixelSession {
        start: [s.plant.start[0], s.plant.start[1]],
        seed: s.seed,
        frames,
    });
    let mut seed = seed;
    let mut cfg = match (config, &scenario) {
        (Some(p), _) => {
            let text = std::fs::read_to_string(&p)
                .map_err(|e| anyhow::anyhow!("reading {}: {e}", p.display()))?;
            toml::from_str(&text).map_err(|e| anyhow::anyhow!("{}: {e}", p.display()))?
        }
        (None, Some(s)) => {
            // The in-process camera's seed, so both runs see alike noise.
            seed = s.seed ^ 0x5eed_c0de;
            s.vision
                .ok_or_else(|| anyhow::anyhow!("scenario `{}` has no [vision] section", s.name))?
        }
        (None, None) => VisionConfig::default(),
    };
    if let Some(r) = rate {
        cfg.rate_hz = r;
    }
    if let Some(n) = noise_px {
        cfg.camera.noise_px = n;
    }
    if let Some(d) = drop_prob {
        cfg.camera.drop_prob = d;
    }
    if let Some(o) = outlier_prob {
        cfg.camera.outlier_prob = o;
    }
    let source = match builtin_motion {
        Some(kind) => TruthSource::Builtin(Motion {
            kind,
            heading: core::f64::consts::PI,
            ..Motion::default()
        }),
        None => TruthSource::Service,
    };
    run_vision(
        &ipc.config()?,
        &cfg,
        source,
        seed,
        duration,
        pixels.as_ref(),
    )
}
