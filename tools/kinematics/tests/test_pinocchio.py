"""The kernel's serial-arm kinematics (kernel/src/kinematics, design §13) against Pinocchio.

The kernel's tables are read from `kinematics_dump table ARM`; a Pinocchio model is built from the same
modified-DH rows (one revolute-z joint per row, the fixed part as the joint placement, the flange row as
an operational frame); forward kinematics and the LOCAL_WORLD_ALIGNED frame Jacobian of 10,000 random
configurations within the joint limits must agree with `kinematics_dump fk ARM` to 1e-12. The tables
themselves are checked against the published classic DH parameters (converted here), and the published
classic DH product is evaluated directly as a second, Pinocchio-free reference.
"""
import json
import math
import subprocess

import numpy as np
import pinocchio as pin
import pytest

N_RANDOM = 10_000
TOL = 1e-12
PI2 = math.pi / 2

# Published classic DH (d_i, a_i, alpha_i), theta_i = q_i.
# KUKA LBR iiwa 14 R820: KUKA's link lengths d_bs = 0.36, d_se = 0.42, d_ew = 0.40, d_wf = 0.126;
# DH as in Faria et al., Mech. Mach. Theory 121 (2018), Table 1.
# Ranges and speeds from KUKA's LBR iiwa 14 R820 specification (degrees, degrees per second).
# UR5e: Universal Robots' "DH parameters for calculations of kinematics and dynamics"; UR5e technical
# specifications (+-360 deg, 180 deg/s on every joint).
PUBLISHED = {
    "iiwa14": {
        "dh": [(0.36, 0, -PI2), (0, 0, PI2), (0.42, 0, PI2), (0, 0, -PI2), (0.40, 0, -PI2), (0, 0, PI2), (0.126, 0, 0)],
        "range_deg": [170, 120, 170, 120, 170, 120, 175],
        "speed_deg": [85, 85, 100, 75, 130, 135, 135],
    },
    "ur5e": {
        "dh": [(0.1625, 0, PI2), (0, -0.425, 0), (0, -0.3922, 0), (0.1333, 0, PI2), (0.0997, 0, -PI2), (0.0996, 0, 0)],
        "range_deg": [360] * 6,
        "speed_deg": [180] * 6,
    },
}
ARMS = list(PUBLISHED)


def table(dump, arm):
    out = subprocess.run([str(dump), "table", arm], capture_output=True, text=True, check=True).stdout
    return json.loads(out)


def kernel_fk(dump, arm, qs):
    """Rotations (M,3,3), origins (M,3), Jacobians (M,6,N) from the kernel."""
    text = "\n".join(",".join(repr(float(v)) for v in q) for q in qs) + "\n"
    out = subprocess.run([str(dump), "fk", arm], input=text, capture_output=True, text=True, check=True).stdout
    a = np.array([[float(v) for v in line.split(",")] for line in out.splitlines()], dtype=np.float64)
    n = qs.shape[1]
    assert a.shape == (len(qs), 12 + 6 * n)
    return a[:, :9].reshape(-1, 3, 3), a[:, 9:12], a[:, 12:].reshape(-1, 6, n)


def rotx(a):
    c, s = math.cos(a), math.sin(a)
    return np.array([[1, 0, 0], [0, c, -s], [0, s, c]], dtype=np.float64)


def rotz(t):
    c, s = math.cos(t), math.sin(t)
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]], dtype=np.float64)


def mdh_fixed(alpha, a, d, theta):
    """Rot_x(alpha) Trans_x(a) Rot_z(theta) Trans_z(d) as a Pinocchio SE3."""
    z = np.zeros(3)
    eye = np.eye(3)
    return (
        pin.SE3(rotx(alpha), z)
        * pin.SE3(eye, np.array([a, 0.0, 0.0]))
        * pin.SE3(rotz(theta), z)
        * pin.SE3(eye, np.array([0.0, 0.0, d]))
    )


def pinocchio_model(tab):
    """One revolute-z joint per modified-DH row (Rot_z(q) commutes with Trans_z(d)), flange as a frame."""
    model = pin.Model()
    parent = 0
    for i, (alpha, a, d, theta) in enumerate(tab["rows"]):
        parent = model.addJoint(parent, pin.JointModelRZ(), mdh_fixed(alpha, a, d, theta), f"joint{i + 1}")
    fid = model.addFrame(pin.Frame("flange", parent, mdh_fixed(*tab["flange"]), pin.FrameType.OP_FRAME))
    return model, fid


def pinocchio_fk(model, fid, qs):
    data = model.createData()
    rot, pos, jac = [], [], []
    for q in qs:
        pin.computeJointJacobians(model, data, q)
        pin.updateFramePlacements(model, data)
        m = data.oMf[fid]
        rot.append(np.array(m.rotation))
        pos.append(np.array(m.translation))
        jac.append(np.array(pin.getFrameJacobian(model, data, fid, pin.ReferenceFrame.LOCAL_WORLD_ALIGNED)))
    return np.array(rot), np.array(pos), np.array(jac)


