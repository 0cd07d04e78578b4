"""The learned arbiter (app.learning.arbiter): costs per stretch, estimates, the choice."""

from __future__ import annotations

import math

import numpy as np
import pytest
from numpy.testing import assert_allclose

from app.learning.arbiter import NO_ARM, ArbiterPolicy, IngredientArbiter

POLICY = ArbiterPolicy(n_arms=2, undo_weight=2.0, step_cost=0.0, explore=0.0, prior_stretches=0.0)
HERE = np.array([0.2, 0.3, 0.7, 0.6])


def run_stretch(arb: IngredientArbiter, policy: ArbiterPolicy, *, toggles: int, moving_steps: int = 20,
                dwells: np.ndarray = HERE, undo: bool = False) -> int:
    """Move for ``moving_steps`` (toggling ``toggles`` times; with ``undo`` the machine moves
    joint 1 up and the user then drives it down), then dwell: returns the arm chosen next."""
    for i in range(moving_steps):
        toggled = i < toggles
        sent = np.array([0.1, 0.0]) if toggled is False else np.zeros(2)
        if undo and i == moving_steps - 3:
            sent = np.array([0.1, 0.05])  # the machine moves joint 1 up while 0 is attended
        if undo and i == moving_steps - 2:
            arb.step(dwells, moved=True, toggled=False, attended=1, signal=-0.5, sent_rad_s=np.array([0.0, -0.1]),
                     policy=policy)
            continue
        arb.step(dwells, moved=not toggled, toggled=toggled, attended=0, signal=0.0 if toggled else 0.5,
                 sent_rad_s=sent, policy=policy)
    arm = NO_ARM
    for _ in range(arb.dwell_steps):
        arm = arb.step(dwells, moved=False, toggled=False, attended=0, signal=0.0, sent_rad_s=np.zeros(2),
                       policy=policy)
    return arm


def test_no_arm_and_nothing_learned_without_a_policy() -> None:
    arb = IngredientArbiter(2, dwell_steps=5)
    assert run_stretch(arb, None, toggles=1) == NO_ARM  # type: ignore[arg-type]
    assert arb.count.sum() == 0.0 and arb.cost_sum.sum() == 0.0


def test_every_arm_is_tried_once_then_the_cheaper_one_is_chosen() -> None:
    arb = IngredientArbiter(2, dwell_steps=5)
    first = run_stretch(arb, POLICY, toggles=0)  # the first dwell: no arm was in force
    assert first == 0 and arb.count.sum() == 0.0
    assert run_stretch(arb, POLICY, toggles=3) == 1  # arm 0 cost 3; arm 1 never tried
    assert run_stretch(arb, POLICY, toggles=1) == 1  # arm 1 cost 1 < 3: greedy
    q, n = arb.estimate(arb.context(HERE), POLICY)
    assert_allclose(q, [3.0, 1.0])
    assert_allclose(n, [1.0, 1.0])


def test_the_estimate_is_the_mean_cost_of_the_context_and_an_undo_costs_its_weight() -> None:
    """Hand-computed: arm 0 gets stretches of 2 and 4 toggles, one of them with an undo
    (weight 2): mean (2 + 2 + 4) / 2 = 4."""
    arb = IngredientArbiter(2, dwell_steps=5)
    run_stretch(arb, POLICY, toggles=0)
    arb.arm = 0
    run_stretch(arb, POLICY, toggles=2, undo=True)
    arb.arm = 0
    run_stretch(arb, POLICY, toggles=4)
    q, n = arb.estimate(arb.context(HERE), POLICY)
    assert q[0] == pytest.approx(4.0) and n[0] == pytest.approx(2.0)


def test_an_undo_is_the_user_driving_against_the_machines_last_motion_once() -> None:
    arb = IngredientArbiter(2, dwell_steps=50)
    kw = {"moved": True, "toggled": False, "policy": POLICY}
    arb.step(HERE, attended=0, signal=0.5, sent_rad_s=np.array([0.1, 0.04]), **kw)  # machine: joint 1 up
    arb.step(HERE, attended=1, signal=0.5, sent_rad_s=np.array([0.0, 0.1]), **kw)   # user: up too
    assert arb._undos == 0
    arb.step(HERE, attended=0, signal=0.5, sent_rad_s=np.array([0.1, 0.04]), **kw)
    arb.step(HERE, attended=1, signal=-0.5, sent_rad_s=np.array([0.0, -0.1]), **kw)  # taken back
    arb.step(HERE, attended=1, signal=-0.5, sent_rad_s=np.array([0.0, -0.1]), **kw)  # the same undo
    assert arb._undos == 1


def test_contexts_are_separate_and_shrink_toward_the_arms_global_mean() -> None:
    arb = IngredientArbiter(2, dwell_steps=5)
    other = np.array([0.8, 0.9, 0.1, 0.2])
    run_stretch(arb, POLICY, toggles=0)
    for toggles, dw in ((6, HERE), (0, other)):
        arb.arm, arb._context = 0, arb.context(dw)  # a stretch starting from dw (its context)
        run_stretch(arb, POLICY, toggles=toggles, dwells=dw)
    assert_allclose(arb.estimate(arb.context(HERE), POLICY)[0][0], 6.0)
    assert_allclose(arb.estimate(arb.context(other), POLICY)[0][0], 0.0)
    k = ArbiterPolicy(n_arms=2, undo_weight=2.0, explore=0.0, prior_stretches=1.0)
    # n = 1 at HERE, global mean 3: (1 * 6 + 1 * 3) / 2
    assert_allclose(arb.estimate(arb.context(HERE), k)[0][0], 4.5)


