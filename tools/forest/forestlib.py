"""Export scikit-learn random forests to tandem's flattened tables, fit WRF
weights (seed 004 Algorithm 4.1) and evaluate NRMSE (eq. 9-10).

Table layout and file format: kernel/src/forest/table.rs and format.rs.
"""
from __future__ import annotations

import csv
import struct
import zlib
from dataclasses import dataclass, field

import numpy as np

LEAF = 0x8000_0000
MAX_TREE_NODES = 0x00FF_FFFF
LINK_OFFSET_SHIFT = 3
MAX_LINK_OFFSET = 0xFFFF >> LINK_OFFSET_SHIFT  # 8191
LEAF_FEATURE = 6
FEATURES = ["fx", "fy", "fz", "tx", "ty", "tz"]
TARGETS = ["vx", "vy", "vz"]
KIND_PER_AXIS = 1
KIND_MULTI = 2
VERSION = 4


MAX_HALVINGS = 20


class WrfDiverged(RuntimeError):
    """Algorithm 4.1's cost became non-finite."""


def load_demo(path):
    """(X, Y) of a demonstration CSV: X = wrench (N, 6), Y = velocity (N, 3)."""
    with open(path, newline="") as f:
        rows = [r for r in csv.reader(line for line in f if not line.startswith("#"))]
    head, body = rows[0], rows[1:]
    cols = [head.index(c) for c in FEATURES + TARGETS]
    a = np.array([[float(r[c]) for c in cols] for r in body], dtype=np.float64)
    return a[:, :6], a[:, 6:]


def f32_not_above(t64):
    """Largest float32 not above each float64 threshold (design § 8)."""
    t64 = np.asarray(t64, dtype=np.float64)
    t32 = t64.astype(np.float32)
    up = t32.astype(np.float64) > t64
    t32[up] = np.nextafter(t32[up], np.float32(-np.inf))
    assert np.all(t32.astype(np.float64) <= t64)
    return t32


@dataclass
class Flat:
    """One flattened forest (tables as numpy arrays) plus the leaf map."""

    n_outputs: int
    node_offset: np.ndarray
    leaf_offset: np.ndarray  # (T+1,) uint32, all 0 for one output
    node_value: np.ndarray  # (N,) uint32: threshold bits; leaf value bits (1 output) or leaf row
    node_link: np.ndarray  # (N,) uint16: feature bits 0-2, child distance bits 3-15 (kernel/src/forest/table.rs)
    leaf: np.ndarray  # (L, O) float32; (0, 1) for one output (the values are in the leaf nodes)
    weight: np.ndarray  # (T, O) float32
    c0: np.ndarray  # (O,) float32
    leaf_map: list = field(default_factory=list)  # per tree: sklearn leaf node id -> tree-local node index

    @property
    def n_trees(self):
        return len(self.node_offset) - 1

    @property
    def feature(self):
        return (self.node_link & np.uint16(7)).astype(np.uint8)

    @property
    def distance(self):
        return (self.node_link >> np.uint16(LINK_OFFSET_SHIFT)).astype(np.int64)

    @property
    def n_splits(self):
        return int(np.sum(self.feature < LEAF_FEATURE))

    def nodes_bytes(self):
        """The node section: (value u32, link u16) little-endian, 6 bytes per node."""
        rec = np.empty(len(self.node_value), dtype=[("value", "<u4"), ("link", "<u2")])
        rec["value"] = self.node_value
        rec["link"] = self.node_link
        assert rec.itemsize == 6
        return rec.tobytes()

    def leaf_values(self, tree, local):
        """(len(local), O) float32 values of tree `tree`'s leaf nodes at
        tree-local node indices `local` (what the kernel's `apply` returns)."""
        g = self.node_offset[tree] + np.asarray(local, dtype=np.int64)
        assert np.all(self.feature[g] == LEAF_FEATURE)
        v = self.node_value[g]
        if self.n_outputs == 1:
            return v.view(np.float32).reshape(-1, 1)
        return self.leaf[v]


def pack_split(threshold32, feature, distance):
    """A split node: (value, link) = (threshold f32 bits, feature | distance << 3);
    the left child is `distance` nodes after it, the right child next to it."""
    bits = int(np.float32(threshold32).view(np.uint32))
    if not 1 <= distance <= MAX_LINK_OFFSET:
        raise ValueError(
            f"a child {distance} nodes after its parent: the node link holds 1..{MAX_LINK_OFFSET} "
            "(trees of at most 8192 nodes always fit)"
        )
    return bits, int(feature) | (int(distance) << LINK_OFFSET_SHIFT)


