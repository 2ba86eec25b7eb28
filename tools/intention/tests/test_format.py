"""TDLS v1 round trip and rejection of bad files (Rust side: exit code 2, message naming the file)."""

import struct
import zlib

import numpy as np
import pytest
from conftest import DEFAULT, keras_forward, replay

import guidance
import tdls


def test_round_trip_keeps_every_weight_bit():
    data = DEFAULT.read_bytes()
    net = tdls.unpack(data)
    assert tdls.pack(net) == data
    rng = np.random.default_rng(4)
    for H in (1, 8, 16, 32):
        net = {
            "mean": rng.normal(size=3),
            "scale": rng.uniform(0.1, 3, size=3),
            "W": rng.normal(size=(3, 4 * H)),
            "U": rng.normal(size=(H, 4 * H)),
            "b": rng.normal(size=4 * H),
            "Wd": rng.normal(size=(H, 4)),
            "bd": rng.normal(size=4),
        }
        data = tdls.pack(net)
        assert len(data) == 16 + tdls.body_len(H)
        back = tdls.unpack(data)
        for k, v in net.items():
            assert np.array_equal(back[k], v), k


def test_header_fields_are_as_specified():
    data = DEFAULT.read_bytes()
    assert data[:4] == b"TDLS"
    ver, ni, nc, H, res, crc = struct.unpack_from("<HBBHHI", data, 4)
    assert (ver, ni, nc, res) == (1, 3, 4, 0)
    assert crc == zlib.crc32(data[16:])
    assert len(data) == 16 + 8 * (6 + 3 * 4 * H + H * 4 * H + 4 * H + 4 * H + 4)


def test_numpy_reference_equals_keras_on_random_weights():
    """The exported layout (gate order i, f, c, o; row-major W, U, Wd) is Keras' own."""
    rng = np.random.default_rng(9)
    H = 5
    net = {
        "mean": np.array([1.0, 0.05, 12.0]),
        "scale": np.array([0.8, 20.0, 0.1]),
        "W": rng.uniform(-1, 1, size=(3, 4 * H)),
        "U": rng.uniform(-1, 1, size=(H, 4 * H)),
        "b": rng.uniform(-1, 1, size=4 * H),
        "Wd": rng.uniform(-2, 2, size=(H, 4)),
        "bd": rng.uniform(-1, 1, size=4),
    }
    net = tdls.unpack(tdls.pack(net))
    X = np.stack([guidance.recordings(21, 2)[k][0][:90] for k in range(8)])
    assert np.max(np.abs(tdls.forward_batch(net, X) - keras_forward(net, X))) <= 1e-12


def corrupt(data):
    body = bytearray(data)
    yield "magic", b"TDLX" + bytes(body[4:]), "magic"
    flipped = bytearray(body)
    flipped[40] ^= 0x01
    yield "crc", bytes(flipped), "crc"
    yield "truncated", bytes(body[:-8]), None
    yield "extra byte", bytes(body) + b"\0", None
    yield "short header", bytes(body[:10]), None
    v2 = bytearray(body)
    v2[4:6] = struct.pack("<H", 2)
    yield "version", bytes(v2), "version"
    h0 = bytearray(body)
    h0[8:10] = struct.pack("<H", 0)
    yield "hidden 0", bytes(h0), None


@pytest.mark.parametrize("case", [c[0] for c in corrupt(b"\0" * 64)])
def test_bad_files_are_rejected_by_python(case):
    bad = dict((n, d) for n, d, _ in corrupt(DEFAULT.read_bytes()))[case]
    with pytest.raises(ValueError):
        tdls.unpack(bad)


@pytest.mark.parametrize("case", [c[0] for c in corrupt(b"\0" * 64)])
def test_bad_files_are_rejected_by_the_kernel(case, tandem, tmp_path):
    name, bad, word = next(c for c in corrupt(DEFAULT.read_bytes()) if c[0] == case)
    w = tmp_path / f"bad-{case.replace(' ', '_')}.tdls"
    w.write_bytes(bad)
    csv = tmp_path / "in.csv"
    csv.write_text("sequence,d_p,d_h,force\n0,0.1,0.01,5.0\n")
    out = tmp_path / "out.csv"
    p = replay(tandem, w, csv, out)
    assert p.returncode == 2, (p.returncode, p.stderr)
    assert str(w) in p.stderr or w.name in p.stderr, p.stderr
    if word:
        assert word in p.stderr.lower(), p.stderr
    assert not out.exists()
