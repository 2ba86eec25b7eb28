//! A **simulated** camera and point tracker (no images, no optical flow
//! solver): it stands in for the Lucas–Kanade tracker of seed 000 §III so
//! that the trust module can be fed realistic, noisy summaries.
//!
//! Symbols: the object carries a grid of points b_i on its top face (object
//! frame). With object pose (t, ψ) and velocity (v, ω) from the plant's
//! ground truth, a point is at p_i = t + R(ψ) b_i in the world. The camera
//! looks straight down from C = (C_x, C_y, h): camera axes x_c = x_w,
//! y_c = −y_w, z_c = −z_w, so depth z_c = h − p_z and the pinhole projection
//! is u = f_x x_c / z_c + c_x, v = f_y y_c / z_c + c_y (pixels).
//!
//! Per frame of period Δt the tracker sees each point at its projection now
//! and at the pose Δt earlier (p − ṗ Δt), each with Gaussian pixel noise σ;
//! the flow is the difference over Δt (px/s). A point is dropped with
//! probability p_drop (lost track) and replaced by an outlier (a random flow
//! up to ±V_out px/s) with probability p_out.
//!
//! The tracker rejects outliers by their distance to the component-wise
//! median flow m: a point is an inlier when |V_i − m| ≤ max(k·1.4826·MAD,
//! r_min), MAD the median of those distances. Over the inliers it reports
//! (design §7) the mean flow V̄, the circular mean direction
//! Ō = atan2(ΣV_y, ΣV_x) in image coordinates (u right, v down: leftward
//! motion in the image is Ō ≈ ±π), the mean resultant length of the unit
//! flow directions (coherence, in [0, 1]) and a moving flag |V̄| > V_min.

use rand::Rng;
use rand_distr::{Distribution, Normal};
use serde::Deserialize;
use tandem_hal::msg::{PlantTruth, VisionSummary};
use tandem_hal::Instant;

/// Pinhole camera looking straight down, and its imperfections.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct CameraConfig {
    /// Focal lengths (px).
    pub fx: f64,
    /// Focal length in v (px).
    pub fy: f64,
    /// Principal point u (px).
    pub cx: f64,
    /// Principal point v (px).
    pub cy: f64,
    /// Image width (px); points outside the image are not tracked.
    pub width: f64,
    /// Image height (px).
    pub height: f64,
    /// Camera position `[x, y, z]` in the world (m); it looks along −z.
    pub position: [f64; 3],
    /// Pixel noise σ of each point position (px).
    pub noise_px: f64,
    /// Probability that a point is not tracked in a frame.
    pub drop_prob: f64,
    /// Probability that a tracked point is an outlier.
    pub outlier_prob: f64,
    /// Outlier flows are uniform in ±this (px/s).
    pub outlier_flow_px_s: f64,
}

impl Default for CameraConfig {
    fn default() -> Self {
        CameraConfig {
            fx: 600.0,
            fy: 600.0,
            cx: 320.0,
            cy: 240.0,
            width: 640.0,
            height: 480.0,
            position: [0.5, 0.0, 2.0],
            noise_px: 0.3,
            drop_prob: 0.1,
            outlier_prob: 0.05,
            outlier_flow_px_s: 800.0,
        }
    }
}

/// The tracked object's point grid and the tracker's settings.
#[derive(Debug, Clone, Copy, PartialEq, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct TrackerConfig {
    /// Size of the object's top face `[length, width]` (m).
    pub object_size: [f64; 2],
    /// Points along each side of the grid.
    pub grid: [u32; 2],
    /// Outlier threshold factor k on the (normal-consistent) MAD.
    pub outlier_k: f64,
    /// Floor of the outlier threshold r_min (px/s).
    pub min_outlier_radius_px_s: f64,
    /// Moving threshold V_min on |V̄| (px/s).
    pub moving_threshold_px_s: f64,
}

impl Default for TrackerConfig {
    fn default() -> Self {
        TrackerConfig {
            object_size: [0.6, 0.4],
            grid: [8, 5],
            outlier_k: 3.0,
            min_outlier_radius_px_s: 15.0,
            moving_threshold_px_s: 8.0,
        }
    }
}

