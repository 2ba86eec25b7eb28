"""The kernel's serial-arm kinematics next to Pinocchio, in one run (not part of the tests).

    .venv/bin/python tools/kinematics/bench.py        (or `cargo xtask bench-kinematics`)

Workload: the 1024 configurations of kernel/examples/support/kinematics_workload.rs (a Weyl sequence
inside the joint limits), cycled. For the iiwa 14 R820 and the UR5e:

* kernel (Rust, release): `forward`, `forward_jacobian` and one full DLS step (FK + Jacobian + damping
  + null space + limits): criterion medians; the best of 5 timed runs of 200,000 calls by
  examples/kinematics_callgrind.rs (the C++ harness's method); callgrind instructions per call
  (difference of a run with 10,000 calls and one with none);
* Pinocchio C++ (the pinned `pin` wheel's headers and libpinocchio_default, g++ -O3, same machine):
  forwardKinematics; computeJointJacobians; computeJointJacobians + updateFramePlacements +
  getFrameJacobian(LOCAL_WORLD_ALIGNED) at the flange (= the kernel's forward_jacobian), best of 5
  timed runs of 200,000 calls, and callgrind instructions per call the same way. The kernel's and
  Pinocchio's timed runs alternate, 3 rounds, the best kept;
* Pinocchio from Python (the same three calls in a Python loop), and the cost of one bound call that
  does no work (forwardKinematics of a model without joints): the binding overhead.

Prints a Markdown table on stdout.
"""

import hashlib
import json
import os
import pathlib
import platform
import re
import subprocess
import sys
import time

import numpy as np
import pinocchio as pin

HERE = pathlib.Path(__file__).resolve().parent
ROOT = HERE.parents[1]
OUT = ROOT / "target" / "kinematics-bench"
ARMS = ["iiwa14", "ur5e"]
PRIMES = [2, 3, 5, 7, 11, 13, 17, 19]


def sh(args, **kw):
    print("bench: $", " ".join(map(str, args)), file=sys.stderr, flush=True)
    return subprocess.run(args, check=True, cwd=ROOT, **kw)


def callgrind(cmd_zero, cmd_n, n):
    def ir(cmd):
        f = OUT / "cg.out"
        subprocess.run(["valgrind", "--tool=callgrind", f"--callgrind-out-file={f}"] + cmd, check=True, capture_output=True)
        m = re.search(r"^summary:\s+(\d+)", f.read_text(), re.M)
        f.unlink()
        return int(m.group(1))

    return (ir(cmd_n) - ir(cmd_zero)) / n


def prefix():
    import cmeel

    return pathlib.Path(cmeel.__file__).resolve().parent.parent / "cmeel.prefix"


def build_cpp():
    p = prefix()
    src = HERE / "bench_pinocchio.cpp"
    exe = OUT / "bench_pinocchio"
    flags = [
        "-O3", "-DNDEBUG", "-std=c++17", "-DPINOCCHIO_ENABLE_TEMPLATE_INSTANTIATION",
        "-DBOOST_MPL_LIMIT_LIST_SIZE=30", "-DBOOST_MPL_LIMIT_VECTOR_SIZE=30", "-DBOOST_MPL_CFG_NO_PREPROCESSED_HEADERS",
        f"-I{p / 'include'}", f"-I{p / 'include' / 'eigen3'}",
    ]
    libs = [f"-L{p / 'lib'}", "-lpinocchio_default", f"-Wl,-rpath,{p / 'lib'}"]
    key = hashlib.sha256((src.read_text() + " ".join(flags + libs) + pin.__version__).encode()).hexdigest()
    stamp = OUT / "bench_pinocchio.sha256"
    if not (exe.exists() and stamp.exists() and stamp.read_text() == key):
        sh(["g++", *flags, src, "-o", exe, *libs])
        stamp.write_text(key)
    return exe


def table(arm):
    dump = ROOT / "target" / "release" / "examples" / "kinematics_dump"
    return json.loads(subprocess.run([dump, "table", arm], capture_output=True, text=True, check=True).stdout)


def cpp_args(tab):
    a = []
    for row, lim in zip(tab["rows"], tab["limits"]):
        a += [repr(v) for v in row] + [repr(lim[0]), repr(lim[1])]
    return a + [repr(v) for v in tab["flange"]]


def configurations(tab):
    lim = np.array(tab["limits"])
    k = np.arange(1, 1025)[:, None]
    g = np.mod(k * np.sqrt(np.array(PRIMES[: len(lim)], dtype=np.float64)), 1.0)
    return lim[:, 0] + (lim[:, 1] - lim[:, 0]) * g


def python_pinocchio(tab):
    model = pin.Model()
    parent = 0

    def mdh(alpha, a, d, theta):
        rx = pin.utils.rotate("x", alpha)
        rz = pin.utils.rotate("z", theta)
        return pin.SE3(rx, np.zeros(3)) * pin.SE3(np.eye(3), np.array([a, 0, 0])) * pin.SE3(rz, np.zeros(3)) * pin.SE3(
            np.eye(3), np.array([0, 0, d])
        )

    for i, row in enumerate(tab["rows"]):
        parent = model.addJoint(parent, pin.JointModelRZ(), mdh(*row), f"joint{i + 1}")
    fid = model.addFrame(pin.Frame("flange", parent, mdh(*tab["flange"]), pin.FrameType.OP_FRAME))
    data = model.createData()
    qs = list(configurations(tab))
    lwa = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED

    def fk(q):
        pin.forwardKinematics(model, data, q)

    def jac(q):
        pin.computeJointJacobians(model, data, q)

    def fjac(q):
        pin.computeJointJacobians(model, data, q)
        pin.updateFramePlacements(model, data)
        pin.getFrameJacobian(model, data, fid, lwa)

    empty = pin.Model()
    edata = empty.createData()
    q0 = np.zeros(0)

    def nothing(_q):
        pin.forwardKinematics(empty, edata, q0)

    res = {}
    for name, f in [("fk", fk), ("jac", jac), ("fjac", fjac), ("call", nothing)]:
        best = float("inf")
        n = 20_000
        for _ in range(5):
            t = time.perf_counter_ns()
            for k in range(n):
                f(qs[k % 1024])
            best = min(best, (time.perf_counter_ns() - t) / n)
        res[name] = best
    return res


