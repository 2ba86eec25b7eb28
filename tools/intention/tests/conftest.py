import os
import pathlib
import subprocess
import sys

# Keras on JAX's CPU backend in float64 (set before anything imports jax or keras).
os.environ.setdefault("KERAS_BACKEND", "jax")
os.environ.setdefault("JAX_PLATFORMS", "cpu")
os.environ["KERAS_X64_MODE"] = "explicit_x64"

import numpy as np  # noqa: E402
import pytest  # noqa: E402

HERE = pathlib.Path(__file__).resolve().parent
ROOT = HERE.parents[2]
sys.path.insert(0, str(HERE.parent))

import guidance  # noqa: E402
import tdls  # noqa: E402

DEFAULT = ROOT / "kernel" / "data" / "intention-default.tdls"


@pytest.fixture(scope="session")
def tandem():
    """The `tandem` binary (built by `cargo xtask test`; TANDEM_BIN overrides)."""
    b = pathlib.Path(os.environ.get("TANDEM_BIN", ROOT / "target" / "debug" / "tandem"))
    if not b.exists():
        subprocess.run(["cargo", "build", "-p", "tandem-cli"], cwd=ROOT, check=True)
    return b


@pytest.fixture(scope="session")
def heldout():
    """The held-out 120-step subsequences of the default data set (seed 3, 150 recordings per class)."""
    _, _, xte, yte = guidance.dataset(seed=3, per_class=150)
    return xte, yte


def keras_forward(net, X):
    """The training library's forward pass in float64: Keras LSTM -> Dense softmax on the same weights."""
    import keras

    keras.config.set_floatx("float64")
    H = net["U"].shape[0]
    inp = keras.Input((None, 3), dtype="float64")
    # zero initialisers: the weights are set below (and jax's float64 normal
    # sampler trips over a float32 constant under explicit_x64)
    z = {"kernel_initializer": "zeros", "bias_initializer": "zeros"}
    x = keras.layers.LSTM(H, return_sequences=True, recurrent_initializer="zeros", name="lstm", **z)(inp)
    out = keras.layers.Dense(4, activation="softmax", name="dense", **z)(x)
    m = keras.Model(inp, out)
    m.get_layer("lstm").set_weights([net["W"], net["U"], net["b"]])
    m.get_layer("dense").set_weights([net["Wd"], net["bd"]])
    assert m.get_layer("lstm").get_weights()[0].dtype == np.float64
    xn = (np.asarray(X, dtype=np.float64) - net["mean"]) * net["scale"]
    return np.asarray(m(xn), dtype=np.float64)


def replay(tandem, weights, csv, out):
    """Run `tandem replay intention`; return the CompletedProcess."""
    return subprocess.run(
        [str(tandem), "replay", "intention", "--weights", str(weights), "--input", str(csv), "--output", str(out)],
        capture_output=True,
        text=True,
    )


def read_rows(out):
    """The rows of `tandem replay intention`'s output: (labels, steps (N,), probabilities (N, 4), classes, s_h (N,))."""
    import csv

    with open(out, newline="") as f:
        r = csv.reader(f)
        assert next(r) == ["sequence", "step", "p_c", "p_dc", "p_o", "p_do", "class", "s_h"]
        rows = list(r)
    labels = [x[0] for x in rows]
    steps = np.array([int(x[1]) for x in rows])
    p = np.array([[float(v) for v in x[2:6]] for x in rows], dtype=np.float64).reshape(-1, 4)
    classes = [x[6] for x in rows]
    s_h = np.array([float(x[7]) for x in rows])
    return labels, steps, p, classes, s_h


def read_replay(out, n_seq, n_step):
    """Probabilities (n_seq, n_step, 4) and classes (n_seq, n_step) of a replay of `n_seq` sequences 0.. of `n_step` steps."""
    labels, steps, p, classes, _ = read_rows(out)
    assert len(labels) == n_seq * n_step
    assert labels == [str(s) for s in range(n_seq) for _ in range(n_step)]
    assert (steps.reshape(n_seq, n_step) == np.arange(n_step)[None, :]).all()
    return p.reshape(n_seq, n_step, 4), np.array(classes, dtype=object).reshape(n_seq, n_step)


CLASS_NAMES = ("c", "dc", "o", "do")