impl CameraConfig {
    /// Check the values.
    pub fn validate(&self) -> anyhow::Result<()> {
        let pos = [self.fx, self.fy, self.width, self.height];
        anyhow::ensure!(
            pos.iter().all(|v| v.is_finite() && *v > 0.0),
            "camera: fx, fy, width, height must be positive"
        );
        anyhow::ensure!(
            self.position
                .iter()
                .chain([self.cx, self.cy].iter())
                .all(|v| v.is_finite()),
            "camera: position and principal point must be finite"
        );
        anyhow::ensure!(
            self.noise_px.is_finite() && self.noise_px >= 0.0,
            "camera: noise_px must be ≥ 0"
        );
        anyhow::ensure!(
            (0.0..=1.0).contains(&self.drop_prob),
            "camera: drop_prob must be in [0, 1]"
        );
        anyhow::ensure!(
            (0.0..=1.0).contains(&self.outlier_prob),
            "camera: outlier_prob must be in [0, 1]"
        );
        anyhow::ensure!(
            self.outlier_flow_px_s.is_finite() && self.outlier_flow_px_s >= 0.0,
            "camera: outlier_flow_px_s must be ≥ 0"
        );
        Ok(())
    }

    /// Project a world point; `None` behind the camera or outside the image.
    pub fn project(&self, p: [f64; 3]) -> Option<[f64; 2]> {
        let xc = p[0] - self.position[0];
        let yc = -(p[1] - self.position[1]);
        let zc = self.position[2] - p[2];
        if zc <= 1e-6 {
            return None;
        }
        let u = self.fx * xc / zc + self.cx;
        let v = self.fy * yc / zc + self.cy;
        if u < 0.0 || v < 0.0 || u > self.width || v > self.height {
            return None;
        }
        Some([u, v])
    }
}

impl TrackerConfig {
    /// Check the values.
    pub fn validate(&self) -> anyhow::Result<()> {
        anyhow::ensure!(
            self.object_size.iter().all(|v| v.is_finite() && *v > 0.0),
            "tracker: object_size must be positive"
        );
        anyhow::ensure!(
            self.grid.iter().all(|n| (1..=100).contains(n)),
            "tracker: grid must be 1..=100 per side"
        );
        anyhow::ensure!(
            self.outlier_k.is_finite() && self.outlier_k > 0.0,
            "tracker: outlier_k must be positive"
        );
        anyhow::ensure!(
            self.min_outlier_radius_px_s.is_finite() && self.min_outlier_radius_px_s >= 0.0,
            "tracker: min_outlier_radius_px_s must be ≥ 0"
        );
        anyhow::ensure!(
            self.moving_threshold_px_s.is_finite() && self.moving_threshold_px_s >= 0.0,
            "tracker: moving_threshold_px_s must be ≥ 0"
        );
        Ok(())
    }

    /// The grid points b_i in the object frame (on the top face, z = 0).
    pub fn grid_points(&self) -> Vec<[f64; 2]> {
        let [nx, ny] = self.grid;
        let step = |n: u32, len: f64, i: u32| {
            if n == 1 {
                0.0
            } else {
                -0.5 * len + len * f64::from(i) / f64::from(n - 1)
            }
        };
        (0..nx)
            .flat_map(|i| (0..ny).map(move |j| (i, j)))
            .map(|(i, j)| {
                [
                    step(nx, self.object_size[0], i),
                    step(ny, self.object_size[1], j),
                ]
            })
            .collect()
    }
}

/// One frame's per-point flows (px/s), as the tracker measured them.
#[derive(Debug, Clone, Default)]
pub struct Frame {
    /// Flow of each tracked point.
    pub flows: Vec<[f64; 2]>,
    /// How many of them the simulation made outliers (for tests).
    pub outliers_injected: usize,
}

/// The simulated camera with its noise source.
#[derive(Debug)]
pub struct SimCamera<R: Rng> {
    camera: CameraConfig,
    points: Vec<[f64; 2]>,
    rng: R,
    noise: Option<Normal<f64>>,
}

fn world_point(pose: &[f64; 4], b: &[f64; 2]) -> [f64; 3] {
    let (s, c) = pose[3].sin_cos();
    [
        pose[0] + c * b[0] - s * b[1],
        pose[1] + s * b[0] + c * b[1],
        pose[2],
    ]
}

