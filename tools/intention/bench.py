"""Single-step inference of the intention LSTM in ONNX Runtime and in Keras/JAX (not part of the tests).

    .venv/bin/python tools/intention/bench.py [--weights kernel/data/intention-default.tdls]

One step = normalise the snapshot, one LSTM step from a given (h, c), the
softmax: what the kernel does per candidate per tick. Reported in ns per step
per candidate, median of --repeats runs of --iters calls each, for one
candidate per call (batch 1) and for 8 candidates in one call (batch 8, time / 8).
Every graph is first checked against the numpy reference (tdls.forward).

ONNX Runtime runs two graphs built with onnx.helper from the exported weights:
the ONNX `LSTM` operator (sequence length 1, gates reordered to i, o, f, c) and
the same step spelled out as MatMul/Add/Sigmoid/Tanh/Mul/Softmax nodes, both in
float32 (what one would deploy) on one intra-op thread, called with
`InferenceSession.run`. Keras/JAX runs the
Keras LSTMCell + Dense step as a Keras functional model called eagerly, and the
same model's stateless_call under jax.jit (float32).

In the same run (unless --no-kernel) it builds and runs the kernel's own
`task_callgrind time` example (release): one LSTM step of the same shipped
table in the kernel (f64, from the flattened weights), and one whole 200 Hz
task stage with 8 candidates (8 LSTM steps, the nearest-point searches and
eq. 1-5). The kernel runs only the shipped table (`--weights` other than the
default refuses the kernel rows). It prints the kernel's per-candidate step
against ONNX Runtime's single step, and the whole stage against the 20 us
goal.
"""

import argparse
import os
import pathlib
import platform
import subprocess
import sys
import time

os.environ.setdefault("KERAS_BACKEND", "jax")
os.environ.setdefault("JAX_PLATFORMS", "cpu")

import numpy as np  # noqa: E402

HERE = pathlib.Path(__file__).resolve().parent
ROOT = HERE.parents[1]
sys.path.insert(0, str(HERE))

import guidance  # noqa: E402
import tdls  # noqa: E402


def onnx_graphs(net):
    """(name, ModelProto) for the LSTM-operator graph and the MatMul graph, float32."""
    import onnx
    from onnx import TensorProto, helper, numpy_helper

    H = net["U"].shape[0]
    f32 = lambda a, n: numpy_helper.from_array(np.asarray(a, dtype=np.float32), n)  # noqa: E731
    io = [
        helper.make_tensor_value_info("x", TensorProto.FLOAT, ["N", 3]),
        helper.make_tensor_value_info("h", TensorProto.FLOAT, ["N", H]),
        helper.make_tensor_value_info("c", TensorProto.FLOAT, ["N", H]),
    ]
    outs = [
        helper.make_tensor_value_info("y", TensorProto.FLOAT, ["N", 4]),
        helper.make_tensor_value_info("h2", TensorProto.FLOAT, ["N", H]),
        helper.make_tensor_value_info("c2", TensorProto.FLOAT, ["N", H]),
    ]
    common = [f32(net["mean"], "mean"), f32(net["scale"], "scale"), f32(net["Wd"], "Wd"), f32(net["bd"], "bd")]
    norm = [helper.make_node("Sub", ["x", "mean"], ["xc"]), helper.make_node("Mul", ["xc", "scale"], ["xn"])]
    head = [
        helper.make_node("MatMul", ["h2", "Wd"], ["ad"]),
        helper.make_node("Add", ["ad", "bd"], ["logits"]),
        helper.make_node("Softmax", ["logits"], ["y"], axis=-1),
    ]

    # ONNX LSTM: W [1, 4H, in], R [1, 4H, H], B [1, 8H], gate order i, o, f, c (Keras: i, f, c, o)
    perm = np.concatenate([np.arange(g * H, (g + 1) * H) for g in (0, 3, 1, 2)])
    Wo = net["W"][:, perm].T[None]
    Ro = net["U"][:, perm].T[None]
    Bo = np.concatenate([net["b"][perm], np.zeros(4 * H)])[None]
    lstm_nodes = (
        norm
        + [
            helper.make_node("Unsqueeze", ["xn", "ax0"], ["X3"]),
            helper.make_node("Unsqueeze", ["h", "ax0"], ["H3"]),
            helper.make_node("Unsqueeze", ["c", "ax0"], ["C3"]),
            helper.make_node("LSTM", ["X3", "W", "R", "B", "", "H3", "C3"], ["", "Yh", "Yc"], hidden_size=H),
            helper.make_node("Squeeze", ["Yh", "ax0"], ["h2"]),
            helper.make_node("Squeeze", ["Yc", "ax0"], ["c2"]),
        ]
        + head
    )
    g1 = helper.make_graph(
        lstm_nodes,
        "tdls_lstm_op",
        io,
        outs,
        common + [f32(Wo, "W"), f32(Ro, "R"), f32(Bo, "B"), numpy_helper.from_array(np.array([0], dtype=np.int64), "ax0")],
    )

    mm_nodes = (
        norm
        + [
            helper.make_node("MatMul", ["xn", "Wk"], ["zx"]),
            helper.make_node("MatMul", ["h", "Uk"], ["zh"]),
            helper.make_node("Add", ["zx", "zh"], ["z0"]),
            helper.make_node("Add", ["z0", "bk"], ["z"]),
            helper.make_node("Split", ["z", "splits"], ["zi", "zf", "zg", "zo"], axis=1),
            helper.make_node("Sigmoid", ["zi"], ["i"]),
            helper.make_node("Sigmoid", ["zf"], ["f"]),
            helper.make_node("Tanh", ["zg"], ["g"]),
            helper.make_node("Sigmoid", ["zo"], ["o"]),
            helper.make_node("Mul", ["f", "c"], ["fc"]),
            helper.make_node("Mul", ["i", "g"], ["ig"]),
            helper.make_node("Add", ["fc", "ig"], ["c2"]),
            helper.make_node("Tanh", ["c2"], ["tc"]),
            helper.make_node("Mul", ["o", "tc"], ["h2"]),
        ]
        + head
    )
    g2 = helper.make_graph(
        mm_nodes,
        "tdls_lstm_matmul",
        io,
        outs,
        common
        + [f32(net["W"], "Wk"), f32(net["U"], "Uk"), f32(net["b"], "bk"), numpy_helper.from_array(np.full(4, H, dtype=np.int64), "splits")],
    )
    models = []
    for name, g in (("ONNX Runtime, LSTM operator", g1), ("ONNX Runtime, MatMul/Sigmoid/Tanh graph", g2)):
        m = helper.make_model(g, opset_imports=[helper.make_opsetid("", 18)])
        m.ir_version = 9
        onnx.checker.check_model(m)
        models.append((name, m))
    return models


