"""Pyramidal Lucas–Kanade tracking with OpenCV and the per-frame summary the
kernel validates (design §7, seed 000 §3 and §5).

Per frame (grey, uint8):

1. Track the previous frame's points with ``cv2.calcOpticalFlowPyrLK``
   (forward), then track the results back (backward); a point is kept when
   both passes succeed, the forward–backward error |p − back(fwd(p))| is at
   most ``fb_max_px`` and it is still inside the image by ``border_px``.
2. Flow of each kept point: (p₁ − p₀) / Δt (px/s), Δt the difference of the
   two frames' capture stamps.
3. Robust outlier rejection around the component-wise median flow m: a point
   is an inlier when |V_i − m| ≤ max(k · 1.4826 · MAD, r_min), MAD the median
   of those distances (the rule of ``sim/src/camera.rs``).
4. Summary over the inliers: mean flow V̄, circular mean direction
   Ō = atan2(ΣV_y, ΣV_x) in (−π, π] (image axes, v down), coherence (mean
   resultant length of the unit flow directions, in [0, 1]), moving flag
   |V̄| > ``moving_px_s``, tracked and inlier counts.
5. Re-detection (seed 000 §5: a point that leaves the view is found again):
   when fewer than ``redetect_fraction · max_points`` points survive, new
   corners from ``cv2.goodFeaturesToTrack`` fill the set back up to
   ``max_points``, away (``min_distance_px``) from the points kept.
"""

from __future__ import annotations

import dataclasses
import math

import cv2
import numpy as np


@dataclasses.dataclass
class FlowConfig:
    """Tracker settings."""

    max_points: int = 200
    quality: float = 0.01
    min_distance_px: float = 7.0
    block_size: int = 7
    window: int = 15
    levels: int = 2
    iterations: int = 30
    epsilon: float = 0.01
    fb_max_px: float = 0.5
    border_px: float = 4.0
    redetect_fraction: float = 0.7
    outlier_k: float = 3.0
    min_outlier_radius_px_s: float = 15.0
    moving_px_s: float = 8.0

    def validate(self) -> None:
        """Raise ValueError naming the first bad key."""
        checks = {
            "max_points": 1 <= self.max_points <= 10000,
            "quality": 0 < self.quality < 1,
            "min_distance_px": self.min_distance_px >= 0,
            "block_size": self.block_size >= 3,
            "window": self.window >= 5 and self.window % 2 == 1,
            "levels": 0 <= self.levels <= 8,
            "iterations": self.iterations >= 1,
            "epsilon": self.epsilon > 0,
            "fb_max_px": self.fb_max_px > 0,
            "border_px": self.border_px >= 0,
            "redetect_fraction": 0 <= self.redetect_fraction <= 1,
            "outlier_k": self.outlier_k > 0,
            "min_outlier_radius_px_s": self.min_outlier_radius_px_s >= 0,
            "moving_px_s": self.moving_px_s >= 0,
        }
        for key, ok in checks.items():
            if not ok:
                raise ValueError(f"flow: {key} = {getattr(self, key)!r} is out of range")


@dataclasses.dataclass
class Summary:
    """One frame's summary (the fields of tandem_hal::msg::VisionSummary but the stamp and sequence)."""

    tracked: int = 0
    inliers: int = 0
    mean_flow: tuple[float, float] = (0.0, 0.0)
    mean_direction: float = 0.0
    coherence: float = 0.0
    moving: bool = False


@dataclasses.dataclass
class Step:
    """What one ``Tracker.update`` saw: the point pairs kept and the summary."""

    summary: Summary
    p0: np.ndarray  # (N, 2) previous positions of the kept points
    p1: np.ndarray  # (N, 2) their current positions
    inlier: np.ndarray  # (N,) bool
    redetected: int


def summarise(flows: np.ndarray, cfg: FlowConfig) -> tuple[Summary, np.ndarray]:
    """Reject outliers and summarise (steps 3–4); returns the inlier mask too."""
    flows = np.asarray(flows, dtype=np.float64).reshape(-1, 2)
    finite = np.all(np.isfinite(flows), axis=1)
    f = flows[finite]
    mask = np.zeros(len(flows), dtype=bool)
    if len(f) == 0:
        return Summary(tracked=0), mask
    m = np.median(f, axis=0)
    dist = np.hypot(f[:, 0] - m[0], f[:, 1] - m[1])
    radius = max(cfg.outlier_k * 1.4826 * float(np.median(dist)), cfg.min_outlier_radius_px_s)
    keep = dist <= radius
    mask[np.flatnonzero(finite)[keep]] = True
    inl = f[keep]
    s = inl.sum(axis=0)
    mean = s / len(inl)
    direction = math.atan2(s[1], s[0])
    if direction <= -math.pi:
        direction = math.pi
    r = np.hypot(inl[:, 0], inl[:, 1])
    nz = r > 1e-12
    coherence = float(np.clip(np.hypot(*(inl[nz] / r[nz, None]).sum(axis=0)) / nz.sum(), 0, 1)) if nz.any() else 0.0
    return (
        Summary(
            tracked=len(f),
            inliers=int(keep.sum()),
            mean_flow=(float(mean[0]), float(mean[1])),
            mean_direction=direction,
            coherence=coherence,
            moving=bool(math.hypot(mean[0], mean[1]) > cfg.moving_px_s),
        ),
        mask,
    )


