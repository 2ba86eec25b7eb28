"""Train the intention classifier (seed 003 Algorithm 1) with Keras 3 on JAX; sweep; export TDLS v1.

    .venv/bin/python tools/intention/train.py --hidden 16 --steps 5 --epochs 30 --out net.tdls
    .venv/bin/python tools/intention/train.py --sweep --table docs/benchmarks/...md

Training (Algorithm 1): a stateful LSTM(H) -> Dense(4, softmax) on every step,
kernels drawn uniformly in [-1, 1]; each batch of 120-step subsequences is fed
in chunks of `train_steps` steps, the state carried from chunk to chunk (the
gradient stops at chunk boundaries) and reset after the subsequence. After each
epoch the network is evaluated; the best epoch is kept. Selection uses a
validation part of the training recordings, never the held-out test set.
"""

import argparse
import os
import pathlib
import sys
import time

os.environ.setdefault("KERAS_BACKEND", "jax")
os.environ.setdefault("JAX_PLATFORMS", "cpu")

import numpy as np  # noqa: E402

HERE = pathlib.Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))

import guidance  # noqa: E402
import tdls  # noqa: E402

LAMBDA = 0.5
DELTA = 40
BATCH = 32


def keras():
    import keras as k

    return k


# ---- metrics -----------------------------------------------------------------


def sequence_rule(P, lam=LAMBDA, delta=DELTA):
    """Seed 003's rule on probabilities P (T, 4): the first class c with y_{t,c} > `lam`
    for all t in [t0, t0 + `delta`] (delta + 1 consecutive steps, as the kernel's
    SequenceRule); -1 if none does."""
    run = np.zeros(P.shape[1], dtype=np.int64)
    for t in range(len(P)):
        run = np.where(P[t] > lam, run + 1, 0)
        hit = np.flatnonzero(run > delta)
        if hit.size:
            return int(hit[0])
    return -1


def macro_f1(y, pred, classes=4):
    f = []
    for c in range(classes):
        tp = np.sum((pred == c) & (y == c))
        fp = np.sum((pred == c) & (y != c))
        fn = np.sum((pred != c) & (y == c))
        f.append(0.0 if tp == 0 else 2 * tp / (2 * tp + fp + fn))
    return float(np.mean(f))


def flips(P):
    """Changes of the winning class between consecutive steps, per sequence: P (N, T, 4) -> (N,)."""
    a = P.argmax(axis=2)
    return (a[:, 1:] != a[:, :-1]).sum(axis=1)


def evaluate(P, y):
    """dict of sequence accuracy (rule), macro-F1 (rule), undecided share, per-step accuracy."""
    pred = np.array([sequence_rule(p) for p in P])
    step = (P.argmax(axis=2) == y[:, None]).mean()
    return {
        "acc": float(np.mean(pred == y)),
        "f1": macro_f1(y, pred),
        "undecided": float(np.mean(pred < 0)),
        "step_acc": float(step),
    }


# ---- data --------------------------------------------------------------------


def data(seed, per_class):
    """Train / validation / test subsequences; the split is by recording."""
    recs = guidance.recordings(seed, per_class)
    train, test = guidance.split(recs, seed)
    fit, val = guidance.split(train, seed + 1, test_fraction=0.125)
    xf, yf, _ = guidance.cut(fit)
    xv, yv, _ = guidance.cut(val)
    xt, yt, _ = guidance.cut(test)
    flat = xf.reshape(-1, 3)
    mean = flat.mean(axis=0)
    scale = 1.0 / flat.std(axis=0)
    return (xf, yf), (xv, yv), (xt, yt), mean, scale


