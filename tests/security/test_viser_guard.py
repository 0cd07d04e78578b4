"""``harden_viser``: a client's share request opens no tunnel; foreign Hosts, Origins and
token-less clients are closed with 1008 before viser reads from them.

The share request is sent the way viser's browser client sends it: a WebSocket with
the ``viser-v<version>`` subprotocol and a msgpack ``{"type": "ShareUrlRequest"}``.
The tunnel class is replaced by a recorder, so nothing ever leaves the machine.
"""

from __future__ import annotations

import logging
import socket
import time
from typing import Any, Iterator

import msgspec.msgpack
import pytest
import viser
import viser._viser
from websockets.exceptions import ConnectionClosed
from websockets.sync.client import ClientConnection, connect
from websockets.typing import Subprotocol

from app.live.auth_throttle import AccessStats
from app.live.viser_guard import guard_stats, harden_viser
from tests.waiting import poll_until

SUBPROTOCOL = Subprotocol(f"viser-v{viser.__version__}")
TOKEN = "t" * 20 + "-viser-guard-test"


class RecordingTunnel:
    """Stands in for viser's ViserTunnel: records construction, never connects."""

    created: list[tuple[str, int]] = []

    def __init__(self, share_domain: str, local_port: int) -> None:
        RecordingTunnel.created.append((share_domain, local_port))

    def get_status(self) -> str:
        return "failed"

    def get_url(self) -> None:
        return None

    def on_connect(self, cb: Any) -> Any:
        return cb

    def on_disconnect(self, cb: Any) -> Any:
        return cb

    def close(self) -> None:
        pass


@pytest.fixture
def tunnels(monkeypatch: pytest.MonkeyPatch) -> list[tuple[str, int]]:
    RecordingTunnel.created = []
    monkeypatch.setattr(viser._viser, "ViserTunnel", RecordingTunnel)
    return RecordingTunnel.created


@pytest.fixture
def server() -> Iterator[viser.ViserServer]:
    s = viser.ViserServer(host="127.0.0.1", port=0, verbose=False)
    yield s
    s.stop()


def _connect(port: int, *, host: str | None = None, origin: str | None = None, path: str = "/",
             headers: dict[str, str] | None = None) -> ClientConnection:
    """A viser client connection; ``host`` sets the Host header (the socket still goes to 127.0.0.1)."""
    sock = socket.create_connection(("127.0.0.1", port), timeout=5)
    uri = f"ws://{host or '127.0.0.1'}:{port}{path}"
    return connect(uri, sock=sock, subprotocols=[SUBPROTOCOL], origin=origin,  # type: ignore[arg-type]
                   additional_headers=headers, open_timeout=5, max_size=None)


def _share_request(ws: ClientConnection) -> None:
    try:
        ws.send(msgspec.msgpack.encode({"type": "ShareUrlRequest"}))
    except ConnectionClosed:  # a refused client may already be closed: the close code is checked after
        pass


def _closed_code(ws: ClientConnection, timeout_s: float = 5.0) -> int | None:
    """The close code if the server closes the connection, None if it keeps talking."""
    deadline = time.monotonic() + timeout_s
    try:
        while time.monotonic() < deadline:
            ws.recv(timeout=max(0.05, deadline - time.monotonic()))
            return None  # it sent us a message: we were let in
    except ConnectionClosed as e:
        return e.rcvd.code if e.rcvd is not None else -1
    except TimeoutError:
        return None
    return None


def _drained_close_code(ws: ClientConnection, timeout_s: float = 5.0) -> int | None:
    """Read whatever the server sent until it closes; the close code (None: still open)."""
    deadline = time.monotonic() + timeout_s
    try:
        while time.monotonic() < deadline:
            ws.recv(timeout=max(0.05, deadline - time.monotonic()))
    except ConnectionClosed as e:
        return e.rcvd.code if e.rcvd is not None else -1
    except TimeoutError:
        return None
    return None


def _wait(predicate: Any, timeout_s: float) -> bool:
    return poll_until(predicate, timeout_s, 0.02)


def test_without_the_guard_a_client_can_open_a_tunnel(server: viser.ViserServer,
                                                      tunnels: list[tuple[str, int]]) -> None:
    """The threat is real (and the recorder sees it): this is what harden_viser removes."""
    with _connect(server.get_port()) as ws:
        _share_request(ws)
        assert _wait(lambda: len(tunnels) > 0, 5.0)
    assert tunnels[0][0] == "share.viser.studio"


