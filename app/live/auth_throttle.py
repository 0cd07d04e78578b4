"""Failed token attempts: counted per client and slowed down (shared by the API and the dashboard).

A *failed attempt* is a request or WebSocket that presented a credential (bearer
header, the token cookie, ``?token=``, the ``dpcc-token.*`` subprotocol) that was
wrong. A request with no credential at all is refused as before but is not an
attempt: a browser that has not opened the ``?token=`` URL yet is not guessing.

What happens to an attempt (decided here; see docs/deployment.md):

* **Slowed.** Every failed attempt is answered after ``delay_s`` (0.5 s), and the
  attempts of one client are answered one after another: a client gets at most
  ``1 / delay_s`` answers to wrong tokens per second however many connections it
  opens. More than ``max_waiting`` (8) of its attempts waiting at once: the rest
  get 429 at once. A right token is never delayed or refused, so a throttled
  address (or everyone behind one proxy) can always get in with the token.
* **Per client.** The client is the socket's peer address. Behind a reverse proxy
  on this machine every peer is loopback, so for a loopback peer the client is
  the peer plus the *last* ``X-Forwarded-For`` entry (or the last ``Forwarded:
  for=``): the address the nearest proxy saw, which a remote client cannot forge
  (nginx's ``$proxy_add_x_forwarded_for`` and Caddy append it). A non-loopback
  peer's own headers are ignored (they are its to forge).
* **Counted.** Totals and the clients with the most failures are in
  ``GET /api/metrics`` (``access``). At most ``max_clients`` (4096) clients are
  remembered, least recent first out.
"""

from __future__ import annotations

import asyncio
import threading
import time
from collections import OrderedDict
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any

__all__ = ["AccessStats", "client_key"]


def _last_forwarded_for(headers: Mapping[str, str]) -> str | None:
    xff = headers.get("x-forwarded-for")
    if xff:
        last = xff.split(",")[-1].strip()
        if last:
            return last
    fwd = headers.get("forwarded")
    if fwd:
        for pair in fwd.split(",")[-1].split(";"):
            key, _, value = pair.strip().partition("=")
            if key.lower() == "for" and value:
                return value.strip('"')
    return None


def client_key(client: Any, headers: Mapping[str, str], *, loopback: bool) -> str:
    """Who is attempting (see the module docstring): the peer, and behind a local proxy whom it saw."""
    peer = str(client[0]) if client else "?"
    if loopback:
        seen = _last_forwarded_for(headers)
        if seen:
            return f"{seen} via {peer}"
    return peer


@dataclass
class _Client:
    failures: int = 0
    waiting: int = 0
    last_s: float = 0.0
    next_free_s: float = 0.0
    """When this client's next failed attempt may be answered."""


@dataclass
class AccessStats:
    """Counts of refusals and the per-client throttle of failed token attempts (thread-safe:
    the API's event loop and viser's each call it)."""

    delay_s: float = 0.5
    max_waiting: int = 8
    max_clients: int = 4096
    clock: Callable[[], float] = time.monotonic
    refused: dict[int, int] = field(default_factory=dict)
    """Refusals by status (400 Host, 403 Origin, 401 token, 429 throttled)."""
    failed_attempts: int = 0
    throttled: int = 0
    """Attempts answered 429 because too many of the client's attempts were waiting."""
    _clients: OrderedDict[str, _Client] = field(default_factory=OrderedDict)
    _lock: threading.Lock = field(default_factory=threading.Lock)

    def count_refusal(self, status: int) -> int:
        """Count one refusal; the total so far (all statuses)."""
        with self._lock:
            self.refused[status] = self.refused.get(status, 0) + 1
            return sum(self.refused.values())

    def _reserve(self, key: str) -> float | None:
        """Book the client's next answer slot: seconds to wait, or None (too many waiting: 429)."""
        with self._lock:
            self.failed_attempts += 1
            c = self._clients.pop(key, None) or _Client()
            self._clients[key] = c  # most recent last
            while len(self._clients) > self.max_clients:
                self._clients.popitem(last=False)
            now = self.clock()
            c.failures += 1
            c.last_s = now
            if c.waiting >= self.max_waiting:
                self.throttled += 1
                return None
            start = max(now, c.next_free_s)
            c.next_free_s = start + self.delay_s
            c.waiting += 1
            return c.next_free_s - now

    def _release(self, key: str) -> None:
        with self._lock:
            c = self._clients.get(key)
            if c is not None and c.waiting > 0:
                c.waiting -= 1

    async def failed_attempt(self, key: str) -> bool:
        """Wait out this client's delay for a failed attempt; False if it must get 429 instead."""
        wait_s = self._reserve(key)
        if wait_s is None:
            return False
        try:
            await asyncio.sleep(wait_s)
        finally:
            self._release(key)
        return True

    def read(self, top: int = 10) -> dict[str, Any]:
        """What ``/api/metrics`` shows."""
        with self._lock:
            worst = sorted(self._clients.items(), key=lambda kv: kv[1].failures, reverse=True)[:top]
            now = self.clock()
            return {
                "refused": {str(k): v for k, v in sorted(self.refused.items())},
                "failed_token_attempts": self.failed_attempts,
                "throttled": self.throttled,
                "delay_s": self.delay_s,
                "clients": [{"client": k, "failed_attempts": c.failures, "last_failure_age_s": round(now - c.last_s, 3)}
                            for k, c in worst],
            }
