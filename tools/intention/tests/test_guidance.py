"""The guidance generator and the sequence rule."""

import numpy as np

import guidance
import train


def test_generator_is_deterministic_and_in_range():
    a = guidance.recordings(5, 3)
    b = guidance.recordings(5, 3)
    assert len(a) == 12
    for (xa, ca), (xb, cb) in zip(a, b):
        assert ca == cb and np.array_equal(xa, xb)
        assert (xa[:, 0] >= 0).all() and (xa[:, 0] <= np.pi).all()
        assert (xa[:, 1] >= 0).all() and (xa[:, 2] >= 0).all() and (xa[:, 2] < 40).all()
    assert [c for _, c in a] == [0, 1, 2, 3] * 3


def test_protocol_cuts_120_steps_and_splits_by_recording():
    recs = guidance.recordings(5, 10)
    train_r, test_r = guidance.split(recs, 5)
    assert len(test_r) == 8 and len(train_r) == 32
    ids_tr = {id(r[0]) for r in train_r}
    assert not any(id(r[0]) in ids_tr for r in test_r)
    X, y, idx = guidance.cut(recs)
    assert X.shape[1:] == (120, 3)
    assert len(X) == sum(len(r[0]) // 120 for r in recs)
    for k in range(len(X)):
        assert y[k] == recs[idx[k]][1]


def test_classes_differ_as_documented():
    X, y, _ = guidance.cut(guidance.recordings(8, 40))
    late = X[:, 60:]  # after the onset
    ang = [np.median(late[y == c][:, :, 0]) for c in range(4)]
    dist = [np.median(late[y == c][:, :, 1]) for c in range(4)]
    assert ang[0] < ang[1] < np.pi / 2 < ang[3] < ang[2]
    assert dist[0] < dist[1] and dist[2] < dist[3] and max(dist[0], dist[2]) < min(dist[1], dist[3])


def test_sequence_rule_by_hand():
    P = np.full((100, 4), 0.1)
    P[:, 1] = 0.7  # class 1 above 0.5 from step 0
    P[10:, 2] = 0.6  # class 2 too, but its run starts later
    assert train.sequence_rule(P) == 1
    P[39, 1] = 0.5  # breaks class 1's run at 39 steps (not > 0.5); class 2 has 41 at step 50, class 1 again at 80
    assert train.sequence_rule(P) == 2
    P[:, 2] = 0.1
    assert train.sequence_rule(P) == 1
    P[:, 1] = 0.1
    assert train.sequence_rule(P) == -1
    # the window [t0, t0 + 40] is 41 steps
    assert train.sequence_rule(np.tile([0.9, 0, 0, 0.1], (40, 1))) == -1
    assert train.sequence_rule(np.tile([0.9, 0, 0, 0.1], (41, 1))) == 0


def test_flips_and_macro_f1():
    P = np.zeros((1, 5, 4))
    P[0, [0, 1, 2, 3, 4], [0, 0, 3, 0, 0]] = 1
    assert train.flips(P).tolist() == [2]
    y = np.array([0, 0, 1, 1])
    assert train.macro_f1(y, np.array([0, 0, 1, 1])) == 0.5  # classes 2, 3 absent: F1 0
    assert abs(train.macro_f1(y, np.array([0, 1, 1, -1]), classes=2) - (2 / 3 + 1 / 2) / 2) < 1e-12
