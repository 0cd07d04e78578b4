"""Switching strategies: the fixed cyclic order, the adaptive offer, a switch walking its offer."""

from __future__ import annotations

import numpy as np
import pytest

from app.control.switching import SwitchState, adaptive_offer, check_switching, continued_order, fixed_offer, next_joint


@pytest.mark.parametrize("n", [2, 3, 4, 5])
def test_fixed_offer_is_the_cyclic_order_ending_at_the_joint_left(n: int) -> None:
    for left in range(n):
        offer = fixed_offer(left, n)
        assert offer == tuple((left + i) % n for i in range(1, n + 1))
        assert offer[-1] == left and sorted(offer) == list(range(n))


def test_adaptive_offer_ranks_by_prediction_and_puts_the_joint_left_last() -> None:
    p = np.array([0.1, 0.5, 0.05, 0.3, 0.9])
    # joint 4 just left: not offered first even though it has the highest prediction
    assert adaptive_offer(4, p) == (1, 3, 0, 2, 4)
    assert adaptive_offer(1, p) == (4, 3, 0, 2, 1)


def test_adaptive_offer_ties_keep_the_cyclic_order() -> None:
    assert adaptive_offer(2, np.zeros(4)) == fixed_offer(2, 4)
    assert adaptive_offer(0, np.array([0.0, np.nan, 0.2])) == (2, 1, 0)


def test_adaptive_offer_refuses_a_joint_outside_the_range() -> None:
    with pytest.raises(ValueError, match="outside"):
        adaptive_offer(3, np.zeros(3))


@pytest.mark.parametrize("n", [2, 3, 4, 5])
def test_fixed_next_joint_equals_the_controllers_cyclic_toggle(n: int) -> None:
    state, att = SwitchState(), 0
    for k in range(3 * n):
        moved = k % 2 == 0  # some toggles continue a switch, some start a new one
        new, state = next_joint(state, att, moved, "fixed", None, n)
        assert new == (att + 1) % n
        att = new


def test_a_switch_walks_down_its_offer_then_revisits_before_the_joint_left() -> None:
    p = np.array([0.2, 0.0, 0.9, 0.4])
    state = SwitchState()
    j, state = next_joint(state, 0, True, "adaptive", p, 4)
    assert j == 2
    # no movement since: the same offer continues, whatever the predictions do now
    seen = [j]
    for _ in range(6):
        j, state = next_joint(state, j, False, "adaptive", np.array([0.0, 1.0, 0.0, 0.0]), 4)
        seen.append(j)
    # every other joint once in the offer's order, then again, the joint left last of all
    assert seen == [2, 3, 1, 2, 3, 1, 0]
    # after movement a new switch starts from the joint now attended
    j, state = next_joint(state, 0, True, "adaptive", np.array([0.0, 1.0, 0.0, 0.0]), 4)
    assert j == 1


def test_a_joint_passed_by_a_double_toggle_comes_back_at_the_next_toggle() -> None:
    # three joints, left 0, wanted 2: a toggle registered twice passes 2 (reaches 1); the
    # next toggle must give 2 back (the cyclic order would give the joint left, 0, first)
    p = np.array([0.0, 0.1, 0.8])
    j, state = next_joint(SwitchState(), 0, True, "adaptive", p, 3)
    assert j == 2
    j, state = next_joint(state, j, False, "adaptive", p, 3)
    assert j == 1
    j, state = next_joint(state, j, False, "adaptive", p, 3)
    assert j == 2
    assert continued_order(state, j) == (1, 0, 2)  # what the dashboard shows next
    # fixed keeps the plain cycle
    j, state = next_joint(SwitchState(), 0, True, "fixed", None, 3)
    j, state = next_joint(state, j, False, "fixed", None, 3)
    j, state = next_joint(state, j, False, "fixed", None, 3)
    assert j == 0


def test_bad_switching_names_are_refused_with_the_choices() -> None:
    assert check_switching("adaptive") == "adaptive"
    with pytest.raises(ValueError, match=r"unknown switching 'cyclic'; choose one of \['adaptive', 'fixed'\]"):
        check_switching("cyclic")


@pytest.mark.parametrize("n", [2, 3, 4, 5])
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_an_adaptive_switch_reaches_every_joint_within_2n_minus_1_toggles(n: int, seed: int) -> None:
    preds = np.random.default_rng(seed).random(n)
    for left in range(n):
        for wanted in range(n):
            state, attended = SwitchState(), left
            attended, state = next_joint(state, attended, True, "adaptive", preds, n)
            toggles = 1
            while attended != wanted:
                attended, state = next_joint(state, attended, False, "adaptive", preds, n)
                toggles += 1
                assert toggles <= 2 * n - 1, (n, left, wanted)
            if wanted == left:  # the joint left comes after every other joint twice (with 2 joints: once)
                assert toggles == (2 if n == 2 else 2 * n - 1)