def pack_leaf(value_bits):
    """A leaf node: (value, link) = (leaf value f32 bits or leaf row, feature 6 | distance 0)."""
    return int(value_bits), LEAF_FEATURE


LAYOUTS = ("dfs", "bfs")  # dfs measured faster (docs/forest.md)


def _tree_tables(t, nb, lb, layout="dfs"):
    """Nodes of one sklearn tree whose first node/leaf row are forest-wide
    nb/lb, siblings adjacent, root first; "bfs": level by level, "dfs": each
    children pair followed by the left child's subtree, then the right's.
    One output: a leaf node holds its value's f32 bits; several: its row.
    Returns (node values, node links, leaf sklearn node ids in row order,
    {leaf sklearn node id: tree-local node index})."""
    cl, cr = t.children_left, t.children_right
    order = [0]
    if layout == "bfs":
        i = 0
        while i < len(order):
            n = order[i]
            if cl[n] != -1:
                order += [cl[n], cr[n]]
            i += 1
    elif layout == "dfs":
        stack = [0]
        while stack:
            n = stack.pop()
            if cl[n] != -1:
                order += [cl[n], cr[n]]
                stack += [cr[n], cl[n]]
    else:
        raise ValueError(f"layout must be one of {LAYOUTS}")
    if nb + len(order) > MAX_TREE_NODES or lb + len(order) > MAX_TREE_NODES:
        raise ValueError(f"forest too large: more than {MAX_TREE_NODES} nodes or leaves")
    pos = {n: i for i, n in enumerate(order)}
    leafs = [n for n in order if cl[n] == -1]
    row = {n: lb + i for i, n in enumerate(leafs)}
    internal = [n for n in order if cl[n] != -1]
    thr = dict(zip(internal, f32_not_above(t.threshold[internal]))) if internal else {}
    one = t.value.shape[1] == 1
    values, links = [], []
    for n in order:
        if cl[n] == -1:
            bits = np.float32(t.value[n, 0, 0]).view(np.uint32) if one else row[n]
            v, l = pack_leaf(bits)
        else:
            assert pos[cr[n]] == pos[cl[n]] + 1 and pos[cl[n]] > pos[n]
            v, l = pack_split(thr[n], t.feature[n], pos[cl[n]] - pos[n])
        values.append(v)
        links.append(l)
    return (np.array(values, dtype=np.uint32), np.array(links, dtype=np.uint16), leafs,
            {int(n): pos[n] for n in leafs})


def flatten(rf, weights=None, c0=None, layout="dfs"):
    """Flatten a fitted RandomForestRegressor. weights: (T, O) or None (1/T);
    layout: node order within a tree (LAYOUTS)."""
    est = rf.estimators_
    n_out = rf.n_outputs_
    node_off, leaf_off = [0], [0]
    values, links, leaves, maps = [], [], [], []
    for e in est:
        t = e.tree_
        v, l, leafs, m = _tree_tables(t, node_off[-1], leaf_off[-1], layout)
        values.append(v)
        links.append(l)
        if n_out > 1:
            leaves.append(t.value[leafs, :, 0].astype(np.float32).reshape(len(leafs), n_out))
        maps.append(m)
        node_off.append(node_off[-1] + len(v))
        leaf_off.append(leaf_off[-1] + (len(leafs) if n_out > 1 else 0))
    T = len(est)
    w = np.full((T, n_out), 1.0 / T) if weights is None else np.asarray(weights).reshape(T, n_out)
    c = np.zeros(n_out) if c0 is None else np.asarray(c0, dtype=np.float64).reshape(n_out)
    return Flat(
        n_outputs=n_out,
        node_offset=np.array(node_off, dtype=np.uint32),
        leaf_offset=np.array(leaf_off, dtype=np.uint32),
        node_value=np.concatenate(values).astype(np.uint32),
        node_link=np.concatenate(links).astype(np.uint16),
        leaf=np.concatenate(leaves) if leaves else np.zeros((0, 1), dtype=np.float32),
        weight=w.astype(np.float32),
        c0=c.astype(np.float32),
        leaf_map=maps,
    )


