//! The camera from pixels (`[vision] source = "pixels"`): rendered 8-bit
//! frames through the OpenCV Lucas–Kanade node, `tools/vision/node.py
//! --poses` (docs/vision.md), as a child process driven over pipes.
//!
//! For every frame this side writes one line `T_NS X Y YAW` — the frame's
//! kernel-clock time and the partner's hands in the world, taken from the
//! plant's state (in process) or its truth channel (`tandem vision
//! --session`) — and reads back exactly one JSON line: the summary of the
//! flow between the previous frame and this one (none for the first). The
//! renderer places the object in the hands (its centre 0.2 m beyond them,
//! as the renderer's own motions do): the camera sees what the partner
//! carries, the way the point-level camera watches the hands, so a robot
//! that holds still (a closed gate) does not hide the partner's motion.
//!
//! The exchange is in lock step, so a run in process is reproducible; the
//! node ends at the end of its input, which is closed when the camera is
//! dropped (it is killed if it has not ended 2 s later).

use crate::camera::{FlowSummary, VisionConfig};
use anyhow::{anyhow, bail, Context, Result};
use serde::Deserialize;
use std::io::{BufRead, BufReader, Write};
use std::path::{Path, PathBuf};
use std::process::{Child, ChildStdin, ChildStdout, Command, Stdio};
use tandem_hal::msg::VisionSummary;
use tandem_hal::Instant;

/// Where the summaries come from.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum VisionSource {
    /// The point-level simulated tracker ([`crate::camera`], no images).
    #[default]
    Points,
    /// Rendered frames through the OpenCV node (this module).
    Pixels,
}

/// `[vision.pixels]`: the rendered camera and the node's tracker.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct PixelConfig {
    /// Image width (px).
    pub width: u32,
    /// Image height (px).
    pub height: u32,
    /// Focal length f_x = f_y (px).
    pub fx: f64,
    /// Points the node tracks.
    pub points: u32,
    /// The camera's `[x, y]` over the table relative to the plant's start
    /// pose (m); 0.2 m along +y centres the view on the held object.
    pub camera_offset: [f64; 2],
    /// Every this many summaries the node writes the frame with its points
    /// and flow arrows to the report (`frames/`); 0: none.
    pub save_every: u32,
}

impl Default for PixelConfig {
    fn default() -> Self {
        PixelConfig {
            width: 320,
            height: 240,
            fx: 300.0,
            points: 200,
            camera_offset: [0.0, 0.2],
            save_every: 30,
        }
    }
}

impl PixelConfig {
    /// Check the values (the message names the key).
    pub fn validate(&self) -> Result<()> {
        if !(16..=8192).contains(&self.width) || !(16..=8192).contains(&self.height) {
            bail!(
                "pixels.width, pixels.height = {} × {}: must be within 16..8192",
                self.width,
                self.height
            );
        }
        if !(self.fx.is_finite() && self.fx >= 1.0 && self.fx <= 1e5) {
            bail!("pixels.fx = {}: must be within [1, 1e5] px", self.fx);
        }
        if !(1..=10_000).contains(&self.points) {
            bail!("pixels.points = {}: must be within 1..10000", self.points);
        }
        if !self
            .camera_offset
            .iter()
            .all(|v| v.is_finite() && v.abs() <= 100.0)
        {
            bail!(
                "pixels.camera_offset = {:?}: must be finite, within ±100 m",
                self.camera_offset
            );
        }
        Ok(())
    }
}

/// The Python interpreter and `node.py`: `TANDEM_PYTHON` and
/// `TANDEM_VISION_NODE` when set, else `.venv/bin/python` and
/// `tools/vision/node.py` in the first folder above the current one (or
/// above the running executable) that has them.
pub fn locate() -> Result<(PathBuf, PathBuf)> {
    let mut starts: Vec<PathBuf> = Vec::new();
    if let Ok(d) = std::env::current_dir() {
        starts.push(d);
    }
    if let Some(d) = std::env::current_exe()
        .ok()
        .and_then(|e| e.parent().map(Path::to_path_buf))
    {
        starts.push(d);
    }
    let find = |rel: &str| {
        starts
            .iter()
            .flat_map(|s| s.ancestors())
            .map(|a| a.join(rel))
            .find(|p| p.is_file())
    };
    let node = match std::env::var_os("TANDEM_VISION_NODE") {
        Some(p) => {
            let p = PathBuf::from(p);
            if !p.is_file() {
                bail!("TANDEM_VISION_NODE={}: no such file", p.display());
            }
            p
        }
        None => find("tools/vision/node.py").ok_or_else(|| {
            anyhow!(
                "the vision node tools/vision/node.py is not in any folder above {} \
                 (run from the repository or set TANDEM_VISION_NODE)",
                starts
                    .first()
                    .map_or_else(String::new, |s| s.display().to_string())
            )
        })?,
    };
    let python = match std::env::var_os("TANDEM_PYTHON") {
        Some(p) => PathBuf::from(p),
        None => {
            let root = node.parent().and_then(Path::parent).and_then(Path::parent);
            let venv = root.map(|r| r.join(".venv/bin/python"));
            match venv.filter(|p| p.exists()) {
                Some(p) => p,
                None => bail!(
                    "no Python for the vision node: .venv/bin/python is missing next to {} \
                     (run `cargo xtask setup-python`, or set TANDEM_PYTHON)",
                    node.display()
                ),
            }
        }
    };
    Ok((python, node))
}

