"""WRF (seed 004 eq. 7, Algorithm 4.1) on the synthetic demonstrations, with
the dataset roles of Fig. 9, and the kernel's weighted sum."""
import numpy as np
import pytest
from sklearn.ensemble import RandomForestRegressor

import forestlib as fl
import train
from conftest import replay


@pytest.mark.parametrize("follower", ["human", "robot"])
def test_wrf_not_worse_than_rf_on_unseen_and_cost_decreases(follower, demos):
    flats, report = train.train(demos, follower, trees=20, depth=8, multi=False, leaf_grid=(5,))
    for axis in report["wrf"]:
        J = np.array(axis["cost"])
        assert len(J) >= 2, J
        assert np.all(np.diff(J) < 0), f"Algorithm 4.1 cost not monotonically decreasing: {J}"
    rf, wrf = np.array(report["nrmse_rf_unseen"]), np.array(report["nrmse_wrf_unseen"])
    print(follower, "NRMSE unseen demo 5: RF", rf, "WRF", wrf)
    # Fig. 9 roles: weights fitted on demo 3, their iteration count chosen on
    # demo 4 (iteration 0 = the plain RF is a candidate), judged on demo 5.
    assert np.all(wrf <= rf), f"WRF NRMSE {wrf} worse than RF {rf} on the unseen demo 5"
    assert np.all(rf < 0.2), rf  # the forest learned something


def test_diverging_weight_fit_stops_with_error():
    rng = np.random.default_rng(0)
    H = rng.normal(size=(200, 10))
    y = H.sum(axis=1)
    with pytest.raises(fl.WrfDiverged):
        fl.fit_wrf(H, y, alpha=10.0, k_max=20)


def test_algorithm_4_1_stops_at_cost_threshold_and_k_max():
    rng = np.random.default_rng(1)
    H = rng.normal(size=(300, 5))
    y = H @ np.array([0.5, 0.1, 0.2, 0.1, 0.1]) + 0.3
    _, _, J = fl.fit_wrf(H, y, alpha=0.01, k_max=3)
    assert len(J) == 4  # k < K_max: three passes
    _, _, J = fl.fit_wrf(H, y, alpha=0.01, k_max=1000, c_th=1e-3)
    assert J[-1] <= 1e-3 and J[-2] > 1e-3 and len(J) < 1001  # stops once J <= C_th
    w, c0, _ = fl.fit_wrf(H, y, alpha=0.01, k_max=1000, c_th=1e-12)
    assert np.allclose(w, [0.5, 0.1, 0.2, 0.1, 0.1], atol=1e-4) and abs(c0 - 0.3) < 1e-4


def test_nrmse_eq_9_10():
    y = np.array([0.0, 1.0, 2.0, 4.0])
    yhat = np.array([0.0, 1.0, 2.0, 2.0])
    assert fl.nrmse(y, yhat)[0] == pytest.approx(np.sqrt(1.0) / 4.0)


def test_kernel_weighted_sum_equals_eq_7(demos, tmp_path, tandem):
    X, Y = fl.load_demo(demos / "robot_1.csv")
    rf = RandomForestRegressor(n_estimators=15, max_depth=6, random_state=0).fit(X.astype(np.float32), Y)
    rng = np.random.default_rng(3)
    W = rng.uniform(0.0, 0.2, size=(15, 3))
    c0 = np.array([0.01, -0.02, 0.003])
    flat = fl.flatten(rf, weights=W, c0=c0)
    tables = tmp_path / "w.tdf"
    tables.write_bytes(fl.to_bytes([flat]))
    v, _ = replay(tandem, tables, X[:2000], tmp_path, combine="weighted", leaves=False)
    H = fl.tree_predictions(rf, X[:2000])  # (N, T, 3)
    want = np.einsum("nto,to->no", H, flat.weight.astype(np.float64)) + flat.c0.astype(np.float64)
    assert np.abs(v - want).max() <= 1e-6 * max(1.0, np.abs(want).max())
