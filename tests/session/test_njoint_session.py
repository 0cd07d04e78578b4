"""Sessions at 3, 4 and 5 joints: features, learner, every assistance strategy, switching,
safety and the simulated user, for subsets of the arm's joints in any toggle order."""

from __future__ import annotations

import numpy as np
import pytest

from app.arms.config import load_arm_config
from app.arms.sim import SimulatedArm
from app.control.assist import assist_names, select_assist
from app.control.controller import UserInput
from app.control.settings import ControlSettings
from app.inputs.simulated_user import SimulatedUser, UserModelConfig
from app.session.clock import SimClock
from app.session.session import Session
from app.tasks import task_from_dict

CFG = load_arm_config("bento_arm")
DT = 1 / 30

# Subsets of the arm's joints in toggle orders that are not the arm's (non-contiguous too).
JOINT_SETS = {
    3: ["wrist_flexion", "shoulder", "hand"],
    4: ["hand", "elbow", "shoulder", "wrist_flexion"],
    5: ["elbow", "wrist_rotation", "shoulder", "hand", "wrist_flexion"],
}


def layout(joints: list[str]) -> dict:
    """A three-waypoint circuit over ``joints``; each leg moves a different pair."""
    n = len(joints)
    lo, hi = -0.1, 0.4
    a = [0.0] * n
    b = [0.2 if j % 2 == 0 else 0.0 for j in range(n)]
    c = [0.2 if j % 2 == 0 else 0.25 for j in range(n)]
    return {
        "type": "waypoints", "name": f"wp{n}", "joints": joints,
        "joint_range": {j: [lo, hi] for j in joints},
        "waypoints": {"a": a, "b": b, "c": c}, "start": "a",
        "circuit": [{"to": "b"}, {"to": "c", "order": list(reversed(joints))}, {"to": "a"}],
        "tolerance_rad": 0.03, "hold_s": 0.5,
    }


def make(joints: list[str], *, mode: str = "dpcc", assist: str = "paper", switching: str = "fixed"):
    task = task_from_dict(layout(joints))
    clock = SimClock()
    q0 = np.zeros(CFG.n_joints)
    q0[[CFG.index(j) for j in task.joints]] = task.start_rad
    arm = SimulatedArm(CFG, clock=clock, initial_rad=q0)
    arm.connect()
    session = Session(arm, task, clock, control=ControlSettings(mode=mode, k=0.1), assist=select_assist(assist),
                      switching=switching)
    return session, arm, clock, task


def drive(session: Session, arm: SimulatedArm, clock: SimClock, task, steps: int, seed: int = 0) -> list:
    user = SimulatedUser(task, 30.0, UserModelConfig(seed=seed))
    recs = []
    unused = [i for i in range(CFG.n_joints) if i not in session.used]
    lo, hi = session.lo_all, session.hi_all
    for _ in range(steps):
        rec = session.step(user.act(clock.now(), session.angles, session.state.attended))
        clock.advance(DT)
        recs.append(rec)
        q = arm.angles_rad
        assert np.isfinite(q).all()
        assert np.all(q >= lo - 1e-9) and np.all(q <= hi + 1e-9)
        assert np.all(q[unused] == 0.0)
    return recs


@pytest.mark.parametrize("n", [3, 4, 5])
@pytest.mark.parametrize("assist", sorted(set(assist_names())))
def test_every_assistance_runs_at_n_joints_within_the_limits(n: int, assist: str) -> None:
    # A TPC circuit first (the learner has seen the task), then the assistance.
    session, arm, clock, task = make(JOINT_SETS[n], mode="tpc", assist=assist)
    drive(session, arm, clock, task, 1500)
    assert len(task.circuits) >= 1
    session.set_control(session.control.replace(mode="dpcc"))
    recs = drive(session, arm, clock, task, 900, seed=1)
    assert session.fault is None
    assert session.prediction.shape == (n,)
    assert all(r.command_rad_s.shape == (n,) and np.isfinite(r.command_rad_s).all() for r in recs)
    # settle moves a joint only toward a trusted prediction of its next rest, which one
    # circuit does not give (tests/control/test_assist_settle.py tests its rules)
    if assist not in ("none", "settle"):
        # automation moved unattended joints at some step
        moved = [r for r in recs if r.dpcc_engaged]
        assert moved and any(np.count_nonzero(r.command_rad_s) > 1 for r in moved)


@pytest.mark.parametrize("n", [3, 4, 5])
def test_the_fixed_toggle_cycles_through_every_joint_in_the_tasks_order(n: int) -> None:
    session, arm, clock, task = make(JOINT_SETS[n], mode="tpc")
    for _ in range(2 * n):
        session.step(UserInput(0.0, True))
        clock.advance(DT)
    names = [e.detail for e in session.events if e.kind == "toggle"]
    joints = JOINT_SETS[n]
    assert names == [joints[(i + 1) % n] for i in range(2 * n)]


@pytest.mark.parametrize("n", [3, 4, 5])
def test_the_user_drives_the_joint_it_wants_in_tpc(n: int) -> None:
    # Only the attended joint moves in TPC, whichever of the arm's joints it is.
    session, arm, clock, task = make(JOINT_SETS[n], mode="tpc")
    recs = drive(session, arm, clock, task, 900)
    for r in recs:
        others = np.delete(r.command_rad_s, r.attended)
        assert np.all(others == 0.0)
    driven = {r.attended for r in recs if r.command_rad_s[r.attended] != 0.0}
    assert len(driven) >= 2


@pytest.mark.parametrize("n", [3, 5])
def test_adaptive_switching_runs_and_reaches_every_joint(n: int) -> None:
    session, arm, clock, task = make(JOINT_SETS[n], mode="tpc", switching="adaptive")
    assert session.switching.usage is not None
    recs = drive(session, arm, clock, task, 1800)
    assert len(task.circuits) >= 1
    assert {r.attended for r in recs} == set(range(n))
    p = session.switching.predictions
    assert p is not None and p.shape == (n,) and np.isfinite(p).all()
    # a switch offers every joint once, the one left last
    offer = session.switching.offer(0)
    assert sorted(offer) == list(range(n)) and offer[-1] == 0
