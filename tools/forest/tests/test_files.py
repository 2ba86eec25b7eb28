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
    f.node[3] = (f.node[3] & ~np.uint64(7 << 32)) | np.uint64(7 << 32)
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
    f.node[0] = f.node[0] & np.uint64((1 << 40) - 1)  # e = 0: the root's right child is the root
    p = _run(tandem, tmp_path, fl.to_bytes([f]))
    assert p.returncode != 0 and "cycle" in p.stderr, p.stderr


def test_older_versions_are_rejected(tandem, tmp_path):
    data = bytearray(fl.to_bytes([fl.flatten(_fit())]))
    for old in (1, 2):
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
    assert r.returncode != 0 and "row 2" in r.stderr and "feature 1" in r.stderr, r.stderr
