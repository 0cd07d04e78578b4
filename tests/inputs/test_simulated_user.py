"""Tests of the simulated TPC user (app.inputs.simulated_user.SimulatedUser)."""

from __future__ import annotations

import numpy as np
import pytest

from app.arms.config import load_arm_config
from app.arms.sim import SimulatedArm
from app.control.controller import UserInput
from app.control.settings import ControlSettings
from app.inputs.simulated_user import SimulatedUser, UserModelConfig
from app.inputs.user.planners import MazePlanner
from app.session.clock import SimClock
from app.session.session import Session
from app.tasks import load_task

CFG = load_arm_config("bento_arm")
RATE = 30.0


def run(task_name: str, config: UserModelConfig, steps: int, mode: str = "tpc", stop_after_circuit: bool = False):
    """The closed loop of the headless runner: user -> session -> simulated arm."""
    task = load_task(task_name)
    clock = SimClock()
    q0 = np.zeros(CFG.n_joints)
    q0[[CFG.index(j) for j in task.joints]] = task.start_rad
    arm = SimulatedArm(CFG, clock=clock, initial_rad=q0)
    arm.connect()
    session = Session(arm, task, clock, control=ControlSettings(mode=mode, rate_hz=RATE))
    user = SimulatedUser(task, RATE, config)
    inputs, attended = [], []
    for _ in range(steps):
        before = session.state.attended
        inp = user.act(clock.now(), session.angles, before)
        session.step(inp)
        clock.advance(1 / RATE)
        inputs.append(inp)
        attended.append((before, session.state.attended))
        if stop_after_circuit and task.circuits:
            break
    return inputs, attended, session


def signals(inputs: list[UserInput]) -> np.ndarray:
    return np.array([u.signal for u in inputs])


@pytest.mark.parametrize("task_name", ["waypoints", "maze"])
def test_deterministic_for_a_seed(task_name: str) -> None:
    a, _, sa = run(task_name, UserModelConfig(seed=3), 400)
    b, _, sb = run(task_name, UserModelConfig(seed=3), 400)
    c, _, _ = run(task_name, UserModelConfig(seed=4), 400)
    assert a == b
    np.testing.assert_array_equal(sa.angles, sb.angles)
    assert not np.array_equal(signals(a), signals(c))


@pytest.mark.parametrize("task_name,seed", [("waypoints", 0), ("maze", 1)])
def test_signal_never_exceeds_one_even_with_heavy_noise(task_name: str, seed: int) -> None:
    inputs, _, _ = run(task_name, UserModelConfig(seed=seed, noise_std=2.0, min_signal=0.9), 600)
    s = signals(inputs)
    assert np.all(np.abs(s) <= 1.0)
    assert np.abs(s).max() == 1.0  # the noise did push it to saturation


@pytest.mark.parametrize("task_name", ["waypoints", "maze"])
def test_toggles_only_by_gesture_with_zero_signal(task_name: str) -> None:
    cfg = UserModelConfig(seed=2)
    inputs, attended, session = run(task_name, cfg, 900)
    s = signals(inputs)
    toggled = [u.toggle for u in inputs]
    changed = [a != b for a, b in attended]
    assert changed == toggled  # attention moves exactly on toggle steps
    assert sum(toggled) >= 3 and session.state.toggles == sum(toggled)
    before = round(cfg.toggle_duration_s * RATE) - 1
    after = round(cfg.after_toggle_pause_s * RATE) - 1
    for i in np.flatnonzero(toggled):
        assert s[i] == 0.0
        assert np.all(s[max(0, i - before) : i] == 0.0)  # the gesture
        assert np.all(s[i + 1 : i + 1 + after] == 0.0)  # listening to the feedback


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_completes_a_waypoint_circuit_in_tpc_within_60_s(seed: int) -> None:
    _, _, session = run("waypoints", UserModelConfig(seed=seed), 3000, stop_after_circuit=True)
    task = session.task
    assert len(task.circuits) == 1
    c = task.circuits[0]
    assert c.t_end_s <= 60.0
    assert c.phase == "tpc" and c.toggles >= 2  # TPC needs toggles to go up then right


def test_rejects_unknown_task_kind() -> None:
    class Other:
        kind = "other"

    with pytest.raises(ValueError, match="other"):
        SimulatedUser(Other(), RATE)  # type: ignore[arg-type]


def test_remembered_maze_plan_equals_a_fresh_one() -> None:
    # The maze planner reuses its last plan while its inputs are unchanged; a twin
    # that plans afresh every time, fed the same observations, acts identically.
    task = load_task("maze")
    clock = SimClock()
    q0 = np.zeros(CFG.n_joints)
    q0[[CFG.index(j) for j in task.joints]] = task.start_rad
    arm = SimulatedArm(CFG, clock=clock, initial_rad=q0)
    arm.connect()
    session = Session(arm, task, clock, control=ControlSettings(mode="tpc", rate_hz=RATE))
    user = SimulatedUser(task, RATE, UserModelConfig(seed=3))
    fresh = SimulatedUser(task, RATE, UserModelConfig(seed=3))
    fresh.planner.plan = fresh.planner.plan_now  # type: ignore[method-assign]
    reused = 0
    for _ in range(3000):
        attended = session.state.attended
        key_before = user.planner.memo_key
        inp = user.act(clock.now(), session.angles, attended)
        assert fresh.act(clock.now(), session.angles, attended) == inp
        assert fresh.plan == user.plan
        reused += key_before is not None and user.planner.memo_key is key_before
        session.step(inp)
        clock.advance(1 / RATE)
    assert task.circuits  # the run got through a circuit (holds at both barriers)
    assert reused > 100  # and the remembered plan was really used


def test_remembered_maze_plan_tracks_every_input() -> None:
    # Repeated observations with the attended joint, the target barrier, the wall
    # margin and the wall history changing in between: the remembered plan is used
    # only when all of them match, so the planner always agrees with one that plans
    # afresh.
    task = load_task("maze")
    user = SimulatedUser(task, RATE, UserModelConfig(seed=0)).planner
    fresh = SimulatedUser(task, RATE, UserModelConfig(seed=0)).planner
    assert isinstance(user, MazePlanner) and isinstance(fresh, MazePlanner)
    rng = np.random.default_rng(2)
    line = task.centerline.points
    # Points on, near and beyond the walls of every segment.
    pts = [a + t * (b - a) + off for a, b in zip(line[:-1], line[1:], strict=True) for t in (0.2, 0.7)
           for off in (np.zeros(2), np.array([0.0, 0.03]), np.array([0.0, -0.045]), np.array([0.04, 0.0]))]
    for _ in range(400):
        seen = pts[rng.integers(len(pts))]
        attended = int(rng.integers(2))
        margin = float(rng.choice([0.005, 0.012]))
        if rng.random() < 0.2:
            task.target = "turn" if task.target == "start" else "start"
        for _rep in range(int(rng.integers(1, 3))):
            a = user.plan(seen, attended, margin)
            b = fresh.plan_now(seen, attended, margin)
            assert a == b
            assert (user.last_wall_d, user.banned_ray) == (fresh.last_wall_d, fresh.banned_ray)