def test_hardened_server_refuses_share_requests_and_logs(server: viser.ViserServer, tunnels: list[tuple[str, int]],
                                                         caplog: pytest.LogCaptureFixture) -> None:
    harden_viser(server)
    caplog.set_level(logging.WARNING, logger="app.live.viser_guard")
    with _connect(server.get_port()) as ws:
        assert _closed_code(ws, 1.0) is None  # a legitimate same-origin client is let in
        for _ in range(3):
            _share_request(ws)
        assert _wait(lambda: guard_stats(server)["share_refusals"] >= 3, 5.0)
        ws.send(msgspec.msgpack.encode({"type": "ShareUrlDisconnect"}))  # harmless, handler gone
        # An absence over real time: viser dispatches handlers on its thread pool, so 0.5 s
        # for a share tunnel that must not open (nothing to wait for when nothing happens).
        time.sleep(0.5)
    assert tunnels == []
    assert server.request_share_url() is None  # a programmatic call is refused as well
    assert tunnels == []
    assert any("share-tunnel request" in r.getMessage() for r in caplog.records)


def test_hardening_twice_is_harmless(server: viser.ViserServer, tunnels: list[tuple[str, int]]) -> None:
    harden_viser(server)
    harden_viser(server)
    with _connect(server.get_port()) as ws:
        _share_request(ws)
        assert _wait(lambda: guard_stats(server)["share_refusals"] >= 1, 5.0)
    assert tunnels == []


@pytest.mark.parametrize("host, origin", [
    ("evil.example", None),                      # DNS rebinding: a foreign Host
    ("127.0.0.1", "http://evil.example"),        # another web site's page
    ("127.0.0.1", "null"),                       # sandboxed iframe / file: page
])
def test_foreign_host_or_origin_is_closed_1008(server: viser.ViserServer, tunnels: list[tuple[str, int]],
                                               host: str, origin: str | None) -> None:
    harden_viser(server)
    port = server.get_port()
    with _connect(port, host=host, origin=origin) as ws:
        _share_request(ws)  # even if it got this far, nothing may happen
        assert _closed_code(ws) == 1008
    with _connect(port, origin=f"http://127.0.0.1:{port}") as ws:  # viser's own page: fine
        assert _closed_code(ws, 1.0) is None
    assert tunnels == []
    assert guard_stats(server)["refused_connections"] >= 1


def test_with_a_token_only_clients_holding_it_get_in(server: viser.ViserServer) -> None:
    harden_viser(server, token=TOKEN, cookie_name="dpcc_token_8000")
    port = server.get_port()
    with _connect(port) as ws:
        assert _closed_code(ws) == 1008
    with _connect(port, headers={"Cookie": "dpcc_token_8000=wrong-token-wrong-token"}) as ws:
        assert _closed_code(ws) == 1008
    with _connect(port, path="/?token=nope") as ws:
        assert _closed_code(ws) == 1008
    with _connect(port, headers={"Cookie": f"other=1; dpcc_token_8000={TOKEN}"}) as ws:  # the API's cookie
        assert _closed_code(ws, 1.0) is None
    with _connect(port, path=f"/?token={TOKEN}") as ws:
        assert _closed_code(ws, 1.0) is None


def test_connections_opened_before_hardening_are_checked_too(server: viser.ViserServer) -> None:
    port = server.get_port()
    early = _connect(port)
    try:
        assert _wait(lambda: len(server._websock_server._live_connections) == 1, 5.0)
        harden_viser(server, token=TOKEN)
        assert _drained_close_code(early) == 1008
    finally:
        early.close()


def test_wrong_tokens_on_the_dashboard_count_with_the_apis(server: viser.ViserServer) -> None:
    """The dashboard shares the API's AccessStats: its failed attempts are slowed and counted there."""
    stats = AccessStats(delay_s=0.3)
    harden_viser(server, token=TOKEN, cookie_name="dpcc_token_8000", stats=stats)
    port = server.get_port()
    t0 = time.monotonic()
    with _connect(port, headers={"Cookie": "dpcc_token_8000=wrong-token-wrong-token",
                                 "X-Forwarded-For": "203.0.113.9"}) as ws:
        assert _closed_code(ws) == 1008
    assert time.monotonic() - t0 >= stats.delay_s
    with _connect(port) as ws:  # no token at all: refused, not an attempt
        assert _closed_code(ws) == 1008
    read = stats.read()
    assert read["failed_token_attempts"] == 1 and read["refused"] == {"401": 2}
    assert read["clients"][0]["client"] == "203.0.113.9 via 127.0.0.1"
