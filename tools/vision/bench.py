#!/usr/bin/env python3
"""Frame-to-summary latency of the OpenCV vision node (not part of the tests).

Renders --frames frames (640×480 by default) of a steady co-carry motion
first, then times, per frame, ``Tracker.update`` (L–K forward and backward,
outlier rejection, re-detection when needed) plus building the wire
message: frame in → summary out, with --points tracked points. Prints the
median, 90th and 99th percentiles and the maximum in ms (wall time), the median process CPU time, the mean tracked
points, and OpenCV's version and thread count.

Usage: bench.py [--frames N] [--points N] [--width W --height H] [--threads N]
"""

import argparse
import pathlib
import sys
import time

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parent))

import cv2  # noqa: E402
import numpy as np  # noqa: E402

import flow  # noqa: E402
import render  # noqa: E402
import wire  # noqa: E402


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--frames", type=int, default=300)
    ap.add_argument("--points", type=int, default=200)
    ap.add_argument("--width", type=int, default=640)
    ap.add_argument("--height", type=int, default=480)
    ap.add_argument("--threads", type=int, help="cv2.setNumThreads (default: OpenCV's choice)")
    a = ap.parse_args()
    if a.frames < 10 or a.points < 1:
        ap.error("--frames must be ≥ 10 and --points ≥ 1")
    if a.threads is not None:
        cv2.setNumThreads(a.threads)
    cam = render.CameraModel(width=a.width, height=a.height, cx=a.width / 2, cy=a.height / 2)
    r = render.Renderer(render.lateral(), cam, seed=11)
    frames = [r.frame(k) for k in range(a.frames)]
    tr = flow.Tracker(flow.FlowConfig(max_points=a.points))
    times, cpu, tracked = [], [], []
    for f in frames:
        t = time.perf_counter()
        c = time.process_time()
        step = tr.update(f.image, f.scene_time)
        if step is not None:
            wire.message(step.summary, round(f.scene_time * 1e9), 0)
            times.append(time.perf_counter() - t)
            cpu.append(time.process_time() - c)
            tracked.append(step.summary.tracked)
    ms = np.array(times) * 1e3
    print(f"opencv {cv2.__version__}, threads {cv2.getNumThreads()}, {a.width}x{a.height}, {a.frames} frames")
    print(f"tracked points: mean {np.mean(tracked):.1f}, min {min(tracked)}")
    print(
        "frame-to-summary ms: median {:.2f}  p90 {:.2f}  p99 {:.2f}  max {:.2f}".format(
            np.median(ms), np.percentile(ms, 90), np.percentile(ms, 99), ms.max()
        )
    )
    print(f"process CPU time per frame ms (all threads): median {np.median(cpu) * 1e3:.2f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
