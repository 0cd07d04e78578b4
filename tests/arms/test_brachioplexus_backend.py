"""The brachIOplexus UDP backend against the emulator, over real loopback sockets:
state in, commands out, bad packets dropped and counted, silence is a fault."""

from __future__ import annotations

import time
from collections.abc import Iterator

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from numpy.testing import assert_array_equal

from app.arms.base import BACKENDS, BackendError, make_backend
from app.arms.brachioplexus import BrachIOplexusArm
from app.arms.config import load_arm_config
from app.arms.protocol_bento import ServoState, encode_state
from app.control.controller import UserInput
from app.emulators.brachioplexus_emulator import BrachIOplexusEmulator, free_udp_port
from app.emulators.harness import commanded_path
from app.session.clock import RealClock
from app.session.session import Session
from app.tasks import load_task
from tests.waiting import wait_until

CFG = load_arm_config("bento_arm")
N = CFG.n_joints
M = CFG.limit_margin_ticks
LO = np.array([j.min_tick + M for j in CFG.joints])
HI = np.array([j.max_tick - M for j in CFG.joints])
START = {1: 1900, 2: 2100, 3: 2048, 4: 2000, 5: 2300}


@pytest.fixture
def rig(request: pytest.FixtureRequest) -> Iterator[tuple[BrachIOplexusEmulator, BrachIOplexusArm]]:
    """An emulator and a connected backend on free ports; ``emulator_options`` via indirect params."""
    opts = getattr(request, "param", {})
    port = free_udp_port()
    emu = BrachIOplexusEmulator(CFG, command_port=0, state_port=port, initial_ticks=START, **opts).start()
    arm = BrachIOplexusArm(CFG, command_port=emu.command_port, state_port=port, connect_timeout_s=1.0)
    arm.connect()
    yield emu, arm
    arm.disconnect()
    emu.stop()


def test_registered_and_built_by_name() -> None:
    assert "brachioplexus" in BACKENDS
    b = make_backend("brachioplexus", CFG, clock=RealClock(), state_port=0)
    assert isinstance(b, BrachIOplexusArm)


def test_reads_the_emulated_servos(rig) -> None:  # type: ignore[no-untyped-def]
    emu, arm = rig
    r = arm.read()
    assert_array_equal(r.extra["position_ticks"], [START[i] for i in range(1, 6)])
    assert_array_equal(r.angles_rad, CFG.ticks_to_rad(np.array([START[i] for i in range(1, 6)])))
    assert_array_equal(r.extra["temperature_c"], 35)
    assert arm.stats["rx_valid"] >= 1


def test_connect_holds_every_joint_where_it_is(rig) -> None:  # type: ignore[no-untyped-def]
    emu, arm = rig
    wait_until(lambda: len(emu.commands) >= 1, 1.0, "len(emu.commands) >= 1")
    first = emu.commands[0]
    assert first.goal_ticks == tuple(START[i] for i in range(1, 6))
    assert min(first.speed_units) >= 1


def test_no_brachioplexus_is_a_clear_connect_error() -> None:
    arm = BrachIOplexusArm(CFG, command_port=free_udp_port(), state_port=free_udp_port(), connect_timeout_s=0.1)
    with pytest.raises(BackendError, match="no state"):
        arm.connect()


def test_a_taken_state_port_is_a_clear_connect_error(rig) -> None:  # type: ignore[no-untyped-def]
    emu, arm = rig
    other = BrachIOplexusArm(CFG, command_port=emu.command_port, state_port=arm.state_port)
    with pytest.raises(BackendError, match="another client"):
        other.connect()


def test_velocity_moves_the_emulated_joint_at_that_speed(rig) -> None:  # type: ignore[no-untyped-def]
    emu, arm = rig
    q0 = emu.positions_rad()
    v = np.array([0.3, -0.2, 0.0, 0.0, 0.0])
    sends = []
    t0 = time.monotonic()
    while time.monotonic() - t0 < 0.6:
        arm.read()
        sends.append((time.monotonic(), arm.send(v)))
        time.sleep(1 / 30)  # a driver's 30 Hz command rate in real time: the speed under test
    moved = emu.positions_rad() - q0
    # The sent speed, for as long as commands kept coming (each reaches 0.15 s ahead).
    expected = commanded_path(sends, t0, time.monotonic(), arm.commander.horizon_s)
    assert abs(sends[-1][1][0]) == pytest.approx(0.3, rel=0.05)
    np.testing.assert_allclose(moved[:2], expected[:2], rtol=0.05, atol=2 * CFG.rad_per_tick)
    assert_array_equal(moved[2:], 0.0)


def test_bad_packets_are_dropped_and_counted_and_the_state_stays_good(rig) -> None:  # type: ignore[no-untyped-def]
    emu, arm = rig
    good = arm.read().angles_rad
    crazy = [ServoState(i, 4000, 0, 0, 35, 0) for i in range(1, 6)]
    bad_checksum = bytearray(encode_state(crazy))
    bad_checksum[-1] ^= 0x55
    unknown = encode_state([*crazy, ServoState(9, 4000, 0, 0, 35, 0)])
    emu.set_silent(True)  # only the injected packets now
    # A state packet sent just before the silence may still be on its way (real UDP; no count
    # to wait for: packets sent before the backend's socket was bound never arrive).
    time.sleep(0.03)
    before = arm.stats
    for p in (b"\xff\xff", b"\x00\x00" + bytes(encode_state(crazy))[2:], bytes(bad_checksum),
              encode_state(crazy) + b"\x00", unknown):
        emu.send_raw(p)
    kinds = ("bad_short", "bad_header", "bad_checksum", "bad_length", "bad_id")
    wait_until(lambda: all(arm.stats.get(k, 0) > before.get(k, 0) for k in kinds), 1.0,
               lambda: f"every bad kind {kinds} counted: {arm.stats}")
    assert arm.stats["rx_valid"] == before["rx_valid"]
    emu.set_silent(False)
    wait_until(lambda: arm.stats["rx_valid"] > before["rx_valid"], 1.0, "arm.stats['rx_valid'] > before['rx_valid']")
    assert_array_equal(arm.read().angles_rad, good)


