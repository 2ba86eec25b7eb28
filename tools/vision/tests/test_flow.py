"""The OpenCV tracker against the renderer's ground truth (issue 16 oracles):
median end-point error ≤ 0.1 px and direction error ≤ 2° on textured
frames; the summary's velocity within 5 % of the true hand motion in steady
motion; the shaking false positive is not "moving"; points come back after
occlusion and after leaving the view."""
import math

import numpy as np
import pytest

import flow
import render

FRAMES = 20


def angle_error(a, b):
    """Wrapped angle between the displacement vectors a and b (N, 2), radians."""
    d = np.arctan2(a[:, 1], a[:, 0]) - np.arctan2(b[:, 1], b[:, 0])
    return np.abs((d + np.pi) % (2 * np.pi) - np.pi)


def run(motion, frames=FRAMES, seed=3, config=None, occlusion=False):
    r = render.Renderer(motion, config=config or render.RenderConfig(occlusion_rate_hz=0.0), seed=seed)
    tr = flow.Tracker()
    steps = []
    for k in range(frames):
        f = r.frame(k, occlusion=occlusion)
        s = tr.update(f.image, f.scene_time)
        if s is not None:
            steps.append((k, f, s))
    return r, steps


@pytest.mark.parametrize(
    "velocity,yaw_rate",
    [((0.2, 0.0), 0.0), ((-0.2, 0.0), 0.0), ((0.12, -0.09), 0.0), ((0.0, 0.25), 0.0), ((0.15, 0.05), 0.2)],
)
def test_flow_accuracy_against_ground_truth(velocity, yaw_rate):
    r, steps = run(render.steady(velocity, yaw_rate=yaw_rate))
    epe, ang = [], []
    for k, _, s in steps:
        gt, layer = r.true_flow(s.p0, k - 1, k)
        moving = layer > 0  # points on the object or the hands (the table has no corners)
        assert moving.mean() > 0.9, f"frame {k}: {moving.mean():.2f} of the points are on the scene's moving parts"
        epe.append(np.linalg.norm(s.p1[moving] - gt[moving], axis=1))
        ang.append(angle_error(s.p1[moving] - s.p0[moving], gt[moving] - s.p0[moving]))
    epe, ang = np.concatenate(epe), np.concatenate(ang)
    assert len(epe) >= 150 * (FRAMES - 1)
    assert np.median(epe) <= 0.1, f"median end-point error {np.median(epe):.4f} px"
    assert math.degrees(np.median(ang)) <= 2.0, f"median direction error {math.degrees(np.median(ang)):.3f}°"


@pytest.mark.parametrize("velocity", [(0.2, 0.0), (-0.2, 0.0), (0.1, 0.1), (-0.05, -0.15)])
def test_summary_follows_the_hand_in_steady_motion(velocity):
    r, steps = run(render.steady(velocity), config=render.RenderConfig())  # noise, drift, default occlusion rate
    truth = np.array(velocity)
    for k, f, s in steps:
        v = r.camera.metric_velocity(np.array(s.summary.mean_flow), r.config.object_z)
        err = np.linalg.norm(v - truth)
        assert err <= 0.05 * np.linalg.norm(truth), f"frame {k}: summary {v} vs hand {truth}"
        assert s.summary.moving and s.summary.coherence > 0.99
        want_dir = math.atan2(-truth[1], truth[0])  # image v is world -y
        d = abs((s.summary.mean_direction - want_dir + math.pi) % (2 * math.pi) - math.pi)
        assert d <= 0.05, f"frame {k}: direction {s.summary.mean_direction} vs {want_dir}"
        assert -math.pi < s.summary.mean_direction <= math.pi


def test_shaking_hands_on_a_still_object_are_not_moving():
    _, steps = run(render.shaking(), frames=40)
    for k, _, s in steps:
        assert not s.summary.moving, f"frame {k}: {s.summary}"


def test_still_scene_is_not_moving():
    _, steps = run(render.steady((0.0, 0.0)), config=render.RenderConfig())
    assert all(not s.summary.moving and s.summary.inliers > 100 for _, _, s in steps)