class Tracker:
    """The L–K point tracker over a stream of grey frames."""

    def __init__(self, config: FlowConfig | None = None):
        self.config = config or FlowConfig()
        self.config.validate()
        c = self.config
        self.lk = dict(
            winSize=(c.window, c.window),
            maxLevel=c.levels,
            criteria=(cv2.TERM_CRITERIA_EPS | cv2.TERM_CRITERIA_COUNT, c.iterations, c.epsilon),
        )
        self.prev: np.ndarray | None = None
        self.prev_stamp: float | None = None
        self.points = np.empty((0, 1, 2), dtype=np.float32)

    def _detect(self, img: np.ndarray, keep: np.ndarray) -> np.ndarray:
        c = self.config
        want = c.max_points - len(keep)
        if want <= 0:
            return keep
        mask = np.full(img.shape, 255, dtype=np.uint8)
        for x, y in keep.reshape(-1, 2):
            cv2.circle(mask, (int(round(x)), int(round(y))), max(1, int(c.min_distance_px)), 0, -1)
        b = int(c.border_px) + 1
        mask[:b, :] = 0
        mask[-b:, :] = 0
        mask[:, :b] = 0
        mask[:, -b:] = 0
        new = cv2.goodFeaturesToTrack(img, maxCorners=want, qualityLevel=c.quality, minDistance=c.min_distance_px, mask=mask, blockSize=c.block_size)
        if new is None:
            return keep
        return np.concatenate([keep, new.astype(np.float32)], axis=0)

    def update(self, img: np.ndarray, stamp: float) -> Step | None:
        """Feed one frame with its capture stamp (s); the summary of the flow
        since the previous frame, or None for the first frame (or a frame
        whose stamp does not advance, which restarts the tracker)."""
        if img.ndim != 2 or img.dtype != np.uint8:
            raise ValueError(f"flow: frames must be 2-D uint8 (grey), got {img.dtype} {img.shape}")
        c = self.config
        if self.prev is None or self.prev_stamp is None or not stamp > self.prev_stamp or self.prev.shape != img.shape:
            self.prev, self.prev_stamp = img, stamp
            self.points = self._detect(img, np.empty((0, 1, 2), dtype=np.float32))
            return None
        dt = stamp - self.prev_stamp
        p0 = self.points
        empty = np.empty((0, 2))
        if len(p0):
            p1, st1, _ = cv2.calcOpticalFlowPyrLK(self.prev, img, p0, None, **self.lk)
            pb, st2, _ = cv2.calcOpticalFlowPyrLK(img, self.prev, p1, None, **self.lk)
            fb = np.linalg.norm((pb - p0).reshape(-1, 2), axis=1)
            h, w = img.shape
            q = p1.reshape(-1, 2)
            inside = (q[:, 0] >= c.border_px) & (q[:, 1] >= c.border_px) & (q[:, 0] < w - 1 - c.border_px) & (q[:, 1] < h - 1 - c.border_px)
            good = (st1.ravel() == 1) & (st2.ravel() == 1) & (fb <= c.fb_max_px) & inside
            a, b = p0.reshape(-1, 2)[good].astype(np.float64), q[good].astype(np.float64)
        else:
            a, b, good = empty, empty, np.zeros(0, dtype=bool)
        summary, inlier = summarise((b - a) / dt, c)
        kept = b.astype(np.float32).reshape(-1, 1, 2)
        n_before = len(kept)
        if n_before < c.redetect_fraction * c.max_points:
            kept = self._detect(img, kept)
        self.points = kept
        self.prev, self.prev_stamp = img, stamp
        return Step(summary, a, b, inlier, len(kept) - n_before)


class ClockMap:
    """Camera clock → kernel clock from (camera stamp, arrival time) pairs.

    The transport delay is never negative and its minimum is the fixed
    latency, so the smallest arrival − camera difference over the last
    ``window`` frames is the clock offset plus that fixed latency (a
    lower-envelope estimate that follows a slow drift). The capture time on
    the kernel clock is camera stamp + that minimum − ``latency_s`` (the
    exposure-to-delivery latency, exposure / 2 + readout).
    """

    def __init__(self, latency_s: float, window: int = 60):
        if not latency_s >= 0:
            raise ValueError(f"clock: latency_s = {latency_s!r} must be ≥ 0")
        self.latency_s = latency_s
        self.window = window
        self.diffs: list[float] = []

    def capture_time(self, camera_stamp: float, arrival: float) -> float:
        """The kernel-clock capture time of a frame stamped ``camera_stamp`` that arrived at ``arrival``."""
        self.diffs.append(arrival - camera_stamp)
        if len(self.diffs) > self.window:
            self.diffs.pop(0)
        return camera_stamp + min(self.diffs) - self.latency_s


def draw(img: np.ndarray, step: Step, scale: float = 0.2) -> np.ndarray:
    """The frame with the tracked points and their flow arrows (seed 000 Fig. 6):
    inliers green, outliers red; each arrow is the point's displacement since
    the previous frame, drawn 1/scale times as long (5× by default)."""
    out = cv2.cvtColor(img, cv2.COLOR_GRAY2BGR)
    gain = 1.0 / scale
    for (a, b, ok) in zip(step.p0, step.p1, step.inlier):
        tip = b + (b - a) * gain
        col = (0, 200, 0) if ok else (0, 0, 255)
        cv2.circle(out, (int(b[0]), int(b[1])), 2, col, -1)
        cv2.arrowedLine(out, (int(b[0]), int(b[1])), (int(tip[0]), int(tip[1])), col, 1, tipLength=0.3)
    return out
