"""Close what viser 1.1 leaves open: the public share tunnel, foreign Hosts and Origins, no token.

viser has no authentication, checks neither Host nor Origin, and any connected
client may send ``ShareUrlRequest``: the server then opens a public tunnel
through ``share.viser.studio`` to this machine (hiding the share button does not
remove the handler). :func:`harden_viser` fixes all of it on a running server:

* the ``ShareUrlRequest`` / ``ShareUrlDisconnect`` handlers are removed from the
  websocket server's dispatch table and replaced by one that refuses and logs;
  ``server.request_share_url()`` is replaced on the instance by a refusal too
  (viser's handler looked the method up on the instance), and an already open
  tunnel is closed;
* every new dashboard WebSocket is checked before viser sees any message from it,
  with the same rules as the API (:func:`app.live.security.check_connection`):
  Host must be the bound host / localhost / 127.0.0.1 / [::1] with viser's port
  (DNS rebinding), Origin must be viser's own origin (another web site may not
  drive the dashboard's sliders), and when a token is given the browser's token
  cookie (set by the API page on the same host: cookies ignore ports),
  ``?token=``, ``Authorization: Bearer`` or the ``dpcc-token.*`` subprotocol.
  A refused connection is closed with 1008 before viser reads from it;
  connections opened before the call are checked the same way and closed.
  A wrong token is a failed attempt, counted and slowed per client together with
  the API's (the same :class:`app.live.auth_throttle.AccessStats`); the dashboard
  never hands out the token itself, so behind a proxy it is reached only by a
  browser that opened the API's ``?token=`` URL once (or sends the token).

viser internals used (1.1.1): ``ViserServer._websock_server`` (the infra
``WebsockServer``) with ``_incoming_handlers``, ``register_handler``,
``_client_connect_cb`` (callbacks run for each new connection before its
message consumer starts) and ``_live_connections`` (client id -> websockets
``ServerConnection``, whose ``request`` has the handshake's path and headers).
A viser without them is refused loudly (RuntimeError) rather than left open.
"""

from __future__ import annotations

import asyncio
import logging
import threading
from collections.abc import Iterable
from typing import Any

from app.live.auth_throttle import AccessStats, client_key
from app.live.security import (
    ConnectionVerdict,
    SecurityConfig,
    allowed_hosts_for,
    check_connection,
    is_loopback_client,
)

__all__ = ["guard_stats", "harden_viser"]

log = logging.getLogger(__name__)


_LOG_FIRST = 5


def _share_messages() -> tuple[type, type]:
    from viser import _messages

    return _messages.ShareUrlRequest, _messages.ShareUrlDisconnect


