"""Task scoring on what the arm did (app.session.scoring), not on sensor noise."""

from __future__ import annotations

import numpy as np

from app.arms.base import ArmReading
from app.arms.config import load_arm_config
from app.arms.sim import SimulatedArm
from app.control.controller import UserInput
from app.control.settings import ControlSettings
from app.session.clock import SimClock
from app.session.scoring import ScoringAngles
from app.session.session import Session
from app.tasks import MazeTask, load_task

CFG = load_arm_config("bento_arm")
RATE = 30.0


def test_simulator_reading_carries_the_true_angles() -> None:
    clock = SimClock()
    arm = SimulatedArm(CFG, clock=clock, noise_std_rad=0.01, seed=1)
    arm.connect()
    arm.send(np.full(CFG.n_joints, 0.1))
    clock.advance(0.5)
    r = arm.read()
    assert r.true_angles_rad is not None
    np.testing.assert_array_equal(r.true_angles_rad, arm.angles_rad)
    assert np.abs(r.angles_rad - r.true_angles_rad).max() > 1e-4  # the reading is noisy, the truth is not
    quiet = SimulatedArm(CFG, clock=clock)
    quiet.connect()
    q = quiet.read()
    np.testing.assert_array_equal(q.angles_rad, q.true_angles_rad)


def _wall_hugging_run(noise_rad: float) -> tuple[MazeTask, list[float]]:
    """TPC along the maze's first (horizontal) segment with the rod 1 mrad inside the
    upper wall, then once across it and back: one true contact. TPC commands do not
    depend on the reading, so the true path is the same with and without noise."""
    task = load_task("maze")
    assert isinstance(task, MazeTask)
    clock = SimClock()
    q0 = np.zeros(CFG.n_joints)
    used = [CFG.index(j) for j in task.joints]
    q0[used] = task.start_rad
    arm = SimulatedArm(CFG, clock=clock, initial_rad=q0, noise_std_rad=noise_rad, seed=5)
    arm.connect()
    s = Session(arm, task, clock, control=ControlSettings(mode="tpc", rate_hz=RATE))
    speed = s.control.user_speed_rad_s
    wall_y = float(task.start_rad[1]) + task.half_width_rad
    plan: list[UserInput] = []
    plan += [UserInput(0.5)] * 2 + [UserInput(0.0)] * 3  # let the first reading in, shoulder a bit right
    plan += [UserInput(0.0, True)]  # to the elbow
    n_up = int(round((wall_y - 0.001 - task.start_rad[1]) / (speed * 0.5) * RATE))
    plan += [UserInput(0.5)] * n_up + [UserInput(0.0)]
    plan += [UserInput(0.0, True)] + [UserInput(0.5)] * 40 + [UserInput(0.0)]  # along the wall, 1 mrad inside
    plan += [UserInput(0.0, True)] + [UserInput(0.5)] * 6 + [UserInput(-0.5)] * 20  # across it and back
    truth = []
    for u in plan:
        s.step(u)
        truth.append(float(arm.angles_rad[used[1]]))
        clock.advance(1 / RATE)
    return task, truth


def test_noise_on_and_off_give_the_same_contacts_for_the_same_true_path() -> None:
    quiet, path_quiet = _wall_hugging_run(0.0)
    noisy, path_noisy = _wall_hugging_run(0.003)  # two MX ticks: flickers across the wall line
    np.testing.assert_allclose(path_noisy, path_quiet)  # the same true path
    assert quiet.total_contacts == 1
    assert noisy.total_contacts == quiet.total_contacts


class _Reading:
    """A real arm's reading: no ground truth."""

    def __init__(self, q: list[float]) -> None:
        self.r = ArmReading(np.array(q), np.zeros(len(q)), 0.0)


def test_real_arm_readings_are_median_filtered() -> None:
    sc = ScoringAngles(slice(0, 2), window=5)
    out = []
    seq = [[0.0, 0.0]] * 4 + [[0.05, -0.05]] + [[0.0, 0.0]] * 4 + [[0.02, 0.02]] * 6
    for q in seq:
        r = _Reading(q).r
        out.append(sc(r, r.angles_rad[0:2]).tolist())
    assert all(o == [0.0, 0.0] for o in out[:9])  # a one-sample spike is not motion
    assert out[-1] == [0.02, 0.02]  # a real move comes through, 2 samples late
    assert out[10] == [0.0, 0.0] and out[11] == [0.02, 0.02]
    assert sc.last is not None and sc.last.tolist() == [0.02, 0.02]


def test_truth_is_used_when_the_backend_knows_it() -> None:
    sc = ScoringAngles(np.array([1, 2]))
    r = ArmReading(np.array([9.0, 9.0, 9.0]), np.zeros(3), 0.0, None, np.array([0.1, 0.2, 0.3]))
    assert sc(r, r.angles_rad[[1, 2]]).tolist() == [0.2, 0.3]
