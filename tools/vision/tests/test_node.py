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
