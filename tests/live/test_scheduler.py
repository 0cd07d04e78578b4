"""The scheduler's rule as a pure function, and its hold after repeated overruns."""

from __future__ import annotations

import threading

import pytest

from app.live.scheduler import Scheduler, TickStats, next_deadline

DT = 0.125  # exact in binary: the grid points below are exact


@pytest.mark.parametrize("now, expected", [
    (0.0625, (0.125, 0)),  # on time: the next grid point
    (0.125, (0.125, 0)),  # exactly at the deadline: still on time
    (0.126, (0.25, 1)),  # just past it: that deadline is skipped
    (0.4375, (0.5, 3)),  # 3 deadlines missed: the first grid point after now
    (0.5, (0.5, 3)),  # landing on a grid point: it is the next deadline
])
def test_next_deadline_stays_on_the_grid_and_skips_missed_ones(now: float, expected: tuple[float, int]) -> None:
    deadline, missed = next_deadline(now, DT, 0.0)
    assert missed == expected[1]
    assert deadline == pytest.approx(expected[0], abs=1e-12)
    assert deadline >= now  # never a deadline in the past: no burst to catch up


def test_next_deadline_does_not_drift_over_many_ticks() -> None:
    last = 0.0
    for _ in range(10000):
        last, missed = next_deadline(last, DT, last)  # ticks that take no time
        assert missed == 0
    assert last == pytest.approx(10000 * DT, rel=1e-12)


def test_stats_count_periods_lateness_and_overruns() -> None:
    st = TickStats(window=10)
    for t, late in [(0.0, 0.0), (0.1, 0.01), (0.2, -0.5), (0.35, 0.05)]:
        st.started(t, late)
    st.overruns = 2
    tm = st.timing(10.0)
    assert tm.ticks == 4 and tm.window == 3 and tm.overruns == 2
    assert tm.period_mean_ms == pytest.approx(1000 * 0.35 / 3)
    assert tm.lateness_max_ms == pytest.approx(50.0)  # early starts count as 0, not negative
    assert tm.lateness_mean_ms == pytest.approx(1000 * 0.06 / 4)


def test_repeated_overruns_hold_the_arm_until_a_tick_is_on_time() -> None:
    clock = type("C", (), {"t": 0.0, "now": lambda self: self.t})()
    holds: list[bool] = []
    alerts: list[int] = []
    stop = threading.Event()
    durations = [0.25] * 4 + [0.01] * 3  # 4 overrunning ticks, then quick ones

    def tick(hold: bool) -> None:
        holds.append(hold)
        clock.t += durations[len(holds) - 1]
        if len(holds) == len(durations):
            stop.set()

    def sleep(s: float) -> None:
        clock.t += s

    sched = Scheduler(clock, sleep, lambda: DT, overrun_hold_ticks=3, on_hold=lambda now, n: alerts.append(n))
    sched.run(tick, stop)
    # Ticks 1-3 overrun; from the 4th on the arm is held, and the alert fires once; the 5th
    # tick starts after an overrun too (held), the 6th follows an on-time one (not held).
    assert holds == [False, False, False, True, True, False, False]
    assert alerts == [3]
    assert sched.stats.overruns > 0 and sched.late_run == 0
