"""node.py as a process: the renderer source, a video file, bad arguments."""
import json
import math
import pathlib
import subprocess
import sys

import cv2
import numpy as np

import render

NODE = pathlib.Path(__file__).resolve().parents[1] / "node.py"


def node(*args):
    return subprocess.run([sys.executable, str(NODE), *args], capture_output=True, text=True, timeout=120)


def lines(out):
    return [json.loads(line) for line in out.splitlines() if line.strip()]


def test_render_source_prints_summaries(tmp_path):
    p = node("--render", "steady-left", "--count", "8", "--fast", "--save-frames", str(tmp_path), "--save-every", "3")
    assert p.returncode == 0, p.stderr
    rows = lines(p.stdout)
    assert [r["sequence"] for r in rows] == list(range(7))
    for r in rows:
        assert r["moving"] and abs(abs(r["mean_direction"]) - math.pi) < 0.05
        assert abs(r["velocity_m_s"][0] + 0.2) < 0.01
    stamps = [r["stamp_ns"] for r in rows]
    assert all(abs((b - a) * 1e-9 - 1 / 30) < 1e-4 for a, b in zip(stamps, stamps[1:]))
    assert sorted(x.name for x in tmp_path.iterdir()) == ["frame_00000.png", "frame_00003.png", "frame_00006.png"]


def test_video_file_source(tmp_path):
    clip = tmp_path / "clip.avi"
    w = cv2.VideoWriter(str(clip), cv2.VideoWriter_fourcc(*"MJPG"), 30.0, (640, 480), isColor=False)
    assert w.isOpened()
    r = render.Renderer(render.steady((0.2, 0.0)), seed=2)
    for k in range(12):
        w.write(r.frame(k).image)
    w.release()
    p = node("--video", str(clip), "--fast")
    assert p.returncode == 0, p.stderr
    rows = lines(p.stdout)
    assert len(rows) == 11
    for row in rows:
        assert row["moving"] and abs(row["mean_direction"]) < 0.05, row
        assert abs(row["velocity_m_s"][0] - 0.2) < 0.01, row


def test_bad_arguments_exit_2(tmp_path):
    for args, msg in [
        (["--video", str(tmp_path / "none.avi")], "no such file"),
        (["--render", "steady-left", "--count", "0"], "--count"),
        (["--render", "steady-left", "--rate", "-3"], "--rate"),
        (["--render", "steady-left", "--camera-height", "0.5"], "--camera-height"),
    ]:
        p = node(*args)
        assert p.returncode == 2 and msg in p.stderr, (args, p.stderr)
    junk = tmp_path / "junk.avi"
    junk.write_bytes(b"not a video")
    p = node("--video", str(junk))
    assert p.returncode == 2 and "cannot open" in p.stderr, p.stderr


def tandem_bin():
    import os

    root = pathlib.Path(__file__).resolve().parents[3]
    b = pathlib.Path(os.environ.get("TANDEM_BIN", root / "target" / "debug" / "tandem"))
    if not b.exists():
        subprocess.run(["cargo", "build", "-p", "tandem-cli", "--bin", "tandem"], cwd=root, check=True)
    return b


def trust_from_video(tmp_path, motion, frames, name):
    """Render a clip, run node.py --video --csv on it, replay the trust stage on the CSV."""
    clip = tmp_path / f"{name}.avi"
    w = cv2.VideoWriter(str(clip), cv2.VideoWriter_fourcc(*"MJPG"), 30.0, (640, 480), isColor=False)
    r = render.Renderer(motion, seed=4)
    for k in range(frames):
        w.write(r.frame(k).image)
    w.release()
    csv = tmp_path / f"{name}.csv"
    p = node("--video", str(clip), "--fast", "--csv", str(csv))
    assert p.returncode == 0, p.stderr
    out = tmp_path / f"{name}-trust.csv"
    q = subprocess.run([str(tandem_bin()), "replay", "trust", "--input", str(csv), "--output", str(out)], capture_output=True, text=True, timeout=120)
    assert q.returncode == 0, q.stderr
    import csv as csvmod

    with open(out) as f:
        return [row for row in csvmod.DictReader(f) if row["event"] == "vision"]


