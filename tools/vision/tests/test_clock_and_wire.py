"""The camera-clock mapping, the renderer's timing and the wire layout."""
import ctypes
import math

import numpy as np

import flow
import render
import wire


def test_renderer_timing_follows_the_camera_clock():
    cfg = render.RenderConfig(clock_offset_s=7.0, clock_drift_ppm=100.0)
    r = render.Renderer(render.steady(), config=cfg, seed=0)
    f0, f1 = r.frame(0), r.frame(30)
    assert math.isclose(f1.camera_stamp - f0.camera_stamp, 1.0)
    assert math.isclose(f1.scene_time - f0.scene_time, 1.0 / (1 + 100e-6))
    assert math.isclose(f0.delivered - f0.scene_time, cfg.exposure_s / 2 + cfg.readout_s)


def test_clock_map_recovers_the_capture_time():
    cfg = render.RenderConfig(clock_offset_s=1234.5, clock_drift_ppm=80.0)
    r = render.Renderer(render.steady(), config=cfg, seed=0)
    clock = flow.ClockMap(cfg.exposure_s / 2 + cfg.readout_s)
    rng = np.random.default_rng(1)
    worst = 0.0
    for k in range(300):
        t = r.capture_time(k)
        arrival = t + cfg.exposure_s / 2 + cfg.readout_s + rng.exponential(0.003)  # transport jitter ≥ 0
        est = clock.capture_time(r.camera_stamp(k), arrival)
        if k >= 60:
            worst = max(worst, abs(est - t))
    assert worst < 1e-3, f"capture-time error {worst * 1e3:.3f} ms"


def test_wire_layout_and_message():
    assert ctypes.sizeof(wire.VisionSummary) == 56
    assert wire.VisionSummary.mean_flow.offset == 24 and wire.VisionSummary.coherence.offset == 48
    s = flow.Summary(tracked=40, inliers=38, mean_flow=(-50.0, 0.0), mean_direction=-math.pi, coherence=0.9, moving=True)
    m = wire.message(s, 123, 2**32 + 5)
    assert (m.stamp, m.sequence, m.tracked, m.inliers, m.moving) == (123, 5, 40, 38, 1)
    assert m.mean_direction == math.pi and list(m.mean_flow) == [-50.0, 0.0]
