"""Simulated partner guidance for the intention classifier (seed 003, Operator intention estimation).

Each recording is one guided motion of the end effector along a straight planned
segment while the partner pushes it; sampled at 100 Hz it yields per step the
interaction snapshot h = (d_p, d_h, |F|) and the recording's class:

    0 C    Concorde            force along the planned motion, hand on the path
    1 D_C  Deviation Concorde  lateral-forward force, the hand leaves the path by a bounded amount
    2 O    Opposite            force against the motion (angle near pi), hand on the path
    3 D_O  Deviation Opposite  lateral-backward force, the hand keeps leaving the path

The model (docs/intention.md describes it): a force magnitude that is nearly zero
for a short delay and then ramps up to a plateau (5-25 N, slowly varying); a
force direction relative to the planned motion that wanders around a nominal angle
for the class (Ornstein-Uhlenbeck) with per-step tremor; the lateral part of the
force moves the end effector off the path through the admittance against the
path controller's stiffness; a force sensor with Gaussian noise on each axis (so
a small force has a meaningless direction: ambiguous onsets); occasional angle
spikes (a regrip: for 1-4 steps the measured direction is anything).

Everything is drawn from numpy's PCG64 through SeedSequence(seed).spawn, so a
seed gives the same data on every machine.
"""

import numpy as np

CLASSES = ("C", "D_C", "O", "D_O")
HZ = 100.0
SUBSEQ = 120

# Nominal force angle (rad, relative to the planned motion) per class: (low, high).
NOMINAL_ANGLE = {0: (0.0, 0.35), 1: (0.5, 1.25), 2: (2.75, np.pi), 3: (1.8, 2.55)}


def recording(rng, cls, spike_rate=0.004):
    """One recording of class `cls`: (X (L, 3) float64 [d_p, d_h, |F|], L)."""
    dt = 1.0 / HZ
    n = int(rng.integers(90, 560))
    delay = int(rng.integers(0, 30))
    ramp = int(rng.integers(15, 80))
    peak = rng.uniform(5.0, 25.0)
    lo, hi = NOMINAL_ANGLE[cls]
    theta0 = rng.uniform(lo, hi)
    side = 1.0 if rng.random() < 0.5 else -1.0
    stiff = rng.uniform(40.0, 120.0)  # path controller's lateral stiffness, N/m
    damp = rng.uniform(60.0, 160.0)  # admittance damping, N s/m
    track = abs(rng.normal(0.0, 0.006))  # steady tracking error, m
    sigma_f = 0.35  # sensor noise per axis, N
    # D_C keeps the target: once off the path the partner turns back towards forward
    settle = rng.uniform(0.15, 0.45) if cls == 1 else theta0
    settle_at = delay + ramp + int(rng.integers(20, 120))

    X = np.empty((n, 3))
    wander = 0.0
    mag_var = 0.0
    e = track
    spike_left = 0
    for t in range(n):
        # force magnitude: delay, ramp, plateau with slow variation
        if t < delay:
            m = 0.0
        elif t < delay + ramp:
            m = peak * (t - delay) / ramp
        else:
            m = peak
        mag_var += -mag_var * dt / 0.5 + 0.15 * np.sqrt(2 * dt / 0.5) * rng.normal()
        m = max(0.0, m * (1.0 + mag_var))
        # direction: nominal (D_C turning back after settle_at), wander, tremor
        nominal = theta0 if t < settle_at else settle + (theta0 - settle) * np.exp(-(t - settle_at) * dt / 0.4)
        wander += -wander * dt / 0.3 + 0.18 * np.sqrt(2 * dt / 0.3) * rng.normal()
        th = float(np.clip(nominal + wander + rng.normal(0.0, 0.12), 0.0, np.pi))
        f_par = m * np.cos(th)
        f_lat = side * m * np.sin(th)
        # lateral admittance against the path controller; D_O overpowers it (the partner walks away)
        k = stiff if cls != 3 else stiff * 0.15
        e += dt * (f_lat - k * (e - side * track)) / damp
        # sensor
        fx = f_par + rng.normal(0.0, sigma_f)
        fy = f_lat + rng.normal(0.0, sigma_f)
        fz = rng.normal(0.0, sigma_f)
        mag = np.sqrt(fx * fx + fy * fy + fz * fz)
        d_p = float(np.arccos(np.clip(fx / mag, -1.0, 1.0))) if mag > 0 else 0.0
        if spike_left == 0 and rng.random() < spike_rate:
            spike_left = int(rng.integers(1, 5))
        if spike_left > 0:
            d_p = rng.uniform(0.0, np.pi)
            spike_left -= 1
        d_h = abs(e) + abs(rng.normal(0.0, 0.002))
        X[t] = (d_p, d_h, mag)
    return X


def recordings(seed, per_class, spike_rate=0.004):
    """`per_class` recordings of each class, interleaved: list of (X, cls)."""
    ss = np.random.SeedSequence(seed)
    kids = ss.spawn(4 * per_class)
    out = []
    for i, kid in enumerate(kids):
        cls = i % 4
        out.append((recording(np.random.default_rng(kid), cls, spike_rate), cls))
    return out


def cut(recs, length=SUBSEQ):
    """The paper's protocol: subsequences of `length` steps, shorter tails discarded.

    Returns (X (N, length, 3), y (N,), rec_index (N,))."""
    xs, ys, idx = [], [], []
    for i, (X, c) in enumerate(recs):
        for k in range(len(X) // length):
            xs.append(X[k * length : (k + 1) * length])
            ys.append(c)
            idx.append(i)
    return np.asarray(xs), np.asarray(ys, dtype=np.int64), np.asarray(idx)


def split(recs, seed, test_fraction=0.2):
    """80/20 split by recording (subsequences of one recording never straddle)."""
    rng = np.random.default_rng(np.random.SeedSequence([seed, 0x5EED]))
    order = rng.permutation(len(recs))
    n_test = int(round(len(recs) * test_fraction))
    test = [recs[i] for i in sorted(order[:n_test])]
    train = [recs[i] for i in sorted(order[n_test:])]
    return train, test


def dataset(seed=3, per_class=150, spike_rate=0.004):
    """(train X, train y, test X, test y): 120-step subsequences, split by recording."""
    train, test = split(recordings(seed, per_class, spike_rate), seed)
    xtr, ytr, _ = cut(train)
    xte, yte, _ = cut(test)
    return xtr, ytr, xte, yte


def write_csv(path, X):
    """Write subsequences X (N, T, 3) as the `tandem replay intention` input CSV."""
    with open(path, "w") as f:
        f.write("sequence,d_p,d_h,force\n")
        for s, seq in enumerate(X):
            for r in seq:
                f.write(f"{s},{float(r[0])!r},{float(r[1])!r},{float(r[2])!r}\n")


if __name__ == "__main__":
    import argparse

    ap = argparse.ArgumentParser(description="write held-out guidance subsequences as a `tandem replay intention` CSV")
    ap.add_argument("--seed", type=int, default=3)
    ap.add_argument("--per-class", type=int, default=150)
    ap.add_argument("--spike-rate", type=float, default=0.004)
    ap.add_argument("--out", required=True)
    a = ap.parse_args()
    _, _, xte, yte = dataset(a.seed, a.per_class, a.spike_rate)
    write_csv(a.out, xte)
    print(f"{len(xte)} held-out subsequences ({xte.shape[0] * xte.shape[1]} steps) -> {a.out}")
