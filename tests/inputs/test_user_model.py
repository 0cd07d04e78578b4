"""The person behind the yardstick: blind, stable at every plausible delay, variable."""

from __future__ import annotations

import math

import numpy as np
import pytest

from app.arms.config import load_arm_config
from app.arms.sim import SimulatedArm
from app.control.settings import ControlSettings
from app.inputs.user import MazeView, SimulatedUser, UserModelConfig, WaypointView, view_of
from app.inputs.user.motor import ForwardModel, MotorNoise, intended_signal
from app.session.clock import SimClock
from app.session.session import Session
from app.tasks import load_task

CFG = load_arm_config("bento_arm")
RATE = 30.0


def _session(task_name: str, mode: str, noise_rad: float = 0.0):  # type: ignore[no-untyped-def]
    task = load_task(task_name)
    clock = SimClock()
    q0 = np.zeros(CFG.n_joints)
    q0[[CFG.index(j) for j in task.joints]] = task.start_rad
    arm = SimulatedArm(CFG, clock=clock, initial_rad=q0, noise_std_rad=noise_rad, seed=9)
    arm.connect()
    k = 0.1 if task.kind == "maze" else 0.025
    return task, clock, Session(arm, task, clock, control=ControlSettings(mode=mode, k=k, rate_hz=RATE))


def test_views_show_no_mode_phase_or_predictions() -> None:
    for name in ("maze", "waypoints"):
        task = load_task(name)
        view = view_of(task)
        assert isinstance(view, (MazeView, WaypointView))
        for hidden in ("phase", "mode", "prediction", "circuits", "circuit_toggles", "update"):
            assert not hasattr(view, hidden)
        with pytest.raises(AttributeError):
            view.phase = "dpcc"  # type: ignore[union-attr]
        with pytest.raises(ValueError):
            view.target_rad[0] = 1.0  # read-only geometry


@pytest.mark.parametrize("task_name", ["maze", "waypoints"])
def test_blind_user_gives_the_same_outputs_for_the_same_observations(task_name: str) -> None:
    # A user drives a DPCC session (automation moving the other joint, predictions in
    # play). A twin with the same seed, reading a separate copy of the task in TPC
    # phase through its read-only view, is fed the same observations: the angles it
    # sees, the joint it hears, the task state those angles produce. Its outputs are
    # identical: nothing of the controller, its mode or its predictions reaches it.
    task, clock, session = _session(task_name, "dpcc")
    user = SimulatedUser(task, RATE, UserModelConfig(seed=5))
    twin_task = load_task(task_name)
    twin_task.phase = "tpc"
    twin = SimulatedUser(view_of(twin_task), RATE, UserModelConfig(seed=5))
    engaged = 0
    for _ in range(2400):
        t = clock.now()
        seen = session.angles if session.scoring.last is None else session.scoring.last
        attended = session.state.attended
        inp = user.act(t, seen, attended)
        assert twin.act(t, seen.copy(), attended) == inp
        rec = session.step(inp)
        engaged += rec.dpcc_engaged
        twin_task.update(t, session.scoring.last)  # the same scene in front of the twin
        clock.advance(1 / RATE)
    assert engaged > 50  # the session really was assisted
    assert session.state.toggles > 3
    # The twin saw the same scene (toggles are counted by the session, not seen).
    assert {**twin_task.progress(), "toggles": 0} == {**task.progress(), "toggles": 0}


@pytest.mark.parametrize("delay_s", [0.1, 0.5])
def test_stable_at_short_and_long_delays(delay_s: float) -> None:
    # The crossover adaptation and the efference copy keep the loop stable: no
    # delay-driven oscillation (which showed as 100+ toggles and circuits past the
    # time limit at 0.35-0.45 s before).
    task, clock, session = _session("maze", "tpc")
    user = SimulatedUser(task, RATE, UserModelConfig(seed=1, reaction_delay_s=delay_s))
    while len(task.circuits) < 2 and clock.now() < 200.0:
        session.step(user.act(clock.now(), session.scoring.last if session.scoring.last is not None
                              else session.angles, session.state.attended))
        clock.advance(1 / RATE)
    assert len(task.circuits) == 2
    for c in task.circuits:
        assert c.time_s < 90.0 and c.toggles < 40


def test_motor_noise_grows_with_the_signal() -> None:
    # Harris & Wolpert (1998): sd proportional to the signal (no baseline here).
    cfg = UserModelConfig(noise_std=0.0, motor_noise_cv=0.2, noise_corr_s=0.05)
    rng = np.random.default_rng(0)
    sds = []
    for u in (0.2, 0.6):
        m = MotorNoise(cfg, 1 / RATE)
        out = np.array([m.apply(u, float(z), 1.0) for z in rng.standard_normal(20000)])
        sds.append(float(np.std(out - u)))
    assert sds[1] / sds[0] == pytest.approx(3.0, rel=0.1)
    m = MotorNoise(cfg, 1 / RATE)
    assert m.apply(0.0, 5.0, 1.0) == 0.0  # a resting muscle is quiet


