"""An overhead camera's 8-bit grey frames of the co-carry workspace, rendered
with numpy and OpenCV's remap, with the ground-truth motion of every pixel.

Scene (world frame, metres; the same pinhole model as ``sim/src/camera.rs``):
a camera at C = (C_x, C_y, C_z) looks straight down (image u = world x,
image v = world -y). The table top is a smooth, untextured plane; on it lie
the carried object (a rectangle with a band-limited random texture) and the
partner's two hands (textured ellipses on the object's near edge). Each layer
is a rigid body in the plane (x, y, yaw) at its height z, so a pixel p on it
maps to the next frame through that body's motion: that is the ground truth
flow (``Renderer.true_flow``).

Imperfections: Gaussian sensor noise (grey levels), a slow lighting drift (a
global gain), occasional occluders (dark blobs crossing part of the view for
a few frames), and the camera's own clock: frame k is exposed at
t_k = offset + k / rate (camera clock), which runs at (1 + drift_ppm 1e-6) of the
kernel's clock from an offset, the image shows the scene at the middle of the
exposure, and it is delivered ``exposure / 2 + readout`` after that instant.
Everything is drawn from one ``numpy.random.Generator`` seeded by the
caller, so a run is reproducible.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Callable

import cv2
import numpy as np


@dataclasses.dataclass
class CameraModel:
    """Pinhole intrinsics and the camera's place over the table."""

    width: int = 640
    height: int = 480
    fx: float = 600.0
    fy: float = 600.0
    cx: float = 320.0
    cy: float = 240.0
    position: tuple[float, float, float] = (0.5, 0.0, 2.0)
    table_z: float = 0.8

    def depth(self, z: float | None = None) -> float:
        """Distance from the camera to the plane at height z (default the table)."""
        d = self.position[2] - (self.table_z if z is None else z)
        if not d > 0:
            raise ValueError(f"camera: the plane z = {z} is not below the camera (z = {self.position[2]})")
        return d

    def metres_per_pixel(self, z: float | None = None) -> float:
        """Image scale on the plane at height z: depth / f_x (m/px)."""
        return self.depth(z) / self.fx

    def project(self, xy: np.ndarray, z: float | None = None) -> np.ndarray:
        """World (x, y) on the plane at height z → pixels (u, v); shape (..., 2)."""
        d = self.depth(z)
        xy = np.asarray(xy, dtype=np.float64)
        u = self.fx * (xy[..., 0] - self.position[0]) / d + self.cx
        v = self.fy * -(xy[..., 1] - self.position[1]) / d + self.cy
        return np.stack([u, v], axis=-1)

    def unproject(self, uv: np.ndarray, z: float | None = None) -> np.ndarray:
        """Pixels (u, v) → world (x, y) on the plane at height z."""
        d = self.depth(z)
        uv = np.asarray(uv, dtype=np.float64)
        x = (uv[..., 0] - self.cx) * d / self.fx + self.position[0]
        y = -(uv[..., 1] - self.cy) * d / self.fy + self.position[1]
        return np.stack([x, y], axis=-1)

    def metric_velocity(self, flow_px_s: np.ndarray, z: float | None = None) -> np.ndarray:
        """Image flow (u̇, v̇) px/s of points on the plane at z → world (ẋ, ẏ) m/s."""
        d = self.depth(z)
        f = np.asarray(flow_px_s, dtype=np.float64)
        return np.stack([f[..., 0] * d / self.fx, -f[..., 1] * d / self.fy], axis=-1)


@dataclasses.dataclass
class SceneState:
    """The scene at one instant: object pose and the hands' reference point."""

    object_pose: tuple[float, float, float]  # x, y, yaw (m, m, rad)
    hand_position: tuple[float, float]  # x, y (m), the middle between the hands


Motion = Callable[[float], SceneState]


def steady(velocity=(0.2, 0.0), start=(0.5, 0.0), yaw_rate=0.0) -> Motion:
    """Object and hands moving together at a constant velocity (m/s)."""

    def f(t: float) -> SceneState:
        x = start[0] + velocity[0] * t
        y = start[1] + velocity[1] * t
        return SceneState((x, y, yaw_rate * t), (x, y - 0.2))

    return f


def lateral(amplitude=0.25, period_s=6.0, start=(0.5, 0.0)) -> Motion:
    """Object and hands carried left and right together: x = x₀ + A sin(2π t / T)."""

    def f(t: float) -> SceneState:
        x = start[0] + amplitude * math.sin(2 * math.pi * t / period_s)
        return SceneState((x, start[1], 0.0), (x, start[1] - 0.2))

    return f