def ort_step(model):
    import onnxruntime as ort

    so = ort.SessionOptions()
    so.intra_op_num_threads = 1
    so.inter_op_num_threads = 1
    so.execution_mode = ort.ExecutionMode.ORT_SEQUENTIAL
    s = ort.InferenceSession(model.SerializeToString(), so, providers=["CPUExecutionProvider"])

    def step(x, h, c):
        return s.run(None, {"x": x, "h": h, "c": c})

    return step, s


def keras_steps(net):
    import jax
    import keras

    H = net["U"].shape[0]
    x = keras.Input((3,))
    h = keras.Input((H,))
    c = keras.Input((H,))
    cell = keras.layers.LSTMCell(H, name="cell")
    xn = keras.layers.Lambda(lambda v: (v - net["mean"].astype("float32")) * net["scale"].astype("float32"))(x)
    h2, (_, c2) = cell(xn, [h, c])
    y = keras.layers.Dense(4, activation="softmax", name="dense")(h2)
    m = keras.Model([x, h, c], [y, h2, c2])
    m.get_layer("cell").set_weights([net["W"], net["U"], net["b"]])
    m.get_layer("dense").set_weights([net["Wd"], net["bd"]])

    def eager(xa, ha, ca):
        return [np.asarray(v) for v in m([xa, ha, ca])]

    tv = [v.value for v in m.trainable_variables]
    ntv = [v.value for v in m.non_trainable_variables]

    @jax.jit
    def pure(xa, ha, ca):
        out, _ = m.stateless_call(tv, ntv, [xa, ha, ca])
        return out

    def jitted(xa, ha, ca):
        out = pure(xa, ha, ca)
        jax.block_until_ready(out)
        return out

    return [("Keras 3 / JAX, model called eagerly", eager), ("Keras 3 / JAX, stateless_call under jax.jit", jitted)]


def check(step, net, X):
    """Run `step` over sequence X from zero state; max |p - numpy reference|."""
    H = net["U"].shape[0]
    ref = tdls.forward(net, X)
    h = np.zeros((1, H), dtype=np.float32)
    c = np.zeros((1, H), dtype=np.float32)
    err = 0.0
    for t, x in enumerate(X):
        y, h, c = step(x[None].astype(np.float32), np.asarray(h, dtype=np.float32), np.asarray(c, dtype=np.float32))
        err = max(err, float(np.max(np.abs(np.asarray(y)[0] - ref[t]))))
    return err