/// [`locate`], then check that the interpreter has the node's packages
/// (OpenCV's `cv2` and numpy): the error says what is missing and how to
/// install it.
pub fn check_node() -> Result<(PathBuf, PathBuf)> {
    let (python, node) = locate()?;
    let out = Command::new(&python)
        .args(["-c", "import cv2, numpy"])
        .stdin(Stdio::null())
        .output()
        .with_context(|| {
            format!(
                "the vision node's Python {} cannot be started (run `cargo xtask setup-python`, or set TANDEM_PYTHON)",
                python.display()
            )
        })?;
    if !out.status.success() {
        let err = String::from_utf8_lossy(&out.stderr);
        bail!(
            "the vision node's Python {} lacks OpenCV or numpy ({}): run `cargo xtask setup-python`",
            python.display(),
            err.lines().last().unwrap_or("no message").trim()
        );
    }
    Ok((python, node))
}

/// One JSON line of `node.py --poses`.
#[derive(Debug, Deserialize)]
struct NodeLine {
    frame: u64,
    sequence: Option<u32>,
    tracked: Option<u32>,
    inliers: Option<u32>,
    moving: Option<bool>,
    mean_flow_px_s: Option<[f64; 2]>,
    mean_direction: Option<f64>,
    coherence: Option<f64>,
    process_ms: Option<f64>,
}

/// The node as a child process.
pub struct PixelCamera {
    child: Child,
    stdin: Option<ChildStdin>,
    stdout: BufReader<ChildStdout>,
    frames: u64,
    line: String,
    /// Frame-to-summary time of the node per summary (ms), as it measured it.
    pub process_ms: Vec<f64>,
}

impl PixelCamera {
    /// Start the node for `config` (its `rate_hz` and `[vision.pixels]`),
    /// the camera over `start` (the plant's start `[x, y]`) plus the
    /// offset; `frames`: the folder for the sample frames.
    pub fn spawn(
        config: &VisionConfig,
        start: [f64; 2],
        seed: u64,
        frames: Option<&Path>,
    ) -> Result<Self> {
        let p = &config.pixels;
        p.validate()?;
        let (python, node) = locate()?;
        let mut cmd = Command::new(&python);
        cmd.arg(&node)
            .arg("--poses")
            .args(["--rate", &config.rate_hz.to_string()])
            .args(["--width", &p.width.to_string()])
            .args(["--height", &p.height.to_string()])
            .args(["--fx", &p.fx.to_string()])
            .args(["--points", &p.points.to_string()])
            .args(["--seed", &(seed % (1 << 32)).to_string()])
            .arg(format!(
                "--camera-xy={},{}",
                start[0] + p.camera_offset[0],
                start[1] + p.camera_offset[1]
            ));
        if let (Some(dir), true) = (frames, p.save_every > 0) {
            cmd.arg("--save-frames")
                .arg(dir)
                .args(["--save-every", &p.save_every.to_string()]);
        }
        let mut child = cmd
            .stdin(Stdio::piped())
            .stdout(Stdio::piped())
            .stderr(Stdio::inherit())
            .spawn()
            .with_context(|| {
                format!(
                    "starting the vision node: {} {} (run `cargo xtask setup-python`, or set TANDEM_PYTHON)",
                    python.display(),
                    node.display()
                )
            })?;
        let stdin = child.stdin.take();
        let stdout = child
            .stdout
            .take()
            .map(BufReader::new)
            .ok_or_else(|| anyhow!("the vision node has no stdout"))?;
        Ok(PixelCamera {
            child,
            stdin,
            stdout,
            frames: 0,
            line: String::new(),
            process_ms: Vec::new(),
        })
    }