def shaking(amplitude=0.004, frequency=6.0, start=(0.5, 0.0)) -> Motion:
    """Object held still, the hands shaking sideways (the false positive)."""

    def f(t: float) -> SceneState:
        dx = amplitude * math.sin(2 * math.pi * frequency * t)
        return SceneState((start[0], start[1], 0.0), (start[0] + dx, start[1] - 0.2))

    return f


@dataclasses.dataclass
class RenderConfig:
    """Renderer settings (all optional)."""

    rate_hz: float = 30.0
    object_size: tuple[float, float] = (0.6, 0.4)  # length (x), width (y), m
    object_z: float = 0.8
    hand_size: tuple[float, float] = (0.09, 0.05)  # ellipse semi-axes, m
    hand_spacing: float = 0.3  # distance between the hands along the object's x (m)
    table_grey: float = 90.0
    noise_grey: float = 2.0  # σ of the sensor noise (grey levels)
    drift_amplitude: float = 0.05  # relative gain change of the lighting drift
    drift_period_s: float = 20.0
    occlusion_rate_hz: float = 0.2  # mean occluder appearances per second
    occlusion_frames: tuple[int, int] = (3, 10)
    clock_offset_s: float = 12.5  # camera clock at kernel t = 0
    clock_drift_ppm: float = 50.0
    exposure_s: float = 0.008
    readout_s: float = 0.012
    texture_px_per_m: float = 1000.0
    texture_blur_px: float = 1.6

    def validate(self) -> None:
        """Raise ValueError naming the first bad key."""
        checks = {
            "rate_hz": 0 < self.rate_hz <= 1000,
            "object_size": all(v > 0 for v in self.object_size),
            "hand_size": all(v > 0 for v in self.hand_size),
            "noise_grey": self.noise_grey >= 0,
            "drift_amplitude": 0 <= self.drift_amplitude < 1,
            "drift_period_s": self.drift_period_s > 0,
            "occlusion_rate_hz": self.occlusion_rate_hz >= 0,
            "occlusion_frames": 1 <= self.occlusion_frames[0] <= self.occlusion_frames[1],
            "exposure_s": self.exposure_s >= 0,
            "readout_s": self.readout_s >= 0,
            "clock_drift_ppm": abs(self.clock_drift_ppm) < 1e4,
            "texture_px_per_m": self.texture_px_per_m > 0,
            "texture_blur_px": self.texture_blur_px >= 0,
        }
        for key, ok in checks.items():
            if not ok:
                raise ValueError(f"render: {key} = {getattr(self, key)!r} is out of range")


@dataclasses.dataclass
class Frame:
    """One rendered frame and its ground truth."""

    index: int
    image: np.ndarray  # (H, W) uint8
    scene_time: float  # kernel-clock time the image shows (mid-exposure), s
    camera_stamp: float  # the camera clock at mid-exposure, s
    delivered: float  # kernel-clock time the frame is available, s
    state: SceneState
    occluded: bool


