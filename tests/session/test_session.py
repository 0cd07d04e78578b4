"""Tests of the shared step function (app.session.session.Session)."""

from __future__ import annotations

import numpy as np
import pytest
from numpy.testing import assert_allclose, assert_array_equal

from app.arms.config import load_arm_config
from app.arms.sim import SimulatedArm
from app.control.controller import UserInput
from app.control.settings import ControlSettings
from app.inputs.simulated_user import SimulatedUser, UserModelConfig
from app.learning.features import FeatureConfig, FeatureVector
from app.learning.gvf import TrueOnlineTD
from app.learning.settings import LearnerSettings
from app.session.clock import SimClock
from app.session.session import Session, SessionEvent
from app.tasks import load_task

CFG = load_arm_config("bento_arm")
DT = 1 / 30


def make(task_name: str = "waypoints", mode: str = "tpc", *, learner: LearnerSettings = LearnerSettings(),
         k: float = 0.1, **arm_options):
    task = load_task(task_name)
    clock = SimClock()
    q0 = np.zeros(CFG.n_joints)
    q0[[CFG.index(j) for j in task.joints]] = task.start_rad
    arm = SimulatedArm(CFG, clock=clock, initial_rad=q0, **arm_options)
    arm.connect()
    session = Session(arm, task, clock, control=ControlSettings(mode=mode, k=k), learner=learner)
    sent: list[np.ndarray] = []
    send = arm.send

    def recording_send(v: np.ndarray) -> np.ndarray:
        sent.append(np.array(v, dtype=np.float64))
        return send(v)

    arm.send = recording_send  # type: ignore[method-assign]
    return session, arm, clock, sent


def drive(session: Session, clock: SimClock, user, steps: int):
    recs = []
    for _ in range(steps):
        inp = user(clock.now(), session) if callable(user) else user
        recs.append(session.step(inp))
        clock.advance(DT)
    return recs


def sim_user(session: Session, seed: int = 0):
    u = SimulatedUser(session.task, 30.0, UserModelConfig(seed=seed))
    return lambda t, s: u.act(t, s.angles, s.state.attended)


def test_step_order_prediction_is_learned_value_at_current_features() -> None:
    session, arm, clock, _ = make(mode="dpcc")
    recs = drive(session, clock, sim_user(session), 400)
    # An independent replica of steps 2-3: features of the angles, learn the
    # transition phi_{t-1} -> phi_t with cumulant (1 - gamma) theta_t, predict at phi_t.
    task = session.task
    fv = FeatureVector(task.lo_rad, task.hi_rad, FeatureConfig())
    gamma = np.array(session.learner_settings.gamma)
    n_active = fv.n_active_nominal
    td = TrueOnlineTD(fv.n_features, 2, 0.3 / n_active, 0.95, gamma,
                      np.tile(task.lo_rad / n_active, (fv.n_features, 1)))
    prev = None
    for rec in recs:
        active = fv(rec.angles_rad)
        p = td.predict(active) if prev is None else td.update(prev, (1 - gamma) * rec.angles_rad, active)
        prev = active
        assert_allclose(rec.prediction_rad, p, rtol=1e-10, atol=1e-12)
    assert_allclose(session.td.w, td.w, rtol=1e-9, atol=1e-12)
    # The prediction the controller used is the recorded one (Eq. 1 on unattended joints).
    engaged = [r for r in recs if r.dpcc_engaged]
    assert len(engaged) > 20
    for r in engaged:
        other = 1 - r.attended
        expected = np.clip((r.prediction_rad[other] - r.angles_rad[other]) * 30 * 0.1, -1.0, 1.0)
        assert r.requested_rad_s[other] == pytest.approx(expected)


def test_first_prediction_is_the_initial_minimum_angle() -> None:
    session, _, clock, _ = make()
    rec = session.step(UserInput())
    task = session.task
    # w0 = min angle / 101 (the nominal active count); hash collisions leave a few
    # less than 101 distinct active features, so the first prediction is just above.
    n_active = FeatureVector(task.lo_rad, task.hi_rad)(rec.angles_rad).size
    assert 95 <= n_active <= 101
    assert_allclose(rec.prediction_rad, task.lo_rad * n_active / 101)


