"""The user learns the arm's lag from what they see of their own commands."""

from __future__ import annotations

import numpy as np
import pytest

from app.arms.config import load_arm_config
from app.arms.sim import SimulatedArm
from app.control.settings import ControlSettings
from app.inputs.user import SimulatedUser, UserModelConfig
from app.inputs.user.lag import ArmLagLearner
from app.session.clock import SimClock
from app.session.session import Session
from app.tasks import load_task

CFG = load_arm_config("bento_arm")
RATE = 30.0
DT = 1 / RATE


def _drive(latency_s: float, seconds: float) -> SimulatedUser:
    """The default user doing the maze in TPC on a simulated arm with ``latency_s``."""
    task = load_task("maze")
    clock = SimClock()
    q0 = np.zeros(CFG.n_joints)
    q0[[CFG.index(j) for j in task.joints]] = task.start_rad
    arm = SimulatedArm(CFG, clock=clock, initial_rad=q0, latency_s=latency_s, seed=3)
    arm.connect()
    session = Session(arm, task, clock, control=ControlSettings(mode="tpc", k=0.1, rate_hz=RATE))
    user = SimulatedUser(task, RATE, UserModelConfig(seed=2))
    while clock.now() < seconds:
        seen = session.scoring.last
        session.step(user.act(clock.now(), session.angles if seen is None else seen, session.state.attended))
        clock.advance(DT)
    return user


@pytest.mark.parametrize(("latency_s", "ticks"), [(0.0, 0), (0.04, 1), (0.12, 3)])
def test_learns_the_arms_latency_in_ticks(latency_s: float, ticks: int) -> None:
    # On a responsive arm nothing is learned (the user there is the calibrated one,
    # bit for bit); on a laggy one the lag beyond it, to the tick.
    user = _drive(latency_s, 40.0)
    assert user.arm_lag.onsets >= 3
    assert user.arm_lag.lag_s == pytest.approx(ticks * DT, abs=1e-12)
    if ticks == 0:
        assert user.arm_lag.lag_s == 0.0


def _onset(learner: ArmLagLearner, t0: float, moves_after_ticks: int | None, joint: int = 0) -> float:
    """One deliberate onset at ``t0`` after a rest, its joint seen to move
    ``moves_after_ticks`` later (None: never); returns the time after it."""
    q = np.zeros(2)
    learner.command(t0, joint, 0.5, True)
    learner.observe(t0, q)  # the arm as it was when the command went out
    t = t0
    for k in range(1, 25):
        t = t0 + k * DT
        if moves_after_ticks is not None and k >= moves_after_ticks:
            q = q.copy()
            q[joint] += 0.001
        learner.observe(t, q)
    return t + 1.0  # a rest before the next onset


def test_estimate_is_a_median_over_onsets_and_starts_after_three() -> None:
    lr = ArmLagLearner(DT)
    t = _onset(lr, 1.0, 4)
    t = _onset(lr, t, 4)
    assert lr.lag_s == 0.0  # two onsets are not yet experience
    t = _onset(lr, t, 9)  # one slow onset (a hesitant arm, a stuck joint) does not decide
    assert lr.lag_s == pytest.approx(2 * DT)
    t = _onset(lr, t, None)  # no motion seen at all (a joint at its limit): teaches nothing
    assert lr.onsets == 3
    for _ in range(9):  # the arm got responsive: the user forgets the old lag
        t = _onset(lr, t, 2)
    assert lr.lag_s == 0.0


def test_only_deliberate_onsets_after_a_rest_count() -> None:
    lr = ArmLagLearner(DT)
    q = np.zeros(2)
    lr.observe(0.0, q)
    lr.command(0.0, 0, 0.4, False)  # a slip: not a movement the user meant
    lr.command(0.1, 0, 0.5, True)  # 0.1 s after the slip: not after a rest
    for k in range(1, 20):
        lr.observe(0.1 + k * DT, q + 0.001 * k)
    assert lr.onsets == 0
