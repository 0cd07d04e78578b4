"""learn_angles (features + learner in one call) gives what the two separate calls give."""

from __future__ import annotations

import numpy as np
import pytest
from numpy.testing import assert_array_equal

from app.learning.features import FeatureVector
from app.learning.fused import AngleStep, learn_angles
from app.learning.gvf import TrueOnlineTD, numba_available

LO, HI = np.array([-0.45, -0.05, -1.0]), np.array([0.45, 0.40, 1.0])
BACKENDS = ["numpy", pytest.param("numba", marks=pytest.mark.skipif(not numba_available(),
                                                                      reason="numba not installed"))]


def _pair(n_joints: int, backend: str) -> tuple[FeatureVector, TrueOnlineTD]:
    fv = FeatureVector(LO[:n_joints], HI[:n_joints], backend=backend)  # type: ignore[arg-type]
    gam = np.linspace(0.9, 0.97, n_joints)
    w0 = np.tile(LO[:n_joints] / fv.n_active_nominal, (fv.n_features, 1))
    return fv, TrueOnlineTD(fv.n_features, n_joints, 0.3 / fv.n_active_nominal, 0.95, gam, w0, backend=backend)


def _walk(n_joints: int, steps: int, seed: int) -> np.ndarray:
    """A random walk that often stays put (unchanged tiles: the cached-set path)."""
    rng = np.random.default_rng(seed)
    moves = rng.normal(0, 0.02, (steps, n_joints)) * (rng.random((steps, 1)) < 0.6)
    return np.clip(LO[:n_joints] + 0.3 + np.cumsum(moves, axis=0), LO[:n_joints], HI[:n_joints])


@pytest.mark.parametrize("bound", [False, True])
@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize("n_joints", [2, 3])
def test_fused_step_equals_features_then_update_bit_for_bit(backend: str, n_joints: int, bound: bool) -> None:
    fa, ta = _pair(n_joints, backend)
    fb, tb = _pair(n_joints, backend)
    stepper = AngleStep(fb, tb)
    gain = 1.0 - ta.gamma
    prev_a = prev_b = None
    reused = 0
    for i, q in enumerate(_walk(n_joints, 400, seed=n_joints)):
        learn = i % 97 != 50  # a stretch without learning, then learning again
        if i == 200:
            prev_a = prev_b = None  # a new stream (as after a fault)
        act_a = fa(q)
        if learn and prev_a is not None:
            pa = ta.update(prev_a, gain * q, act_a, assume_unique=True)
        else:
            pa = ta.predict(act_a, assume_unique=True)
        if bound:
            act_b, pb = stepper(q, prev_b, gain, learn)
        else:
            act_b, pb = learn_angles(fb, tb, q, prev_b, gain, learn)
        reused += act_b is prev_b
        assert_array_equal(act_b, act_a)
        assert not act_b.flags.writeable
        assert_array_equal(pb, pa)
        assert_array_equal(tb.delta, ta.delta)
        prev_a, prev_b = act_a, act_b
    assert reused > 50  # the unchanged-tiles path was exercised
    assert_array_equal(tb.w, ta.w)
    assert_array_equal(tb.e, ta.e)
    assert_array_equal(fb.traces, fa.traces)


@pytest.mark.parametrize("backend", BACKENDS)
def test_fused_step_takes_a_writable_previous_set(backend: str) -> None:
    """A previous set from a checkpoint is a plain (writable) array: same result."""
    fa, ta = _pair(2, backend)
    fb, tb = _pair(2, backend)
    gain = 1.0 - ta.gamma
    q0, q1 = np.array([0.1, 0.2]), np.array([0.15, 0.1])
    prev = np.array(fa(q0))  # writable copy
    fb(q0)
    pa = ta.update(prev, gain * q1, fa(q1), assume_unique=True)
    _, pb = learn_angles(fb, tb, q1, prev.copy(), gain, True)
    assert_array_equal(pb, pa)


@pytest.mark.skipif(not numba_available(), reason="numba not installed")
def test_fused_step_refuses_angles_that_do_not_fit() -> None:
    fv, td = _pair(2, "numba")
    with pytest.raises(ValueError):
        learn_angles(fv, td, np.zeros(3), None, 1.0 - td.gamma)
    with pytest.raises(ValueError):
        learn_angles(fv, td, np.zeros(2), None, np.ones(3))


@pytest.mark.skipif(not numba_available(), reason="numba not installed")
def test_bound_step_follows_a_learner_switched_to_numpy() -> None:
    fa, ta = _pair(2, "numba")
    fb, tb = _pair(2, "numba")
    stepper = AngleStep(fb, tb)
    gain = 1.0 - ta.gamma
    prev_a = prev_b = None
    for i, q in enumerate(_walk(2, 120, seed=7)):
        if i == 60:
            ta.backend = tb.backend = "numpy"
        act_a = fa(q)
        pa = ta.update(prev_a, gain * q, act_a, assume_unique=True) if prev_a is not None else ta.predict(act_a)
        prev_b, pb = stepper(q, prev_b, gain)
        prev_a = act_a
        assert_array_equal(pb, pa)


@pytest.mark.parametrize("backend", BACKENDS)
def test_a_copied_bound_step_drives_the_copies(backend: str) -> None:
    """copy.deepcopy (a compare branches a run) gives a step on the copied objects."""
    import copy

    fv, td = _pair(2, backend)
    stepper = AngleStep(fv, td)
    gain = 1.0 - td.gamma
    prev = None
    walk = _walk(2, 80, seed=3)
    for q in walk[:40]:
        prev, _ = stepper(q, prev, gain)
    # As app.experiment.compare branches a run: the learner cloned through its checkpoint
    # (it holds a module, which deepcopy refuses), the rest deep-copied around it.
    state = td.state_dict()
    clone = TrueOnlineTD(fv.n_features, 2, td.alpha, td.lam, td.gamma, backend=backend)  # type: ignore[arg-type]
    clone.load_state_dict(state)
    c = copy.deepcopy({"step": stepper, "fv": fv, "td": td, "prev": prev}, {id(td): clone})
    assert c["step"].td is c["td"] and c["step"].features is c["fv"]
    p2 = c["prev"]
    for q in walk[40:]:
        prev, pa = stepper(q, prev, gain)
        p2, pb = c["step"](q, p2, gain)
        assert_array_equal(pb, pa)
    assert_array_equal(c["td"].w, td.w)
    assert c["td"]._m is not td._m
