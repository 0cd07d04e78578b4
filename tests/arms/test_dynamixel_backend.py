"""The direct Dynamixel backend against the protocol 1.0 bus emulator on a pty:
connect (ping, torque on), bulk/per-servo reads, sync-written commands, faults."""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Iterator

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from numpy.testing import assert_array_equal

from app.arms.base import BACKENDS, BackendError, make_backend
from app.arms.config import load_arm_config
from app.control.controller import UserInput
from app.emulators.harness import commanded_path
from app.emulators.mx_servo import ERR
from app.session.clock import RealClock
from app.session.session import Session
from app.tasks import load_task
from tests.waiting import wait_until

pytest.importorskip("serial", reason="the dynamixel backend needs pyserial")

from app.arms.dynamixel import DynamixelArm  # noqa: E402
from app.emulators.dynamixel_emulator import DynamixelBusEmulator  # noqa: E402

CFG = load_arm_config("bento_arm")
N = CFG.n_joints
M = CFG.limit_margin_ticks
LO = np.array([j.min_tick + M for j in CFG.joints])
HI = np.array([j.max_tick - M for j in CFG.joints])
START = {1: 1900, 2: 2100, 3: 2048, 4: 2000, 5: 2300}
START_T = np.array([START[i] for i in range(1, 6)])
TIMEOUT_S = 0.3
"""Bus time-out for the emulator: generous, so a loaded test machine does not fail a read."""


@pytest.fixture(params=["bulk", "per_servo"])
def rig(request: pytest.FixtureRequest) -> Iterator[tuple[DynamixelBusEmulator, DynamixelArm]]:
    emu = DynamixelBusEmulator(CFG, initial_ticks=START).start()
    arm = DynamixelArm(CFG, port=emu.path, read_mode=request.param, timeout_s=TIMEOUT_S)
    arm.connect()
    yield emu, arm
    arm.disconnect()
    emu.stop()


def test_registered_and_built_by_name() -> None:
    assert isinstance(make_backend("dynamixel", CFG, clock=RealClock(), port="/nonexistent"), DynamixelArm)
    assert "dynamixel" in BACKENDS


def test_a_missing_port_is_a_clear_connect_error() -> None:
    with pytest.raises(BackendError, match="cannot open /nonexistent"):
        DynamixelArm(CFG, port="/nonexistent").connect()


def test_a_missing_servo_is_named_at_connect() -> None:
    with DynamixelBusEmulator(CFG) as emu:
        emu.set_silent(4)
        with pytest.raises(BackendError, match=r"servo id\(s\) \[4\]"):
            DynamixelArm(CFG, port=emu.path, timeout_s=TIMEOUT_S).connect()
        assert not any(emu.torque().values())


def test_connect_switches_torque_on_holding_each_servo_where_it_is(rig) -> None:  # type: ignore[no-untyped-def]
    emu, arm = rig
    assert all(emu.torque().values())
    w = emu.sync_writes[0]
    assert [w.goal_ticks[i] for i in range(1, 6)] == START_T.tolist()
    assert min(w.speed_units.values()) >= 1
    time.sleep(0.05)  # an absence over the emulator's real time: nothing moves
    assert_array_equal(emu.positions_ticks(), START_T)  # nothing jumped


def test_disconnect_switches_torque_off() -> None:
    with DynamixelBusEmulator(CFG) as emu:
        arm = DynamixelArm(CFG, port=emu.path, timeout_s=TIMEOUT_S)
        arm.connect()
        arm.disconnect()
        arm.disconnect()  # idempotent
        wait_until(lambda: not any(emu.torque().values()), 1.0, "not any(emu.torque().values())")


def test_reads_position_speed_load_voltage_temperature(rig) -> None:  # type: ignore[no-untyped-def]
    emu, arm = rig
    r = arm.read()
    assert_array_equal(r.extra["position_ticks"], START_T)
    assert_array_equal(r.angles_rad, CFG.ticks_to_rad(START_T))
    assert_array_equal(r.extra["temperature_c"], 35)
    assert_array_equal(r.extra["voltage_v"], 12.0)


def test_velocity_moves_the_emulated_joint_at_that_speed(rig) -> None:  # type: ignore[no-untyped-def]
    emu, arm = rig
    q0 = emu.positions_rad()
    v = np.array([0.0, 0.25, 0.0, -0.4, 0.0])
    sends = []
    t0 = time.monotonic()
    while time.monotonic() - t0 < 0.6:
        arm.read()
        sends.append((time.monotonic(), arm.send(v)))
        time.sleep(1 / 30)  # a driver's 30 Hz command rate in real time: the speed under test
    moved = emu.positions_rad() - q0
    # The sent speed, for as long as commands kept coming (each reaches 0.15 s ahead).
    expected = commanded_path(sends, t0, time.monotonic(), arm.commander.horizon_s)
    assert abs(sends[-1][1][3]) == pytest.approx(0.4, rel=0.05)
    np.testing.assert_allclose(moved[[1, 3]], expected[[1, 3]], rtol=0.05, atol=2 * CFG.rad_per_tick)
    assert_array_equal(moved[[0, 2, 4]], 0.0)


