"""Tests of app.control.safety.SafetyFilter: property tests over random command streams."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from numpy.testing import assert_allclose, assert_array_equal

from app.arms.config import load_arm_config
from app.control.safety import SafetyFilter

CFG = load_arm_config("bento_arm")
LO, HI = CFG.limits_rad()
CAP = CFG.speed_cap_rad_s
DT = 1 / 30
N = CFG.n_joints


def make() -> SafetyFilter:
    return SafetyFilter(LO.copy(), HI.copy(), CAP.copy(), DT)


any_float = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True),
    st.floats(-5.0, 5.0),
    st.sampled_from([0.0, 1e300, -1e300, 1e-300, float("nan"), float("inf"), -float("inf")]),
)
command = st.lists(any_float, min_size=N, max_size=N).map(np.array)
fraction = st.lists(st.floats(0.0, 1.0), min_size=N, max_size=N).map(np.array)


@pytest.mark.filterwarnings("ignore::RuntimeWarning")  # numpy on inf - inf / overflowing sums
@settings(max_examples=300, deadline=None)
@given(st.lists(st.tuples(command, fraction), min_size=1, max_size=20))
def test_output_always_finite_capped_and_inside_limits(stream) -> None:
    f = make()
    rejected = 0
    for v, s in stream:
        q = LO + s * (HI - LO)
        out = f.apply(v, q)
        assert out.shape == (N,)
        assert np.all(np.isfinite(out))
        assert np.all(np.abs(out) <= CAP)
        nxt = q + out * DT
        tol = 1e-12
        assert np.all(nxt >= LO - tol) and np.all(nxt <= HI + tol)
        if not np.all(np.isfinite(v)):
            rejected += 1
            assert_array_equal(out, 0.0)
    assert f.rejected_nonfinite >= rejected


@settings(max_examples=200, deadline=None)
@given(st.lists(st.floats(-5.0, 5.0), min_size=N, max_size=N).map(np.array), fraction)
def test_finite_commands_are_clipped_not_replaced(v: np.ndarray, s: np.ndarray) -> None:
    q = LO + s * (HI - LO)
    out = make().apply(v, q)
    expected = np.clip(np.clip(v, -CAP, CAP), np.minimum((LO - q) / DT, 0.0), np.maximum((HI - q) / DT, 0.0))
    assert_allclose(out, expected)


def test_safe_command_passes_unchanged() -> None:
    f = make()
    q = (LO + HI) / 2
    v = np.array([0.1, -0.2, 0.0, 0.3, -0.05])
    assert_array_equal(f.apply(v, q), v)
    assert f.clamped == 0 and f.rejected_nonfinite == 0


def test_joint_at_a_limit_can_only_move_away() -> None:
    f = make()
    q = HI.copy()
    out = f.apply(np.full(N, 1.0), q)
    assert_array_equal(out, 0.0)
    out = f.apply(np.full(N, -1.0), q)
    assert_allclose(out, -1.0)
    out = f.apply(np.full(N, -1.0), LO.copy())
    assert_array_equal(out, 0.0)
    assert f.clamped == 2


@pytest.mark.filterwarnings("ignore::RuntimeWarning")
def test_speed_cap_and_counters() -> None:
    f = make()
    q = (LO + HI) / 2
    out = f.apply(np.full(N, 50.0), q)
    assert_allclose(out, np.minimum(CAP, (HI - q) / DT))
    assert f.clamped == 1
    v = np.zeros(N)
    v[2] = np.nan
    assert_array_equal(f.apply(v, q), 0.0)
    q_bad = q.copy()
    q_bad[0] = np.inf
    assert_array_equal(f.apply(np.full(N, 0.1), q_bad), 0.0)  # no trusted position: hold
    assert f.rejected_nonfinite == 2


def test_wrong_shape_is_rejected_to_hold() -> None:
    f = make()
    assert_array_equal(f.apply(np.zeros(2), np.zeros(N)), np.zeros(N))
    assert f.rejected_nonfinite == 1


def _reference_apply(f: SafetyFilter, v: list[float], q: list[float]) -> tuple[list[float], int, int]:
    """The filter's rules joint by joint, with no fast path: (output, rejected, clamped)."""
    out, changed = [], False
    for vi, qi, lo, hi, cap in zip(v, q, LO.tolist(), HI.tolist(), CAP.tolist(), strict=True):
        if not (np.isfinite(vi) and np.isfinite(qi)):
            return [0.0] * N, 1, 0
        up = min(max((hi - qi) * (1.0 / DT), 0.0), cap)
        down = max(min((lo - qi) * (1.0 / DT), 0.0), -cap)
        o = up if vi > up else (down if vi < down else vi)
        changed = changed or o != vi
        out.append(o)
    return out, 0, int(changed)


position = st.one_of(st.floats(-2.5, 2.5), st.sampled_from([float("nan"), float("inf"), 0.0]))


@settings(max_examples=400, deadline=None)
@given(st.lists(any_float, min_size=N, max_size=N), st.lists(position, min_size=N, max_size=N),
       st.lists(st.booleans(), min_size=N, max_size=N))
def test_apply_floats_equals_the_rules_joint_by_joint(v, q, rest) -> None:
    """Its fast paths (all joints inside their limits; joints at rest) change nothing: the
    same output bit for bit, the same counters, as the rules applied to every joint."""
    v = [0.0 if r else x for x, r in zip(v, rest, strict=True)]  # most joints rest, most steps
    f = make()
    out = f.apply_floats(list(v), list(q))
    want, rejected, clamped = _reference_apply(f, v, q)
    assert out.tolist() == want or (rejected and not out.any())
    assert [np.signbit(x) for x in out.tolist()] == [np.signbit(x) for x in want]
    assert (f.rejected_nonfinite, f.clamped) == (rejected, clamped)