def spiky_test(seed, per_class, rate=0.03):
    """The same held-out recordings' generator with angle spikes `rate` per step (Fig. 6)."""
    recs = guidance.recordings(seed + 1000, per_class // 2, spike_rate=rate)
    x, y, _ = guidance.cut(recs)
    return x, y


# ---- LSTM --------------------------------------------------------------------


def lstm_model(H, steps, seed, batch=BATCH):
    k = keras()
    init = k.initializers.RandomUniform(-1.0, 1.0, seed=seed)
    rinit = k.initializers.RandomUniform(-1.0, 1.0, seed=seed + 1)
    dinit = k.initializers.RandomUniform(-1.0, 1.0, seed=seed + 2)
    inp = k.Input(batch_shape=(batch, steps, 3))
    x = k.layers.LSTM(H, return_sequences=True, stateful=True, kernel_initializer=init, recurrent_initializer=rinit, name="lstm")(inp)
    out = k.layers.Dense(4, activation="softmax", kernel_initializer=dinit, name="dense")(x)
    m = k.Model(inp, out)
    m.compile(optimizer=k.optimizers.Adam(3e-3), loss="sparse_categorical_crossentropy")
    return m


def lstm_net(model, mean, scale):
    """The TDLS net dict (float64) of a trained Keras model."""
    W, U, b = (np.asarray(a, dtype=np.float64) for a in model.get_layer("lstm").get_weights())
    Wd, bd = (np.asarray(a, dtype=np.float64) for a in model.get_layer("dense").get_weights())
    return {"mean": mean, "scale": scale, "W": W, "U": U, "b": b, "Wd": Wd, "bd": bd}


def train_lstm(H, steps, epochs, fit, val, mean, scale, seed=7, log=None):
    """Algorithm 1; returns (best net dict, best validation accuracy, epoch of it, seconds)."""
    k = keras()
    k.utils.set_random_seed(seed)
    xf, yf = fit
    xn = ((xf - mean) * scale).astype(np.float32)
    model = lstm_model(H, steps, seed)
    layer = model.get_layer("lstm")
    rng = np.random.default_rng(seed)
    best, best_acc, best_ep = None, -1.0, -1
    t0 = time.time()
    for ep in range(epochs):
        order = rng.permutation(len(xn))
        for j in range(len(order) // BATCH):
            sel = order[j * BATCH : (j + 1) * BATCH]
            xb = xn[sel]
            yb = np.repeat(yf[sel][:, None], steps, axis=1)
            for s in range(0, guidance.SUBSEQ - steps + 1, steps):
                model.train_on_batch(xb[:, s : s + steps], yb)
            layer.reset_states()
        net = lstm_net(model, mean, scale)
        m = evaluate(tdls.forward_batch(net, val[0]), val[1])
        if m["acc"] > best_acc:
            best, best_acc, best_ep = net, m["acc"], ep + 1
        if log:
            log(f"  H={H} steps={steps} epoch {ep + 1}: val acc {m['acc']:.3f} f1 {m['f1']:.3f} step {m['step_acc']:.3f}")
    return best, best_acc, best_ep, time.time() - t0


# ---- FF baseline (Cacace et al. 2018's shape) ----------------------------------


def train_ff(epochs, fit, val, mean, scale, seed=7, log=None):
    """One hidden layer of 25 sigmoid units on single snapshots; best epoch on validation."""
    k = keras()
    k.utils.set_random_seed(seed)
    xf, yf = fit
    X = ((xf.reshape(-1, 3) - mean) * scale).astype(np.float32)
    Y = np.repeat(yf, xf.shape[1])
    m = k.Sequential([k.Input((3,)), k.layers.Dense(25, activation="sigmoid"), k.layers.Dense(4, activation="softmax")])
    m.compile(optimizer=k.optimizers.Adam(3e-3), loss="sparse_categorical_crossentropy")
    best, best_acc, best_ep = None, -1.0, -1
    t0 = time.time()
    for ep in range(epochs):
        m.fit(X, Y, batch_size=256, epochs=1, shuffle=True, verbose=0)
        w = [np.asarray(a, dtype=np.float64) for a in m.get_weights()]
        acc = evaluate(ff_forward(w, mean, scale, val[0]), val[1])["acc"]
        if acc > best_acc:
            best, best_acc, best_ep = w, acc, ep + 1
        if log:
            log(f"  FF epoch {ep + 1}: val acc {acc:.3f}")
    return best, best_acc, best_ep, time.time() - t0


def ff_forward(w, mean, scale, X):
    W1, b1, W2, b2 = w
    xn = (np.asarray(X, dtype=np.float64) - mean) * scale
    h = tdls.sigmoid(xn @ W1 + b1)
    a = h @ W2 + b2
    e = np.exp(a - a.max(axis=-1, keepdims=True))
    return e / e.sum(axis=-1, keepdims=True)


# ---- commands ----------------------------------------------------------------


def sweep(a):
    fit, val, test, mean, scale = data(a.seed, a.per_class)
    spx, spy = spiky_test(a.seed, a.per_class)
    log = print if a.verbose else None
    rows = []
    ff, ff_val, ff_ep, ff_s = train_ff(a.ff_epochs, fit, val, mean, scale, log=log)
    ff_m = evaluate(ff_forward(ff, mean, scale, test[0]), test[1])
    ff_sp = ff_forward(ff, mean, scale, spx)
    ff_m["flips"] = float(flips(ff_sp).mean())
    ff_m.update(spike_acc=evaluate(ff_sp, spy)["acc"])
    print(f"FF 25 sigmoid: epoch {ff_ep} ({ff_s:.0f} s) test acc {ff_m['acc']:.4f} f1 {ff_m['f1']:.4f} flips {ff_m['flips']:.2f}", flush=True)
    best = None
    for H in a.hidden:
        for steps in a.steps:
            net, vacc, ep, secs = train_lstm(H, steps, a.epochs, fit, val, mean, scale, log=log)
            m = evaluate(tdls.forward_batch(net, test[0]), test[1])
            sp = tdls.forward_batch(net, spx)
            m["flips"] = float(flips(sp).mean())
            m.update(spike_acc=evaluate(sp, spy)["acc"])
            rows.append((H, steps, ep, vacc, secs, m))
            print(f"LSTM H={H} steps={steps}: epoch {ep} val {vacc:.4f} ({secs:.0f} s) test acc {m['acc']:.4f} f1 {m['f1']:.4f} step {m['step_acc']:.4f} flips {m['flips']:.2f}", flush=True)
            if best is None or vacc > best[0]:
                best = (vacc, H, steps, net)
    if a.out:
        tdls.write(a.out, best[3])
        print(f"chosen by validation: H={best[1]} steps={best[2]} -> {a.out}")
    if a.table:
        write_table(a, rows, (ff_ep, ff_val, ff_s, ff_m), test, spx, best)


def write_table(a, rows, ff, test, spx, best):
    ff_ep, ff_val, ff_s, ff_m = ff
    n_test = len(test[1])
    lines = [
        "| network | train steps | best epoch / bound | validation acc | test acc (%) | test macro-F1 | undecided | per-step acc (%) | flips / sequence (spiky) | test acc spiky (%) | training time (s) |",
        "|---|---|---|---|---|---|---|---|---|---|---|",
        f"| FF 25 sigmoid (single snapshot) | – | {ff_ep} / {a.ff_epochs} | {ff_val:.4f} | {100 * ff_m['acc']:.2f} | {ff_m['f1']:.3f} | {ff_m['undecided']:.3f} | {100 * ff_m['step_acc']:.2f} | {ff_m['flips']:.2f} | {100 * ff_m['spike_acc']:.2f} | {ff_s:.0f} |",
    ]
    for H, steps, ep, vacc, secs, m in rows:
        lines.append(
            f"| LSTM {H} | {steps} | {ep} / {a.epochs} | {vacc:.4f} | {100 * m['acc']:.2f} | {m['f1']:.3f} | {m['undecided']:.3f} | {100 * m['step_acc']:.2f} | {m['flips']:.2f} | {100 * m['spike_acc']:.2f} | {secs:.0f} |"
        )
    text = "\n".join(lines) + "\n"
    pathlib.Path(a.table).write_text(text)
    print(f"table ({n_test} test subsequences, {len(spx)} spiky) -> {a.table}")


def single(a):
    fit, val, test, mean, scale = data(a.seed, a.per_class)
    net, vacc, ep, secs = train_lstm(a.hidden[0], a.steps[0], a.epochs, fit, val, mean, scale, log=print if a.verbose else None)
    m = evaluate(tdls.forward_batch(net, test[0]), test[1])
    print(f"LSTM H={a.hidden[0]} steps={a.steps[0]}: epoch {ep} val {vacc:.4f} ({secs:.0f} s) test acc {m['acc']:.4f} f1 {m['f1']:.4f} step {m['step_acc']:.4f}")
    if a.out:
        tdls.write(a.out, net)
        print(f"-> {a.out}")


def compare(a):
    """FF baseline against the LSTM in --compare on the test set and the spiky set, paired per sequence."""
    fit, val, test, mean, scale = data(a.seed, a.per_class)
    spx, spy = spiky_test(a.seed, a.per_class)
    ff, _, ff_ep, _ = train_ff(a.ff_epochs, fit, val, mean, scale)
    net = tdls.read(a.compare)
    res = {}
    for name, fwd in (("FF", lambda X: ff_forward(ff, mean, scale, X)), ("LSTM", lambda X: tdls.forward_batch(net, X))):
        P, Ps = fwd(test[0]), fwd(spx)
        m, ms = evaluate(P, test[1]), evaluate(Ps, spy)
        pred = np.array([sequence_rule(p) for p in P])
        per = [float(np.mean(pred[test[1] == c] == c)) for c in range(4)]
        res[name] = flips(Ps)
        print(
            f"{name}: test acc {m['acc']:.4f} f1 {m['f1']:.4f} step {m['step_acc']:.4f} undecided {m['undecided']:.3f}"
            f" per-class acc {' '.join(f'{guidance.CLASSES[c]} {per[c]:.3f}' for c in range(4))};"
            f" spiky acc {ms['acc']:.4f} f1 {ms['f1']:.4f}; flips mean {res[name].mean():.2f} median {np.median(res[name]):.0f} max {res[name].max()}"
        )
    d = res["LSTM"] - res["FF"]
    print(f"spiky set: {len(spx)} subsequences; LSTM flips fewer in {np.mean(d < 0):.3f}, as many in {np.mean(d == 0):.3f}, more in {np.mean(d > 0):.3f} (FF best epoch {ff_ep})")


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--seed", type=int, default=3, help="data seed (default 3)")
    ap.add_argument("--per-class", type=int, default=150, help="recordings per class (default 150)")
    ap.add_argument("--hidden", type=int, nargs="+", default=[16])
    ap.add_argument("--steps", type=int, nargs="+", default=[5], help="train_steps (must divide 120)")
    ap.add_argument("--epochs", type=int, default=30, help="epoch bound per LSTM configuration")
    ap.add_argument("--ff-epochs", type=int, default=30)
    ap.add_argument("--sweep", action="store_true", help="every --hidden x --steps, plus the FF baseline")
    ap.add_argument("--compare", metavar="TDLS", help="compare this network with the FF baseline (test and spiky sets)")
    ap.add_argument("--out", help="write the chosen network as TDLS v1")
    ap.add_argument("--table", help="write the sweep's markdown table")
    ap.add_argument("-v", "--verbose", action="store_true")
    a = ap.parse_args()
    for s in a.steps:
        if s < 1 or guidance.SUBSEQ % s:
            ap.error(f"--steps {s}: must divide {guidance.SUBSEQ}")
    for h in a.hidden:
        if not 1 <= h <= 32:
            ap.error(f"--hidden {h}: must be 1..=32 (TDLS v1)")
    (compare if a.compare else sweep if a.sweep else single)(a)


if __name__ == "__main__":
    main()
