"""The control loop: deadline scheduling and timing statistics on a fake clock,
settings landing at step boundaries, deadman on external input."""

from __future__ import annotations

import threading

import numpy as np
import pytest

from app.live.loop import ControlLoop, LoopConfig
from app.live.settings import apply_settings


class FakeClock:
    """Time moves only when the loop sleeps (plus scripted lateness)."""

    def __init__(self) -> None:
        self.t = 0.0

    def now(self) -> float:
        return self.t


def _run_ticks(loop: ControlLoop, clock: FakeClock, n: int, extra_late: dict[int, float]) -> list[float]:
    """Run the loop's own scheduler for ``n`` ticks; return the tick start times.

    ``extra_late[i]``: tick ``i`` (1-based) takes this long to run.
    """
    starts: list[float] = []
    stop = threading.Event()

    def tick(hold: bool) -> None:
        starts.append(clock.t)
        if len(starts) >= n:
            stop.set()
        loop.tick(hold)
        clock.t += extra_late.get(len(starts), 0.0)  # this tick ran long

    loop.scheduler.run(tick, stop)
    return starts


def _loop(clock: FakeClock, overshoot: dict[int, float] | None = None, **kw) -> ControlLoop:  # type: ignore[no-untyped-def]
    """A loop on the fake clock; ``overshoot[i]``: the i-th sleep wakes this much late."""
    calls = [0]

    def sleep(dt: float) -> None:
        calls[0] += 1
        clock.t += dt + (overshoot or {}).get(calls[0], 0.0)

    return ControlLoop(LoopConfig(task="waypoints", **kw), clock=clock, sleep=sleep)


def test_ticks_stay_on_the_deadline_grid_without_drift() -> None:
    clock = FakeClock()
    loop = _loop(clock)
    starts = _run_ticks(loop, clock, 300, {})
    dt = 1 / 30
    np.testing.assert_allclose(np.diff(starts), dt, atol=1e-9)
    tm = loop.timing()
    assert tm.period_mean_ms == pytest.approx(1000 / 30, abs=1e-6)
    assert tm.lateness_p99_ms == pytest.approx(0.0, abs=1e-6)
    assert tm.overruns == 0
    assert tm.ticks == 300
    loop.stop()


def test_late_tick_is_not_followed_by_a_burst_and_is_counted() -> None:
    clock = FakeClock()
    loop = _loop(clock)
    dt = 1 / 30
    # Tick 10 (due at 9 dt) runs 3.5 periods long, to 12.5 dt: deadlines 10-12 are missed.
    starts = _run_ticks(loop, clock, 40, {10: 3.5 * dt})
    gaps = np.diff(starts)
    # No two ticks closer than a period (no catch-up burst) ...
    assert gaps.min() >= dt - 1e-9
    # ... and after the overrun the ticks are back on the original grid (no drift).
    phase = (np.array(starts[12:]) / dt) % 1.0
    np.testing.assert_allclose(np.minimum(phase, 1 - phase), 0.0, atol=1e-6)
    # They were skipped, not run late: the next tick is at 13 dt.
    assert loop.timing().overruns == 3
    assert starts[10] == pytest.approx(13 * dt)
    loop.stop()


def test_sleep_overshoot_shows_in_lateness_without_overruns() -> None:
    clock = FakeClock()
    dt = 1 / 30
    # Every 10th sleep wakes 20% of a period late (sleep overshoots on this VM).
    loop = _loop(clock, overshoot={i: 0.2 * dt for i in range(1, 200, 10)})
    _run_ticks(loop, clock, 200, {})
    tm = loop.timing()
    assert tm.overruns == 0
    assert tm.lateness_max_ms == pytest.approx(0.2 * dt * 1000, rel=1e-6)
    assert tm.lateness_p99_ms > 0
    # The late ticks are absorbed: the mean period stays at the grid's.
    assert tm.period_mean_ms == pytest.approx(1000 / 30, rel=1e-3)
    loop.stop()


