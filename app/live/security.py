"""Who may talk to the live system: access token, loopback cookie, Host and Origin checks.

The rules (``python -m app serve`` applies them to the API; :mod:`app.live.viser_guard`
applies the same checks to the viser dashboard's WebSocket):

* **Bind address.** Both servers bind ``127.0.0.1`` by default. Binding any other
  address needs an access token: ``--token`` / ``DPCC_TOKEN``, or else one is read
  from ``--token-file`` (default ``runs/token``) if that file exists and is private,
  or generated (``secrets.token_urlsafe(32)``), stored there with mode 0600 and
  printed once. On loopback without ``--token`` no token is required: everyone
  who can open a connection to 127.0.0.1 is a user of this machine.
* **Token.** When a token is set, every request needs it except ``GET /api/health``,
  the entry pages (``/`` and the static files of the input page) and CORS-free
  preflights: ``Authorization: Bearer <token>``, or the cookie below; WebSockets
  may also give ``?token=<token>`` or offer the subprotocol ``dpcc-token.<token>``.
  Comparison is constant-time (:func:`hmac.compare_digest`). Failures: HTTP 401
  (``WWW-Authenticate: Bearer``); WebSockets are accepted and closed at once with
  code 1008 and a reason, so a page can tell "refused" from "server down".
* **Browser cookie.** A browser on this machine never needs to type the token: a
  GET of an entry page (``/``, ``/static/index.html``, ``/docs``, ``/redoc``)
  that is *plainly local* (:func:`may_issue_cookie`: a loopback client address,
  a loopback name in Host, no proxy header such as ``Forwarded``,
  ``X-Forwarded-For``, ``X-Real-IP`` or ``Via``, and not HTTP/1.0, which nginx
  uses to reach its upstream by default) sets the cookie ``dpcc_token_<api
  port>`` (HttpOnly, SameSite=Strict, Path=/; Secure over HTTPS) holding the
  token. Anyone else, including every browser behind a reverse proxy on this
  machine, opens the printed ``http://host:port/?token=...`` once, which sets the
  same cookie and redirects to the page without the token in the address bar.
  The browser then sends the cookie itself with every same-origin ``fetch`` and
  WebSocket, and (cookies ignore ports) with the viser dashboard's WebSocket on
  the same host. Consequences to know: the token keeps the *network* out, not
  other users of this machine (any local process can fetch ``/`` over
  loopback); and a proxy that hides itself (no forwarding header, HTTP/1.1,
  ``Host`` rewritten to 127.0.0.1) cannot be told from a local browser: put the
  proxy in front as docs/deployment.md shows.
* **Failed token attempts** are counted per client and slowed down
  (:mod:`app.live.auth_throttle`); ``GET /api/metrics`` shows them.
* **Host header** (DNS rebinding): only the bound host, ``localhost``,
  ``127.0.0.1`` and ``[::1]`` with the server's port, plus any ``--allowed-host``
  (a wildcard bind adds this machine's names and addresses) -> else 400.
* **Origin** (cross-site request forgery, cross-site WebSocket hijacking): a
  state-changing request (any method but GET/HEAD/OPTIONS) or a WebSocket whose
  ``Origin`` is not the server's own origin is refused (403 / close 1008), also
  on loopback without a token: otherwise any web page the user visits could
  POST to ``http://127.0.0.1:8000/api/task/start`` or open ``/api/ws/input``.
  Requests without ``Origin`` (curl, scripts) are not browser-forged and pass.
* **CORS** is closed: there is no CORS middleware, so no response carries
  ``Access-Control-Allow-Origin`` and browsers keep other origins from reading
  anything.

Here: the per-connection verdict (:func:`check_connection`) and the ASGI middleware
that applies it. The token itself (constant-time match, the private token file,
:func:`resolve_token`) is :mod:`app.live.tokens`; addresses, Host and proxy headers
are :mod:`app.live.addresses`; both are re-exported from here.
"""

from __future__ import annotations

import json
import logging
from collections.abc import Awaitable, Callable, Mapping
from dataclasses import dataclass, field
from typing import Any
from urllib.parse import parse_qsl, urlencode, urlsplit

from starlette.requests import cookie_parser