impl<R: Rng> SimCamera<R> {
    /// A camera over the tracker's point grid.
    pub fn new(camera: CameraConfig, tracker: &TrackerConfig, rng: R) -> anyhow::Result<Self> {
        camera.validate()?;
        tracker.validate()?;
        let noise = if camera.noise_px > 0.0 {
            Some(Normal::new(0.0, camera.noise_px)?)
        } else {
            None
        };
        Ok(SimCamera {
            camera,
            points: tracker.grid_points(),
            rng,
            noise,
        })
    }

    fn jitter(&mut self) -> f64 {
        match &self.noise {
            Some(n) => n.sample(&mut self.rng),
            None => 0.0,
        }
    }

    /// Observe the object at `pose` moving with `velocity`, over a frame
    /// period `dt` (s).
    pub fn observe(&mut self, pose: &[f64; 4], velocity: &[f64; 4], dt: f64) -> Frame {
        let before = [
            pose[0] - velocity[0] * dt,
            pose[1] - velocity[1] * dt,
            pose[2] - velocity[2] * dt,
            pose[3] - velocity[3] * dt,
        ];
        let mut frame = Frame::default();
        let points = core::mem::take(&mut self.points);
        for b in &points {
            if self.rng.random::<f64>() < self.camera.drop_prob {
                continue;
            }
            let (Some(p1), Some(p0)) = (
                self.camera.project(world_point(pose, b)),
                self.camera.project(world_point(&before, b)),
            ) else {
                continue;
            };
            let flow = if self.rng.random::<f64>() < self.camera.outlier_prob {
                frame.outliers_injected += 1;
                let a = self.camera.outlier_flow_px_s;
                [self.rng.random_range(-a..=a), self.rng.random_range(-a..=a)]
            } else {
                let du = (p1[0] + self.jitter()) - (p0[0] + self.jitter());
                let dv = (p1[1] + self.jitter()) - (p0[1] + self.jitter());
                [du / dt, dv / dt]
            };
            frame.flows.push(flow);
        }
        self.points = points;
        frame
    }
}

/// The tracker's per-frame result (the values of a [`VisionSummary`]).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct FlowSummary {
    /// Points tracked.
    pub tracked: u32,
    /// Inliers after outlier rejection.
    pub inliers: u32,
    /// Mean inlier flow (px/s).
    pub mean_flow: [f64; 2],
    /// Circular mean direction atan2(ΣV_y, ΣV_x), in (−π, π].
    pub mean_direction: f64,
    /// Mean resultant length of the inlier directions, in [0, 1].
    pub coherence: f64,
    /// |V̄| above the moving threshold.
    pub moving: bool,
}

impl FlowSummary {
    /// As a message.
    pub fn to_message(&self, stamp: Instant, sequence: u32) -> VisionSummary {
        VisionSummary {
            stamp,
            sequence,
            tracked: self.tracked,
            inliers: self.inliers,
            moving: u8::from(self.moving),
            reserved: [0; 3],
            mean_flow: self.mean_flow,
            mean_direction: self.mean_direction,
            coherence: self.coherence,
        }
    }
}

fn median(values: &mut [f64]) -> f64 {
    values.sort_by(f64::total_cmp);
    let n = values.len();
    if n == 0 {
        return 0.0;
    }
    let hi = values.get(n / 2).copied().unwrap_or(0.0);
    if n % 2 == 1 {
        hi
    } else {
        0.5 * (values.get(n / 2 - 1).copied().unwrap_or(0.0) + hi)
    }
}