@pytest.mark.parametrize("rig", [{"corruption": 0.5, "state_loss": 0.3, "seed": 3}], indirect=True)
def test_a_lossy_corrupting_link_still_gives_only_true_readings(rig) -> None:  # type: ignore[no-untyped-def]
    emu, arm = rig
    truth = np.array([START[i] for i in range(1, 6)])
    for _ in range(40):
        assert_array_equal(arm.read().extra["position_ticks"], truth)
        time.sleep(0.01)  # 40 reads over 0.4 s of a lossy link in real time: the behaviour under test
    s = arm.stats
    assert sum(v for k, v in s.items() if k.startswith("bad_")) > 0
    assert emu.stats["states_lost"] > 0


def test_silence_is_a_fault_within_the_stale_timeout_and_recovers(rig) -> None:  # type: ignore[no-untyped-def]
    emu, arm = rig
    arm.read()
    emu.set_silent(True)
    time.sleep(arm.stale_timeout_s + 0.05)  # the backend's staleness timeout on the real clock is the subject
    with pytest.raises(BackendError, match="old"):
        arm.read()
    with pytest.raises(BackendError):
        arm.send(np.full(N, 0.1))
    n = len(emu.commands)
    arm.hold()  # a hold still goes out, to the last known positions
    wait_until(lambda: len(emu.commands) > n, 1.0, "len(emu.commands) > n")
    assert emu.commands[-1].goal_ticks == tuple(START[i] for i in range(1, 6))
    emu.set_silent(False)
    wait_until(lambda: _reads(arm), 1.0, "_reads(arm)")
    assert arm.stats["stale_reads"] >= 1


def _reads(arm: BrachIOplexusArm) -> bool:
    try:
        arm.read()
        return True
    except BackendError:
        return False


def test_a_hot_servo_is_a_fault(rig) -> None:  # type: ignore[no-untyped-def]
    emu, arm = rig
    emu.set_temperature(2, 81)
    wait_until(lambda: not _reads(arm), 1.0, "not _reads(arm)")
    with pytest.raises(BackendError, match="servo 2 at 81 C"):
        arm.read()


def test_session_latches_a_fault_and_holds_when_brachioplexus_goes_silent(rig) -> None:  # type: ignore[no-untyped-def]
    emu, arm = rig
    session = Session(arm, load_task("waypoints"), RealClock())
    for _ in range(5):
        assert session.step(UserInput(0.8, False)).fault is None
        time.sleep(1 / 30)  # the session's steps at 30 Hz against a real-time emulator
    emu.set_silent(True)
    time.sleep(arm.stale_timeout_s + 0.05)  # silence for longer than the staleness timeout: the subject
    n = len(emu.commands)
    rec = session.step(UserInput(0.8, False))
    assert rec.fault is not None and "read failed" in session.fault  # type: ignore[operator]
    assert_array_equal(rec.command_rad_s, 0.0)
    wait_until(lambda: len(emu.commands) > n, 1.0, "len(emu.commands) > n")
    hold = emu.commands[-1]
    assert hold.speed_units == (arm.commander.stop_speed_units,) * N
    # Safe state: the arm settles and stays put.
    time.sleep(0.3)  # the servos decelerate in the emulator's real time
    q = emu.positions_ticks()
    time.sleep(0.2)  # and then nothing moves for 0.2 s: an absence, observed over real time
    assert_array_equal(emu.positions_ticks(), q)


velocity = st.one_of(st.floats(-3, 3), st.just(0.0), st.sampled_from([np.nan, np.inf, -np.inf, 1e-9]))


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(st.lists(st.lists(velocity, min_size=N, max_size=N), min_size=1, max_size=15))
def test_no_command_the_emulator_receives_has_speed_zero_or_a_goal_outside_the_limits(
        rig, stream: list[list[float]]) -> None:  # type: ignore[no-untyped-def]
    emu, arm = rig
    n0 = len(emu.commands)
    for v in stream:
        arm.send(np.array(v))
    arm.hold()
    wait_until(lambda: len(emu.commands) >= n0 + len(stream) + 1, 1.0, "len(emu.commands) >= n0 + len(stream) + 1")
    for c in list(emu.commands)[n0:]:
        assert min(c.speed_units) >= 1
        assert (np.array(c.goal_ticks) >= LO).all() and (np.array(c.goal_ticks) <= HI).all()
    assert emu.stats["zero_speed_commands"] == 0


def test_the_emulator_receives_exactly_the_commanders_output() -> None:
    port = free_udp_port()
    with BrachIOplexusEmulator(CFG, command_port=0, state_port=port) as emu:
        arm = BrachIOplexusArm(CFG, command_port=emu.command_port, state_port=port)
        arm.connect()
        try:
            arm.send(np.array([0.2, 0, 0, 0, -0.5]))
            cmd = arm.last_command
            assert cmd is not None
            wait_until(lambda: len(emu.commands) >= 2, 1.0, "len(emu.commands) >= 2")
            got = emu.commands[-1]
            assert got.goal_ticks == tuple(cmd.goal_ticks) and got.speed_units == tuple(cmd.speed_units)
        finally:
            arm.disconnect()