from app.live.addresses import (
    PROXY_HEADERS,
    allowed_hosts_for,
    forwarded_proto,
    is_loopback_client,
    is_loopback_host,
    is_proxied,
    is_secure,
    may_issue_cookie,
    normalise_host,
)
from app.live.auth_throttle import AccessStats, client_key
from app.live.tokens import MIN_TOKEN_CHARS, read_token_file, resolve_token, token_matches, write_token_file

__all__ = [
    "MIN_TOKEN_CHARS",
    "PROXY_HEADERS",
    "TOKEN_SUBPROTOCOL_PREFIX",
    "ConnectionVerdict",
    "SecurityConfig",
    "SecurityMiddleware",
    "allowed_hosts_for",
    "check_connection",
    "cookie_name_for",
    "forwarded_proto",
    "is_loopback_client",
    "is_loopback_host",
    "is_proxied",
    "may_issue_cookie",
    "normalise_host",
    "read_token_file",
    "resolve_token",
    "token_matches",
    "write_token_file",
]

log = logging.getLogger(__name__)

TOKEN_SUBPROTOCOL_PREFIX = "dpcc-token."
OPEN_PATHS = frozenset({"/api/health", "/favicon.ico"})
"""Answered without a token (health is what monitors and the page's first probe read)."""
ENTRY_PATHS = frozenset({"/", "/static/index.html", "/docs", "/redoc"})
"""Pages a browser opens: a loopback GET here sets the token cookie; ``?token=`` here sets it too."""
OPEN_PAGES = frozenset({"/"})
OPEN_PREFIXES = ("/static/",)
"""The input page's own files (no data in them) load without a token."""
SAFE_METHODS = frozenset({"GET", "HEAD", "OPTIONS"})
_ASGI = Callable[[dict[str, Any], Callable[[], Awaitable[dict[str, Any]]],
                  Callable[[dict[str, Any]], Awaitable[None]]], Awaitable[None]]


def cookie_name_for(api_port: int | None) -> str:
    """Cookies ignore ports: the name carries the API port so two servers on one host do not clash."""
    return "dpcc_token" if not api_port else f"dpcc_token_{api_port}"


# -- the per-connection verdict ------------------------------------------------------------------
@dataclass(frozen=True)
class SecurityConfig:
    """What :class:`SecurityMiddleware` (and the viser guard) enforce.

    ``SecurityConfig()`` (no token, no Host list) still refuses cross-origin
    state changes and WebSockets; ``serve`` always passes the Host list too.
    """

    token: str | None = None
    """None: no token required (loopback only)."""
    allowed_hosts: frozenset[str] | None = None
    """``name:port`` values accepted in the Host header; None: any (in-process tests)."""
    cookie_name: str = "dpcc_token"
    open_paths: frozenset[str] = OPEN_PATHS
    entry_paths: frozenset[str] = ENTRY_PATHS
    open_pages: frozenset[str] = OPEN_PAGES
    open_prefixes: tuple[str, ...] = OPEN_PREFIXES
    stats: AccessStats = field(default_factory=AccessStats, compare=False)
    """Refusals and the failed-attempt throttle (shared with the dashboard's guard; in /api/metrics)."""


@dataclass(frozen=True)
class ConnectionVerdict:
    status: int
    """200: pass; 400: bad Host; 403: cross-origin; 401: no or wrong token."""
    reason: str = ""
    failed_attempt: bool = False
    """401 because a credential was presented and was wrong (counted and slowed per client)."""
    subprotocol: str | None = None
    """The ``dpcc-token.*`` subprotocol that carried the token (to echo on accept)."""
    via_query: bool = False
    """The token came in ``?token=`` (entry pages then redirect without it)."""

    @property
    def ok(self) -> bool:
        return self.status == 200


def _cookies(headers: Mapping[str, str]) -> dict[str, str]:
    """Cookies as browsers send them. (Not ``http.cookies.SimpleCookie``: one odd cookie of
    another local app, e.g. a JSON value, makes it drop every cookie of the header.)"""
    raw = headers.get("cookie")
    return cookie_parser(raw) if raw else {}


def _bearer(headers: Mapping[str, str]) -> str | None:
    auth = headers.get("authorization", "")
    scheme, _, value = auth.partition(" ")
    return value.strip() if scheme.lower() == "bearer" and value.strip() else None


def _origin_ok(origin: str, host_norm: str | None, secure: bool) -> bool:
    """``origin`` is this server's own origin (same scheme, host and port)."""
    if origin == "null" or host_norm is None:
        return False
    try:
        parts = urlsplit(origin)
    except ValueError:
        return False
    if parts.scheme != ("https" if secure else "http") or parts.path not in ("", "/") or parts.query:
        return False
    o = normalise_host(parts.netloc, 443 if parts.scheme == "https" else 80)
    return o is not None and o == host_norm