def test_commands_stay_within_limits_even_with_wild_predictions() -> None:
    session, arm, clock, sent = make(mode="dpcc", k=1.0)
    rng = np.random.default_rng(0)
    session.td.w[...] = rng.normal(0.0, 1.0, session.td.w.shape)  # predictions of several rad
    lo, hi = session.lo_all, session.hi_all
    used = session.used

    def wild(t, s):
        return UserInput(float(rng.uniform(-3, 3)), bool(rng.random() < 0.03))

    recs = drive(session, clock, wild, 900)
    # It did ask for motion out of the range, which the safety filter refused.
    assert any(np.any((r.angles_rad + r.requested_rad_s * DT > hi[used]) | (r.angles_rad + r.requested_rad_s * DT < lo[used]))
               for r in recs)
    assert session.safety.clamped > 0
    for r in recs:
        assert np.all(np.abs(r.command_rad_s) <= CFG.speed_cap_rad_s[used] + 1e-12)
        assert np.all(r.angles_rad + r.command_rad_s * DT <= hi[used] + 1e-9)
        assert np.all(r.angles_rad + r.command_rad_s * DT >= lo[used] - 1e-9)
    for v in sent:
        assert np.all(np.abs(v) <= CFG.speed_cap_rad_s)
    assert np.all(arm.angles_rad >= lo - 1e-9) and np.all(arm.angles_rad <= hi + 1e-9)
    # The controlled joints are confined to the task's range inside the arm's limits.
    assert_allclose(lo[used], session.task.lo_rad)
    assert_allclose(hi[used], session.task.hi_rad)


def test_nan_reading_latches_fault_until_cleared() -> None:
    session, arm, clock, sent = make()
    drive(session, clock, UserInput(0.8), 5)
    assert session.fault is None and np.abs(arm.velocity_rad_s).max() > 0
    arm.faults.add("nan")
    rec = session.step(UserInput(0.8))
    clock.advance(DT)
    assert rec.fault == "non-finite joint reading"
    assert_array_equal(rec.command_rad_s, 0.0)
    assert_array_equal(sent[-1], 0.0)
    assert_array_equal(arm.velocity_rad_s, 0.0)
    arm.faults.discard("nan")  # the sensor recovers, the latch holds
    n_sent = len(sent)
    recs = drive(session, clock, UserInput(0.8), 10)
    assert all(r.fault == "non-finite joint reading" for r in recs)
    assert all(np.all(r.command_rad_s == 0.0) for r in recs)
    assert all(np.all(v == 0.0) for v in sent[n_sent:])
    assert_array_equal(arm.velocity_rad_s, 0.0)
    assert [e.kind for e in session.events].count("fault") == 1
    session.clear_fault()
    rec = session.step(UserInput(0.8))
    assert rec.fault is None
    assert rec.command_rad_s[0] == pytest.approx(0.8 * 0.2)


def test_nan_fault_from_the_start() -> None:
    session, arm, clock, sent = make(faults={"nan"})
    rec = session.step(UserInput(1.0))
    assert rec.fault is not None
    assert_array_equal(rec.command_rad_s, 0.0)
    assert sent and np.all(sent[-1] == 0.0)
    assert_array_equal(session.td.w, np.tile(session.task.lo_rad / 101, (2049, 1)))


def test_disconnect_latches_within_one_step() -> None:
    session, arm, clock, _ = make()
    drive(session, clock, UserInput(0.8), 3)
    arm.faults.add("disconnect")
    rec = session.step(UserInput(0.8))
    assert rec.fault is not None and rec.fault.startswith("read failed")
    assert_array_equal(rec.command_rad_s, 0.0)
    drive(session, clock, UserInput(0.8), 5)
    assert session.fault.startswith("read failed")
    faults = [e for e in session.events if e.kind == "fault"]
    assert len(faults) == 1 and faults[0].step == 3