def test_the_confidence_bound_explores_the_less_tried_arm() -> None:
    arb = IngredientArbiter(2, dwell_steps=5)
    slots = arb.context(HERE)
    arb.cost_sum[slots, 0], arb.count[slots, 0] = 10 * 1.0, 10.0  # arm 0: 10 stretches of cost 1
    arb.cost_sum[slots, 1], arb.count[slots, 1] = 1 * 1.5, 1.0   # arm 1: one of cost 1.5
    greedy = ArbiterPolicy(explore=0.0, prior_stretches=0.0)
    wide = ArbiterPolicy(explore=1.0, prior_stretches=0.0)
    assert arb.choose(slots, greedy) == 0
    q, n = arb.estimate(slots, wide)
    assert_allclose(n, [10.0, 1.0])  # stretches seen from this context (the global slot is the prior's)
    bonus = np.sqrt(math.log(1 + n.sum()) / (n + 1))
    assert q[1] - bonus[1] < q[0] - bonus[0]
    assert arb.choose(slots, wide) == 1


def test_a_long_stretch_is_closed_without_a_dwell() -> None:
    arb = IngredientArbiter(2, dwell_steps=5, max_steps=30)
    arb.arm, arb._context = 1, arb.context(HERE)
    for _ in range(30):
        arb.step(HERE, moved=True, toggled=False, attended=0, signal=0.5, sent_rad_s=np.array([0.1, 0.0]),
                 policy=POLICY)
    assert arb.count[arb.global_slot, 1] == 1.0


def test_state_dict_round_trip_and_refusal() -> None:
    arb = IngredientArbiter(2, dwell_steps=5)
    run_stretch(arb, POLICY, toggles=0)
    run_stretch(arb, POLICY, toggles=2)
    arb.step(HERE, moved=True, toggled=True, attended=0, signal=0.0, sent_rad_s=np.zeros(2), policy=POLICY)
    sd = arb.state_dict()
    fresh = IngredientArbiter(2, dwell_steps=5)
    fresh.load_state_dict(sd)
    for k, v in fresh.state_dict().items():
        assert_allclose(v, sd[k])
    bad = dict(sd, counters=np.array([7, 0, 0, 0, 0, 1]))
    with pytest.raises(ValueError, match="out of range"):
        IngredientArbiter(2, dwell_steps=5).load_state_dict(bad)
    with pytest.raises(ValueError, match="do not fit"):
        IngredientArbiter(3, dwell_steps=5).load_state_dict(sd)


def _session(assist: str, mode: str):
    from app.arms.config import load_arm_config
    from app.arms.sim import SimulatedArm
    from app.control.assist import select_assist
    from app.control.settings import ControlSettings
    from app.session.clock import SimClock
    from app.session.session import Session
    from app.tasks import load_task

    task = load_task("waypoints")
    clock = SimClock()
    arm = load_arm_config("bento_arm")
    q0 = np.zeros(arm.n_joints)
    q0[[arm.index(j) for j in task.joints]] = task.start_rad
    b = SimulatedArm(arm, clock=clock, initial_rad=q0)
    b.connect()
    return Session(b, task, clock, control=ControlSettings(mode=mode), assist=select_assist(assist)), clock


@pytest.mark.parametrize(("assist", "mode", "learns_costs"),
                         [("arbitrate", "dpcc", True), ("arbitrate", "tpc", False), ("follow", "dpcc", False)])
def test_in_a_session_costs_are_learned_only_while_arbitrate_drives(assist: str, mode: str,
                                                                    learns_costs: bool) -> None:
    """Three stretches (move, toggle once, move, rest 2.5 s): the toggles per stretch are
    counted whatever drives; an arm is chosen and its costs learned only under
    ``arbitrate`` in dpcc mode."""
    from app.control.controller import UserInput

    s, clock = _session(assist, mode)
    arb = s.assist.learner.arbiter
    for _ in range(3):
        for i in range(40):
            s.step(UserInput(0.0, toggle=True) if i == 20 else UserInput(0.4 if i < 20 else -0.4))
            clock.advance(1 / 30)
        for _ in range(75):
            s.step(UserInput(0.0))
            clock.advance(1 / 30)
    g = arb.global_slot
    assert arb.stretches[g] == 2.0 and arb.toggle_sum[g] == 2.0  # the first stretch had no start
    assert (arb.count.sum() > 0) == learns_costs
    assert (arb.arm >= 0) == learns_costs
    assert s.assist.signals.arm == arb.arm


def test_the_session_checkpoint_resumes_the_arbiter_and_an_older_one_starts_it_fresh() -> None:
    from app.control.controller import UserInput
    from app.learning.assist_learner import AssistLearner

    s, clock = _session("arbitrate", "dpcc")
    for _ in range(2):
        for i in range(40):
            s.step(UserInput(0.0, toggle=True) if i == 20 else UserInput(0.4))
            clock.advance(1 / 30)
        for _ in range(75):
            s.step(UserInput(0.0))
            clock.advance(1 / 30)
    data = s.assist.state_dict()
    assert data["assist_arbiter_stretches"].sum() > 0
    other, _ = _session("arbitrate", "dpcc")
    other.assist.finish_load(other.assist.prepare_load(data))
    for k, v in other.assist.learner.arbiter.state_dict().items():
        assert_allclose(v, s.assist.learner.arbiter.state_dict()[k])
    older = {k: v for k, v in data.items() if not k.startswith("assist_arbiter_")}
    learner = other.assist.prepare_load(older)
    assert isinstance(learner, AssistLearner) and learner.arbiter.stretches.sum() == 0.0
