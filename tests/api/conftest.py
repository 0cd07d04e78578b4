"""The control loop (simulated arm and user) behind a TestClient, on a simulated clock.

The loop runs no thread here: the test steps it (``step(n)``, ``run_until(pred)``)
through the loop's own scheduler, with a sleep that advances a :class:`SimClock`.
Time on the loop's clock passes only when the test says so, so deadman timeouts,
holds and step counts are exact and nothing waits on a real 30 Hz thread. Requests
that send work to the loop (``loop.call``) run it at once, between two of the test's
steps, as the loop thread would between two of its own.
"""

from __future__ import annotations

import threading
import warnings
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import pytest

with warnings.catch_warnings():  # starlette prefers httpx2; httpx is what is installed
    warnings.filterwarnings("ignore", message="Using `httpx` with `starlette.testclient`")
    from fastapi.testclient import TestClient

from app.core.clock import SimClock
from app.live.api import create_app
from app.live.loop import ControlLoop, LoopConfig


class Stepper:
    """Runs the loop's scheduler on its simulated clock for a given number of ticks."""

    def __init__(self, loop: ControlLoop, clock: SimClock) -> None:
        self.loop = loop
        self.clock = clock

    @property
    def dt_s(self) -> float:
        return 1.0 / self.loop.session.control.rate_hz

    def __call__(self, n: int = 1) -> None:
        """``n`` ticks, one period apart (then the clock is at the next deadline)."""
        if n <= 0:
            return
        stop = threading.Event()
        done = [0]

        def tick(hold: bool) -> None:
            self.loop.tick(hold=hold)
            done[0] += 1
            if done[0] >= n:
                stop.set()

        self.loop.scheduler.run(tick, stop)
        self.clock.advance(self.dt_s)  # the ticks took no simulated time: on to the next deadline

    def seconds(self, s: float) -> None:
        """Ticks for ``s`` seconds of the loop's clock."""
        self(round(s / self.dt_s))

    def until(self, predicate: Callable[[], Any], max_s: float = 10.0) -> Any:
        """Step one tick at a time until ``predicate()`` is truthy (checked before each
        tick); fail after ``max_s`` seconds of the loop's clock."""
        for _ in range(round(max_s / self.dt_s) + 1):
            v = predicate()
            if v:
                return v
            self(1)
        raise AssertionError(f"condition not met within {max_s} s of loop time")


@pytest.fixture
def clock() -> SimClock:
    return SimClock()


@pytest.fixture
def loop(tmp_path: Path, clock: SimClock) -> Iterator[ControlLoop]:
    lp = ControlLoop(LoopConfig(task="waypoints", record_dir=tmp_path / "rec"), clock=clock, sleep=clock.advance)
    yield lp
    lp.stop()


@pytest.fixture
def step(loop: ControlLoop, clock: SimClock) -> Stepper:
    """``step(n)`` ticks, ``step.seconds(s)``, ``step.until(predicate, max_s)``."""
    return Stepper(loop, clock)


@pytest.fixture
def run_until(step: Stepper) -> Callable[..., Any]:
    """``run_until(predicate, max_s=10.0)``: step the loop until truthy, fail after ``max_s`` loop seconds."""
    return step.until


@pytest.fixture
def client(loop: ControlLoop, tmp_path: Path) -> Iterator[TestClient]:
    with TestClient(create_app(loop, checkpoint_dir=tmp_path / "ckpt")) as c:
        yield c
