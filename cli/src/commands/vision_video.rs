//! `tandem vision --video FILE`: a recorded clip through the OpenCV vision
//! node (`tools/vision/node.py`: pyramidal L–K flow, forward–backward
//! check, outlier rejection, re-detection; docs/vision.md) and the kernel's
//! co-carry trust stage (the same [`TrustReplay`] as `tandem replay trust`,
//! default settings). Prints one line per summary: sequence, direction,
//! speed, metric velocity, moving, trust, gate.
//!
//! The node runs as a child process: `--python` (default
//! `.venv/bin/python`) with `--node` (default `tools/vision/node.py`), both
//! relative to the current folder unless absolute — run it from the
//! repository's root, where `cargo xtask setup-python` made the venv.

use crate::commands::replay::trust::{TrustReplay, VisionRow};
use crate::io::input_error;
use anyhow::{bail, Context, Result};
use std::io::BufRead;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use tandem_kernel::trust::TrustConfig;

/// One JSON line of `node.py`.
#[derive(Debug, serde::Deserialize)]
struct NodeLine {
    sequence: u32,
    stamp_ns: u64,
    tracked: u32,
    inliers: u32,
    moving: bool,
    mean_flow_px_s: [f64; 2],
    mean_direction: f64,
    coherence: f64,
    velocity_m_s: [f64; 2],
}

/// Run the clip at `video` through the node and the trust stage. `fast`:
/// frames as fast as they are processed (else at the file's rate);
/// `instance`: also publish the summaries on `tandem/<instance>/vision`.
pub fn run_video(
    video: &Path,
    python: &Path,
    node: &Path,
    fast: bool,
    instance: Option<&str>,
) -> Result<()> {
    if !video.is_file() {
        return Err(input_error(format!(
            "--video {}: no such file",
            video.display()
        )));
    }
    if !node.is_file() {
        return Err(input_error(format!(
            "--node {}: no such file (run from the repository's root or give --node)",
            node.display()
        )));
    }
    let mut cmd = Command::new(python);
    cmd.arg(node).arg("--video").arg(video);
    if fast {
        cmd.arg("--fast");
    }
    if let Some(i) = instance {
        cmd.args(["--instance", i]);
    }
    let mut child = cmd
        .stdout(Stdio::piped())
        .stderr(Stdio::inherit())
        .spawn()
        .with_context(|| format!("starting {} {}", python.display(), node.display()))?;
    let stdout = child.stdout.take().context("the node's stdout")?;
    let mut trust = TrustReplay::new(TrustConfig::default())?;
    println!("sequence direction_rad speed_px_s vx_m_s vy_m_s moving trust gate");
    let mut n = 0u64;
    for line in std::io::BufReader::new(stdout).lines() {
        let line = line.context("reading the node's output")?;
        let l: NodeLine = serde_json::from_str(&line)
            .with_context(|| format!("the node printed `{line}`, not a summary"))?;
        let row = VisionRow {
            stamp_ns: l.stamp_ns,
            sequence: l.sequence,
            tracked: l.tracked,
            inliers: l.inliers,
            moving: u8::from(l.moving),
            flow_u: l.mean_flow_px_s[0],
            flow_v: l.mean_flow_px_s[1],
            direction: l.mean_direction,
            coherence: l.coherence,
            arrival_ns: None,
        };
        let mut last = None;
        trust.feed(&row, |r| {
            if r.event == "vision" {
                last = Some(r);
            }
            Ok(())
        })?;
        if let Some(r) = last {
            println!(
                "{} {:.4} {:.2} {:.4} {:.4} {} {:.4} {}",
                l.sequence,
                l.mean_direction,
                l.mean_flow_px_s[0].hypot(l.mean_flow_px_s[1]),
                l.velocity_m_s[0],
                l.velocity_m_s[1],
                u8::from(l.moving),
                r.trust,
                if r.gate_open == 1 { "open" } else { "closed" }
            );
        }
        n += 1;
    }
    let status = child.wait().context("waiting for the node")?;
    if !status.success() {
        let code = status.code().unwrap_or(1);
        if code == 2 {
            return Err(input_error(format!(
                "the vision node refused the input (exit {code})"
            )));
        }
        bail!("the vision node failed (exit {code})");
    }
    log::info!("vision --video: {n} summaries");
    Ok(())
}

/// The default interpreter: the repository's venv.
pub fn default_python() -> PathBuf {
    PathBuf::from(".venv/bin/python")
}

/// The default node script.
pub fn default_node() -> PathBuf {
    PathBuf::from("tools/vision/node.py")
}