def test_occlusion_loses_points_and_redetection_brings_them_back():
    cfg = render.RenderConfig(occlusion_rate_hz=6.0, occlusion_frames=(4, 6))
    r, steps = run(render.steady((0.2, 0.0)), frames=60, config=cfg, occlusion=True)
    occluded = [f.occluded for _, f, _ in steps]
    assert sum(occluded) >= 10
    assert sum(s.redetected for _, _, s in steps) > 0
    for k, f, s in steps:
        # Points under the occluder fail the forward–backward check or
        # become outliers; the summary stays right.
        v = r.camera.metric_velocity(np.array(s.summary.mean_flow), cfg.object_z)
        assert s.summary.inliers >= 20, f"frame {k}: {s.summary}"
        assert np.linalg.norm(v - [0.2, 0.0]) <= 0.01, f"frame {k}: {v}"


def test_points_that_leave_the_view_are_found_again():
    # 0.9 m/s to the right from x = 0.5: the object (and the hands) leave the
    # 640 px view (x ≤ 1.14 m at 1.2 m depth) after about 1 s; from t = 1.2 s
    # the motion goes back and brings them in again.
    def motion(t):
        x = 0.5 + 0.9 * t if t < 1.2 else 0.5 + 0.9 * 1.2 - 0.9 * (t - 1.2)
        return render.SceneState((x, 0.0, 0.0), (x, -0.2))

    _, steps = run(motion, frames=90)
    out = [s.summary for k, _, s in steps if 1.05 < k / 30 < 1.3]
    # Out of view: only corners of the sensor noise on the plain table are left.
    assert out and all(s.tracked <= 100 and math.hypot(*s.mean_flow) < 25 for s in out), out
    back = [s.summary for k, _, s in steps if 2.0 < k / 30 < 2.7]
    assert all(s.tracked >= 40 and abs(s.mean_flow[0] + 450) < 5 for s in back), back
    assert max(s.tracked for s in back) >= 140, "re-detection fills the set up again"
    assert sum(s.redetected for _, _, s in steps) > 200


def test_outliers_do_not_move_the_summary():
    rng = np.random.default_rng(5)
    flows = np.tile([[-100.0, 2.0]], (60, 1)) + rng.normal(0, 3, (60, 2))
    flows[:8] = rng.uniform(-800, 800, (8, 2))
    s, mask = flow.summarise(flows, flow.FlowConfig())
    assert s.tracked == 60 and s.inliers <= 52 and not mask[:8].any()
    assert abs(s.mean_flow[0] + 100) < 2 and abs(s.mean_flow[1] - 2) < 2
    assert abs(abs(s.mean_direction) - math.pi) < 0.05


def test_circular_mean_direction_of_leftward_flow():
    s, _ = flow.summarise(np.array([[-100.0, 5.0], [-100.0, -5.0], [-100.0, 4.0], [-100.0, -4.0]]), flow.FlowConfig())
    assert abs(abs(s.mean_direction) - math.pi) < 1e-9


def test_empty_frames_are_safe():
    s, mask = flow.summarise(np.empty((0, 2)), flow.FlowConfig())
    assert (s.tracked, s.inliers, s.moving) == (0, 0, False) and len(mask) == 0
    tr = flow.Tracker()
    blank = np.full((480, 640), 90, np.uint8)
    assert tr.update(blank, 0.0) is None
    step = tr.update(blank, 1 / 30)
    assert step.summary.tracked == 0


def test_bad_inputs_name_the_key():
    with pytest.raises(ValueError, match="flow: window"):
        flow.FlowConfig(window=4).validate()
    with pytest.raises(ValueError, match="render: rate_hz"):
        render.Renderer(render.steady(), config=render.RenderConfig(rate_hz=0))
    with pytest.raises(ValueError, match="2-D uint8"):
        flow.Tracker().update(np.zeros((4, 4, 3), np.uint8), 0.0)
    with pytest.raises(ValueError, match="clock: latency_s"):
        flow.ClockMap(-1.0)