    /// The node's process ID.
    pub fn pid(&self) -> u32 {
        self.child.id()
    }

    /// Frame at kernel time `at` of the hands at `hands` (`[x, y, yaw]`):
    /// the node's summary, none for the first frame.
    pub fn frame(&mut self, at: Instant, hands: [f64; 3]) -> Result<Option<VisionSummary>> {
        if !hands.iter().all(|v| v.is_finite()) {
            bail!(
                "vision node: frame {}: the hands' pose {hands:?} is not finite",
                self.frames
            );
        }
        let k = self.frames;
        let stdin = self
            .stdin
            .as_mut()
            .ok_or_else(|| anyhow!("vision node: closed"))?;
        let sent = writeln!(
            stdin,
            "{} {:.9} {:.9} {:.9}",
            at.as_nanos(),
            hands[0],
            hands[1],
            hands[2]
        )
        .and_then(|()| stdin.flush());
        self.line.clear();
        let read = self.stdout.read_line(&mut self.line);
        if sent.is_err() || !matches!(read, Ok(n) if n > 0) {
            let status = self.child.try_wait().ok().flatten();
            bail!(
                "the vision node (node.py --poses) ended before answering frame {k} ({}; its message, if any, is in its stderr)",
                status.map_or_else(|| "still running".to_owned(), |s| s.to_string())
            );
        }
        self.frames += 1;
        let l: NodeLine = serde_json::from_str(self.line.trim())
            .with_context(|| format!("vision node: frame {k}: bad line {:?}", self.line.trim()))?;
        if l.frame != k {
            bail!("vision node: answered frame {} for frame {k}", l.frame);
        }
        let Some(sequence) = l.sequence else {
            return Ok(None);
        };
        let get = || -> Option<FlowSummary> {
            Some(FlowSummary {
                tracked: l.tracked?,
                inliers: l.inliers?,
                mean_flow: l.mean_flow_px_s?,
                mean_direction: l.mean_direction?,
                coherence: l.coherence?,
                moving: l.moving?,
            })
        };
        let s =
            get().ok_or_else(|| anyhow!("vision node: frame {k}: a summary field is missing"))?;
        if let Some(ms) = l.process_ms {
            self.process_ms.push(ms);
        }
        Ok(Some(s.to_message(at, sequence)))
    }
}

impl Drop for PixelCamera {
    fn drop(&mut self) {
        // End of input: the node's loop ends and it exits.
        self.stdin = None;
        let deadline = std::time::Instant::now() + std::time::Duration::from_secs(2);
        loop {
            match self.child.try_wait() {
                Ok(Some(_)) | Err(_) => return,
                Ok(None) if std::time::Instant::now() >= deadline => break,
                Ok(None) => std::thread::sleep(std::time::Duration::from_millis(10)),
            }
        }
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_source_and_the_pixel_keys_parse_with_defaults() {
        let v: VisionConfig =
            toml::from_str("source = \"pixels\"\n[pixels]\nwidth = 160\n").unwrap();
        assert_eq!(v.source, VisionSource::Pixels);
        assert_eq!(v.pixels.width, 160);
        assert_eq!(v.pixels.height, PixelConfig::default().height);
        let d: VisionConfig = toml::from_str("").unwrap();
        assert_eq!(d.source, VisionSource::Points);
        assert!(toml::from_str::<VisionConfig>("source = \"pixel\"").is_err());
        let e = toml::from_str::<VisionConfig>("[pixels]\nwidht = 1").unwrap_err();
        assert!(e.to_string().contains("unknown field `widht`"), "{e}");
    }

    #[test]
    fn bad_pixel_values_are_refused_naming_the_key() {
        let bad = [
            (
                PixelConfig {
                    width: 8,
                    ..PixelConfig::default()
                },
                "pixels.width",
            ),
            (
                PixelConfig {
                    fx: f64::NAN,
                    ..PixelConfig::default()
                },
                "pixels.fx",
            ),
            (
                PixelConfig {
                    points: 0,
                    ..PixelConfig::default()
                },
                "pixels.points",
            ),
            (
                PixelConfig {
                    camera_offset: [0.0, 1e9],
                    ..PixelConfig::default()
                },
                "pixels.camera_offset",
            ),
        ];
        for (c, key) in bad {
            let e = c.validate().unwrap_err().to_string();
            assert!(e.starts_with(key), "{e}");
        }
        PixelConfig::default().validate().unwrap();
    }
}
