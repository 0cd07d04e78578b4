"""The whole live session (ControlLoop, simulated user, DPCC) on the Dynamixel bus
emulator over a pty in real time: the emulated joints go where the session commands."""

from __future__ import annotations

import numpy as np
import pytest

from app.emulators.harness import BackendRecorder, start_ticks
from app.live.loop import ControlLoop, LoopConfig
from app.tasks import load_task
from tests.live_drive import CFG, UNUSED, check_commands, check_drive, drive_then_let_go

pytest.importorskip("serial", reason="the dynamixel backend needs pyserial")

from app.emulators.dynamixel_emulator import DynamixelBusEmulator  # noqa: E402


@pytest.mark.slow
def test_session_drives_the_emulated_dynamixel_bus() -> None:
    start = start_ticks(CFG, load_task("waypoints"))
    with DynamixelBusEmulator(CFG, initial_ticks=start) as emu:
        loop = ControlLoop(LoopConfig(backend="dynamixel", task="waypoints", input_source="sim",
                                      backend_options={"port": emu.path, "timeout_s": 0.3}))
        rec = BackendRecorder(loop.backend)
        assert all(emu.torque().values())
        loop.start()
        try:
            drive = drive_then_let_go(loop, rec, emu.positions_rad, lambda: len(emu.sync_writes))
        finally:
            loop.stop()
        writes = list(emu.sync_writes)
        torque_after = emu.torque()

    check_drive(drive, rec)
    ids = [j.servo_id for j in CFG.joints]
    goals = np.array([[w.goal_ticks[i] for i in ids] for w in writes])
    speeds = np.array([[w.speed_units[i] for i in ids] for w in writes])
    check_commands(goals, speeds, [start[ids[i]] for i in UNUSED])
    assert not any(torque_after.values())  # stop() disconnects: torque off
