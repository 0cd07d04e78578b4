"""The usage GVFs behind adaptive switching learn which joint follows which state."""

from __future__ import annotations

import numpy as np
import pytest

from app.learning.usage import UsageConfig, UsagePredictor

LO, HI = np.zeros(3), np.ones(3)


def _predictor(**kw: object) -> UsagePredictor:
    return UsagePredictor(LO, HI, alpha=0.3, lam=0.9, rate_hz=30.0, config=UsageConfig(horizon_s=1.0, **kw))  # type: ignore[arg-type]


def _settle(u: UsagePredictor, q: np.ndarray, attended: int) -> np.ndarray:
    """The predictions at ``q`` once the feature traces have settled there (no learning)."""
    for _ in range(400):
        p = u.step(q, attended, -1, False)
    return p


def _drive(u: UsagePredictor, q: np.ndarray, attended: int, joint: int, steps: int) -> np.ndarray:
    """Pause at ``q`` (``attended``), then drive ``joint`` for ``steps`` steps; the end point."""
    q = q.copy()
    for _ in range(5):
        u.step(q, attended, -1, True)
    for _ in range(steps):
        u.step(q, joint, joint, True)
        q[joint] += 0.002
    return q


def test_predictions_rank_the_joint_that_follows_each_state() -> None:
    # After pausing at A the user drives joint 2, after B joint 0: at A joint 2 must rank
    # first, at B joint 0.
    a, b = np.array([0.2, 0.2, 0.2]), np.array([0.8, 0.8, 0.5])
    u = _predictor()
    for _ in range(30):
        _drive(u, a, 0, 2, 30)
        _drive(u, b, 1, 0, 30)
    at_a, at_b = _settle(u, a, 0), _settle(u, b, 1)
    assert int(np.argmax(at_a)) == 2 and int(np.argmax(at_b)) == 0
    # a discounted share of time: about in [0, 1]
    assert -0.05 <= min(at_a.min(), at_b.min()) and max(at_a.max(), at_b.max()) <= 1.05


def test_the_attended_joint_tells_apart_what_follows_one_state() -> None:
    # At the same angles the user drives joint 1 after attending 0 and joint 2 after
    # attending 1 (a staircase's alternation): only a state that knows the attended
    # joint can rank both right.
    a = np.array([0.5, 0.5, 0.5])

    def train(u: UsagePredictor) -> tuple[np.ndarray, np.ndarray]:
        for _ in range(40):
            _drive(u, a, 0, 1, 20)
            _drive(u, a, 1, 2, 20)
        return _settle(u, a, 0), _settle(u, a, 1)

    p0, p1 = train(_predictor(by_attended=True))
    assert p0[1] > p0[2] and p1[2] > p1[0]  # the joint that follows, past the other candidate
    q0, q1 = train(_predictor(by_attended=False))
    np.testing.assert_allclose(q0, q1)  # blind to the attended joint: one prediction for both


def test_the_state_has_one_copy_of_the_tiles_per_context() -> None:
    u = _predictor(by_attended=True, by_previous=True)
    x = u.state(np.array([0.3, 0.4, 0.5]), 2)
    k = u.features.n_active_nominal
    assert np.all(np.diff(x) > 0) and x.max() < u.n_features  # sorted, unique, in range
    f = u.features.n_features
    copies = np.unique(x // f)
    assert copies.tolist() == [0, 1 + 2, 1 + 3 + 0]  # shared, attended joint 2, no joint before yet
    assert x.size <= 3 * k and u.n_active_nominal == 3 * k


def test_the_joint_driven_before_the_last_is_tracked() -> None:
    u = _predictor(by_previous=True)
    q = np.full(3, 0.5)
    for driven in (0, 0, -1, 1, 1, -1, 2):
        u.step(q, max(driven, 0), driven, True)
    assert (u._last_driven, u._before) == (2, 1)


def test_no_learning_leaves_the_weights_alone() -> None:
    u = _predictor()
    for _ in range(20):
        u.step(np.full(3, 0.5), 1, 1, False)
    assert np.all(u.predictions == 0.0) and not np.abs(u.td.w).any()


def test_checkpoint_state_round_trips_and_bad_state_is_refused() -> None:
    u = _predictor(by_previous=True)
    _drive(u, np.full(3, 0.3), 0, 1, 40)
    _drive(u, np.full(3, 0.4), 1, 2, 40)
    state = u.state_dict()
    v = _predictor(by_previous=True)
    v.load_state_dict(state)
    np.testing.assert_array_equal(v.td.w, u.td.w)
    np.testing.assert_array_equal(v.features.traces, u.features.traces)  # type: ignore[arg-type]
    assert (v._last_driven, v._before) == (2, 1)
    q = np.array([0.35, 0.45, 0.5])
    np.testing.assert_array_equal(v.step(q, 2, 2, True), u.step(q, 2, 2, True))
    for key, bad in (("driven", np.array([5, 0])), ("feature_traces", np.full(3, np.nan)),
                     ("prev_state", np.array([3, 2]))):
        w = _predictor(by_previous=True)
        with pytest.raises(ValueError, match=key):
            w.load_state_dict({**state, key: bad})
        assert not np.abs(w.td.w).any()
