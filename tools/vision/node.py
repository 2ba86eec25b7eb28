#!/usr/bin/env python3
"""tandem's OpenCV vision node: grey frames → pyramidal Lucas–Kanade flow →
one VisionSummary per frame (design §7), printed as JSON lines and, with
--instance, published on the host link's vision channel over iceoryx2.

Frame sources (one of):
  --render MOTION   frames from the built-in renderer (render.py): steady-right,
                    steady-left, lateral, shaking, still; paced at the camera's clock
                    unless --fast (--prerender: all frames rendered first)
  --video FILE      a video file read with cv2.VideoCapture; the frames are
                    stamped from the file's positions (CAP_PROP_POS_MSEC) from
                    the time the file was opened, and paced at that rate
                    unless --fast
  --device DEV      a V4L2 camera (index or /dev/videoN); a frame is stamped
                    at its arrival minus --latency
  --poses           frames rendered from scene poses read on stdin, one line
                    per frame: "T_NS X Y YAW" (the kernel-clock time of the
                    frame and the partner's hands in the world, m, m, rad; the
                    object is held at their far side); answers each line with
                    exactly one JSON line on stdout, {"frame": k} alone while
                    there is no flow yet (the first frame); exits 0 at the end
                    of stdin, 2 on a bad line. This is how `tandem run` drives the node from
                    the plant's truth ([vision] source = "pixels").

Each JSON line has: sequence, stamp_ns, tracked, inliers, moving,
mean_flow_px_s, mean_direction, coherence, velocity_m_s (the mean flow on
the table plane through the intrinsics: depth / f, image v down = world -y),
process_ms (frame in → summary out). The first frame gives no summary (no
flow yet). --csv FILE also writes them in the input format of
`tandem replay trust`, which turns them into the trust trace offline
(arrival_ns is the stamp with --fast, else the time the line was written). Exit 0 at the end of the source or after --count frames; 2 on a
bad argument or a source that cannot be opened.
"""

from __future__ import annotations

import argparse
import json
import os
import pathlib
import sys
import time

HERE = pathlib.Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))

try:
    import cv2  # noqa: E402
    import numpy as np  # noqa: E402
except ImportError as e:
    print(f"node.py: {e} in {sys.executable}: run `cargo xtask setup-python` (tools/vision/requirements.txt)", file=sys.stderr)
    sys.exit(2)

import flow  # noqa: E402
import render  # noqa: E402
import wire  # noqa: E402

MOTIONS = {
    "steady-right": lambda: render.steady((0.2, 0.0)),
    "steady-left": lambda: render.steady((-0.2, 0.0), start=(0.7, 0.0)),
    "lateral": lambda: render.lateral(),
    "shaking": lambda: render.shaking(),
    "still": lambda: render.steady((0.0, 0.0)),
}


def positive(name):
    def f(s):
        try:
            v = float(s)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{name}: {s!r} is not a number")
        if not v > 0:
            raise argparse.ArgumentTypeError(f"{name}: {s!r} must be > 0")
        return v

    return f