def harden_viser(server: Any, *, token: str | None = None, cookie_name: str = "dpcc_token",
                 allowed_hosts: Iterable[str] | None = None, stats: AccessStats | None = None) -> None:
    """Make ``server`` (a started :class:`viser.ViserServer`) refuse share tunnels and
    connections that do not belong (see the module docstring). Idempotent; a later
    call may add a token.

    Args:
        server: the viser server.
        token: access token (None: none required, Host and Origin still checked).
        cookie_name: the API's token cookie (``app.live.security.cookie_name_for(api_port)``).
        allowed_hosts: ``name:port`` Host values; default: the server's bound host,
            localhost, 127.0.0.1 and [::1] with its port.
        stats: where refusals and failed token attempts are counted and throttled
            (``serve`` passes the API's, so both count together); default: the
            guard's own.
    """
    ws = getattr(server, "_websock_server", None)
    needed = ("_incoming_handlers", "register_handler", "_client_connect_cb", "_live_connections")
    if ws is None or not all(hasattr(ws, a) for a in needed):
        raise RuntimeError("harden_viser: this viser version has no known share-handler/connection hooks; "
                           "refusing to run it unguarded (check viser's version)")
    share_request, share_disconnect = _share_messages()
    state = getattr(server, "_dpcc_guard", None)
    if state is None:
        state = {"share_refusals": 0, "refused_connections": 0, "lock": threading.Lock()}
        server._dpcc_guard = state

    # 1. No share tunnel, whoever asks.
    def refuse_message(client_id: Any, message: Any) -> None:
        with state["lock"]:
            state["share_refusals"] += 1
            n = state["share_refusals"]
        if n <= _LOG_FIRST or n % 100 == 0:
            log.warning("viser: refused a public share-tunnel request from client %s (%d so far)", client_id, n)

    def refuse_call(*args: Any, **kwargs: Any) -> None:
        with state["lock"]:
            state["share_refusals"] += 1
        log.warning("viser: request_share_url() refused: the dashboard must not be shared publicly")

    ws._incoming_handlers.pop(share_request, None)
    ws._incoming_handlers.pop(share_disconnect, None)
    ws.register_handler(share_request, refuse_message)
    server.request_share_url = refuse_call
    tunnel = getattr(server, "_share_tunnel", None)
    if tunnel is not None:
        try:
            tunnel.close()
        finally:
            server._share_tunnel = None
        log.warning("viser: closed an open share tunnel")

    # 2. Host / Origin / token for every dashboard WebSocket.
    if allowed_hosts is None:
        allowed_hosts = allowed_hosts_for(str(getattr(ws, "_host", "127.0.0.1")), int(server.get_port()))
    if stats is None:
        stats = state.get("stats") or AccessStats()
    state["stats"] = stats
    cfg = SecurityConfig(token=token, allowed_hosts=frozenset(allowed_hosts), cookie_name=cookie_name,
                         open_paths=frozenset(), entry_paths=frozenset(), open_pages=frozenset(), open_prefixes=(),
                         stats=stats)
    state["config"] = cfg

    def verdict_for(connection: Any) -> tuple[ConnectionVerdict, dict[str, str]]:
        request = getattr(connection, "request", None)
        if request is None:
            return ConnectionVerdict(400, "no handshake request"), {}
        path, _, query = str(request.path).partition("?")
        headers: dict[str, str] = {}
        for k, v in request.headers.raw_items():
            name = k.lower()
            headers[name] = headers[name] + ("; " if name == "cookie" else ", ") + v if name in headers else v
        v = check_connection(state["config"], method="GET", path=path, query=query, headers=headers,
                             client=getattr(connection, "remote_address", None), websocket=True)
        return v, headers

    async def close(client_id: Any, connection: Any, verdict: ConnectionVerdict, headers: dict[str, str]) -> None:
        config: SecurityConfig = state["config"]
        reason = verdict.reason
        peer = getattr(connection, "remote_address", None)
        if verdict.failed_attempt:
            key = client_key(peer, headers, loopback=is_loopback_client(peer))
            if not await config.stats.failed_attempt(key):
                verdict = ConnectionVerdict(429, "too many failed token attempts from this client at once")
                reason = verdict.reason
        config.stats.count_refusal(verdict.status)
        with state["lock"]:
            state["refused_connections"] += 1
        log.warning("viser: refused dashboard connection %s from %s: %s", client_id, peer or "?", reason)
        try:
            await connection.close(1008, reason[:120])
        except Exception:  # already gone
            pass

    async def gate(conn: Any) -> None:
        connection = ws._live_connections.get(conn.client_id)
        if connection is None:
            return
        verdict, headers = verdict_for(connection)
        if not verdict.ok:
            await close(conn.client_id, connection, verdict, headers)

    if not state.get("gate_installed"):
        ws._client_connect_cb.insert(0, gate)  # before viser's own: it must not build GUI for a refused client
        state["gate_installed"] = True

    async def sweep() -> None:
        for client_id, connection in list(ws._live_connections.items()):
            verdict, headers = verdict_for(connection)
            if not verdict.ok:
                await close(client_id, connection, verdict, headers)

    event_loop = getattr(ws, "_background_event_loop", None) or getattr(server, "_event_loop", None)
    if event_loop is not None and ws._live_connections:
        try:
            running = asyncio.get_running_loop()
        except RuntimeError:
            running = None
        if running is not None and running is event_loop:
            running.create_task(sweep())
        else:
            asyncio.run_coroutine_threadsafe(sweep(), event_loop).result(timeout=15.0)


def guard_stats(server: Any) -> dict[str, int]:
    """Share requests and connections refused so far on ``server``."""
    state = getattr(server, "_dpcc_guard", None) or {}
    return {"share_refusals": int(state.get("share_refusals", 0)),
            "refused_connections": int(state.get("refused_connections", 0))}
