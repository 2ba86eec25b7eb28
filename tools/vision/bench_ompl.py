#!/usr/bin/env python3
"""OMPL's RRTConnect on the assisting planner's 100 random workspaces, next
to tandem's (``rrt`` crate) RRT-Connect on the same problems. Not a test.

    TANDEM_BENCH_EXPORT=ws.json cargo test -p tandem-sim --release --lib \\
        export_random_workspaces -- --ignored
    python -m venv /tmp/ompl && /tmp/ompl/bin/pip install ompl==2.0.1
    /tmp/ompl/bin/python tools/vision/bench_ompl.py ws.json

Each case: RRTConnect (range = the exported ``extend_length``, state
validity = distance to every obstacle and the bounds above clearance +
margin, motions checked every ``check_step``) between each pair of
neighbouring waypoints, 1 s per segment at most; a case succeeds when every
segment has an exact solution. The time is the sum of the segments' solve
times (no simplification); tandem's, exported with the file, is its
``plan_path`` (segments and shortcuts; an already free straight segment is
taken without growing a tree)."""

from __future__ import annotations

import json
import math
import statistics
import sys
import time


def distance(o, p):
    if o["kind"] == "box":
        dx = max(o["min"][0] - p[0], 0.0, p[0] - o["max"][0])
        dy = max(o["min"][1] - p[1], 0.0, p[1] - o["max"][1])
        if dx == 0 and dy == 0:
            return -min(p[0] - o["min"][0], o["max"][0] - p[0], p[1] - o["min"][1], o["max"][1] - p[1])
        return math.hypot(dx, dy)
    return math.hypot(p[0] - o["centre"][0], p[1] - o["centre"][1]) - o["radius"]


def main(argv) -> int:
    if len(argv) != 1:
        print("usage: bench_ompl.py WORKSPACES.json", file=sys.stderr)
        return 2
    try:
        cases = json.load(open(argv[0]))
    except (OSError, ValueError) as e:
        print(f"bench_ompl.py: {argv[0]}: {e}", file=sys.stderr)
        return 2
    try:
        from ompl import base as ob, geometric as og, util as ou
    except ImportError as e:
        print(f"bench_ompl.py: {e}: pip install ompl==2.0.1", file=sys.stderr)
        return 2
    ou.setLogLevel(ou.LogLevel.LOG_WARN)
    rows = []
    for c in cases:
        need = c["clearance"] + c["margin"]
        lo, hi = c["min"], c["max"]

        def free(p, c=c, need=need, lo=lo, hi=hi):
            if min(p[0] - lo[0], hi[0] - p[0], p[1] - lo[1], hi[1] - p[1]) < need:
                return False
            return all(distance(o, p) >= need for o in c["obstacles"])

        sp = ob.RealVectorStateSpace(2)
        b = ob.RealVectorBounds(2)
        for i in range(2):
            b.setLow(i, lo[i])
            b.setHigh(i, hi[i])
        sp.setBounds(b)
        ok, ms, vertices = True, 0.0, 0
        wps = c["waypoints"]
        for a, z in zip(wps, wps[1:]):
            ss = og.SimpleSetup(sp)
            ss.setStateValidityChecker(lambda s, free=free: free((s[0], s[1])))
            si = ss.getSpaceInformation()
            si.setStateValidityCheckingResolution(c["check_step"] / sp.getMaximumExtent())
            start, goal = sp.allocState(), sp.allocState()
            start[0], start[1], goal[0], goal[1] = a[0], a[1], z[0], z[1]
            ss.setStartAndGoalStates(start, goal)
            planner = og.RRTConnect(si)
            planner.setRange(c["extend_length"])
            ss.setPlanner(planner)
            t = time.perf_counter()
            ss.solve(1.0)
            ms += (time.perf_counter() - t) * 1e3
            pd = ob.PlannerData(si)
            planner.getPlannerData(pd)
            vertices += pd.numVertices()
            if not ss.haveExactSolutionPath():
                ok = False
                break
        rows.append((c["case"], ok, ms, vertices, c["tandem"]))
    def summary(name, oks, times, verts):
        t = sorted(times)
        print(f"{name}: {sum(oks)}/{len(oks)} cases with every segment solved; time median {statistics.median(t):.2f} ms, "
              f"p90 {t[int(0.9 * (len(t) - 1))]:.2f} ms, max {t[-1]:.2f} ms; tree vertices median {statistics.median(verts):.0f}")
    summary("OMPL RRTConnect", [r[1] for r in rows], [r[2] for r in rows], [r[3] for r in rows])
    summary("tandem rrt crate", [r[4]["ok"] for r in rows], [r[4]["ms"] for r in rows], [r[4]["tree_vertices"] for r in rows])
    both = sum(1 for r in rows if r[1] and r[4]["ok"])
    only_ompl = [r[0] for r in rows if r[1] and not r[4]["ok"]]
    only_tandem = [r[0] for r in rows if r[4]["ok"] and not r[1]]
    print(f"both {both}; only OMPL {len(only_ompl)} {only_ompl}; only tandem {len(only_tandem)} {only_tandem}")
    sys.stdout.flush()
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
