"""Session.with_backend: a session on another arm that keeps what was learned."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from app.arms.config import load_arm_config
from app.arms.sim import SimulatedArm
from app.control.controller import UserInput
from app.control.settings import ControlSettings
from app.learning.settings import LearnerSettings
from app.session.clock import SimClock
from app.session.session import Session
from app.tasks import load_task


def _arm(clock: SimClock, task):  # type: ignore[no-untyped-def]
    cfg = load_arm_config("bento_arm")
    q0 = np.zeros(cfg.n_joints)
    q0[[cfg.index(j) for j in task.joints]] = task.start_rad
    arm = SimulatedArm(cfg, clock=clock, initial_rad=q0)
    arm.connect()
    return arm


def test_the_new_session_keeps_weights_traces_and_settings_but_no_transition() -> None:
    clock, task = SimClock(), load_task("waypoints")
    s = Session(_arm(clock, task), task, clock, control=ControlSettings(k=0.05),
                learner=LearnerSettings(gamma=(0.9,), alpha=0.2))
    for _ in range(60):
        s.step(UserInput(1.0, False))
        clock.advance(1 / 30)
    w, traces = s.td.w.copy(), s.features.traces.copy()  # type: ignore[union-attr]
    new_arm = _arm(clock, task)
    t = s.with_backend(new_arm)
    assert t is not s and t.backend is new_arm and t.task is s.task
    np.testing.assert_array_equal(t.td.w, w)
    np.testing.assert_array_equal(t.features.traces, traces)  # type: ignore[arg-type]
    assert t.control == s.control and t.learner_settings == s.learner_settings
    assert t._prev_active is None  # no transition learned across the swap
    assert t.step_index == 0 and t.events == []
    t.step(UserInput(0.0, False))  # the first step only predicts: the weights are untouched
    np.testing.assert_array_equal(t.td.w, w)
    clock.advance(1 / 30)
    t.step(UserInput(0.0, False))
    assert not np.array_equal(t.td.w, w)  # from the second step it learns again


def test_an_arm_without_the_tasks_joints_is_refused() -> None:
    clock, task = SimClock(), load_task("waypoints")
    s = Session(_arm(clock, task), task, clock)
    cfg = load_arm_config("bento_arm")
    renamed = replace(cfg, joints=tuple(replace(j, name=f"joint{i}") for i, j in enumerate(cfg.joints)))
    with pytest.raises(ValueError, match="unknown joint"):
        s.with_backend(SimulatedArm(renamed, clock=clock))


def test_the_assistance_strategy_and_what_it_learned_come_along() -> None:
    from app.control.assist import select_assist

    clock, task = SimClock(), load_task("maze")
    s = Session(_arm(clock, task), task, clock, control=ControlSettings(mode="dpcc"),
                assist=select_assist("recommended"))
    for _ in range(60):
        s.step(UserInput(1.0, False))
        clock.advance(1 / 30)
    assert s.assist.learner is not None
    before = s.assist.state_dict()
    t = s.with_backend(_arm(clock, task))
    assert t.assist.selection == s.assist.selection
    after = t.assist.state_dict()
    assert before.keys() == after.keys() and before
    for k in before:
        np.testing.assert_array_equal(after[k], before[k], err_msg=k)


def test_a_fresh_session_with_a_learned_strategy_can_swap_before_its_first_step() -> None:
    """A never-stepped learner marks its ``v_old`` with NaN: that is not a damaged state."""
    from app.control.assist import select_assist

    clock, task = SimClock(), load_task("maze")
    s = Session(_arm(clock, task), task, clock, assist=select_assist("recommended"))
    t = s.with_backend(_arm(clock, task))
    assert t.assist.selection == s.assist.selection
    t.step(UserInput(1.0, False))
    clock.advance(1 / 30)
    t.step(UserInput(1.0, False))
    assert t.assist.learner is not None


def test_a_damaged_assistance_state_is_still_refused() -> None:
    from app.control.assist import select_assist

    clock, task = SimClock(), load_task("maze")
    s = Session(_arm(clock, task), task, clock, assist=select_assist("recommended"))
    for _ in range(5):
        s.step(UserInput(1.0, False))
        clock.advance(1 / 30)
    state = s.assist.state_dict()
    key = next(k for k in state if np.asarray(state[k]).dtype.kind == "f" and not k.endswith("v_old"))
    state[key] = np.full_like(state[key], np.nan)
    with pytest.raises(ValueError, match="non-finite"):
        s.assist.prepare_load(state)


def test_a_resume_under_paper_keeps_what_the_assistance_learned(tmp_path) -> None:  # type: ignore[no-untyped-def]
    """Resumed under a strategy that needs no signals, the learned assistance state is kept
    and saved again (not dropped and then overwritten by the next checkpoint)."""
    from app.control.assist import select_assist
    from app.session.checkpoint import load_checkpoint, save_checkpoint

    clock, task = SimClock(), load_task("maze")
    s = Session(_arm(clock, task), task, clock, control=ControlSettings(mode="dpcc"),
                assist=select_assist("recommended"))
    for _ in range(60):
        s.step(UserInput(1.0, False))
        clock.advance(1 / 30)
    save_checkpoint(s, tmp_path / "c.npz")
    t = Session(_arm(clock, task), task, clock, control=ControlSettings(mode="dpcc"))
    assert t.assist.learner is None
    load_checkpoint(t, tmp_path / "c.npz")
    assert t.assist.learner is not None
    save_checkpoint(t, tmp_path / "again.npz")
    with np.load(tmp_path / "c.npz") as a, np.load(tmp_path / "again.npz") as b:
        keys = [k for k in a.files if k.startswith("assist_")]
        assert keys and all(k in b.files for k in keys)
        for k in keys:
            np.testing.assert_array_equal(a[k], b[k], err_msg=k)
