"""The kernel's LSTM (through `tandem replay intention`) against Keras' forward pass in float64."""

import numpy as np
import pytest
from conftest import CLASS_NAMES, DEFAULT, keras_forward, read_replay, read_rows, replay

import tdls

TOL = 1e-6


def test_default_network_is_a_small_tdls_file():
    data = DEFAULT.read_bytes()
    net = tdls.unpack(data)
    assert len(data) < 16 * 1024
    assert net["U"].shape[0] in (8, 16)
    assert tdls.pack(net) == data


def test_numpy_reference_equals_keras(heldout):
    """The format's step (tdls.forward_batch, the kernel's arithmetic) is Keras' LSTM on the file's weights."""
    net = tdls.read(DEFAULT)
    X, _ = heldout
    ref = tdls.forward_batch(net, X)
    ker = keras_forward(net, X)
    assert X.shape[0] * X.shape[1] >= 10_000
    assert np.max(np.abs(ref - ker)) <= 1e-12
    # and the single-sequence loop agrees with the batched one
    assert np.max(np.abs(tdls.forward(net, X[0]) - ref[0])) <= 1e-15


def test_kernel_equals_keras_on_heldout(tandem, heldout, tmp_path):
    """≥ 10 000 held-out steps, every class probability within 1e-6 of Keras (float64, same weights)."""
    import guidance

    net = tdls.read(DEFAULT)
    X, y = heldout
    csv = tmp_path / "in.csv"
    guidance.write_csv(csv, X)
    out = tmp_path / "out.csv"
    p = replay(tandem, DEFAULT, csv, out)
    assert p.returncode == 0, p.stderr
    got, classes = read_replay(out, X.shape[0], X.shape[1])
    want = keras_forward(net, X)
    assert got.size // 4 >= 10_000
    err = np.max(np.abs(got - want))
    assert err <= TOL, f"max |kernel - keras| = {err:g}"
    # the network is not trivial on these inputs: every class wins somewhere
    assert set(np.unique(got.argmax(axis=2))) == {0, 1, 2, 3}
    # the kernel's sequence rule (its first assignment, at the same step) is train.sequence_rule on Keras' output
    import train

    decided = 0
    for k in range(len(X)):
        c = train.sequence_rule(want[k])
        first = next((t for t, v in enumerate(classes[k]) if v), None)
        if c < 0:
            assert first is None, k
        else:
            decided += 1
            assert classes[k, first] == CLASS_NAMES[c], k
            run = want[k, : first + 1, c] > 0.5
            assert run[-41:].all() and not (first >= 41 and run[-42]), k
    assert decided > 0.8 * len(X)


def test_kernel_equals_keras_on_a_freshly_trained_network(tandem, tmp_path):
    """Export straight from training (hidden 8, one epoch) and compare on random-length sequences."""
    import guidance
    import train

    fit, val, _, mean, scale = train.data(seed=11, per_class=12)
    net, _, _, _ = train.train_lstm(8, 20, 1, fit, val, mean, scale, seed=5)
    w = tmp_path / "fresh.tdls"
    tdls.write(w, net)
    rng = np.random.default_rng(1)
    recs = guidance.recordings(12, 3)
    csv = tmp_path / "in.csv"
    with open(csv, "w") as f:
        f.write("sequence,d_p,d_h,force\n")
        for s, (Xs, _) in enumerate(recs):
            for r in Xs[: int(rng.integers(1, 200))]:
                f.write(f"{100 + 3 * s},{float(r[0])!r},{float(r[1])!r},{float(r[2])!r}\n")
    out = tmp_path / "out.csv"
    p = replay(tandem, w, csv, out)
    assert p.returncode == 0, p.stderr
    labels, steps, got, _, _ = read_rows(out)
    inp = np.loadtxt(csv, delimiter=",", skiprows=1, dtype=np.float64)
    assert len(labels) == len(inp)
    assert labels == [str(int(v)) for v in inp[:, 0]]
    back = tdls.read(w)
    for sid in np.unique(inp[:, 0]):
        rows = inp[:, 0] == sid
        assert (steps[rows] == np.arange(rows.sum())).all()
        want = keras_forward(back, inp[rows, 1:][None])[0]
        assert np.max(np.abs(got[rows] - want)) <= TOL