def _body(f: Flat) -> bytes:
    parts = [
        struct.pack("<4I", f.n_trees, len(f.node_value), len(f.leaf), f.n_outputs),
        f.c0.astype("<f4").tobytes(),
        f.node_offset.astype("<u4").tobytes(),
        f.leaf_offset.astype("<u4").tobytes(),
        f.nodes_bytes(),
        f.leaf.astype("<f4").tobytes(),
        f.weight.astype("<f4").tobytes(),
    ]
    return b"".join(parts)


def to_bytes(forests: list[Flat]) -> bytes:
    """The table file (format v4) for 3 per-axis forests or 1 multi-output forest."""
    kind = KIND_PER_AXIS if len(forests) == 3 else KIND_MULTI
    if kind == KIND_MULTI and (len(forests) != 1 or forests[0].n_outputs != 3):
        raise ValueError("need 3 single-output forests or 1 three-output forest")
    body = b"".join(_body(f) for f in forests)
    return b"TDFR" + struct.pack("<HBBII", VERSION, kind, 0, len(body), zlib.crc32(body)) + body


def _arr(name, ty, values, fmt):
    items = ",".join(fmt(v) for v in values)
    return f"pub static {name}: [{ty}; {len(values)}] = [{items}];\n"


def _f32(v):
    r = repr(float(v))
    return r if ("." in r or "e" in r or "inf" in r or "nan" in r) else r + ".0"


def to_rust(forests: list[Flat], kernel="tandem_kernel", data_only=False, header="") -> str:
    """Rust source: one module per forest (x, y, z or multi) with `pub static`
    arrays, and (unless data_only) `parts()` / `model()` constructors."""
    names = ["x", "y", "z"] if len(forests) == 3 else ["multi"]
    out = [f"// @generated by tools/forest — do not edit.\n{header}"]
    out.append("#![no_std]\n#![allow(missing_docs, clippy::all)]\n" if data_only else "")
    if data_only:
        # the kernel's node layout, without depending on the kernel crate
        out.append(
            "#[repr(C, packed)]\npub struct Node { value: u32, link: u16 }\n"
            "impl Node { pub const fn new(value: u32, link: u16) -> Self { Node { value, link } } }\n"
        )
    for name, f in zip(names, forests):
        out.append(f"/// Forest `{name}`: {f.n_trees} trees, {len(f.node_value)} nodes, {f.n_splits} splits.\npub mod {name} {{\n")
        out.append(f"pub const N_OUTPUTS: usize = {f.n_outputs};\n")
        out.append(_arr("NODE_OFFSET", "u32", f.node_offset, str))
        out.append(_arr("LEAF_OFFSET", "u32", f.leaf_offset, str))
        out.append(f"use {'super' if data_only else kernel + '::forest'}::Node;\n")
        items = ",".join(f"Node::new({int(v):#x},{int(l)})" for v, l in zip(f.node_value, f.node_link))
        out.append(f"pub static NODE: [Node; {len(f.node_value)}] = [{items}];\n")
        out.append(_arr("LEAF", "f32", f.leaf.reshape(-1), _f32))
        out.append(_arr("WEIGHT", "f32", f.weight.reshape(-1), _f32))
        out.append(_arr("C0", "f32", f.c0, _f32))
        if not data_only:
            out.append(
                f"/// The columns of this forest.\npub fn parts() -> {kernel}::forest::Parts<'static, {kernel}::forest::Native> {{\n"
                f"    {kernel}::forest::Parts {{ n_outputs: N_OUTPUTS, node_offset: &NODE_OFFSET, leaf_offset: &LEAF_OFFSET, "
                "node: &NODE, leaf: &LEAF, "
                "weight: &WEIGHT, c0: &C0 }\n}\n"
            )
        out.append("}\n")
    if not data_only:
        k = kernel
        sig = f"pub fn model(combine: {k}::forest::Combine) -> Result<{k}::forest::Model<'static, {k}::forest::Native>, {k}::forest::TableError>"
        if len(forests) == 3:
            body = (
                f"    {k}::forest::Model::per_axis([{k}::forest::Forest::new(x::parts())?, "
                f"{k}::forest::Forest::new(y::parts())?, {k}::forest::Forest::new(z::parts())?], combine)\n"
            )
        else:
            body = f"    {k}::forest::Model::multi({k}::forest::Forest::new(multi::parts())?, combine)\n"
        out.append(f"/// The checked model.\n{sig} {{\n{body}}}\n")
    return "".join(out)


# ---- WRF ------------------------------------------------------------------


