"""Failed token attempts: counted per client, answered after a delay one at a time, in /api/metrics.

The client behind a local proxy is the address the proxy saw (the last
X-Forwarded-For entry); a remote peer's own X-Forwarded-For is ignored. A right
token is never delayed or refused.
"""

from __future__ import annotations

import asyncio
import time
from collections.abc import Callable
from typing import Any

from app.live.auth_throttle import AccessStats, client_key
from app.live.security import SecurityConfig, allowed_hosts_for
from tests.security.conftest import (
    API_PORT,
    COOKIE,
    LOOPBACK_CLIENT,
    REMOTE_CLIENT,
    TOKEN,
)

WRONG = {"Authorization": "Bearer wrong-token-wrong-token-wrong"}
BEARER = {"Authorization": f"Bearer {TOKEN}"}


def _cfg(stats: AccessStats) -> SecurityConfig:
    return SecurityConfig(token=TOKEN, allowed_hosts=allowed_hosts_for("127.0.0.1", API_PORT), cookie_name=COOKIE,
                          stats=stats)


class FakeClock:
    def __init__(self) -> None:
        self.t = 100.0

    def __call__(self) -> float:
        return self.t


def test_one_clients_attempts_are_answered_one_after_another() -> None:
    clock = FakeClock()
    stats = AccessStats(delay_s=0.5, max_waiting=3, clock=clock)
    assert [stats._reserve("a") for _ in range(3)] == [0.5, 1.0, 1.5]  # queued behind each other
    assert stats._reserve("b") == 0.5  # another client is not held up by a's
    assert stats._reserve("a") is None  # a has 3 waiting: the 4th gets 429 at once
    for _ in range(3):
        stats._release("a")
    clock.t += 10.0
    assert stats._reserve("a") == 0.5  # the queue drained: back to one delay
    r = stats.read()
    assert r["failed_token_attempts"] == 6 and r["throttled"] == 1
    assert r["clients"][0] == {"client": "a", "failed_attempts": 5, "last_failure_age_s": 0.0}


def test_the_delay_is_really_waited() -> None:
    stats = AccessStats(delay_s=0.2)

    async def three() -> float:
        t0 = time.monotonic()
        await asyncio.gather(*(stats.failed_attempt("a") for _ in range(3)))
        return time.monotonic() - t0

    assert asyncio.run(three()) >= 0.6  # one after another: 3 x 0.2 s at least


def test_only_remembers_so_many_clients() -> None:
    stats = AccessStats(max_clients=3, clock=FakeClock())
    for key in "abcde":
        stats._reserve(key)
    assert [c["client"] for c in stats.read()["clients"]] == ["c", "d", "e"]


def test_who_the_client_is() -> None:
    xff = {"x-forwarded-for": "198.51.100.1, 203.0.113.9"}
    assert client_key(("127.0.0.1", 5), xff, loopback=True) == "203.0.113.9 via 127.0.0.1"  # what the proxy saw
    assert client_key(("192.0.2.7", 5), xff, loopback=False) == "192.0.2.7"  # a remote peer's header is its own
    assert client_key(("127.0.0.1", 5), {"forwarded": 'for=198.51.100.2, for="[2001:db8::1]"'},
                      loopback=True) == "[2001:db8::1] via 127.0.0.1"
    assert client_key(("127.0.0.1", 5), {}, loopback=True) == "127.0.0.1"


def test_wrong_tokens_are_slowed_and_counted_and_the_right_one_is_not(loop: Any,
                                                                      make_client: Callable[..., Any]) -> None:
    stats = AccessStats()  # the default 0.5 s
    client = make_client(client=LOOPBACK_CLIENT, security_config=_cfg(stats))
    proxied = {"X-Forwarded-For": "203.0.113.9"}
    t0 = time.monotonic()
    assert client.post("/api/task/stop", headers={**WRONG, **proxied}).status_code == 401
    assert time.monotonic() - t0 >= stats.delay_s
    assert client.get("/api/state", headers={"Cookie": f"{COOKIE}=not-it-not-it-not-it"}).status_code == 401
    assert client.get("/api/state").status_code == 401  # no credential: refused, not an attempt
    before = stats.failed_attempts
    assert client.get("/api/state", headers=BEARER).status_code == 200
    assert stats.failed_attempts == before == 2
    metrics = client.get("/api/metrics", headers=BEARER).json()["access"]
    assert metrics["failed_token_attempts"] == 2
    assert metrics["refused"] == {"401": 3}
    assert {c["client"]: c["failed_attempts"] for c in metrics["clients"]} == {
        "203.0.113.9 via 127.0.0.1": 1, "127.0.0.1": 1}


def test_too_many_waiting_attempts_get_429(loop: Any, make_client: Callable[..., Any]) -> None:
    stats = AccessStats(delay_s=0.5, max_waiting=0)
    client = make_client(client=REMOTE_CLIENT, security_config=_cfg(stats))
    r = client.patch("/api/settings", json={"k": 0.5}, headers=WRONG)
    assert r.status_code == 429 and r.headers["retry-after"] == "1"
    assert client.patch("/api/settings", json={"k": 0.5}, headers=BEARER).status_code == 200  # never locked out
    with client.websocket_connect("ws://127.0.0.1:8000/api/ws/input?source=api&token=wrong-wrong-wrong-wrong") as ws:
        msg = ws.receive()
    assert msg["type"] == "websocket.close" and msg["code"] == 1008
    assert stats.read()["throttled"] == 2 and stats.read()["refused"] == {"429": 2}
