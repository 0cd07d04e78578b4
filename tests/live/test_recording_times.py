"""MCAP message times are the wall time each step ran, in every session of a process.

The loop's clock counts from the loop's start, so a second session (after a task
switch) has large ``t_s`` values; its log times must not be the recorder's start
plus that uptime (which stamped it into the future)."""

from __future__ import annotations

import time
from pathlib import Path

from app.live.loop import ControlLoop, LoopConfig
from app.session.recording import MCAP_FILE, read_mcap


class FakeClock:
    def __init__(self, t_s: float) -> None:
        self.t = t_s

    def now(self) -> float:
        return self.t


def test_two_sessions_in_one_process_are_stamped_when_they_ran(tmp_path: Path) -> None:
    dt = 1 / 30
    clock = FakeClock(5000.0)  # the loop has been up for 5000 s of its clock
    wall_start_ns = time.time_ns()
    loop = ControlLoop(LoopConfig(task="waypoints", record_dir=tmp_path), clock=clock, sleep=lambda s: None)
    for _ in range(30):
        loop.tick()
        clock.t += dt
    first = loop.recorder.folder  # type: ignore[union-attr]
    clock.t += 1000.0  # a while later, on the loop's clock
    loop.set_task("maze")
    second = loop.recorder.folder  # type: ignore[union-attr]
    for _ in range(30):
        loop.tick()
        clock.t += dt
    loop.stop()
    wall_end_ns = time.time_ns()
    assert first != second
    for folder in (first, second):
        steps, events, t_steps, t_events = read_mcap(folder / MCAP_FILE, log_times=True)
        assert len(steps) == 30 and len(t_steps) == 30
        # Every message lies within the test's wall-clock span (plus the 1 s the fake clock
        # moved during the 30 steps, which real time did not) ...
        slack_ns = int(30 * dt * 1e9) + 1
        assert all(wall_start_ns <= t <= wall_end_ns + slack_ns for t in t_steps + t_events), folder
        # ... and the steps are spaced by the clock's steps (dt), in order.
        gaps = [b - a for a, b in zip(t_steps, t_steps[1:], strict=False)]
        assert all(abs(g - dt * 1e9) < 1e3 for g in gaps)
        assert steps[0]["t_s"] >= 5000.0  # t_s inside the message stays the session clock's time
