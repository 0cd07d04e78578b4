"""The control loop behind the API with the access token set, as ``serve`` builds it (on a simulated clock)."""

from __future__ import annotations

import os
import time
import warnings
from pathlib import Path
from typing import Any, Callable, Iterator

import pytest

with warnings.catch_warnings():  # starlette prefers httpx2; httpx is what is installed
    warnings.filterwarnings("ignore", message="Using `httpx` with `starlette.testclient`")
    from fastapi.testclient import TestClient

from app.live.api import create_app
from app.live.auth_throttle import AccessStats
from app.core.clock import SimClock
from app.live.loop import ControlLoop, LoopConfig
from app.live.security import SecurityConfig, allowed_hosts_for, cookie_name_for
from tests.sim_loop import Stepper, sim_loop

TOKEN = "s3cret-token-for-tests-0123456789"
API_PORT = 8000
BASE_URL = f"http://127.0.0.1:{API_PORT}"
COOKIE = cookie_name_for(API_PORT)
LOOPBACK_CLIENT = ("127.0.0.1", 51000)
REMOTE_CLIENT = ("192.0.2.7", 51000)  # TEST-NET-1: a machine on the network


@pytest.fixture
def loop(tmp_path: Path) -> Iterator[ControlLoop]:
    """The loop on a simulated clock, no thread: a test steps it with ``step`` (tests/sim_loop.py);
    what the API sends it (``loop.call``) runs at once, as between two of its steps."""
    lp, _ = sim_loop(LoopConfig(task="waypoints", record_dir=None, auto_dpcc_after=None))
    yield lp
    lp.stop()


@pytest.fixture
def step(loop: ControlLoop) -> Stepper:
    """``step(n)``: ``n`` ticks of the loop on its simulated clock."""
    assert isinstance(loop.clock, SimClock)
    return Stepper(loop, loop.clock)


FAST_THROTTLE_S = 0.01
"""The failed-attempt delay in these tests (0.5 s by default: tests/security/test_throttle.py checks that)."""


@pytest.fixture
def security() -> SecurityConfig:
    return SecurityConfig(token=TOKEN, allowed_hosts=allowed_hosts_for("127.0.0.1", API_PORT), cookie_name=COOKIE,
                          stats=AccessStats(delay_s=FAST_THROTTLE_S))


@pytest.fixture
def make_client(loop: ControlLoop, tmp_path: Path, security: SecurityConfig) -> Iterator[Callable[..., TestClient]]:
    """``make_client(client=(host, port), security=..., **kw)``: a TestClient on the token-protected app."""
    clients: list[TestClient] = []

    def make(client: tuple[str, int] = REMOTE_CLIENT, security_config: SecurityConfig | None = security,
             **kw: Any) -> TestClient:
        app = create_app(loop, checkpoint_dir=tmp_path / "ckpt", security=security_config)
        c = TestClient(app, base_url=BASE_URL, client=client, **kw)
        c.__enter__()
        clients.append(c)
        return c

    yield make
    for c in clients:
        c.__exit__(None, None, None)


def idle_cores(sample_s: float = 1.0) -> float:
    """How many CPU cores were idle over ``sample_s`` (from /proc/stat; inf where unavailable).

    Timing assertions (loop period, overruns) measure the control loop only when the
    machine has a core to spare: on the 2-core VM a concurrent headless Chromium run
    takes both cores and every real-time loop misses deadlines, whatever its code."""

    def read() -> tuple[int, int]:
        with open("/proc/stat") as f:
            v = [int(x) for x in f.readline().split()[1:]]
        idle = v[3] + (v[4] if len(v) > 4 else 0)
        return idle, sum(v[:8])

    try:
        i0, t0 = read()
        time.sleep(sample_s)  # the CPU counters over sample_s of real time: a measurement, not a wait
        i1, t1 = read()
    except (OSError, ValueError, IndexError):
        return float("inf")
    return (os.cpu_count() or 1) * (i1 - i0) / max(1, t1 - t0)


MIN_IDLE_CORES = 1.0
"""Below this many idle cores before a timing test starts, its timing assertions are skipped
(its functional assertions still run and must pass)."""
