"""The controller, every assistance strategy's step and the safety filter at 3, 4 and 5 joints."""

from __future__ import annotations

import numpy as np
import pytest
from numpy.testing import assert_allclose, assert_array_equal

from app.control.assist import assist_names, assist_step, select_assist
from app.control.controller import ControllerState, UserInput, control_step
from app.control.safety import SafetyFilter
from app.control.settings import ControlSettings
from app.core.signals import AssistSignals

N = [3, 4, 5]


@pytest.mark.parametrize("n", N)
def test_toggles_cycle_through_all_n_joints(n: int) -> None:
    s, st = ControlSettings(mode="tpc"), ControllerState()
    seen = []
    for k in range(2 * n):
        v, st, info = control_step(np.zeros(n), np.zeros(n), UserInput(0.0, True), st, s, float(k))
        assert info.toggled and not v.any()
        seen.append(st.attended)
    assert seen == [(k + 1) % n for k in range(2 * n)]


@pytest.mark.parametrize("n", N)
@pytest.mark.parametrize("att", [0, 2])
def test_dpcc_drives_every_unattended_joint_by_eq1(n: int, att: int) -> None:
    s = ControlSettings(mode="dpcc", k=0.1, rate_hz=30.0, automation_speed_cap_rad_s=10.0)
    q = np.linspace(0.0, 0.1, n)
    p = q + np.arange(1, n + 1) * 0.01
    v, _, info = control_step(q, p, UserInput(0.5, False), ControllerState(attended=att), s, 10.0)
    assert info.dpcc_engaged
    expect = (p - q) * 30.0 * 0.1
    expect[att] = 0.5 * s.user_speed_rad_s
    assert_allclose(v, expect, rtol=1e-12)


def _signals(n: int, q: np.ndarray) -> AssistSignals:
    """A GVF bank at 5, 20 and 120 steps that predicts each joint moving on, confidently."""
    pred = q[:, None] + 0.02 * np.arange(1, 4)[None, :]
    return AssistSignals((5, 20, 120), pred, np.full((n, 3), 0.01), np.full((n, 3), 0.001), 50.0)


@pytest.mark.parametrize("n", N)
@pytest.mark.parametrize("name", sorted(set(assist_names())))
def test_every_strategy_steps_at_n_joints(n: int, name: str) -> None:
    s = ControlSettings(mode="dpcc", k=0.1)
    q = np.linspace(-0.1, 0.1, n)
    sig = _signals(n, q)
    v, _, info, out = assist_step(q, q + 0.05, np.full(n, 20.0), sig, UserInput(0.5, False),
                                  ControllerState(attended=1), s, 10.0, select_assist(name))
    assert v.shape == (n,) and np.isfinite(v).all()
    assert v[1] == 0.5 * s.user_speed_rad_s
    for arr in out:
        assert np.asarray(arr).shape == (n,)
    assert np.all(np.abs(np.delete(v, 1)) <= s.automation_speed_cap_rad_s + 1e-12)


@pytest.mark.parametrize("n", N)
def test_safety_clamps_each_of_n_joints(n: int) -> None:
    lo, hi = np.full(n, -0.5), np.full(n, 0.5)
    f = SafetyFilter(lo, hi, np.full(n, 1.0), 1 / 30)
    q = np.zeros(n)
    q[-1] = 0.5  # at its upper limit
    v = np.full(n, 3.0)
    out = f.apply(v, q)
    assert_allclose(out[:-1], 1.0)  # the speed cap
    assert out[-1] == 0.0  # cannot push past the limit
    v[0] = np.nan
    assert_array_equal(f.apply(v, q), np.zeros(n))  # non-finite: hold everything
    assert_array_equal(f.apply(np.ones(n - 1), q), np.zeros(n))  # wrong length: hold
