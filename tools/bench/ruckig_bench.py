#!/usr/bin/env python3
"""Ruckig (PyPI `ruckig`) peer figures for the trajectory benchmark.

Measures, for the same number of DoF as the tandem bench (6):

* fresh: the target changes every cycle, so every `update` runs a full
  calculation (the peer of a receding-horizon re-solve). Reported both as
  Ruckig's own `calculation_duration` (C++-internal, µs) and as the wall
  time of the Python `update` call.
* steady: nothing changes, `update` only samples the trajectory (the peer
  of a 1 kHz sample). Wall time of the Python call (includes the binding).

Prints one JSON object on stdout. Usage: ruckig_bench.py [--cycles N]
(`--mode fresh|steady --cycles N` runs only that loop, for callgrind).
"""
import argparse
import json
import statistics
import time

from ruckig import InputParameter, OutputParameter, Result, Ruckig

DOF = 6
DT = 0.001


def make():
    otg = Ruckig(DOF, DT)
    inp = InputParameter(DOF)
    out = OutputParameter(DOF)
    inp.current_position = [0.0] * DOF
    inp.current_velocity = [0.0] * DOF
    inp.current_acceleration = [0.0] * DOF
    inp.target_position = [0.25 + 0.01 * i for i in range(DOF)]
    inp.target_velocity = [0.0] * DOF
    inp.target_acceleration = [0.0] * DOF
    inp.max_velocity = [10.0] * DOF
    inp.max_acceleration = [100.0] * DOF
    inp.max_jerk = [1000.0] * DOF
    return otg, inp, out


def fresh(cycles):
    """Target changes every cycle: every update recalculates."""
    otg, inp, out = make()
    calc_us, wall_ns = [], []
    for k in range(cycles):
        w = (k % 97) * 1e-3
        inp.target_position = [0.25 + w + 0.01 * i for i in range(DOF)]
        t0 = time.perf_counter_ns()
        res = otg.update(inp, out)
        t1 = time.perf_counter_ns()
        assert res in (Result.Working, Result.Finished), res
        assert out.new_calculation
        calc_us.append(out.calculation_duration)
        wall_ns.append(t1 - t0)
        out.pass_to_input(inp)
    return calc_us, wall_ns


def steady(cycles, bare=False):
    """Nothing changes: update only advances along the current trajectory.

    The standard Ruckig loop (`update`, then `out.pass_to_input(inp)`; with
    the Python binding, `update` without `pass_to_input` recalculates every
    time). Timed as one bulk loop; the same loop with `pass_to_input` alone
    is subtracted, so the figure is the `update` call (C++ plus the thin
    binding). Returns ns per update.
    """
    otg, inp, out = make()
    inp.target_position = [1000.0 + i for i in range(DOF)]  # far: stays Working
    otg.update(inp, out)
    out.pass_to_input(inp)
    update, passing = otg.update, out.pass_to_input
    t0 = time.perf_counter_ns()
    for _ in range(cycles):
        res = update(inp, out)
        passing(inp)
    t1 = time.perf_counter_ns()
    assert res == Result.Working and not out.new_calculation
    if bare:
        return None
    for _ in range(cycles):
        passing(inp)
    t2 = time.perf_counter_ns()
    return ((t1 - t0) - (t2 - t1)) / cycles


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--cycles", type=int, default=20000)
    ap.add_argument("--mode", choices=["fresh", "steady"])
    args = ap.parse_args()
    if args.mode == "fresh":
        fresh(args.cycles)
        return
    if args.mode == "steady":
        steady(args.cycles, bare=True)
        return
    fresh(1000)  # warm-up
    calc_us, fresh_wall = fresh(args.cycles)
    steady_wall = steady(args.cycles)
    import ruckig

    print(json.dumps({
        "ruckig_version": getattr(ruckig, "__version__", "unknown"),
        "dof": DOF,
        "cycles": args.cycles,
        "fresh_calculation_us_median": statistics.median(calc_us),
        "fresh_update_wall_ns_median": statistics.median(fresh_wall),
        "steady_update_wall_ns_mean": steady_wall,
    }))


if __name__ == "__main__":
    main()
