"""The exporter's byte file is what the kernel checks: malformed files made
by editing an exported one are rejected with a message saying where."""
import struct
import subprocess
import zlib

import numpy as np
from sklearn.ensemble import RandomForestRegressor

import forestlib as fl


def _fit():
    rng = np.random.default_rng(0)
    X = rng.normal(size=(500, 6)).astype(np.float32)
    return RandomForestRegressor(n_estimators=4, max_depth=4, random_state=0).fit(X, X[:, :3] * 0.01)


def _run(tandem, tmp, data):
    p = tmp / "t.tdf"
    p.write_bytes(data)
    (tmp / "in.csv").write_text("fx,fy,fz,tx,ty,tz\n0,0,0,0,0,0\n")
    return subprocess.run(
        [str(tandem), "replay", "forest", "--tables", str(p), "--input", str(tmp / "in.csv"), "--output", str(tmp / "o.csv")],
        capture_output=True,
        text=True,
    )


def _reseal(body):
    return b"TDFR" + struct.pack("<HBBII", fl.VERSION, 2, 0, len(body), zlib.crc32(body)) + body


def test_exported_file_loads(tandem, tmp_path):
    assert _run(tandem, tmp_path, fl.to_bytes([fl.flatten(_fit())])).returncode == 0


def test_feature_out_of_range_is_rejected_with_location(tandem, tmp_path):
    f = fl.flatten(_fit())
    assert f.feature[3] <= fl.LEAF_FEATURE
    f.node_link[3] = f.node_link[3] | np.uint16(7)
    p = _run(tandem, tmp_path, fl.to_bytes([f]))
    assert p.returncode != 0 and "feature 7" in p.stderr and "tree 0" in p.stderr, p.stderr


def test_corrupted_byte_fails_checksum(tandem, tmp_path):
    data = bytearray(fl.to_bytes([fl.flatten(_fit())]))
    data[40] ^= 0x10
    p = _run(tandem, tmp_path, bytes(data))
    assert p.returncode != 0 and "checksum" in p.stderr, p.stderr


def test_cycle_is_rejected(tandem, tmp_path):
    f = fl.flatten(_fit())
    assert f.feature[0] < fl.LEAF_FEATURE  # the root of tree 0 is a split
    f.node_link[0] = f.node_link[0] & np.uint16(7)  # distance 0: the root's left child is the root
    p = _run(tandem, tmp_path, fl.to_bytes([f]))
    assert p.returncode != 0 and "cycle" in p.stderr, p.stderr


def test_older_versions_are_rejected(tandem, tmp_path):
    data = bytearray(fl.to_bytes([fl.flatten(_fit())]))
    for old in (1, 2, 3):
        data[4:6] = struct.pack("<H", old)
        p = _run(tandem, tmp_path, bytes(data))
        assert p.returncode != 0 and f"version {old}" in p.stderr, p.stderr


def test_nan_input_row_is_rejected(tandem, tmp_path):
    p = tmp_path / "t.tdf"
    p.write_bytes(fl.to_bytes([fl.flatten(_fit())]))
    (tmp_path / "in.csv").write_text("fx,fy,fz,tx,ty,tz\n0,0,0,0,0,0\n0,NaN,0,0,0,0\n")
    r = subprocess.run(
        [str(tandem), "replay", "forest", "--tables", str(p), "--input", str(tmp_path / "in.csv"), "--output", str(tmp_path / "o.csv")],
        capture_output=True,
        text=True,
    )
    # exit 2 (bad input), naming the 1-based line and the column, no output left
    assert r.returncode == 2 and "line 3" in r.stderr and "column `fy`" in r.stderr, r.stderr
    assert not (tmp_path / "o.csv").exists()


def test_per_axis_file_keeps_leaf_values_in_the_nodes(tandem, tmp_path):
    """One output: no `leaf` rows, the values in the leaf nodes; the file
    still predicts what scikit-learn does (f32 leaves)."""
    rng = np.random.default_rng(1)
    X = rng.normal(size=(400, 6)).astype(np.float32)
    rfs = [RandomForestRegressor(n_estimators=3, max_depth=5, random_state=a).fit(X, X[:, a] * 0.1) for a in range(3)]
    flats = [fl.flatten(r) for r in rfs]
    for f in flats:
        assert f.leaf.shape == (0, 1) and not f.leaf_offset.any()
    data = fl.to_bytes(flats)
    # header 16 + per forest: 4 counts, c0, 2 offset tables, 6 bytes per node, weights
    assert len(data) == 16 + sum(16 + 4 + 2 * 4 * (f.n_trees + 1) + 6 * len(f.node_value) + 4 * f.n_trees for f in flats)
    p = tmp_path / "t.tdf"
    p.write_bytes(data)
    inp = tmp_path / "in.csv"
    inp.write_text("fx,fy,fz,tx,ty,tz\n" + "".join(",".join(repr(float(v)) for v in r) + "\n" for r in X[:50]))
    out = tmp_path / "o.csv"
    r = subprocess.run([str(tandem), "replay", "forest", "--tables", str(p), "--input", str(inp), "--output", str(out)],
                       capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    got = np.loadtxt(out, delimiter=",", skiprows=1)
    want = np.stack([r.predict(X[:50]) for r in rfs], axis=1)
    assert np.abs(got - want).max() <= np.abs(want).max() * 2.0**-23


def test_non_finite_leaf_value_in_a_node_is_rejected(tandem, tmp_path):
    rng = np.random.default_rng(2)
    X = rng.normal(size=(200, 6)).astype(np.float32)
    flats = [fl.flatten(RandomForestRegressor(n_estimators=2, max_depth=3, random_state=a).fit(X, X[:, a])) for a in range(3)]
    f = flats[1]
    leaf = int(np.flatnonzero(f.feature == fl.LEAF_FEATURE)[0])
    f.node_value[leaf] = np.float32(np.nan).view(np.uint32)
    tree = int(np.searchsorted(f.node_offset, leaf, side="right") - 1)
    p = _run(tandem, tmp_path, fl.to_bytes(flats))
    assert p.returncode != 0 and f"tree {tree} node {leaf - f.node_offset[tree]}: leaf value not finite" in p.stderr, p.stderr


def test_too_distant_child_is_refused_by_the_exporter():
    with np.testing.assert_raises_regex(ValueError, "8191"):
        fl.pack_split(np.float32(0.5), 0, fl.MAX_LINK_OFFSET + 1)
