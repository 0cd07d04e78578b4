"""The control loop (simulated arm and user) behind a TestClient, on a simulated clock.

The loop runs no thread here: the test steps it (``step(n)``, ``run_until(pred)``)
through the loop's own scheduler (:mod:`tests.sim_loop`), with a sleep that advances
a :class:`SimClock`.
"""

from __future__ import annotations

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
from tests.sim_loop import Stepper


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