/// Reject outliers and summarise the inlier flow (see the module doc).
pub fn summarise(flows: &[[f64; 2]], cfg: &TrackerConfig) -> FlowSummary {
    let finite: Vec<[f64; 2]> = flows
        .iter()
        .copied()
        .filter(|f| f[0].is_finite() && f[1].is_finite())
        .collect();
    let tracked = u32::try_from(finite.len()).unwrap_or(u32::MAX);
    if finite.is_empty() {
        return FlowSummary {
            tracked,
            ..FlowSummary::default()
        };
    }
    let m = [
        median(&mut finite.iter().map(|f| f[0]).collect::<Vec<_>>()),
        median(&mut finite.iter().map(|f| f[1]).collect::<Vec<_>>()),
    ];
    let dist: Vec<f64> = finite
        .iter()
        .map(|f| (f[0] - m[0]).hypot(f[1] - m[1]))
        .collect();
    let mad = median(&mut dist.clone());
    let radius = (cfg.outlier_k * 1.4826 * mad).max(cfg.min_outlier_radius_px_s);
    let inliers: Vec<[f64; 2]> = finite
        .iter()
        .zip(&dist)
        .filter(|(_, d)| **d <= radius)
        .map(|(f, _)| *f)
        .collect();
    let n = inliers.len() as f64;
    if inliers.is_empty() {
        return FlowSummary {
            tracked,
            ..FlowSummary::default()
        };
    }
    let sum = inliers
        .iter()
        .fold([0.0, 0.0], |a, f| [a[0] + f[0], a[1] + f[1]]);
    let mean_flow = [sum[0] / n, sum[1] / n];
    let mut direction = sum[1].atan2(sum[0]);
    if direction <= -core::f64::consts::PI {
        direction = core::f64::consts::PI;
    }
    let (mut ux, mut uy, mut nonzero) = (0.0, 0.0, 0.0);
    for f in &inliers {
        let r = f[0].hypot(f[1]);
        if r > 1e-12 {
            ux += f[0] / r;
            uy += f[1] / r;
            nonzero += 1.0;
        }
    }
    let coherence = if nonzero > 0.0 {
        (ux.hypot(uy) / nonzero).clamp(0.0, 1.0)
    } else {
        0.0
    };
    let moving = mean_flow[0].hypot(mean_flow[1]) > cfg.moving_threshold_px_s;
    FlowSummary {
        tracked,
        inliers: u32::try_from(inliers.len()).unwrap_or(u32::MAX),
        mean_flow,
        mean_direction: direction,
        coherence,
        moving,
    }
}

/// What the camera watches — the partner's hands (`[x, y, z]` of
/// [`PlantTruth::hand_position`], with the object's yaw) — extrapolated to
/// `at` at constant velocity. The hands, not the object: a robot that holds
/// the object still would otherwise hide the partner's motion from the
/// camera, and the trust gate could never open.
pub fn extrapolate(truth: &PlantTruth, at: Instant) -> ([f64; 4], [f64; 4]) {
    let dt = at.as_nanos() as f64 * 1e-9 - truth.stamp.as_nanos() as f64 * 1e-9;
    let h = truth.hand_position;
    let hv = truth.hand_velocity;
    let vel = [hv[0], hv[1], hv[2], truth.object_velocity[3]];
    let mut pose = [h[0], h[1], h[2], truth.object_pose[3]];
    for (p, v) in pose.iter_mut().zip(vel.iter()) {
        *p += v * dt;
    }
    (pose, vel)
}

/// The recent truth samples of a camera process, so that a frame shows the
/// scene at its exposure instant on the camera's own clock, however late
/// the process woke to take it: a real camera's exposures are periodic even
/// when its host is busy; only their delivery is late. Holds at most
/// [`TruthHistory::CAPACITY`] samples, oldest dropped first.
#[derive(Debug, Clone, Default)]
pub struct TruthHistory {
    samples: std::collections::VecDeque<PlantTruth>,
}

impl TruthHistory {
    /// Samples kept (half a second of a 1 kHz plant).
    pub const CAPACITY: usize = 512;

    /// An empty history.
    pub fn new() -> Self {
        Self::default()
    }

    /// Add a sample; one older than the newest is ignored (the channel
    /// delivers in order, so that is a repeat).
    pub fn push(&mut self, t: PlantTruth) {
        if self.samples.back().is_some_and(|b| t.stamp < b.stamp) {
            return;
        }
        if self.samples.len() == Self::CAPACITY {
            self.samples.pop_front();
        }
        self.samples.push_back(t);
    }

    /// The newest sample.
    pub fn latest(&self) -> Option<&PlantTruth> {
        self.samples.back()
    }

    /// Hand pose (x, y, z, object yaw) and velocity at `at`: linear
    /// interpolation between the two samples around it, else
    /// [`extrapolate`] from the nearest end. `None` when empty.
    pub fn at(&self, at: Instant) -> Option<([f64; 4], [f64; 4])> {
        let after = self.samples.iter().position(|s| s.stamp >= at);
        let (a, b) = match after {
            None => return self.samples.back().map(|s| extrapolate(s, at)),
            Some(0) => return self.samples.front().map(|s| extrapolate(s, at)),
            Some(i) => (self.samples.get(i - 1)?, self.samples.get(i)?),
        };
        let span = b.stamp.saturating_since(a.stamp).as_nanos() as f64;
        let w = if span > 0.0 {
            at.saturating_since(a.stamp).as_nanos() as f64 / span
        } else {
            1.0
        };
        let (pa, va) = extrapolate(a, a.stamp);
        let (pb, vb) = extrapolate(b, b.stamp);
        let mut pose = [0.0; 4];
        let mut vel = [0.0; 4];
        for i in 0..4 {
            pose[i] = pa[i] + w * (pb[i] - pa[i]);
            vel[i] = va[i] + w * (vb[i] - va[i]);
        }
        Some((pose, vel))
    }
}