def tree_predictions(rf, X):
    """h_j(X) for every tree: (N, T, O), computed as scikit-learn does (float32 input)."""
    X32 = np.asarray(X, dtype=np.float32)
    return np.stack([e.predict(X32).reshape(len(X32), -1) for e in rf.estimators_], axis=1)


def wrf_cost(H, y, w, c0):
    """Eq. 8: J(W) = 1/2 (Y - W H)^T (Y - W H)."""
    r = y - (H @ w + c0)
    return 0.5 * float(r @ r)


def fit_wrf(H, y, alpha=None, k_max=8, c_th=0.0, seed=0, history=None):
    """Algorithm 4.1 (stochastic LMS) for one output.

    H: (N, T) tree predictions on a dataset the trees did not see, y: (N,).
    Start from the plain RF (w_j = 1/T, C_0 = 0); C_0 is w_0 with h_0 = 1.
    Loop while k < K_max and J(W) > C_th (the seed's "k <= K_max OR J <= C_th"
    is a typo, design § 8). Inner loop as written: for each sample i,
    for each tree j, w_j <- w_j + alpha (Y_i - W.H_i) h_j with the residual
    re-evaluated after every single-weight update (Gauss-Seidel order); the
    sequence of residuals has the closed form r_{j+1} = r_j (1 - alpha h_j^2),
    used here to vectorise over j. The samples of a demonstration are a
    time series; each pass visits them in a fresh random order (seeded), the
    usual stochastic choice, so that the weights do not drift to the last
    motion. A pass that would raise J is undone and retried with alpha
    halved (at most MAX_HALVINGS times, then the fit stops as converged), so
    the recorded costs decrease strictly. alpha defaults to
    0.0005 / mean ||[1, h]||^2. Returns
    (w, c0, costs): costs[k] is J after k passes. If `history` is a list,
    (w, c0) after every pass is appended to it. Raises WrfDiverged on a
    non-finite cost.
    """
    H = np.asarray(H, dtype=np.float64)
    y = np.asarray(y, dtype=np.float64)
    N, T = H.shape
    Hb = np.hstack([np.ones((N, 1)), H])  # h_0 = 1 for C_0
    if alpha is None:
        alpha = 0.0005 / float(np.mean(np.sum(Hb * Hb, axis=1)))
    rng = np.random.default_rng(seed)
    w = np.concatenate([[0.0], np.full(T, 1.0 / T)])
    J = wrf_cost(H, y, w[1:], w[0])
    costs = [J]
    k = 0
    if history is not None:
        history.append((w[1:].copy(), w[0]))
    while k < k_max and J > c_th:
        k += 1
        # One pass of the inner loops. A pass that would raise the cost (the
        # stochastic steps overshooting near the optimum) is undone and
        # retried with half the step: J(W) then decreases at every accepted
        # pass (a decision, design § 8: the seed uses a constant alpha).
        for _ in range(MAX_HALVINGS + 1):
            trial = w.copy()
            with np.errstate(over="ignore", invalid="ignore"):
                _pass(Hb, y, trial, alpha, rng.permutation(N))
                J_new = wrf_cost(H, y, trial[1:], trial[0])
            if not np.isfinite(J_new):
                raise WrfDiverged(f"Algorithm 4.1 diverged at iteration {k} (alpha={alpha})")
            if J_new < J:
                break
            alpha *= 0.5
        else:
            break  # no step lowers the cost any more: converged
        w, J = trial, J_new
        costs.append(J)
        if history is not None:
            history.append((w[1:].copy(), w[0]))
    return w[1:], w[0], costs


def _pass(Hb, y, w, alpha, order):
    for i in order:
        h = Hb[i]
        r0 = y[i] - h @ w
        decay = np.cumprod(np.concatenate([[1.0], 1.0 - alpha * h[:-1] * h[:-1]]))
        w += alpha * r0 * decay * h


def wrf_predict(H, w, c0):
    return H @ w + c0


def nrmse(y, yhat):
    """Eq. 9-10 per column: sqrt(MSE) / (Y_max - Y_min)."""
    y = np.asarray(y, dtype=np.float64).reshape(len(y), -1)
    yhat = np.asarray(yhat, dtype=np.float64).reshape(len(y), -1)
    mse = np.mean((y - yhat) ** 2, axis=0)
    return np.sqrt(mse) / (y.max(axis=0) - y.min(axis=0))
