"""``arbitrate`` (app.control.assist.arbitrate): the arbiter's choice, the paper's rules kept."""

from __future__ import annotations

import numpy as np
import pytest
from numpy.testing import assert_allclose, assert_array_equal

from app.control.assist import assist_step, select_assist
from app.control.assist.arbitrate import FOLLOW_ARM, GATE_ARM
from app.control.controller import ControllerState, UserInput
from app.control.settings import ControlSettings
from app.core.signals import AssistSignals

DPCC = ControlSettings(mode="dpcc", k=0.1, rate_hz=30.0)
ANGLES = np.array([0.1, 0.2, 0.3])
PRED = np.array([0.3, 0.1, 0.5])
H_PAPER = np.full(3, 20.0)
REST_AT = np.array([0.3, 0.4, 0.3])
MOVING = UserInput(0.5)
START = ControllerState()


def sig(arm: int, *, sd: float = 0.0, visits: float = 1e9, horizons: tuple[int, ...] = (20, 120)) -> AssistSignals:
    p = np.repeat(PRED[:, None], len(horizons), axis=1)
    return AssistSignals(horizons, p, np.full(p.shape, sd), np.zeros(p.shape), visits, REST_AT.copy(),
                         np.zeros(3), 1.0, 1e9, arm)


def step(name: str, signals: AssistSignals, user: UserInput = MOVING, state: ControllerState = START,
         t_s: float = 10.0, **params: float):
    return assist_step(ANGLES, PRED, H_PAPER, signals, user, state, DPCC, t_s, select_assist(name, params))


def test_the_chosen_arm_decides_gate_alone_or_follow() -> None:
    assert_array_equal(step("arbitrate", sig(GATE_ARM))[0], step("follow", sig(GATE_ARM), rest=0.0)[0])
    assert_array_equal(step("arbitrate", sig(FOLLOW_ARM))[0], step("follow", sig(FOLLOW_ARM))[0])
    assert not np.allclose(step("arbitrate", sig(GATE_ARM))[0], step("arbitrate", sig(FOLLOW_ARM))[0])
    # no arm chosen yet: follow
    assert_array_equal(step("arbitrate", sig(-1))[0], step("follow", sig(-1))[0])


def test_the_papers_output_at_full_confidence_with_the_gate_chosen() -> None:
    paper = step("paper", sig(GATE_ARM))[0]
    assert_allclose(step("arbitrate", sig(GATE_ARM))[0], paper, rtol=1e-12, atol=1e-15)


@pytest.mark.parametrize("arm", [GATE_ARM, FOLLOW_ARM, -1])
def test_zero_assistance_at_zero_confidence(arm: int) -> None:
    s = sig(arm, sd=1e6, visits=0.0)._replace(rest_sd_rad=np.full(3, 1e6), rest_count=0.0)
    v, _, _, out = step("arbitrate", s)
    assert_array_equal(v[[1, 2]], 0.0)
    assert_array_equal(out.strength[[1, 2]], 0.0)


@pytest.mark.parametrize("arm", [GATE_ARM, FOLLOW_ARM])
def test_hold_after_toggle_and_no_motion_while_the_user_rests(arm: int) -> None:
    _, state, _, _ = step("arbitrate", sig(arm), UserInput(0.0, toggle=True), t_s=2.0)
    v, _, _, _ = step("arbitrate", sig(arm), UserInput(0.5), state, t_s=2.3)  # within 0.5 s
    assert_array_equal(v[[0, 2]], 0.0)
    v, _, _, _ = step("arbitrate", sig(arm), UserInput(0.5), state, t_s=2.6)
    assert np.any(v[[0, 2]] != 0.0)
    v, _, _, _ = step("arbitrate", sig(arm), UserInput(0.0))
    assert_array_equal(v, 0.0)


def test_its_parameters_are_validated() -> None:
    with pytest.raises(ValueError, match="arb_explore"):
        select_assist("arbitrate", {"arb_explore": -1.0})
    with pytest.raises(ValueError, match="no parameter"):
        select_assist("arbitrate", {"arb_nonsense": 1.0})