def test_reading_far_outside_limits_is_a_fault() -> None:
    session, arm, clock, _ = make()
    arm.angles_rad[1] = 3.0
    rec = session.step(UserInput(0.5))
    assert rec.fault == "joint reading outside limits"
    assert_array_equal(rec.command_rad_s, 0.0)


def test_reading_with_the_wrong_number_of_joints_is_a_fault() -> None:
    session, arm, clock, sent = make()
    read = arm.read

    def short_read():
        r = read()
        return r._replace(angles_rad=r.angles_rad[:3])

    arm.read = short_read  # type: ignore[method-assign]
    rec = session.step(UserInput(0.5))
    assert rec.fault == "reading of 3 joints, expected 5"
    assert not sent or not np.any(sent[-1])  # nothing but hold reached the arm


def test_learning_off_leaves_weights_unchanged() -> None:
    session, arm, clock, _ = make(learner=LearnerSettings(learning=False))
    w0 = session.td.w.copy()
    drive(session, clock, sim_user(session), 300)
    assert np.abs(session.angles - session.task.start_rad).max() > 0.05  # the arm did move
    assert_array_equal(session.td.w, w0)
    session.set_learner(LearnerSettings(learning=True))
    drive(session, clock, sim_user(session), 30)
    assert not np.array_equal(session.td.w, w0)
    w1 = session.td.w.copy()
    session.set_learner(LearnerSettings(learning=False))
    drive(session, clock, UserInput(0.5), 30)
    assert_array_equal(session.td.w, w1)


def test_unused_joints_always_get_zero_command() -> None:
    session, arm, clock, sent = make(mode="dpcc")
    rng = np.random.default_rng(1)
    session.td.w[...] = rng.normal(0.0, 0.01, session.td.w.shape)
    recs = drive(session, clock, sim_user(session), 600)
    assert any(r.dpcc_engaged for r in recs)
    assert len(sent) >= 600
    unused = [i for i in range(CFG.n_joints) if i not in session.used]
    assert unused == [2, 3, 4]
    for v in sent:
        assert_array_equal(v[unused], 0.0)
    assert_allclose(arm.angles_rad[unused], 0.0)


def test_toggles_produce_session_events_with_joint_names() -> None:
    session, arm, clock, _ = make()
    rec = session.step(UserInput(0.0, toggle=True))
    clock.advance(DT)
    assert rec.toggle and rec.attended == 1
    assert_array_equal(rec.command_rad_s, 0.0)
    session.step(UserInput(0.0, toggle=True))
    toggles = [e for e in session.events if e.kind == "toggle"]
    assert [(e.detail, e.step) for e in toggles] == [("elbow", 0), ("shoulder", 1)]
    assert isinstance(toggles[0], SessionEvent) and toggles[0].t_s == 0.0
    assert session.state.toggles == 2


def test_toggles_are_counted_by_the_task_in_a_circuit() -> None:
    session, _, clock, _ = make()
    drive(session, clock, UserInput(), round(3.2 / DT))  # hold at waypoint 1: circuit starts
    assert session.task.in_circuit
    drive(session, clock, UserInput(0.0, toggle=True), 3)
    assert session.task.circuit_toggles == 3
    kinds = [e.detail for e in session.events if e.kind == "task"]
    assert kinds[:3] == ["reached", "held", "circuit_start"]


def test_record_fields() -> None:
    session, arm, clock, _ = make()
    recs = drive(session, clock, UserInput(0.5), 10)
    assert [r.step for r in recs] == list(range(10))
    assert_allclose([r.t_s for r in recs], np.arange(10) * DT)
    assert all(r.mode == "tpc" and r.signal == 0.5 and r.circuit == 0 for r in recs)
    assert_allclose(recs[-1].command_rad_s, [0.1, 0.0])
    assert session.last is recs[-1]


def test_set_control_switches_mode_and_dt() -> None:
    session, _, clock, _ = make()
    session.set_control(ControlSettings(mode="dpcc", rate_hz=60.0))
    assert session.safety.dt_s == pytest.approx(1 / 60)
    assert session.step(UserInput(0.5)).mode == "dpcc"