def classic_dh_fk(dh, q):
    """The published classic DH product: prod Rot_z(q_i) Trans_z(d_i) Trans_x(a_i) Rot_x(alpha_i)."""
    t = np.eye(4)
    for (d, a, alpha), qi in zip(dh, q):
        m = np.eye(4)
        m[:3, :3] = rotz(qi) @ rotx(alpha)
        m[:3, 3] = [a * math.cos(qi), a * math.sin(qi), d]
        t = t @ m
    return t


def configurations(tab, n, seed):
    lim = np.array(tab["limits"], dtype=np.float64)
    rng = np.random.default_rng(seed)
    qs = rng.uniform(lim[:, 0], lim[:, 1], size=(n, len(lim)))
    # The limits themselves, the zero pose and the singular poses the property tests use.
    special = [np.zeros(len(lim)), lim[:, 0], lim[:, 1]]
    for k in range(len(lim)):
        s = qs[k].copy()
        s[k] = 0.0
        special.append(s)
    return np.vstack([np.array(special), qs])


@pytest.mark.parametrize("arm", ARMS)
def test_tables_are_the_published_parameters(dump, arm):
    tab = table(dump, arm)
    pub = PUBLISHED[arm]
    n = len(pub["dh"])
    assert len(tab["rows"]) == n
    # Classic -> modified: row i gets alpha_{i-1}, a_{i-1}; row 1 gets 0, 0; (a_N, alpha_N) is the flange row.
    for i, (alpha, a, d, theta) in enumerate(tab["rows"]):
        prev_alpha, prev_a = (0.0, 0.0) if i == 0 else (pub["dh"][i - 1][2], pub["dh"][i - 1][1])
        assert (alpha, a, d, theta) == (prev_alpha, prev_a, pub["dh"][i][0], 0.0), f"row {i + 1}"
    last = pub["dh"][-1]
    assert tab["flange"] == [last[2], last[1], 0.0, 0.0]
    for i, (lo, hi, v, acc) in enumerate(tab["limits"]):
        assert math.isclose(hi, math.radians(pub["range_deg"][i]), rel_tol=1e-15), f"joint {i + 1} range"
        assert lo == -hi
        assert math.isclose(v, math.radians(pub["speed_deg"][i]), rel_tol=1e-15), f"joint {i + 1} speed"
        assert acc > 0


@pytest.mark.parametrize("arm", ARMS)
def test_fk_and_jacobian_agree_with_pinocchio(dump, arm):
    tab = table(dump, arm)
    qs = configurations(tab, N_RANDOM, seed=18)
    assert len(qs) >= N_RANDOM
    model, fid = pinocchio_model(tab)
    assert model.nq == len(tab["rows"])
    kr, kp, kj = kernel_fk(dump, arm, qs)
    pr, pp, pj = pinocchio_fk(model, fid, qs)
    err = {
        "rotation": np.abs(kr - pr).max(),
        "translation": np.abs(kp - pp).max(),
        "jacobian": np.abs(kj - pj).max(),
    }
    print(f"{arm}: {len(qs)} configurations, max |kernel - Pinocchio|: " + ", ".join(f"{k} {v:.2e}" for k, v in err.items()))
    for what, e in err.items():
        assert e <= TOL, f"{arm} {what}: max error {e:.3e} > {TOL}"


@pytest.mark.parametrize("arm", ARMS)
def test_fk_agrees_with_the_published_classic_dh_product(dump, arm):
    tab = table(dump, arm)
    qs = configurations(tab, 1000, seed=19)
    kr, kp, _ = kernel_fk(dump, arm, qs)
    worst = 0.0
    for q, r, p in zip(qs, kr, kp):
        t = classic_dh_fk(PUBLISHED[arm]["dh"], q)
        worst = max(worst, np.abs(t[:3, :3] - r).max(), np.abs(t[:3, 3] - p).max())
    print(f"{arm}: max |kernel - classic DH product| = {worst:.3e}")
    assert worst <= TOL


def test_dump_rejects_a_malformed_line(dump):
    r = subprocess.run([str(dump), "fk", "ur5e"], input="0,0,0\n", capture_output=True, text=True)
    assert r.returncode != 0
    assert "stdin line 1: expected 6 joint positions, got 3" in r.stderr
    r = subprocess.run([str(dump), "fk", "iiwa14"], input="0,0,0,0,0,0,nan\n", capture_output=True, text=True)
    assert r.returncode != 0 and "`q[6]` is not finite" in r.stderr
    assert r.stdout == ""
