"""The whole live session (ControlLoop, simulated user, DPCC) on the brachIOplexus
emulator in real time: the emulated joints go where the session commands them."""

from __future__ import annotations

import numpy as np
import pytest

from app.emulators.brachioplexus_emulator import BrachIOplexusEmulator, free_udp_port
from app.emulators.harness import BackendRecorder, start_ticks
from app.live.loop import ControlLoop, LoopConfig
from app.tasks import load_task
from tests.live_drive import CFG, UNUSED, check_commands, check_drive, drive_then_let_go


@pytest.mark.slow
@pytest.mark.exclusive  # real time on the whole machine: a state packet over 0.2 s old is a fault (tests/conftest.py)
def test_session_drives_the_emulated_arm_through_brachioplexus() -> None:
    start = start_ticks(CFG, load_task("waypoints"))
    port = free_udp_port()
    with BrachIOplexusEmulator(CFG, command_port=0, state_port=port, initial_ticks=start) as emu:
        loop = ControlLoop(LoopConfig(backend="brachioplexus", task="waypoints", input_source="sim",
                                      backend_options={"command_port": emu.command_port, "state_port": port}))
        rec = BackendRecorder(loop.backend)
        loop.start()
        try:
            drive = drive_then_let_go(loop, rec, emu.positions_rad, lambda: len(emu.commands))
        finally:
            loop.stop()
        commands = list(emu.commands)

    check_drive(drive, rec)
    goals = np.array([c.goal_ticks for c in commands])
    speeds = np.array([c.speed_units for c in commands])
    check_commands(goals, speeds, [start[CFG.joints[i].servo_id] for i in UNUSED])
