"""The TDLS v1 LSTM weight-table file (kernel side: `tandem replay intention --weights`).

Little-endian. Header (16 bytes): magic b"TDLS", version u16 = 1, inputs u8 = 3,
classes u8 = 4, hidden u16 (1..=32), reserved u16 = 0, crc32 u32 (zlib.crc32 of
the body). Body, f64 each: input_mean[inputs], input_scale[inputs],
W[inputs][4H], U[H][4H], b[4H], Wd[H][classes], bd[classes]; gate order i, f, c, o.

Also the numpy reference of one step (the kernel's arithmetic in float64).
"""

import struct
import zlib

import numpy as np

MAGIC = b"TDLS"
VERSION = 1
INPUTS = 3
CLASSES = 4
HEADER = struct.Struct("<4sHBBHHI")


def body_len(hidden, inputs=INPUTS, classes=CLASSES):
    h4 = 4 * hidden
    return 8 * (2 * inputs + inputs * h4 + hidden * h4 + h4 + hidden * classes + classes)


def pack(net):
    """bytes of a TDLS v1 file for net = dict(mean, scale, W (3, 4H), U (H, 4H), b (4H,), Wd (H, 4), bd (4,))."""
    W = np.asarray(net["W"], dtype="<f8")
    H = W.shape[1] // 4
    if W.shape != (INPUTS, 4 * H) or not 1 <= H <= 32:
        raise ValueError(f"W has shape {W.shape}; want ({INPUTS}, 4H) with 1 <= H <= 32")
    parts = [
        (net["mean"], (INPUTS,)),
        (net["scale"], (INPUTS,)),
        (W, (INPUTS, 4 * H)),
        (net["U"], (H, 4 * H)),
        (net["b"], (4 * H,)),
        (net["Wd"], (H, CLASSES)),
        (net["bd"], (CLASSES,)),
    ]
    body = b""
    for a, shape in parts:
        a = np.asarray(a, dtype="<f8")
        if a.shape != shape:
            raise ValueError(f"array of shape {a.shape}, want {shape}")
        body += np.ascontiguousarray(a).tobytes()
    assert len(body) == body_len(H)
    return HEADER.pack(MAGIC, VERSION, INPUTS, CLASSES, H, 0, zlib.crc32(body)) + body


def unpack(data):
    """The net dict of TDLS v1 bytes; ValueError naming the problem."""
    if len(data) < HEADER.size:
        raise ValueError(f"{len(data)} bytes, shorter than the {HEADER.size}-byte header")
    magic, ver, ni, nc, H, res, crc = HEADER.unpack_from(data)
    if magic != MAGIC:
        raise ValueError(f"bad magic {magic!r}")
    if ver != VERSION or ni != INPUTS or nc != CLASSES or not 1 <= H <= 32 or res != 0:
        raise ValueError(f"unsupported header: version {ver}, inputs {ni}, classes {nc}, hidden {H}, reserved {res}")
    body = data[HEADER.size :]
    if len(body) != body_len(H):
        raise ValueError(f"body is {len(body)} bytes, want {body_len(H)} for hidden {H}")
    if zlib.crc32(body) != crc:
        raise ValueError("CRC mismatch")
    v = np.frombuffer(body, dtype="<f8").astype(np.float64)
    out, o = {}, 0
    for name, shape in [
        ("mean", (INPUTS,)),
        ("scale", (INPUTS,)),
        ("W", (INPUTS, 4 * H)),
        ("U", (H, 4 * H)),
        ("b", (4 * H,)),
        ("Wd", (H, CLASSES)),
        ("bd", (CLASSES,)),
    ]:
        n = int(np.prod(shape))
        out[name] = v[o : o + n].reshape(shape)
        o += n
    return out


def read(path):
    with open(path, "rb") as f:
        return unpack(f.read())


def write(path, net):
    with open(path, "wb") as f:
        f.write(pack(net))


def sigmoid(z):
    return 1.0 / (1.0 + np.exp(-z))


def forward(net, X):
    """Probabilities (T, 4) of one sequence X (T, 3), state from zero: the kernel's step in float64."""
    H = net["U"].shape[0]
    h = np.zeros(H)
    c = np.zeros(H)
    out = np.empty((len(X), CLASSES))
    for t, x in enumerate(np.asarray(X, dtype=np.float64)):
        xn = (x - net["mean"]) * net["scale"]
        z = xn @ net["W"] + h @ net["U"] + net["b"]
        i = sigmoid(z[0:H])
        f = sigmoid(z[H : 2 * H])
        g = np.tanh(z[2 * H : 3 * H])
        o = sigmoid(z[3 * H : 4 * H])
        c = f * c + i * g
        h = o * np.tanh(c)
        a = h @ net["Wd"] + net["bd"]
        e = np.exp(a - a.max())
        out[t] = e / e.sum()
    return out


def forward_batch(net, X):
    """forward() on many sequences at once: X (N, T, 3) -> (N, T, 4)."""
    X = np.asarray(X, dtype=np.float64)
    N, T, _ = X.shape
    H = net["U"].shape[0]
    h = np.zeros((N, H))
    c = np.zeros((N, H))
    out = np.empty((N, T, CLASSES))
    for t in range(T):
        xn = (X[:, t] - net["mean"]) * net["scale"]
        z = xn @ net["W"] + h @ net["U"] + net["b"]
        i = sigmoid(z[:, 0:H])
        f = sigmoid(z[:, H : 2 * H])
        g = np.tanh(z[:, 2 * H : 3 * H])
        o = sigmoid(z[:, 3 * H : 4 * H])
        c = f * c + i * g
        h = o * np.tanh(c)
        a = h @ net["Wd"] + net["bd"]
        e = np.exp(a - a.max(axis=1, keepdims=True))
        out[:, t] = e / e.sum(axis=1, keepdims=True)
    return out
