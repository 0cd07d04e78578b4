"""The usage GVFs behind adaptive switching learn which joint follows which state."""

from __future__ import annotations

import numpy as np

from app.learning.usage import UsagePredictor


def test_predictions_rank_the_joint_that_follows_each_state() -> None:
    # Two states A and B (disjoint active features). After A the user drives joint 2 for
    # 30 steps, after B joint 0: at A joint 2 must rank first, at B joint 0.
    n_features = 64
    a = np.arange(0, 10, dtype=np.int64)
    b = np.arange(20, 30, dtype=np.int64)
    moving_a = np.arange(40, 50, dtype=np.int64)
    moving_b = np.arange(50, 60, dtype=np.int64)
    u = UsagePredictor(n_features, 3, alpha=0.3 / 10, lam=0.9, horizon_steps=30.0)
    prev = None
    for _ in range(40):
        for state, moving, joint in ((a, moving_a, 2), (b, moving_b, 0)):
            u.step(prev, state, -1, True)
            prev = state
            for k in range(30):
                u.step(prev, moving, joint, True)
                prev = moving
    at_a = u.td.predict(a, assume_unique=True)
    at_b = u.td.predict(b, assume_unique=True)
    assert int(np.argmax(at_a)) == 2 and int(np.argmax(at_b)) == 0
    # a discounted share of time: in [0, 1]
    assert 0.0 <= at_a.min() and at_a.max() <= 1.0 + 1e-6


def test_no_learning_leaves_the_weights_alone() -> None:
    u = UsagePredictor(16, 3, alpha=0.1, lam=0.9, horizon_steps=30.0)
    act = np.arange(4, dtype=np.int64)
    for _ in range(20):
        u.step(act, act, 1, False)
    assert np.all(u.predictions == 0.0)