/// The vision node's settings (a TOML file with `[camera]` and `[tracker]`
/// tables, every field optional).
#[derive(Debug, Clone, Copy, PartialEq, serde::Deserialize)]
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
    /// `"points"` (default): this module's point-level tracker;
    /// `"pixels"`: rendered frames through the OpenCV node
    /// ([`crate::pixel_camera`]).
    pub source: crate::pixel_camera::VisionSource,
    /// The rendered camera (`source = "pixels"`).
    pub pixels: crate::pixel_camera::PixelConfig,
}

impl Default for VisionConfig {
    fn default() -> Self {
        VisionConfig {
            rate_hz: 30.0,
            truth_timeout: 0.25,
            camera: CameraConfig::default(),
            tracker: TrackerConfig::default(),
            source: crate::pixel_camera::VisionSource::Points,
            pixels: crate::pixel_camera::PixelConfig::default(),
        }
    }
}

impl VisionConfig {
    /// Check the values.
    pub fn validate(&self) -> anyhow::Result<()> {
        anyhow::ensure!(
            self.rate_hz.is_finite() && self.rate_hz > 0.0 && self.rate_hz <= 1000.0,
            "rate_hz must be in (0, 1000]"
        );
        anyhow::ensure!(
            self.truth_timeout.is_finite() && self.truth_timeout > 0.0,
            "truth_timeout must be positive"
        );
        self.camera.validate()?;
        self.pixels.validate()?;
        self.tracker.validate()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use core::f64::consts::PI;
    use rand::rngs::StdRng;
    use rand::SeedableRng;

    fn truth_at(ns: u64, x: f64, v: f64) -> PlantTruth {
        PlantTruth {
            stamp: Instant::from_nanos(ns),
            hand_position: [x, 0.0, 0.0],
            hand_velocity: [v, 0.0, 0.0],
            ..PlantTruth::default()
        }
    }

    #[test]
    fn truth_history_interpolates_at_the_exposure_instant() {
        let mut h = TruthHistory::new();
        assert!(h.at(Instant::from_nanos(0)).is_none());
        // x = 0.5 t, sampled every 1 ms (one sample repeated out of order).
        for k in 0..600u64 {
            let t = k as f64 * 1e-3;
            h.push(truth_at(k * 1_000_000, 0.5 * t, 0.5));
        }
        h.push(truth_at(10_000_000, 9.0, 9.0));
        assert_eq!(h.samples.len(), TruthHistory::CAPACITY);
        // Between samples: exact on linear motion.
        let (p, v) = h.at(Instant::from_nanos(500_300_000)).unwrap();
        assert!((p[0] - 0.5 * 0.5003).abs() < 1e-12 && (v[0] - 0.5).abs() < 1e-12);
        // Beyond the newest and before the oldest: extrapolated.
        let (p, _) = h.at(Instant::from_nanos(700_000_000)).unwrap();
        assert!((p[0] - 0.35).abs() < 1e-12);
        let (p, _) = h.at(Instant::from_nanos(0)).unwrap();
        assert!(p[0].abs() < 1e-12, "{p:?}");
        assert_eq!(h.latest().unwrap().stamp, Instant::from_nanos(599_000_000));
    }

    fn camera(noise: f64, drop: f64, out: f64) -> SimCamera<StdRng> {
        let cam = CameraConfig {
            noise_px: noise,
            drop_prob: drop,
            outlier_prob: out,
            ..CameraConfig::default()
        };
        SimCamera::new(cam, &TrackerConfig::default(), StdRng::seed_from_u64(7)).unwrap()
    }

    const POSE: [f64; 4] = [0.5, 0.0, 0.8, 0.0];

    #[test]
    fn noiseless_translation_gives_the_pinhole_flow() {
        // Closed form: depth 2.0 − 0.8 = 1.2 m, u̇ = f_x ẋ / z = 600·(−0.2)/1.2 = −100 px/s.
        let mut cam = camera(0.0, 0.0, 0.0);
        let f = cam.observe(&POSE, &[-0.2, 0.0, 0.0, 0.0], 1.0 / 30.0);
        assert_eq!(f.flows.len(), 40);
        let s = summarise(&f.flows, &TrackerConfig::default());
        assert_eq!(s.inliers, 40);
        assert!(
            (s.mean_flow[0] + 100.0).abs() < 1e-9 && s.mean_flow[1].abs() < 1e-9,
            "{s:?}"
        );
        assert!(
            (s.mean_direction - PI).abs() < 1e-12,
            "leftward is +π, got {}",
            s.mean_direction
        );
        assert!((s.coherence - 1.0).abs() < 1e-12);
        assert!(s.moving);
        // +y in the world is up in the image (v decreases): Ō = −π/2.
        let f = cam.observe(&POSE, &[0.0, 0.12, 0.0, 0.0], 1.0 / 30.0);
        let s = summarise(&f.flows, &TrackerConfig::default());
        assert!((s.mean_flow[1] + 60.0).abs() < 1e-9, "{s:?}");
        assert!((s.mean_direction + PI / 2.0).abs() < 1e-12);
    }

    #[test]
    fn circular_mean_is_not_the_arithmetic_mean_of_angles() {
        // Leftward flow with a little up/down spread: angles near +π and −π.
        let flows = [[-100.0, 5.0], [-100.0, -5.0], [-100.0, 4.0], [-100.0, -4.0]];
        let s = summarise(&flows, &TrackerConfig::default());
        let arithmetic: f64 = flows.iter().map(|f| f[1].atan2(f[0])).sum::<f64>() / 4.0;
        assert!(
            arithmetic.abs() < 0.01,
            "arithmetic mean points right: {arithmetic}"
        );
        assert!(
            (s.mean_direction.abs() - PI).abs() < 1e-9,
            "circular mean points left: {}",
            s.mean_direction
        );
    }

    #[test]
    fn rotation_in_place_is_incoherent_and_not_moving() {
        let mut cam = camera(0.0, 0.0, 0.0);
        let f = cam.observe(&POSE, &[0.0, 0.0, 0.0, 0.5], 1.0 / 30.0);
        let s = summarise(&f.flows, &TrackerConfig::default());
        assert!(s.coherence < 0.1, "{s:?}");
        assert!(!s.moving, "{s:?}");
    }

    #[test]
    fn the_tracker_rejects_the_injected_outliers() {
        let mut cam = camera(0.3, 0.1, 0.2);
        let cfg = TrackerConfig::default();
        let (mut worst_robust, mut worst_naive, mut outliers) = (0.0f64, 0.0f64, 0);
        for _ in 0..200 {
            let f = cam.observe(&POSE, &[-0.2, 0.0, 0.0, 0.0], 1.0 / 30.0);
            outliers += f.outliers_injected;
            let s = summarise(&f.flows, &cfg);
            assert!(s.inliers <= s.tracked && s.tracked <= 40);
            worst_robust = worst_robust.max((s.mean_flow[0] + 100.0).hypot(s.mean_flow[1]));
            let n = f.flows.len() as f64;
            let naive = f
                .flows
                .iter()
                .fold([0.0, 0.0], |a, v| [a[0] + v[0] / n, a[1] + v[1] / n]);
            worst_naive = worst_naive.max((naive[0] + 100.0).hypot(naive[1]));
        }
        assert!(
            outliers > 1000,
            "the simulation injected outliers: {outliers}"
        );
        // Pixel noise σ = 0.3 px at both ends over 1/30 s gives a flow σ of
        // 0.3·√2·30 ≈ 13 px/s per point; the mean of ~30 inliers has σ ≈ 2.3 px/s.
        assert!(worst_robust < 15.0, "robust mean error {worst_robust}");
        assert!(
            worst_naive > 50.0,
            "the naive mean is spoiled by outliers: {worst_naive}"
        );
    }

    #[test]
    fn empty_and_still_frames_are_safe() {
        let s = summarise(&[], &TrackerConfig::default());
        assert_eq!((s.tracked, s.inliers, s.moving), (0, 0, false));
        let s = summarise(&[[0.0, 0.0]; 5], &TrackerConfig::default());
        assert_eq!((s.inliers, s.moving, s.coherence), (5, false, 0.0));
    }
}
