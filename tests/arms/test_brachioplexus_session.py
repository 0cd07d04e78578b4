"""The whole live session (ControlLoop, simulated user, DPCC) on the brachIOplexus
emulator in real time: the emulated joints go where the session commands them."""

from __future__ import annotations

import time

import numpy as np
import pytest

from app.arms.config import load_arm_config
from app.emulators.brachioplexus_emulator import BrachIOplexusEmulator, free_udp_port
from app.emulators.harness import BackendRecorder, path_error, start_ticks
from app.live.loop import ControlLoop, LoopConfig
from app.tasks import load_task
from tests.waiting import poll_until

CFG = load_arm_config("bento_arm")
TICK = CFG.rad_per_tick
M = CFG.limit_margin_ticks
LO = np.array([j.min_tick + M for j in CFG.joints])
HI = np.array([j.max_tick - M for j in CFG.joints])


def allowance_ticks(sends: list[tuple[float, np.ndarray]], t: float, lag_s: float) -> float:
    """2 ticks, plus how far the fastest joint commanded around ``t`` moves in ``lag_s``."""
    recent = [np.abs(v).max() for ts, v in sends if t - lag_s - 0.1 <= ts <= t]
    return 2.0 + (max(recent) if recent else 0.0) * lag_s / TICK


DRIVE_TIMEOUT_S = 20.0
"""At most this long the simulated user drives the emulated arm (it is done once it has
driven the elbow 0.1 rad, over at least 120 ticks and 140 commands: about 4-5 s)."""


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
            loop.call(lambda: loop.session.set_control(loop.session.control.replace(mode="dpcc")))
            samples = []
            # The simulated user first holds the start waypoint for 3 s, then reacts and
            # drives the elbow 0.1 rad about 4.1 s in (seed 0, measured headless).
            elbow = CFG.index("elbow")

            def driven() -> bool:  # what the assertions below need, and no longer
                q = [a[elbow] for _, a in list(rec.reads)]
                return (len(q) > 1 and max(q) - min(q) > 0.1 and loop.timing().ticks >= 120
                        and len(emu.commands) >= 140)

            t_end = time.monotonic() + DRIVE_TIMEOUT_S
            while not driven() and time.monotonic() < t_end:
                time.sleep(0.1)  # one sample of the loop's view against the emulator's truth per 0.1 s
                snap = loop.snapshot
                age_s = loop.clock.now() - snap.t_s
                samples.append((time.monotonic(), age_s, emu.positions_rad(), np.array(snap.angles_all_rad)))
            snap = loop.snapshot
            timing = loop.timing()
            loop.call(lambda: loop.set_running(False))  # the user lets go: every joint holds
            def gap() -> np.ndarray:
                return np.abs(emu.positions_rad() - np.array(loop.snapshot.angles_all_rad))

            poll_until(lambda: gap().max() <= 1.0 * TICK, 0.4)  # held within 0.4 s (asserted below)
            settled = gap()
        finally:
            loop.stop()
        commands = list(emu.commands)

    assert snap.fault is None and snap.mode == "dpcc"
    assert timing.ticks >= 120
    err = np.array([np.abs(truth - seen).max() for _, _, truth, seen in samples]) / TICK
    allowed = [allowance_ticks(rec.sends, t, age + 0.03) for t, age, _, _ in samples]
    # The loop's view is the reading taken at its last tick: it lags the truth by what
    # the joints moved since (plus a state packet's age). At rest they agree exactly.
    assert np.median(err) <= 1.0 and (err <= allowed).all(), (err.max(), max(allowed))
    assert settled.max() <= 1.0 * TICK
    q = np.array([a for _, a in rec.reads])
    assert np.ptp(q[:, CFG.index("elbow")]) > 0.1  # the user really drove the arm
    # Over each second the joints follow the integral of what was sent within a few ticks.
    follow = path_error(rec.reads, rec.sends, horizon_s=1.0) / TICK
    assert follow.max() <= 6.0, follow.max()
    goals = np.array([c.goal_ticks for c in commands])
    speeds = np.array([c.speed_units for c in commands])
    assert len(commands) >= 140
    assert (speeds >= 1).all() and (goals >= LO).all() and (goals <= HI).all()
    # Joints the task does not use were held where they started, all along.
    unused = [i for i, j in enumerate(CFG.joints) if j.name not in ("shoulder", "elbow")]
    assert (goals[:, unused] == [start[CFG.joints[i].servo_id] for i in unused]).all()
