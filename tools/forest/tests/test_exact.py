"""The kernel's forest equals scikit-learn's RandomForestRegressor: same leaf
in every tree for every input, predictions equal up to the f32 rounding of
the leaf values (and bit-equal to the f64 mean of those f32 leaves)."""
import numpy as np
import pytest
from sklearn.ensemble import RandomForestRegressor

import forestlib as fl
from conftest import replay

N_INPUTS = 10_000


def inputs(rf_list, X, rng):
    """10,000 inputs: random in the data's range, plus split thresholds
    themselves and their f32 neighbours (the cases a wrong rounding breaks)."""
    lo, hi = X.min(axis=0), X.max(axis=0)
    n_rand = N_INPUTS // 2
    R = rng.uniform(lo - 0.1 * (hi - lo), hi + 0.1 * (hi - lo), size=(n_rand, 6))
    edges = []
    for rf in rf_list:
        for e in rf.estimators_:
            t = e.tree_
            internal = np.flatnonzero(t.children_left != -1)
            edges.append(np.stack([t.feature[internal], t.threshold[internal]], axis=1))
    edges = np.concatenate(edges)
    pick = edges[rng.integers(0, len(edges), size=N_INPUTS - n_rand)]
    E = X[rng.integers(0, len(X), size=len(pick))].copy()
    t32 = fl.f32_not_above(pick[:, 1])
    which = rng.integers(0, 3, size=len(pick))
    val = np.where(which == 0, t32, np.where(which == 1, np.nextafter(t32, np.float32(np.inf)), t32.astype(np.float64)))
    # the plain float64 threshold too (rounds to nearest f32 when read as f32 by both)
    val = np.where(rng.random(len(pick)) < 0.2, pick[:, 1], val)
    E[np.arange(len(pick)), pick[:, 0].astype(int)] = val
    return np.vstack([R, E])


def check(rfs, flats, X, tmp, tandem):
    tables = tmp / "model.tdf"
    tables.write_bytes(fl.to_bytes(flats))
    v, leaves = replay(tandem, tables, X, tmp)
    X32 = X.astype(np.float32)
    # scikit-learn's own predictions and leaves
    sk = rfs[0].predict(X32).reshape(len(X), -1) if len(rfs) == 1 else np.stack([r.predict(X32) for r in rfs], axis=1)
    col = 0
    emul = np.zeros_like(sk)
    for fi, (rf, flat) in enumerate(zip(rfs, flats)):
        T = len(rf.estimators_)
        sk_leaves = rf.apply(X32)  # (N, T) sklearn node ids
        for t in range(T):
            m = flat.leaf_map[t]
            lut = np.full(rf.estimators_[t].tree_.node_count, -1, dtype=np.int64)
            lut[list(m.keys())] = list(m.values())
            want = lut[sk_leaves[:, t]]
            got = leaves[:, col + t]
            bad = np.flatnonzero(want != got)
            assert len(bad) == 0, f"forest {fi} tree {t}: {len(bad)} leaf mismatches, first input {X[bad[0]]}"
        col += T
        # f64 mean of the f32 leaves in tree order: what the kernel computes
        acc = np.zeros((len(X), flat.n_outputs))
        for t in range(T):
            acc += flat.leaf_values(t, leaves[:, col - T + t]).astype(np.float64)
        acc /= T
        if len(rfs) == 1:
            emul[:] = acc
        else:
            emul[:, fi] = acc[:, 0]
    assert np.array_equal(v, emul), "kernel differs from the f64 mean of its f32 leaves"
    # vs scikit-learn: at most half an f32 ulp of the largest leaf magnitude
    biggest = max(np.abs(e.tree_.value).max() for rf in rfs for e in rf.estimators_)
    bound = float(np.float32(biggest)) * 2.0**-24
    err = np.abs(v - sk).max()
    assert err <= bound, f"max |kernel - sklearn| = {err} > {bound}"
    return err


@pytest.mark.parametrize("trees,depth", [(20, 6), (100, 12)])
@pytest.mark.parametrize("shape", ["per-axis", "multi"])
def test_kernel_equals_sklearn(trees, depth, shape, demos, tmp_path, tandem):
    X, Y = fl.load_demo(demos / "human_1.csv")
    rng = np.random.default_rng(trees + depth)
    kw = dict(n_estimators=trees, max_depth=depth, random_state=1, n_jobs=1, max_features=0.6)
    if trees >= 100:
        kw["max_samples"] = 0.3  # keep CI training to a few seconds; trees still reach depth 12
    if shape == "multi":
        rfs = [RandomForestRegressor(**kw).fit(X.astype(np.float32), Y)]
    else:
        rfs = [RandomForestRegressor(**kw).fit(X.astype(np.float32), Y[:, a]) for a in range(3)]
    assert max(e.tree_.max_depth for r in rfs for e in r.estimators_) == depth
    flats = [fl.flatten(r) for r in rfs]
    Xt = inputs(rfs, X, rng)
    assert len(Xt) == N_INPUTS
    check(rfs, flats, Xt, tmp_path, tandem)


def test_threshold_is_largest_f32_not_above():
    rng = np.random.default_rng(0)
    t = np.concatenate([rng.normal(0, 50, 10000), [0.5, -0.0, 1e-40, 3.4e38]])
    t32 = fl.f32_not_above(t)
    assert np.all(t32.astype(np.float64) <= t)
    up = np.nextafter(t32, np.float32(np.inf))
    assert np.all(up.astype(np.float64) > t)
    # and the comparison it buys: x32 <= t64  <=>  x32 <= t32, for x32 around t
    for x in (t32, up, np.nextafter(t32, np.float32(-np.inf))):
        assert np.array_equal(x.astype(np.float64) <= t, x <= t32)