def parse(argv):
    ap = argparse.ArgumentParser(prog="node.py", description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    src = ap.add_mutually_exclusive_group(required=True)
    src.add_argument("--render", choices=sorted(MOTIONS), help="render frames of this motion")
    src.add_argument("--video", type=pathlib.Path, help="read this video file")
    src.add_argument("--device", help="V4L2 camera: an index or /dev/videoN")
    src.add_argument("--poses", action="store_true", help="render frames of the scene poses read on stdin (see above)")
    ap.add_argument("--instance", help="publish on tandem/<instance>/vision (default: only print)")
    ap.add_argument("--wait", type=float, default=0.0, help="seconds to wait for a subscriber before the first frame (default 0)")
    ap.add_argument("--count", type=int, help="stop after this many frames")
    ap.add_argument("--rate", type=positive("--rate"), default=30.0, help="renderer frame rate, Hz (default 30)")
    ap.add_argument("--width", type=int, default=640, help="renderer image width, px (default 640)")
    ap.add_argument("--height", type=int, default=480, help="renderer image height, px (default 480)")
    ap.add_argument("--seed", type=int, default=1, help="renderer seed (default 1)")
    ap.add_argument("--fast", action="store_true", help="do not pace frames at the source's rate")
    ap.add_argument("--prerender", action="store_true", help="--render: render all --count frames before the clock starts (for latency measurements)")
    ap.add_argument("--points", type=int, default=200, help="tracked points (default 200)")
    ap.add_argument("--fx", type=positive("--fx"), default=600.0, help="focal length, px (default 600; fy = fx)")
    ap.add_argument("--camera-height", type=float, default=2.0, help="camera height above the floor, m (default 2.0)")
    ap.add_argument("--table-z", type=float, default=0.8, help="height of the tracked plane, m (default 0.8)")
    ap.add_argument("--camera-xy", default="0.5,0.0", help="--poses: the camera's x,y in the world, m (default 0.5,0.0)")
    ap.add_argument("--latency", type=float, default=0.0, help="--device: exposure-to-arrival latency, s (default 0)")
    ap.add_argument("--csv", type=pathlib.Path, help="also write the summaries as the vision CSV of `tandem replay trust` (columns stamp_ns, sequence, tracked, inliers, moving, flow_u, flow_v, direction, coherence, arrival_ns)")
    ap.add_argument("--save-frames", type=pathlib.Path, help="write every --save-every-th frame with points and arrows (PNG) here")
    ap.add_argument("--save-every", type=int, default=15)
    a = ap.parse_args(argv)
    if a.count is not None and a.count < 1:
        ap.error(f"--count: {a.count} must be ≥ 1")
    if not (16 <= a.width <= 8192 and 16 <= a.height <= 8192):
        ap.error(f"--width/--height: {a.width}×{a.height} must be within 16..8192")
    if not 1 <= a.points <= 10000:
        ap.error(f"--points: {a.points} must be within 1..10000")
    if not a.camera_height > a.table_z:
        ap.error(f"--camera-height {a.camera_height} must be above --table-z {a.table_z}")
    if a.latency < 0:
        ap.error(f"--latency: {a.latency} must be ≥ 0")
    if a.prerender and (a.render is None or a.count is None):
        ap.error("--prerender needs --render and --count")
    if a.save_every < 1:
        ap.error(f"--save-every: {a.save_every} must be ≥ 1")
    try:
        xy = [float(v) for v in a.camera_xy.split(",")]
    except ValueError:
        xy = []
    if len(xy) != 2 or not all(abs(v) < 1e3 for v in xy):
        ap.error(f"--camera-xy: {a.camera_xy!r} must be two numbers X,Y (m)")
    a.camera_xy = tuple(xy)
    return a


def make_renderer(a):
    cam = render.CameraModel(width=a.width, height=a.height, fx=a.fx, fy=a.fx, cx=a.width / 2, cy=a.height / 2, position=(0.5, 0.0, a.camera_height), table_z=a.table_z)
    return render.Renderer(MOTIONS[a.render](), cam, render.RenderConfig(rate_hz=a.rate, object_z=a.table_z), seed=a.seed)


HAND_TO_OBJECT = 0.2  # the object's centre beyond the hands along +y (as render.steady), m


def poses_renderer(a):
    cam = render.CameraModel(width=a.width, height=a.height, fx=a.fx, fy=a.fx, cx=a.width / 2, cy=a.height / 2, position=(a.camera_xy[0], a.camera_xy[1], a.camera_height), table_z=a.table_z)
    return render.Renderer(lambda t: render.SceneState((0.0, 0.0, 0.0), (0.0, 0.0)), cam, render.RenderConfig(rate_hz=a.rate, object_z=a.table_z), seed=a.seed, affine=True)


def pose_lines(lines):
    """Parse "T_NS X Y YAW" lines; a bad line is an error naming its number."""
    for i, line in enumerate(lines, 1):
        parts = line.split()
        try:
            if len(parts) != 4:
                raise ValueError
            t_ns = int(parts[0])
            x, y, yaw = (float(v) for v in parts[1:])
            if t_ns < 0 or not all(abs(v) < 1e3 for v in (x, y, yaw)):
                raise ValueError
        except ValueError:
            print(f"node.py: --poses: stdin line {i}: {line.strip()!r} is not \"T_NS X Y YAW\" (ns ≥ 0, then three finite numbers)", file=sys.stderr)
            raise SystemExit(2)
        yield t_ns, x, y, yaw


def run_poses(a, tracker) -> int:
    """The --poses loop: one frame and one JSON line per input line. One
    OpenCV thread: the node shares a loaded machine with the kernel and the
    plant, and a frame's few milliseconds gain nothing from a thread pool."""
    cv2.setNumThreads(1)
    r = poses_renderer(a)
    seq = 0
    for k, (t_ns, x, y, yaw) in enumerate(pose_lines(sys.stdin)):
        t = t_ns * 1e-9
        c, s = np.cos(yaw), np.sin(yaw)
        st = render.SceneState((x - s * HAND_TO_OBJECT, y + c * HAND_TO_OBJECT, yaw), (x, y))
        img, _ = r.image(st, t)
        t_in = time.perf_counter()
        step = tracker.update(img, t)
        if step is None:
            print(json.dumps({"frame": k}), flush=True)
            continue
        s_ = step.summary
        msg = wire.message(s_, t_ns, seq)
        vel = r.camera.metric_velocity(np.array(s_.mean_flow))
        print(json.dumps(summary_json(msg, s_, vel, (time.perf_counter() - t_in) * 1e3) | {"frame": k}), flush=True)
        if a.save_frames and seq % a.save_every == 0:
            cv2.imwrite(str(a.save_frames / f"frame_{seq:05d}.png"), flow.draw(img, step))
        seq += 1
    return 0


def summary_json(msg, s, vel, process_ms):
    return {
        "sequence": msg.sequence,
        "stamp_ns": msg.stamp,
        "tracked": s.tracked,
        "inliers": s.inliers,
        "moving": s.moving,
        "mean_flow_px_s": list(s.mean_flow),
        "mean_direction": msg.mean_direction,
        "coherence": s.coherence,
        "velocity_m_s": [float(vel[0]), float(vel[1])],
        "process_ms": process_ms,
    }


def frames_render(a, r, t0):
    """Rendered frames with their kernel-clock capture stamps. Paced: frame k
    is handed over at t0 + its delivery time (or when it is ready, if the
    renderer is slower than the camera); --fast: at once, with the simulated
    delivery time as its arrival."""
    clock = flow.ClockMap(r.config.exposure_s / 2 + r.config.readout_s)
    cache = None
    if a.prerender:
        cache = [r.frame(k) for k in range(a.count)]
        t0 = time.monotonic()
    k = 0
    while cache is None or k < len(cache):
        f = cache[k] if cache is not None else r.frame(k)
        arrival = t0 + f.delivered
        if not a.fast:
            d = arrival - time.monotonic()
            if d > 0:
                time.sleep(d)
            arrival = max(arrival, time.monotonic())
        yield f.image, clock.capture_time(f.camera_stamp, arrival)
        k += 1


def frames_capture(cap, a, t0, video):
    first = None
    while True:
        ok, img = cap.read()
        if not ok:
            return
        now = time.monotonic()
        if video:
            pos = cap.get(cv2.CAP_PROP_POS_MSEC) / 1000.0
            if first is None:
                first = pos
            stamp = t0 + (pos - first)
            if not a.fast and stamp > now:
                time.sleep(stamp - now)
        else:
            stamp = now - a.latency
        if img.ndim == 3:
            img = cv2.cvtColor(img, cv2.COLOR_BGR2GRAY)
        yield img, stamp


def main(argv=None) -> int:
    a = parse(argv if argv is not None else sys.argv[1:])
    pub = None
    if a.instance:
        pub = wire.Publisher(a.instance)
        if a.wait > 0 and not pub.wait_for_subscriber(a.wait):
            print(f"node.py: no subscriber on tandem/{a.instance}/vision within {a.wait} s", file=sys.stderr)
            return 1
    if a.save_frames:
        try:
            a.save_frames.mkdir(parents=True, exist_ok=True)
        except OSError as e:
            print(f"node.py: --save-frames {a.save_frames}: {e.strerror}", file=sys.stderr)
            return 2
    if a.poses:
        try:
            return run_poses(a, flow.Tracker(flow.FlowConfig(max_points=a.points)))
        except (KeyboardInterrupt, BrokenPipeError):
            return 0
    t0 = time.monotonic()
    cap = None
    if a.render:
        source = frames_render(a, make_renderer(a), t0)
    else:
        if a.video:
            if not a.video.is_file():
                print(f"node.py: --video {a.video}: no such file", file=sys.stderr)
                return 2
            cap = cv2.VideoCapture(str(a.video))
        else:
            dev = int(a.device) if a.device.isdigit() else a.device
            cap = cv2.VideoCapture(dev, cv2.CAP_V4L2)
        if not cap.isOpened():
            what = f"--video {a.video}" if a.video else f"--device {a.device}"
            print(f"node.py: {what}: OpenCV cannot open it", file=sys.stderr)
            return 2
        source = frames_capture(cap, a, t0, bool(a.video))
    cam = render.CameraModel(fx=a.fx, fy=a.fx, position=(0.0, 0.0, a.camera_height), table_z=a.table_z)
    tracker = flow.Tracker(flow.FlowConfig(max_points=a.points))
    csv_file = None
    if a.csv:
        try:
            csv_file = open(a.csv, "w")
        except OSError as e:
            print(f"node.py: --csv {a.csv}: {e.strerror}", file=sys.stderr)
            return 2
        csv_file.write("stamp_ns,sequence,tracked,inliers,moving,flow_u,flow_v,direction,coherence,arrival_ns\n")
    seq = 0
    n = 0
    try:
        for img, stamp in source:
            t_in = time.perf_counter()
            step = tracker.update(img, stamp)
            n += 1
            if step is not None:
                s = step.summary
                msg = wire.message(s, round(stamp * 1e9), seq)
                if pub is not None:
                    pub.send(msg)
                done = time.perf_counter()
                vel = cam.metric_velocity(np.array(s.mean_flow))
                print(json.dumps(summary_json(msg, s, vel, (done - t_in) * 1e3)), flush=True)
                if csv_file is not None:
                    arrival = max(msg.stamp, round(time.monotonic() * 1e9)) if not a.fast else msg.stamp
                    csv_file.write(
                        f"{msg.stamp},{seq},{s.tracked},{s.inliers},{int(s.moving)},{s.mean_flow[0]!r},{s.mean_flow[1]!r},{msg.mean_direction!r},{s.coherence!r},{arrival}\n"
                    )
                if a.save_frames and seq % a.save_every == 0:
                    cv2.imwrite(str(a.save_frames / f"frame_{seq:05d}.png"), flow.draw(img, step))
                seq += 1
            if a.count is not None and n >= a.count:
                break
    except KeyboardInterrupt:
        pass
    finally:
        if cap is not None:
            cap.release()
        if csv_file is not None:
            csv_file.close()
    return 0


if __name__ == "__main__":
    sys.exit(main())