def test_settings_change_lands_between_steps_and_atomically() -> None:
    loop = ControlLoop(LoopConfig(task="waypoints"))
    seen: list[tuple[str, float]] = []
    in_step = threading.Event()
    violations: list[str] = []
    orig_step = loop.session.step

    def step(inp):  # type: ignore[no-untyped-def]
        in_step.set()
        c = loop.session.control
        seen.append((c.mode, c.k))
        r = orig_step(inp)
        in_step.clear()
        return r

    loop.session.step = step  # type: ignore[method-assign]
    loop.start()
    try:
        def probe() -> None:
            if in_step.is_set():
                violations.append("command ran inside a step")

        for _ in range(5):
            loop.call(probe)
        k0 = loop.session.control.k
        apply_settings(loop, {"mode": "dpcc", "k": 0.07})
        # Two more step boundaries: the step between them ran with the new settings.
        loop.call(lambda: None)
        loop.call(lambda: None)
    finally:
        loop.stop()
    assert not violations
    assert ("tpc", k0) in seen and ("dpcc", 0.07) in seen
    # Never a half-applied change: new mode with old k or old mode with new k.
    assert ("dpcc", k0) not in seen and ("tpc", 0.07) not in seen


def test_external_input_deadman_holds_the_arm() -> None:
    clock = FakeClock()
    loop = _loop(clock, input_source="api")
    dt = 1 / 30
    joint = loop.session.state.attended
    q0 = loop.session.angles[joint]
    assert loop.post_input(1.0, False, "api")
    for _ in range(3):
        loop.tick()
        clock.t += dt
    q1 = loop.session.angles[joint]
    assert q1 > q0  # the input moves the attended joint
    # No new input: once it is older than the 200 ms timeout the arm holds.
    for _ in range(12):
        loop.tick()
        clock.t += dt
    held = loop.session.angles[joint]
    for _ in range(10):
        loop.tick()
        clock.t += dt
    assert loop.session.angles[joint] == held
    assert loop.snapshot.command_rad_s[joint] == 0.0
    # Input from a source that is not selected is refused.
    assert not loop.post_input(1.0, False, "browser")
    loop.stop()


def test_release_input_stops_a_streaming_client_at_once() -> None:
    clock = FakeClock()
    loop = _loop(clock, input_source="browser")
    loop.post_input(1.0, False, "browser")
    loop.tick()
    clock.t += 1 / 30
    loop.release_input("browser")
    rec = loop.tick()
    assert rec.signal == 0.0
    loop.stop()


@pytest.mark.filterwarnings("ignore::pytest.PytestUnhandledThreadExceptionWarning")  # the thread dies on purpose
def test_thread_alive_and_the_error_that_ended_it() -> None:
    loop = ControlLoop(LoopConfig(task="waypoints"))
    assert loop.alive  # never started: nothing has died
    assert not loop.thread_alive and loop.thread_error is None
    loop.start()
    try:
        assert loop.thread_alive
        loop.call(lambda: None)  # it steps
        assert loop.thread_error is None

        def boom(inp):  # type: ignore[no-untyped-def]
            raise RuntimeError("a bug in the step")

        loop.call(lambda: setattr(loop.session, "step", boom))
        thread = loop.thread
        if thread is not None:
            thread.join(timeout=5.0)
        assert not loop.thread_alive and not loop.alive  # died: the supervisor sees it
        assert isinstance(loop.thread_error, RuntimeError) and "a bug in the step" in str(loop.thread_error)
        # The arm was told to hold when the thread died.
        assert not np.any(loop.backend.velocity_rad_s)  # type: ignore[attr-defined]
    finally:
        loop.stop()
    assert loop.thread_error is not None  # stop() leaves the reason readable


def test_backend_switch_keeps_the_learner_and_starts_a_new_recording(tmp_path) -> None:  # type: ignore[no-untyped-def]
    clock = FakeClock()
    loop = _loop(clock, record_dir=tmp_path)
    for _ in range(40):
        loop.tick()
        clock.t += 1 / 30
    w = loop.session.td.w.copy()
    first = loop.recorder.folder  # type: ignore[union-attr]
    old_backend = loop.backend
    loop.set_backend("sim")
    assert loop.backend is not old_backend and loop.config.backend == "sim"
    np.testing.assert_array_equal(loop.session.td.w, w)
    assert loop.recorder is not None and loop.recorder.folder != first
    loop.tick()
    assert loop.session.fault is None
    loop.stop()