def test_tremor_is_an_oscillation_at_its_frequency() -> None:
    cfg = UserModelConfig(noise_std=0.0, motor_noise_cv=0.0, tremor_amp=0.3, tremor_hz=6.0)
    m = MotorNoise(cfg, 1 / RATE)
    out = np.array([m.apply(0.5, 0.0, 1.0) for _ in range(300)]) - 0.5
    spec = np.abs(np.fft.rfft(out))
    freqs = np.fft.rfftfreq(out.size, 1 / RATE)
    assert freqs[int(np.argmax(spec))] == pytest.approx(6.0, abs=0.2)
    assert np.abs(out).max() == pytest.approx(0.3, abs=0.02)


def test_gain_falls_as_the_delay_grows() -> None:
    cfg = UserModelConfig()
    fast = intended_signal(0.02, cfg, 0.2, 1.0)
    slow = intended_signal(0.02, cfg, 0.4, 1.0)
    assert 0.0 < slow < fast <= 1.0
    assert slow == pytest.approx(0.02 / (cfg.closing_time_per_delay * 0.4 * cfg.speed_rad_s))
    assert intended_signal(-1.0, cfg, 0.2, 0.7) == -0.7  # saturates at the current peak effort
    assert intended_signal(1e-4, cfg, 0.2, 1.0) == cfg.min_signal  # never below a deliberate signal


def test_forward_model_extrapolates_own_commands_over_the_delay() -> None:
    fm = ForwardModel(speed_rad_s=0.2, gain=0.5, dt_s=1 / RATE)
    for i in range(30):  # 1 s of full signal on joint 1
        fm.record(i / RATE, 1, 1.0)
    d = fm.displacement(30 / RATE, 0.2, 2)
    assert d[0] == 0.0
    assert d[1] == pytest.approx(0.5 * 0.2 * 6 / RATE, rel=0.2)  # the last 0.2 s of commands, half believed


def test_double_and_failed_toggles() -> None:
    def toggles(cfg: UserModelConfig) -> tuple[list[bool], int]:
        task, clock, session = _session("waypoints", "tpc")
        user = SimulatedUser(task, RATE, cfg)
        tog = []
        for _ in range(2400):
            inp = user.act(clock.now(), session.angles, session.state.attended)
            tog.append(inp.toggle)
            session.step(inp)
            clock.advance(1 / RATE)
        return tog, len(task.circuits)

    base = dict(toggle_fail_prob=0.0, double_toggle_prob=0.0, seed=3)
    clean, _ = toggles(UserModelConfig(**base))  # type: ignore[arg-type]
    assert not any(a and b for a, b in zip(clean[:-1], clean[1:], strict=True))
    double, n = toggles(UserModelConfig(**{**base, "double_toggle_prob": 0.5}))  # type: ignore[arg-type]
    assert any(a and b for a, b in zip(double[:-1], double[1:], strict=True))  # toggled past the joint
    assert n >= 1  # and still gets round: the extra toggle is corrected
    _, n_fail = toggles(UserModelConfig(**{**base, "toggle_fail_prob": 0.4}))  # type: ignore[arg-type]
    assert n_fail >= 1


def test_attention_drifts_but_stays_bounded() -> None:
    task = load_task("maze")
    user = SimulatedUser(task, RATE, UserModelConfig(seed=2, attention_sd=0.5, attention_corr_s=10.0))
    q = task.start_rad.copy()
    att = []
    for i in range(9000):
        user.act(i / RATE, q, 0)
        att.append(math.log(user.attention))
    a = np.array(att)
    assert 0.3 < a.std() < 0.7  # the configured spread of the log
    assert np.corrcoef(a[:-30], a[30:])[0, 1] > 0.8  # slow: correlated over a second


def test_kept_gain_gives_the_same_signal_as_the_formula() -> None:
    from app.inputs.user.motor import Gain

    cfg = UserModelConfig()
    gain = Gain(cfg)
    rng = np.random.default_rng(1)
    for delay in (0.2, 0.2, 0.2333, 0.45, 0.2):  # kept, then changed, then back
        for err in rng.normal(0.0, 0.05, 50):
            peak = float(rng.uniform(0.3, 1.0))
            assert gain.signal(float(err), delay, peak) == intended_signal(float(err), cfg, delay, peak)


def test_forward_model_sums_each_joint_oldest_first_and_forgets_what_is_seen() -> None:
    fm = ForwardModel(speed_rad_s=0.2, gain=1.0, dt_s=0.1)
    for i, (j, u) in enumerate([(0, 0.5), (1, 0.25), (0, 0.125), (1, -1.0)]):
        fm.record(i * 0.1, j, u)
    fm.record(0.35, 0, 0.0)  # no command: nothing to remember
    assert fm.displacement(0.3, 1.0, 2) == pytest.approx([0.625 * 0.02, -0.75 * 0.02])
    fm.forget(0.3, 0.15)  # the arm seen now shows the commands before 0.15 s
    assert fm.displacement_of(0) == pytest.approx(0.125 * 0.02)
    assert fm.displacement_of(1) == pytest.approx(-1.0 * 0.02)
    assert fm.displacement_of(5) == 0.0