def test_video_to_trust_lateral_motion_opens_the_gate(tmp_path):
    # Leftward carry: every summary accepted, trust rises, the gate opens.
    rows = trust_from_video(tmp_path, render.steady((-0.2, 0.0), start=(0.9, 0.0)), 45, "left")
    assert len(rows) == 44 and all(r["accepted"] == "1" for r in rows)
    assert any(r["gate_open"] == "1" for r in rows)
    assert float(rows[-1]["trust"]) > 0.3


def test_video_to_trust_shaking_never_opens_the_gate(tmp_path):
    rows = trust_from_video(tmp_path, render.shaking(), 45, "shake")
    assert len(rows) == 44
    assert all(r["gate_open"] == "0" and r["moving"] == "0" for r in rows)
    assert all(float(r["trust"]) == 0.0 for r in rows)


def test_tandem_vision_video_prints_summaries_and_trust(tmp_path):
    clip = tmp_path / "left.avi"
    w = cv2.VideoWriter(str(clip), cv2.VideoWriter_fourcc(*"MJPG"), 30.0, (640, 480), isColor=False)
    r = render.Renderer(render.steady((-0.2, 0.0), start=(0.9, 0.0)), seed=6)
    for k in range(30):
        w.write(r.frame(k).image)
    w.release()
    p = subprocess.run(
        [str(tandem_bin()), "vision", "--video", str(clip), "--fast", "--python", sys.executable, "--node", str(NODE)],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert p.returncode == 0, p.stderr
    lines_ = p.stdout.splitlines()
    assert lines_[0].split() == ["sequence", "direction_rad", "speed_px_s", "vx_m_s", "vy_m_s", "moving", "trust", "gate"]
    rows = [line.split() for line in lines_[1:]]
    assert len(rows) == 29
    assert all(abs(abs(float(x[1])) - math.pi) < 0.05 and abs(float(x[3]) + 0.2) < 0.01 for x in rows)
    assert rows[-1][7] == "open" and float(rows[-1][6]) > 0.3
    p = subprocess.run([str(tandem_bin()), "vision", "--video", str(tmp_path / "none.avi")], capture_output=True, text=True, timeout=60)
    assert p.returncode == 2 and "no such file" in p.stderr


def test_affine_renderer_draws_the_exact_renderers_image():
    """The warpAffine path of --poses against the per-pixel maps, rotated
    and shifted layers, two image sizes: the same image within a few grey
    levels at the worst pixel and 0.01 on average."""
    for w, h, f in ((320, 240, 300.0), (640, 480, 600.0)):
        cam = render.CameraModel(width=w, height=h, fx=f, fy=f, cx=w / 2, cy=h / 2)
        for pose in ((0.45, 0.15, 0.0), (0.45, 0.15, 0.3), (1.1, 0.5, -0.2)):
            st = render.SceneState(pose, (pose[0] + 0.05, pose[1] - 0.2))
            exact = render.Renderer(render.steady(), cam, seed=1).render_state(st, 1.0)
            fast = render.Renderer(render.steady(), cam, seed=1, affine=True).render_state(st, 1.0)
            d = np.abs(exact - fast)
            assert d.mean() < 0.01 and d.max() < 4.0, (w, pose, d.mean(), d.max())


def test_poses_source_tracks_the_hands_it_is_given():
    """--poses: one JSON line per input line, {"frame": 0} first; a carry at
    0.18 m/s along +x is seen as that velocity; a bad line exits 2 naming it."""
    poses = "".join(f"{k * 33_333_333} {0.5 + 0.006 * k:.4f} 0.0 0.0\n" for k in range(10))
    p = subprocess.run(
        [sys.executable, str(NODE), "--poses", "--width", "320", "--height", "240", "--fx", "300", "--camera-xy", "0.55,0.2"],
        input=poses, capture_output=True, text=True, timeout=120,
    )
    assert p.returncode == 0, p.stderr
    rows = lines(p.stdout)
    assert [r["frame"] for r in rows] == list(range(10))
    assert rows[0] == {"frame": 0}
    for r in rows[1:]:
        assert r["moving"] and r["inliers"] > 50
        assert abs(r["velocity_m_s"][0] - 0.18) < 0.009 and abs(r["velocity_m_s"][1]) < 0.009
        assert r["stamp_ns"] == r["frame"] * 33_333_333
    bad = subprocess.run([sys.executable, str(NODE), "--poses"], input="0 0 0 0\n1 2 x\n", capture_output=True, text=True, timeout=120)
    assert bad.returncode == 2 and "stdin line 2: '1 2 x'" in bad.stderr, bad.stderr
