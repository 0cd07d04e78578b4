"""Adaptive switching learns a usage pattern against the cyclic order within a few circuits."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import pytest

from app.arms.config import load_arm_config
from app.arms.sim import SimulatedArm
from app.control.controller import UserInput
from app.control.settings import ControlSettings
from app.session.clock import SimClock
from app.session.session import Session
from app.tasks import WaypointTask, task_from_dict

CFG = load_arm_config("bento_arm")
DT = 1 / 30

# One joint per leg, in the order shoulder -> wrist -> elbow -> shoulder -> ...: every switch
# goes against the cyclic order (shoulder, elbow, wrist), which costs two toggles each.
LAYOUT = {
    "type": "waypoints", "name": "against_the_cycle", "joints": ["shoulder", "elbow", "wrist_flexion"],
    "joint_range": {"shoulder": [-0.1, 0.4], "elbow": [-0.1, 0.4], "wrist_flexion": [-0.1, 0.4]},
    "waypoints": {"a": [0.0, 0.0, 0.0], "b": [0.25, 0.0, 0.0], "c": [0.25, 0.0, 0.25], "d": [0.25, 0.25, 0.25],
                  "e": [0.0, 0.25, 0.25], "f": [0.0, 0.25, 0.0], "g": [0.0, 0.0, 0.0]},
    "start": "a",
    "circuit": [{"to": "b"}, {"to": "c"}, {"to": "d"}, {"to": "e"}, {"to": "f"}, {"to": "a"}],
    "tolerance_rad": 0.02, "hold_s": 0.5,
}


class ScriptedUser:
    """Wants the one joint that is off target; toggles (hearing the joint after each) until
    it attends it, then drives it there. Knows nothing of the switching strategy."""

    def __init__(self, task: WaypointTask) -> None:
        self.task = task
        self.pause = 0

    def act(self, angles: np.ndarray, attended: int) -> UserInput:
        if self.pause:
            self.pause -= 1
            return UserInput(0.0, False)
        err = self.task.target_rad - angles
        off = np.flatnonzero(np.abs(err) > 0.005)
        if off.size == 0:
            return UserInput(0.0, False)
        want = int(off[np.argmax(np.abs(err[off]))])
        if want != attended:
            self.pause = 6  # hear the joint's name
            return UserInput(0.0, True)
        return UserInput(float(np.clip(err[want] / 0.05, -1.0, 1.0)), False)


def run(switching: str, circuits: int) -> list[int]:
    task = task_from_dict(LAYOUT)
    assert isinstance(task, WaypointTask)
    clock = SimClock()
    q0 = np.zeros(CFG.n_joints)
    arm = SimulatedArm(CFG, clock=clock, initial_rad=q0)
    arm.connect()
    session = Session(arm, task, clock, control=ControlSettings(mode="tpc"), switching=switching)
    user = ScriptedUser(task)
    for _ in range(circuits * 1500):
        session.step(user.act(session.angles, session.state.attended))
        clock.advance(DT)
        if len(task.circuits) >= circuits:
            break
    assert len(task.circuits) == circuits
    return [c.toggles for c in task.circuits]


def test_fixed_pays_two_toggles_per_switch_against_the_cycle() -> None:
    # six switches a circuit (five in the first: it starts on the shoulder, already attended)
    assert run("fixed", 3) == [10, 12, 12]


@pytest.mark.parametrize("circuits", [6])
def test_adaptive_learns_the_pattern_within_a_few_circuits(circuits: int) -> None:
    toggles = run("adaptive", circuits)
    # untrained it is the cyclic order; within the first circuits one toggle per switch
    assert toggles[0] > 6
    assert toggles[2:] == [6] * (circuits - 2)


def _drive(session: Session, clock: SimClock, steps: int, until: Callable[[], bool] | None = None) -> None:
    """At most ``steps`` steps of the scripted user driving ``session`` (fewer once ``until()``)."""
    user = ScriptedUser(session.task)  # type: ignore[arg-type]
    for _ in range(steps):
        session.step(user.act(session.angles, session.state.attended))
        clock.advance(DT)
        if until is not None and until():
            return


def _adaptive_session() -> tuple[Session, SimClock]:
    task = task_from_dict(LAYOUT)
    clock = SimClock()
    arm = SimulatedArm(CFG, clock=clock, initial_rad=np.zeros(CFG.n_joints))
    arm.connect()
    return Session(arm, task, clock, control=ControlSettings(mode="tpc"), switching="adaptive"), clock


def test_the_usage_predictions_go_into_checkpoints_and_come_back(tmp_path) -> None:
    from app.session.checkpoint import CheckpointError, load_checkpoint, save_checkpoint

    a, clock = _adaptive_session()
    _drive(a, clock, 900)
    assert a.switching.usage is not None and np.abs(a.switching.usage.td.w).max() > 0
    save_checkpoint(a, tmp_path / "c.npz")
    b, _ = _adaptive_session()
    load_checkpoint(b, tmp_path / "c.npz")
    assert b.switching.usage is not None
    np.testing.assert_array_equal(b.switching.usage.td.w, a.switching.usage.td.w)
    # weights that are not finite are refused, nothing changes
    with np.load(tmp_path / "c.npz") as z:
        data = {k: z[k] for k in z.files}
    data["switch_w"] = np.full_like(data["switch_w"], np.nan)
    np.savez(tmp_path / "bad.npz", **data)
    c, _ = _adaptive_session()
    with pytest.raises(CheckpointError, match="switching predictions do not fit"):
        load_checkpoint(c, tmp_path / "bad.npz")
    assert c.switching.usage is not None and not np.abs(c.switching.usage.td.w).any()
    # traces that are not finite too: they would poison the weights a few steps later
    data["switch_w"] = np.asarray(a.switching.usage.td.w)
    data["switch_e"] = np.full_like(data["switch_e"], np.nan)
    np.savez(tmp_path / "bad_e.npz", **data)
    with pytest.raises(CheckpointError, match="non-finite values in \\['e'\\]"):
        load_checkpoint(c, tmp_path / "bad_e.npz")


def test_a_resume_under_fixed_switching_restores_the_adaptive_strategy_that_learned(tmp_path) -> None:
    """A checkpoint carries its switching strategy: resumed into a session started with
    ``fixed`` (a service restarted without the live PATCH), the predictions are not dropped."""
    from app.session.checkpoint import load_checkpoint, save_checkpoint

    a, clock = _adaptive_session()
    _drive(a, clock, 600)
    save_checkpoint(a, tmp_path / "c.npz")
    task, clock2 = task_from_dict(LAYOUT), SimClock()
    arm = SimulatedArm(CFG, clock=clock2, initial_rad=np.zeros(CFG.n_joints))
    arm.connect()
    b = Session(arm, task, clock2, control=ControlSettings(mode="tpc"))
    assert b.switching.name == "fixed"
    load_checkpoint(b, tmp_path / "c.npz")
    assert b.switching.name == "adaptive" and b.switching.usage is not None
    np.testing.assert_array_equal(b.switching.usage.td.w, a.switching.usage.td.w)  # type: ignore[union-attr]
    save_checkpoint(b, tmp_path / "again.npz")
    with np.load(tmp_path / "again.npz") as z:
        assert "switch_w" in z.files


def test_the_switching_strategy_can_be_swapped_between_steps() -> None:
    s, clock = _adaptive_session()
    user = ScriptedUser(s.task)  # type: ignore[arg-type]
    for _ in range(300):
        s.step(user.act(s.angles, s.state.attended))
        clock.advance(DT)
    learned = s.switching
    s.set_switching("adaptive")  # the same: kept, with what it learned
    assert s.switching is learned
    with pytest.raises(ValueError, match="unknown switching 'smart'"):
        s.set_switching("smart")
    assert s.switching is learned
    s.set_switching("fixed")
    assert s.switching.name == "fixed" and s.switching.usage is None
    for _ in range(60):  # still steps, toggling cyclically
        s.step(user.act(s.angles, s.state.attended))
        clock.advance(DT)


def test_a_fault_and_a_backend_swap_break_the_usage_stream() -> None:
    """No usage transition is learned across a gap: after a fault's latch, and in the session
    a backend swap builds, the usage learner starts a new stream (as the session's own)."""
    s, clock = _adaptive_session()
    user = ScriptedUser(s.task)  # type: ignore[arg-type]
    for _ in range(300):
        s.step(user.act(s.angles, s.state.attended))
        clock.advance(DT)
    usage = s.switching.usage
    assert usage is not None and usage._prev is not None
    new = s.with_backend(s.backend)
    assert new.switching.usage is not None and new.switching.usage._prev is None
    np.testing.assert_array_equal(new.switching.usage.td.w, usage.td.w)
    s._latch(clock.now(), "test fault", 300)
    assert s._prev_active is None and usage._prev is None and s.switching._driven_prev == -1


def test_a_resume_continues_the_usage_cumulant_of_the_last_step(tmp_path) -> None:
    """The joint driven at the checkpoint's last step is the next transition's cumulant: it
    is saved and restored (and refused when it names no joint)."""
    from app.session.checkpoint import CheckpointError, load_checkpoint, save_checkpoint

    a, clock = _adaptive_session()
    _drive(a, clock, 400, until=lambda: a.switching._driven_prev >= 0)
    assert a.switching._driven_prev >= 0
    save_checkpoint(a, tmp_path / "c.npz")
    b, _ = _adaptive_session()
    load_checkpoint(b, tmp_path / "c.npz")
    assert b.switching._driven_prev == a.switching._driven_prev
    with np.load(tmp_path / "c.npz") as z:
        data = {k: z[k] for k in z.files}
    data["switch_driven_prev"] = np.array([7], dtype=np.int64)
    np.savez(tmp_path / "bad.npz", **data)
    c, _ = _adaptive_session()
    with pytest.raises(CheckpointError, match="driven_prev must be one joint index"):
        load_checkpoint(c, tmp_path / "bad.npz")


def test_a_checkpoint_of_the_earlier_usage_layout_loads_with_fresh_usage_predictions(tmp_path) -> None:
    """Usage weights saved before the usage learner had its own state (no ``switch_prev_state``;
    weights over the session's features) cannot be carried over: the learner and the strategy
    load, the usage predictions start afresh, and the returned meta says why."""
    from app.session.checkpoint import load_checkpoint, save_checkpoint

    a, clock = _adaptive_session()
    _drive(a, clock, 300)
    save_checkpoint(a, tmp_path / "c.npz")
    with np.load(tmp_path / "c.npz") as z:
        data = {k: z[k] for k in z.files if not k.startswith("switch_")}
    n = a.td.w.shape[0]  # the earlier layout: weights over the session's own features
    data.update(switch_w=np.ones((n, 3)), switch_e=np.zeros((n, 3)), switch_v_old=np.zeros(3))
    np.savez(tmp_path / "old.npz", **data)
    task, clock2 = task_from_dict(LAYOUT), SimClock()
    arm = SimulatedArm(CFG, clock=clock2, initial_rad=np.zeros(CFG.n_joints))
    arm.connect()
    b = Session(arm, task, clock2, control=ControlSettings(mode="tpc"))
    meta = load_checkpoint(b, tmp_path / "old.npz")
    assert "switching_reset" in meta
    assert b.switching.name == "adaptive" and b.switching.usage is not None
    assert not np.abs(b.switching.usage.td.w).any()
    np.testing.assert_array_equal(b.td.w, a.td.w)