def _texture(rng: np.random.Generator, shape: tuple[int, int], blur: float, lo: float, hi: float) -> np.ndarray:
    t = rng.random(shape).astype(np.float32)
    # Blobs at two scales: corners for the detector, smooth enough for L–K.
    coarse = cv2.resize(rng.random((max(2, shape[0] // 8), max(2, shape[1] // 8))).astype(np.float32), (shape[1], shape[0]), interpolation=cv2.INTER_CUBIC)
    t = 0.5 * t + 0.5 * coarse
    if blur > 0:
        t = cv2.GaussianBlur(t, (0, 0), blur)
    t = (t - t.min()) / max(1e-6, float(t.max() - t.min()))
    return (lo + (hi - lo) * t).astype(np.float32)


class Renderer:
    """Renders frames of ``motion`` (kernel-clock time → scene) as the camera sees them."""

    def __init__(self, motion: Motion, camera: CameraModel | None = None, config: RenderConfig | None = None, seed: int = 0, affine: bool = False):
        """``affine``: draw each layer with one ``cv2.warpAffine`` of its
        texture and of a precomputed edge-distance image (the camera looks
        straight down, so pixel → body is affine) instead of per-pixel maps
        and ``remap``: the same image within a grey level or so, several
        times faster (what ``node.py --poses`` uses to keep up in real time)."""
        self.motion = motion
        self.affine = affine
        self.camera = camera or CameraModel()
        self.config = config or RenderConfig()
        self.config.validate()
        self.rng = np.random.default_rng(seed)
        c = self.config
        s = c.texture_px_per_m
        self.obj_tex = _texture(self.rng, (int(c.object_size[1] * s), int(c.object_size[0] * s)), c.texture_blur_px, 40, 230)
        hs = (int(2 * c.hand_size[1] * s), int(2 * c.hand_size[0] * s))
        self.hand_tex = _texture(self.rng, hs, c.texture_blur_px, 120, 210)
        h, w = self.camera.height, self.camera.width
        self.uv = np.stack(np.meshgrid(np.arange(w, dtype=np.float64), np.arange(h, dtype=np.float64)), axis=-1)
        yy, xx = np.mgrid[0:h, 0:w]
        r2 = ((xx - w / 2) / w) ** 2 + ((yy - h / 2) / h) ** 2
        self.table = (c.table_grey * (1.0 - 0.3 * r2)).astype(np.float32)  # smooth vignetting, no corners
        self._occluder: tuple[int, np.ndarray, np.ndarray] | None = None  # frames left, centre, velocity
        self._affine_layers = None

    # ---- time -------------------------------------------------------------
    def camera_stamp(self, k: int) -> float:
        """The camera clock at the middle of frame k's exposure (s)."""
        c = self.config
        return c.clock_offset_s + k / c.rate_hz + c.exposure_s / 2

    def capture_time(self, k: int) -> float:
        """Kernel-clock mid-exposure time of frame k: the camera clock reads
        offset + (1 + drift) t at kernel time t."""
        c = self.config
        return (self.camera_stamp(k) - c.clock_offset_s) / (1 + c.clock_drift_ppm * 1e-6)

    # ---- layers -----------------------------------------------------------
    def _layer_poses(self, st: SceneState):
        c = self.config
        ox, oy, yaw = st.object_pose
        hx, hy = st.hand_position
        cs, sn = math.cos(yaw), math.sin(yaw)
        hands = []
        for sgn in (-1.0, 1.0):
            dx = sgn * c.hand_spacing / 2
            hands.append((hx + cs * dx, hy + sn * dx, yaw))
        return (ox, oy, yaw), hands

    def _body_coords(self, pose, z: float, uv: np.ndarray) -> np.ndarray:
        """Pixels → body-frame (x, y) of a rigid layer at ``pose`` on plane z."""
        w = self.camera.unproject(uv, z)
        cs, sn = math.cos(pose[2]), math.sin(pose[2])
        dx, dy = w[..., 0] - pose[0], w[..., 1] - pose[1]
        return np.stack([cs * dx + sn * dy, -sn * dx + cs * dy], axis=-1)

    def _body_to_pixels(self, pose, z: float, b: np.ndarray) -> np.ndarray:
        cs, sn = math.cos(pose[2]), math.sin(pose[2])
        x = pose[0] + cs * b[..., 0] - sn * b[..., 1]
        y = pose[1] + sn * b[..., 0] + cs * b[..., 1]
        return self.camera.project(np.stack([x, y], axis=-1), z)

    def _hand_z(self) -> float:
        return self.config.object_z + 0.03

    def _masks(self, st: SceneState, uv: np.ndarray):
        """Per pixel: body-frame coordinates and coverage of the object and each hand."""
        c = self.config
        obj, hands = self._layer_poses(st)
        b = self._body_coords(obj, c.object_z, uv)
        half = np.array(c.object_size) / 2
        px = 1.0 / (self.camera.fx / self.camera.depth(c.object_z))  # one pixel in metres
        cov_obj = np.clip(0.5 + (np.min(half - np.abs(b), axis=-1)) / px, 0, 1)
        hand_layers = []
        for hp in hands:
            hb = self._body_coords(hp, self._hand_z(), uv)
            r = np.sqrt((hb[..., 0] / c.hand_size[0]) ** 2 + (hb[..., 1] / c.hand_size[1]) ** 2)
            cov = np.clip(0.5 + (1.0 - r) * min(c.hand_size) / px, 0, 1)
            hand_layers.append((hb, cov))
        return b, cov_obj, hand_layers

    def _sample(self, tex: np.ndarray, b: np.ndarray, size: tuple[float, float]) -> np.ndarray:
        s = self.config.texture_px_per_m
        mx = ((b[..., 0] + size[0] / 2) * s).astype(np.float32)
        my = ((b[..., 1] + size[1] / 2) * s).astype(np.float32)
        return cv2.remap(tex, mx, my, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REFLECT)

    def _pixel_m(self) -> float:
        """One image pixel on the object's plane, m (the edges' ramp)."""
        return 1.0 / (self.camera.fx / self.camera.depth(self.config.object_z))

    def _affine_setup(self):
        """Padded textures and edge-distance images (m, > 0 inside) of the
        object and a hand, in texture pixels."""
        c = self.config
        s = c.texture_px_per_m
        pad_m = max(3 * self._pixel_m(), 0.01)
        pad = int(math.ceil(pad_m * s))
        layers = []
        for tex, size, ellipse in ((self.obj_tex, c.object_size, False), (self.hand_tex, (2 * c.hand_size[0], 2 * c.hand_size[1]), True)):
            padded = cv2.copyMakeBorder(tex, pad, pad, pad, pad, cv2.BORDER_REFLECT)
            h, w = padded.shape
            bx = (np.arange(w, dtype=np.float32) / s - pad / s - size[0] / 2)[None, :]
            by = (np.arange(h, dtype=np.float32) / s - pad / s - size[1] / 2)[:, None]
            if ellipse:
                hs = c.hand_size
                dist = (1.0 - np.sqrt((bx / hs[0]) ** 2 + (by / hs[1]) ** 2)) * min(hs)
            else:
                dist = np.minimum(size[0] / 2 - np.abs(bx), size[1] / 2 - np.abs(by))
            layers.append((padded, dist.astype(np.float32), size, pad / s))
        self._affine_layers = layers

    def _affine_matrix(self, pose, z: float, size, pad_m: float) -> np.ndarray:
        """Image (u, v) → padded-texture pixel of a rigid layer at ``pose``."""
        cam, s = self.camera, self.config.texture_px_per_m
        d = cam.depth(z)
        a, b = d / cam.fx, -d / cam.fy
        x0 = cam.position[0] - a * cam.cx - pose[0]
        y0 = cam.position[1] - b * cam.cy - pose[1]
        cs, sn = math.cos(pose[2]), math.sin(pose[2])
        return s * np.array(
            [
                [cs * a, sn * b, cs * x0 + sn * y0 + size[0] / 2 + pad_m],
                [-sn * a, cs * b, -sn * x0 + cs * y0 + size[1] / 2 + pad_m],
            ]
        )

    def _render_affine(self, st: SceneState) -> np.ndarray:
        if self._affine_layers is None:
            self._affine_setup()
        c = self.config
        w, h = self.camera.width, self.camera.height
        px = self._pixel_m()
        obj, hands = self._layer_poses(st)
        (otex, odist, osize, opad), (htex, hdist, hsize, hpad) = self._affine_layers
        img = self.table.copy()
        flags = cv2.INTER_LINEAR | cv2.WARP_INVERSE_MAP
        for pose, z, tex, dist, size, pad in [(obj, c.object_z, otex, odist, osize, opad)] + [(hp, self._hand_z(), htex, hdist, hsize, hpad) for hp in hands]:
            # Only the layer's bounding box (with its edge ramp) is drawn.
            cs, sn = math.cos(pose[2]), math.sin(pose[2])
            hx, hy = size[0] / 2 + 2 * px, size[1] / 2 + 2 * px
            corners = np.array([[pose[0] + cs * x - sn * y, pose[1] + sn * x + cs * y] for x in (-hx, hx) for y in (-hy, hy)])
            uv = self.camera.project(corners, z)
            u0, v0 = max(0, int(math.floor(uv[:, 0].min()))), max(0, int(math.floor(uv[:, 1].min())))
            u1, v1 = min(w, int(math.ceil(uv[:, 0].max())) + 1), min(h, int(math.ceil(uv[:, 1].max())) + 1)
            if u1 <= u0 or v1 <= v0:
                continue
            m = self._affine_matrix(pose, z, size, pad)
            m[:, 2] += m[:, 0] * u0 + m[:, 1] * v0
            roi = (u1 - u0, v1 - v0)
            layer = cv2.warpAffine(tex, m, roi, flags=flags, borderMode=cv2.BORDER_REPLICATE)
            dd = cv2.warpAffine(dist, m, roi, flags=flags, borderMode=cv2.BORDER_REPLICATE)
            cov = np.clip(0.5 + dd / px, 0, 1)
            sub = img[v0:v1, u0:u1]
            img[v0:v1, u0:u1] = sub * (1 - cov) + layer * cov
        return img

    def render_state(self, st: SceneState, t: float) -> np.ndarray:
        """The noiseless float image of the scene (before occlusion and noise)."""
        c = self.config
        if self.affine:
            gain = 1.0 + c.drift_amplitude * math.sin(2 * math.pi * t / c.drift_period_s)
            return (self._render_affine(st) * gain).astype(np.float32)
        b, cov_obj, hands = self._masks(st, self.uv)
        img = self.table.copy()
        obj = self._sample(self.obj_tex, b, c.object_size)
        img = img * (1 - cov_obj) + obj * cov_obj
        hsize = (2 * c.hand_size[0], 2 * c.hand_size[1])
        for hb, cov in hands:
            img = img * (1 - cov) + self._sample(self.hand_tex, hb, hsize) * cov
        gain = 1.0 + c.drift_amplitude * math.sin(2 * math.pi * t / c.drift_period_s)
        return (img * gain).astype(np.float32)

    def frame(self, k: int, occlusion: bool = True, noise: bool = True) -> Frame:
        """Render frame k (call in increasing k for the occluders' continuity)."""
        c = self.config
        t = self.capture_time(k)
        st = self.motion(t)
        image, occluded = self.image(st, t, occlusion, noise)
        return Frame(k, image, t, self.camera_stamp(k), t + c.exposure_s / 2 + c.readout_s, st, occluded)

    def image(self, st: SceneState, t: float, occlusion: bool = True, noise: bool = True) -> tuple[np.ndarray, bool]:
        """The 8-bit frame of scene ``st`` at kernel time ``t`` (lighting drift,
        occluders, sensor noise) and whether an occluder is in it; for a scene
        given from outside (``node.py --poses``: the plant's truth) instead of
        the renderer's motion. Call in time order for the occluders' continuity."""
        c = self.config
        img = self.render_state(st, t)
        occluded = False
        if occlusion:
            occluded = self._occlude(img)
        if noise and c.noise_grey > 0:
            img = img + self.rng.normal(0.0, c.noise_grey, img.shape).astype(np.float32)
        return np.clip(np.rint(img), 0, 255).astype(np.uint8), occluded

    def _occlude(self, img: np.ndarray) -> bool:
        c = self.config
        h, w = img.shape
        if self._occluder is None and self.rng.random() < c.occlusion_rate_hz / c.rate_hz:
            n = int(self.rng.integers(c.occlusion_frames[0], c.occlusion_frames[1] + 1))
            centre = np.array([self.rng.uniform(0, w), self.rng.uniform(0, h)])
            vel = self.rng.uniform(-15, 15, 2)
            self._occluder = (n, centre, vel)
        if self._occluder is None:
            return False
        n, centre, vel = self._occluder
        axes = (int(w * 0.12), int(h * 0.2))
        mask = np.zeros_like(img, dtype=np.uint8)
        cv2.ellipse(mask, (int(centre[0]), int(centre[1])), axes, 30, 0, 360, 255, -1)
        img[mask > 0] = 25.0
        self._occluder = (n - 1, centre + vel, vel) if n > 1 else None
        return True

    # ---- ground truth -----------------------------------------------------
    def true_flow(self, pts: np.ndarray, k0: int, k1: int) -> tuple[np.ndarray, np.ndarray]:
        """Where the scene points seen at pixels ``pts`` (N, 2) in frame k0 are
        in frame k1, and which layer each belongs to (0 table, 1 object,
        2 hand). Points on the table do not move."""
        c = self.config
        st0 = self.motion(self.capture_time(k0))
        st1 = self.motion(self.capture_time(k1))
        pts = np.asarray(pts, dtype=np.float64).reshape(-1, 2)
        b, cov_obj, hands = self._masks(st0, pts)
        out = pts.copy()
        layer = np.zeros(len(pts), dtype=np.int8)
        obj1, hands1 = self._layer_poses(st1)
        on_obj = cov_obj >= 0.5
        out[on_obj] = self._body_to_pixels(obj1, c.object_z, b[on_obj])
        layer[on_obj] = 1
        for (hb, cov), hp1 in zip(hands, hands1):
            on = cov >= 0.5
            out[on] = self._body_to_pixels(hp1, self._hand_z(), hb[on])
            layer[on] = 2
        return out, layer
