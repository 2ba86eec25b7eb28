//! `tandem vision`: the **simulated** camera and tracker as a process. It
//! reads the plant's ground truth (the truth channel, or a built-in motion),
//! renders a frame at the configured rate (30 Hz by default) with
//! [`super::camera`], and publishes one [`VisionSummary`] per frame.
//!
//! When no truth arrives for `truth_timeout` the node publishes nothing, so
//! the kernel's trust module sees the vision go stale — exactly what a
//! crashed camera would look like.

use super::camera::{extrapolate, summarise, CameraConfig, SimCamera, TrackerConfig};
use super::truth::Motion;
use crate::link::{monotonic_now, Channel, Endpoint, IpcConfig};
use anyhow::Result;
use rand::rngs::StdRng;
use rand::SeedableRng;
use serde::Deserialize;
use tandem_hal::msg::PlantTruth;

/// Where the vision node gets the object's motion.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum TruthSource {
    /// The truth channel (the plant simulation or `tandem truth-sim`).
    Service,
    /// A built-in closed-form motion (no other process needed).
    Builtin(Motion),
}

/// The vision node's settings (a TOML file with `[camera]` and `[tracker]`
/// tables, every field optional).
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct VisionConfig {
    /// Frame rate (Hz).
    pub rate_hz: f64,
    /// Truth older than this stops the output (s).
    pub truth_timeout: f64,
    /// The camera.
    pub camera: CameraConfig,
    /// The tracker.
    pub tracker: TrackerConfig,
}

impl Default for VisionConfig {
    fn default() -> Self {
        VisionConfig {
            rate_hz: 30.0,
            truth_timeout: 0.25,
            camera: CameraConfig::default(),
            tracker: TrackerConfig::default(),
        }
    }
}

impl VisionConfig {
    /// Check the values.
    pub fn validate(&self) -> Result<()> {
        anyhow::ensure!(
            self.rate_hz.is_finite() && self.rate_hz > 0.0 && self.rate_hz <= 1000.0,
            "rate_hz must be in (0, 1000]"
        );
        anyhow::ensure!(
            self.truth_timeout.is_finite() && self.truth_timeout > 0.0,
            "truth_timeout must be positive"
        );
        self.camera.validate()?;
        self.tracker.validate()
    }
}

/// Run the vision node until `duration` (if any) or a termination signal.
pub fn run_vision(
    ipc: &IpcConfig,
    config: &VisionConfig,
    source: TruthSource,
    seed: u64,
    duration: Option<f64>,
) -> Result<()> {
    config.validate()?;
    let endpoint = Endpoint::open(ipc, "tandem-vision")?;
    let truth_rx = match source {
        TruthSource::Service => Some(endpoint.receiver::<PlantTruth>(Channel::Truth)?),
        TruthSource::Builtin(_) => None,
    };
    let mut sender = endpoint.sender::<tandem_hal::msg::VisionSummary>(Channel::Vision)?;
    let mut camera = SimCamera::new(config.camera, &config.tracker, StdRng::seed_from_u64(seed))?;
    let dt = 1.0 / config.rate_hz;
    let period = core::time::Duration::from_secs_f64(dt);
    let start = monotonic_now();
    let mut latest: Option<PlantTruth> = None;
    let mut seq = 0u32;
    log::info!(
        "vision (simulated camera): publishing on {} at {} Hz",
        ipc.service_path(Channel::Vision),
        config.rate_hz
    );
    let mut next = start;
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
        }
        let wait = next.saturating_since(monotonic_now());
        if endpoint
            .node()
            .wait(core::time::Duration::from_nanos(wait.as_nanos()))
            .is_err()
        {
            break;
        }
        let now = monotonic_now();
        if let Some(d) = duration {
            if now.saturating_since(start).as_secs_f64() >= d {
                break;
            }
        }
        let truth = match (&truth_rx, source) {
            (Some(rx), _) => {
                while let Some(r) = rx.receive()? {
                    if crate::link::validate::check_header::<PlantTruth>(&r.header).is_ok()
                        && r.payload
                            .object_pose
                            .iter()
                            .chain(r.payload.object_velocity.iter())
                            .chain(r.payload.hand_position.iter())
                            .chain(r.payload.hand_velocity.iter())
                            .all(|v| v.is_finite())
                    {
                        latest = Some(r.payload);
                    }
                }
                match latest {
                    Some(t)
                        if now.saturating_since(t.stamp).as_secs_f64() <= config.truth_timeout =>
                    {
                        t
                    }
                    _ => continue,
                }
            }
            (None, TruthSource::Builtin(m)) => m.truth(start, now, seq),
            (None, TruthSource::Service) => continue,
        };
        let (pose, vel) = extrapolate(&truth, now);
        let frame = camera.observe(&pose, &vel, dt);
        let summary = summarise(&frame.flows, &config.tracker);
        sender.send(&summary.to_message(now, seq))?;
        seq = seq.wrapping_add(1);
    }
    Ok(())
}