def main():
    OUT.mkdir(parents=True, exist_ok=True)
    sh(["cargo", "build", "--release", "-p", "tandem-kernel", "--example", "kinematics_callgrind", "--example", "kinematics_dump"])
    cpp = build_cpp()
    sh(["cargo", "bench", "-p", "tandem-kernel", "--bench", "kinematics", "--", "--warm-up-time", "1", "--measurement-time", "3"],
       stdout=subprocess.DEVNULL)
    rust_cg = ROOT / "target" / "release" / "examples" / "kinematics_callgrind"
    rows = {}
    for arm in ARMS:
        tab = table(arm)
        args = cpp_args(tab)
        r = {}
        for what, crit in [("forward", "forward"), ("fkj", "forward_jacobian"), ("dls", "dls_step")]:
            est = json.loads((ROOT / "target/criterion" / f"kinematics_{arm}_{crit}" / "new/estimates.json").read_text())
            r[f"kernel {what}"] = {
                "criterion": est["median"]["point_estimate"],
                "ns": float("inf"),
                "ir": callgrind([str(rust_cg), what, arm, "0"], [str(rust_cg), what, arm, "10000"], 10_000),
            }
        for what in ["fk", "jac", "fjac"]:
            r[f"pinocchio C++ {what}"] = {
                "ns": float("inf"),
                "ir": callgrind([str(cpp), what, "0", *args], [str(cpp), what, "-10000", *args], 10_000),
            }
        # The same timing for both (best of 5 runs of 200,000 calls), the
        # kernel and Pinocchio alternating, 3 rounds, best kept: the
        # machine is shared, and the minimum is the least disturbed.
        for _ in range(3):
            for what in ["forward", "fkj", "dls"]:
                out = subprocess.run([str(rust_cg), what, arm, "200000", "time"], capture_output=True, text=True, check=True)
                r[f"kernel {what}"]["ns"] = min(r[f"kernel {what}"]["ns"], float(out.stdout.split()[0]))
            for what in ["fk", "jac", "fjac"]:
                out = subprocess.run([str(cpp), what, "200000", *args], capture_output=True, text=True, check=True)
                r[f"pinocchio C++ {what}"]["ns"] = min(r[f"pinocchio C++ {what}"]["ns"], float(out.stdout.split()[0]))
        for what, ns in python_pinocchio(tab).items():
            r[f"pinocchio Python {what}"] = {"ns": ns}
        rows[arm] = r
    (OUT / "results.json").write_text(json.dumps(rows, indent=1))
    cpu = next((l.split(":", 1)[1].strip() for l in open("/proc/cpuinfo") if l.startswith("model name")), platform.machine())
    print(f"\n{cpu}, {os.cpu_count()} cores, load average {os.getloadavg()[0]:.2f}; pin {pin.__version__}; "
          f"{platform.python_implementation()} {platform.python_version()}\n")
    labels = {
        "kernel forward": "kernel `forward` (FK)",
        "kernel fkj": "kernel `forward_jacobian` (FK + J)",
        "kernel dls": "kernel `Dls::step` (FK + J + DLS step)",
        "pinocchio C++ fk": "Pinocchio C++ `forwardKinematics`",
        "pinocchio C++ jac": "Pinocchio C++ `computeJointJacobians`",
        "pinocchio C++ fjac": "Pinocchio C++ `computeJointJacobians` + `updateFramePlacements` + `getFrameJacobian`",
        "pinocchio Python fk": "Pinocchio Python `forwardKinematics`",
        "pinocchio Python jac": "Pinocchio Python `computeJointJacobians`",
        "pinocchio Python fjac": "Pinocchio Python, the three calls",
        "pinocchio Python call": "Pinocchio Python, one bound call doing nothing (0-joint model)",
    }
    print("| what | " + " | ".join(f"{a} ns (best) | {a} ns (criterion median) | {a} instructions" for a in ARMS) + " |")
    print("|---|" + "---:|---:|---:|" * len(ARMS))
    for key, label in labels.items():
        cells = []
        for arm in ARMS:
            v = rows[arm][key]
            cells += [f"{v['ns']:.0f}", f"{v['criterion']:.0f}" if "criterion" in v else "—",
                      f"{v['ir']:.0f}" if "ir" in v else "—"]
        print(f"| {label} | " + " | ".join(cells) + " |")
    for arm in ARMS:
        r = rows[arm]
        print(f"\n{arm}: kernel DLS step / Pinocchio C++ FK + frame Jacobian = "
              f"{r['kernel dls']['ns'] / r['pinocchio C++ fjac']['ns']:.2f} in time, "
              f"{r['kernel dls']['ir'] / r['pinocchio C++ fjac']['ir']:.2f} in instructions; "
              f"kernel FK + J / Pinocchio's = {r['kernel fkj']['ns'] / r['pinocchio C++ fjac']['ns']:.2f} in time, "
              f"{r['kernel fkj']['ir'] / r['pinocchio C++ fjac']['ir']:.2f} in instructions")


if __name__ == "__main__":
    main()