def check_connection(cfg: SecurityConfig, *, method: str, path: str, query: str, headers: Mapping[str, str],
                     client: Any, websocket: bool, scheme: str = "http",
                     http_version: str | None = None) -> ConnectionVerdict:
    """The verdict for one HTTP request or WebSocket handshake (``headers``: lower-case names;
    ``scheme``: the ASGI scope's, http/https/ws/wss; ``http_version``: the scope's)."""
    secure = is_secure(scheme, headers)
    host_raw = headers.get("host", "")
    host_norm = normalise_host(host_raw, 443 if secure else 80) if host_raw else None
    if cfg.allowed_hosts is not None and (host_norm is None or host_norm not in cfg.allowed_hosts):
        return ConnectionVerdict(400, f"Host {host_raw!r} is not served here (DNS rebinding protection)")
    origin = headers.get("origin")
    if websocket or method.upper() not in SAFE_METHODS:
        if origin is not None and not _origin_ok(origin, host_norm, secure):
            return ConnectionVerdict(403, f"cross-origin request from {origin!r} refused")
        if headers.get("sec-fetch-site") == "cross-site":
            return ConnectionVerdict(403, "cross-site request refused")
    token = cfg.token
    if token is None:
        return ConnectionVerdict(200)
    if path in cfg.open_paths or (not websocket and method.upper() == "OPTIONS"):
        return ConnectionVerdict(200)
    # Credentials, in order: bearer header, cookie, then (WebSockets and entry pages) the query.
    bearer, cookie = _bearer(headers), _cookies(headers).get(cfg.cookie_name)
    if token_matches(bearer, token) or token_matches(cookie, token):
        return ConnectionVerdict(200)
    presented = bool(bearer or cookie)
    entry = not websocket and path in cfg.entry_paths and method.upper() in ("GET", "HEAD")
    q = dict(parse_qsl(query, keep_blank_values=True)) if query else {}
    if (websocket or entry) and "token" in q:
        if token_matches(q["token"], token):
            return ConnectionVerdict(200, via_query=True)
        return ConnectionVerdict(401, "wrong access token", failed_attempt=True)
    if websocket:
        for p in (s.strip() for s in headers.get("sec-websocket-protocol", "").split(",")):
            if p.startswith(TOKEN_SUBPROTOCOL_PREFIX):
                if token_matches(p[len(TOKEN_SUBPROTOCOL_PREFIX):], token):
                    return ConnectionVerdict(200, subprotocol=p)
                presented = True
    if entry and may_issue_cookie(client, headers, http_version):
        return ConnectionVerdict(200)  # the middleware sets the cookie on the way out
    if not websocket and method.upper() in ("GET", "HEAD") and (
            path in cfg.open_pages or path.startswith(cfg.open_prefixes)):
        return ConnectionVerdict(200)  # the page itself holds nothing; its API calls need the token
    if presented:
        return ConnectionVerdict(401, "wrong access token", failed_attempt=True)
    return ConnectionVerdict(401, "an access token is required (Authorization: Bearer <token>)")


# -- the ASGI middleware ---------------------------------------------------------------------
def _headers(scope: dict[str, Any]) -> dict[str, str]:
    """Lower-case names; repeated headers joined as HTTP joins them ("; " for Cookie)."""
    out: dict[str, str] = {}
    for k, v in scope.get("headers", ()):
        name = k.decode("latin-1").lower()
        value = v.decode("latin-1")
        if name in out:
            value = out[name] + ("; " if name == "cookie" else ", ") + value
        out[name] = value
    return out