def test_a_corrupted_answer_is_asked_again_and_counted(rig) -> None:  # type: ignore[no-untyped-def]
    emu, arm = rig
    emu.corrupt_next(1)  # servo 1's answer
    assert_array_equal(arm.read().extra["position_ticks"], START_T)
    assert arm.stats["bad_checksum"] == 1 and arm.stats["retries"] == 1


def test_a_servo_garbled_twice_is_a_read_fault(rig) -> None:  # type: ignore[no-untyped-def]
    emu, arm = rig
    emu.set_silent(2)
    emu.corrupt_next(1)  # servo 1's first answer; servo 2 says nothing at all
    with pytest.raises(BackendError, match=r"no valid answer from servo\(s\) \[2\]"):
        arm.read()
    assert arm.stats["retries"] == 2


def test_a_silent_servo_is_a_read_fault_that_leaves_torque_on(rig) -> None:  # type: ignore[no-untyped-def]
    emu, arm = rig
    emu.set_silent(3)
    with pytest.raises(BackendError, match=r"servo\(s\) \[3\]"):
        arm.read()
    assert arm.stats["timeouts"] >= 1
    assert all(emu.torque().values())
    emu.set_silent(3, False)
    arm.read()


@pytest.mark.parametrize("bits", [ERR["overload"], ERR["overheating"], ERR["voltage"]])
def test_a_hardware_error_switches_torque_off_and_latches(rig, bits: int) -> None:  # type: ignore[no-untyped-def]
    emu, arm = rig
    arm.read()
    emu.inject_error(2, bits)
    with pytest.raises(BackendError, match="servo 2"):
        arm.read()
    wait_until(lambda: not any(emu.torque().values()), 1.0, "not any(emu.torque().values())")
    assert arm.fault is not None
    with pytest.raises(BackendError, match="torque is off"):
        arm.send(np.zeros(N))


def test_a_temperature_above_the_arm_limit_is_a_hardware_fault() -> None:
    cfg = dataclasses.replace(CFG, max_temperature_c=70.0)  # the servos' own alarm is at 80 C
    with DynamixelBusEmulator(cfg) as emu:
        arm = DynamixelArm(cfg, port=emu.path, timeout_s=TIMEOUT_S)
        arm.connect()
        emu.set_temperature(5, 70)
        arm.read()
        emu.set_temperature(5, 71)
        with pytest.raises(BackendError, match="servo 5 at 71 C, above 70 C"):
            arm.read()
        wait_until(lambda: not any(emu.torque().values()), 1.0, "not any(emu.torque().values())")
        arm.disconnect()


def test_a_stale_reading_refuses_motion(rig) -> None:  # type: ignore[no-untyped-def]
    emu, arm = rig
    arm.read()
    time.sleep(arm.stale_timeout_s + 0.02)  # the backend's staleness timeout on the real clock is the subject
    with pytest.raises(BackendError, match="old"):
        arm.send(np.full(N, 0.1))


def test_session_latches_a_fault_on_a_hardware_error(rig) -> None:  # type: ignore[no-untyped-def]
    emu, arm = rig
    session = Session(arm, load_task("waypoints"), RealClock())
    for _ in range(3):
        assert session.step(UserInput(0.8, False)).fault is None
    emu.inject_error(1, ERR["overload"])
    rec = session.step(UserInput(0.8, False))
    assert rec.fault is not None and "overload" in rec.fault
    assert_array_equal(rec.command_rad_s, 0.0)
    wait_until(lambda: not any(emu.torque().values()), 1.0, "not any(emu.torque().values())")
    q = emu.positions_ticks()
    time.sleep(0.1)  # torque off: nothing moves for 0.1 s, an absence observed over real time
    assert_array_equal(emu.positions_ticks(), q)


velocity = st.one_of(st.floats(-3, 3), st.just(0.0), st.sampled_from([np.nan, np.inf, -np.inf, 1e-9]))


@settings(max_examples=30, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(st.lists(st.lists(velocity, min_size=N, max_size=N), min_size=1, max_size=15))
def test_no_sync_write_has_speed_zero_or_a_goal_outside_the_limits(
        rig, stream: list[list[float]]) -> None:  # type: ignore[no-untyped-def]
    emu, arm = rig
    n0 = len(emu.sync_writes)
    for v in stream:
        arm.read()
        arm.send(np.array(v))
    arm.hold()
    arm.read()  # a round trip: every earlier write has been handled
    writes = list(emu.sync_writes)[n0:]
    assert len(writes) == len(stream) + 1
    for w in writes:
        assert min(w.speed_units.values()) >= 1
        g = np.array([w.goal_ticks[i] for i in range(1, 6)])
        assert (g >= LO).all() and (g <= HI).all()
    assert emu.stats["zero_speed_writes"] == 0