def timeit(step, batch, H, iters, repeats):
    rng = np.random.default_rng(0)
    x = np.abs(rng.normal(size=(batch, 3))).astype(np.float32)
    h = rng.uniform(-0.5, 0.5, size=(batch, H)).astype(np.float32)
    c = rng.uniform(-0.5, 0.5, size=(batch, H)).astype(np.float32)
    for _ in range(max(10, iters // 10)):
        step(x, h, c)
    runs = []
    for _ in range(repeats):
        t0 = time.perf_counter_ns()
        for _ in range(iters):
            step(x, h, c)
        runs.append((time.perf_counter_ns() - t0) / iters / batch)
    return float(np.median(runs)), float(min(runs))


def kernel_times(iters, repeats):
    """(stage, lstm) as (median, min) ns per call from the kernel's example."""
    subprocess.run(
        ["cargo", "build", "--quiet", "--release", "-p", "tandem-kernel", "--example", "task_callgrind"],
        cwd=ROOT,
        check=True,
    )
    exe = ROOT / "target" / "release" / "examples" / "task_callgrind"
    out = subprocess.run([str(exe), "time", str(iters), str(repeats)], capture_output=True, text=True, check=True).stdout
    rows = {}
    for line in out.splitlines():
        name, med, mn = line.split()
        rows[name] = (float(med), float(mn))
    return rows["stage"], rows["lstm"]


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--weights", default=str(ROOT / "kernel" / "data" / "intention-default.tdls"))
    ap.add_argument("--iters", type=int, default=2000)
    ap.add_argument("--repeats", type=int, default=7)
    ap.add_argument("--no-kernel", action="store_true", help="leave out the kernel's rows (no cargo build)")
    a = ap.parse_args()
    default_weights = (ROOT / "kernel" / "data" / "intention-default.tdls").resolve()
    with_kernel = not a.no_kernel
    if with_kernel and pathlib.Path(a.weights).resolve() != default_weights:
        sys.exit("bench.py: the kernel rows use the shipped table only; pass --no-kernel with --weights")
    import jax
    import keras
    import onnx
    import onnxruntime

    net = tdls.read(a.weights)
    H = net["U"].shape[0]
    X = guidance.recordings(3, 1)[1][0][:200]
    steps = []
    for n, m in onnx_graphs(net):
        steps.append((n, ort_step(m)[0]))
    steps += keras_steps(net)
    shown = pathlib.Path(a.weights).resolve()
    shown = shown.relative_to(ROOT) if shown.is_relative_to(ROOT) else shown
    print(f"network: {shown} (hidden {H}); {platform.processor() or platform.machine()}, python {platform.python_version()}")
    print(f"onnxruntime {onnxruntime.__version__}, onnx {onnx.__version__}, keras {keras.__version__}, jax {jax.__version__}")
    print(f"median (min) of {a.repeats} runs of {a.iters} calls; ns per step per candidate; max |p - numpy f64 reference| over 200 steps")
    print()
    print("| runtime | batch 1 (ns/step) | batch 8 (ns/step/candidate) | max error vs reference |")
    print("|---|---|---|---|")
    ort_single = None
    for name, step in steps:
        err = check(step, net, X)
        it = a.iters if "eagerly" not in name else max(50, a.iters // 20)
        m1, n1 = timeit(step, 1, H, it, a.repeats)
        m8, n8 = timeit(step, 8, H, it, a.repeats)
        if ort_single is None and name.startswith("ONNX Runtime"):
            ort_single = m1
        print(f"| {name} | {m1:,.0f} ({n1:,.0f}) | {m8:,.0f} ({n8:,.0f}) | {err:.1e} |", flush=True)
    if with_kernel:
        (sm, sn), (lm, ln) = kernel_times(a.iters, a.repeats)
        print(
            f"| tandem kernel, TDLS step (f64); batch 8 = one 200 Hz task stage of 8 candidates / 8 "
            f"| {lm:,.0f} ({ln:,.0f}) | {sm / 8:,.0f} ({sn / 8:,.0f}) | not measured here (the kernel's test: <= 1e-6) |",
            flush=True,
        )
        print()
        print(f"kernel step / ONNX Runtime single step (first ONNX row, medians): {lm / ort_single:.3f} (goal <= 0.5)")
        print(f"whole task stage, 8 candidates: {sm / 1000:.2f} us median, {sn / 1000:.2f} us min (goal <= 20 us)")


if __name__ == "__main__":
    main()