class SecurityMiddleware:
    """Pure ASGI middleware applying :func:`check_connection` to every HTTP request and
    WebSocket handshake, and handing out the token cookie (see the module docstring)."""

    def __init__(self, app: _ASGI, config: SecurityConfig) -> None:
        self.app = app
        self.config = config
        self.refused = 0
        """Requests and WebSockets refused so far (any reason; by status in ``config.stats``)."""

    def _cookie_header(self, secure: bool = False) -> tuple[bytes, bytes]:
        assert self.config.token is not None
        value = f"{self.config.cookie_name}={self.config.token}; Path=/; HttpOnly; SameSite=Strict"
        if secure:
            value += "; Secure"
        return b"set-cookie", value.encode("latin-1")

    async def __call__(self, scope: dict[str, Any], receive: Any, send: Any) -> None:
        kind = scope["type"]
        if kind not in ("http", "websocket"):
            await self.app(scope, receive, send)
            return
        headers = _headers(scope)
        path = scope.get("path", "")
        query = scope.get("query_string", b"").decode("latin-1")
        method = scope.get("method", "GET")
        client = scope.get("client")
        scheme = scope.get("scheme", "http")
        verdict = check_connection(self.config, method=method, path=path, query=query, headers=headers,
                                   client=client, websocket=kind == "websocket", scheme=scheme,
                                   http_version=scope.get("http_version"))
        if not verdict.ok:
            if verdict.failed_attempt:
                key = client_key(client, headers, loopback=is_loopback_client(client))
                if not await self.config.stats.failed_attempt(key):
                    verdict = ConnectionVerdict(429, "too many failed token attempts from this client at once")
            self.refused = self.config.stats.count_refusal(verdict.status)
            if self.refused <= 20 or self.refused % 100 == 0:  # a flood of refusals is not a flood of logs
                what = "WebSocket" if kind == "websocket" else method
                who = (client or ("?",))[0]
                log.warning("refused %s %s from %s: %s (%d refused so far)", what, path, who, verdict.reason,
                            self.refused)
            if kind == "websocket":
                await self._close_websocket(receive, send, verdict.reason)
            else:
                await self._deny_http(send, verdict)
            return
        if kind == "websocket":
            if verdict.subprotocol:
                await self.app(scope, receive, self._echo_subprotocol(send, verdict.subprotocol))
            else:
                await self.app(scope, receive, send)
            return
        token = self.config.token
        secure = is_secure(scheme, headers)
        if token is not None and path in self.config.entry_paths and method in ("GET", "HEAD"):
            if verdict.via_query:  # set the cookie and drop the token from the address bar
                rest = [(k, v) for k, v in parse_qsl(query, keep_blank_values=True) if k != "token"]
                location = path + ("?" + urlencode(rest) if rest else "")
                await send({"type": "http.response.start", "status": 303,
                            "headers": [(b"location", location.encode("latin-1")), self._cookie_header(secure),
                                        (b"cache-control", b"no-store"), (b"content-length", b"0")]})
                await send({"type": "http.response.body", "body": b""})
                return
            if may_issue_cookie(client, headers, scope.get("http_version")) and not token_matches(
                    _cookies(headers).get(self.config.cookie_name), token):
                await self.app(scope, receive, self._add_cookie(send, secure))
                return
        await self.app(scope, receive, send)

    def _add_cookie(self, send: Any, secure: bool) -> Any:
        async def wrapped(message: dict[str, Any]) -> None:
            if message["type"] == "http.response.start":
                message = {**message, "headers": [*message.get("headers", ()), self._cookie_header(secure),
                                                  (b"cache-control", b"no-store")]}
            await send(message)

        return wrapped

    @staticmethod
    def _echo_subprotocol(send: Any, subprotocol: str) -> Any:
        async def wrapped(message: dict[str, Any]) -> None:
            if message["type"] == "websocket.accept" and not message.get("subprotocol"):
                message = {**message, "subprotocol": subprotocol}
            await send(message)

        return wrapped

    @staticmethod
    async def _deny_http(send: Any, verdict: ConnectionVerdict) -> None:
        body = json.dumps({"detail": verdict.reason}).encode()
        headers = [(b"content-type", b"application/json"), (b"content-length", str(len(body)).encode())]
        if verdict.status == 401:
            headers.append((b"www-authenticate", b'Bearer realm="dpcc"'))
        elif verdict.status == 429:
            headers.append((b"retry-after", b"1"))
        await send({"type": "http.response.start", "status": verdict.status, "headers": headers})
        await send({"type": "http.response.body", "body": body})

    @staticmethod
    async def _close_websocket(receive: Any, send: Any, reason: str) -> None:
        message = await receive()
        if message["type"] != "websocket.connect":
            return
        # Accept, then close with 1008 (policy violation): a browser sees the code and the
        # reason, where a refused handshake would only show 1006.
        await send({"type": "websocket.accept"})
        await send({"type": "websocket.close", "code": 1008, "reason": reason[:120]})
