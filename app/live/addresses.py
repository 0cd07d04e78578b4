"""Addresses and hosts for the access rules of :mod:`app.live.security`: loopback peers, Host
header normalisation, the Host values a server accepts, and what a reverse proxy adds.

A request relayed by a proxy on this machine comes from a loopback peer; only
the headers the proxy adds (:data:`PROXY_HEADERS`, any ``X-Forwarded-*``) tell
it apart from a local browser, which is why :func:`may_issue_cookie` looks at
them (and at Host and the HTTP version) before the token cookie is handed out.
"""

from __future__ import annotations

import ipaddress
import socket
from collections.abc import Iterable, Mapping
from typing import Any

__all__ = ["PROXY_HEADERS", "allowed_hosts_for", "forwarded_proto", "is_loopback_client", "is_loopback_host",
           "is_proxied", "is_secure", "may_issue_cookie", "normalise_host"]

PROXY_HEADERS = frozenset({
    "forwarded", "via", "x-real-ip", "x-client-ip", "client-ip", "true-client-ip", "cf-connecting-ip",
    "fastly-client-ip", "x-cluster-client-ip", "x-original-forwarded-for", "x-proxyuser-ip", "x-original-host",
    "x-original-url", "x-rewrite-url", "x-proxy-id", "x-host",
})
"""Headers a reverse proxy adds (besides every ``X-Forwarded-*``): their presence means the
request was relayed, so its loopback peer address says nothing about the browser."""


def _ip(host: str) -> ipaddress.IPv4Address | ipaddress.IPv6Address | None:
    try:
        ip = ipaddress.ip_address(host.strip("[]").split("%")[0])
    except ValueError:
        return None
    if isinstance(ip, ipaddress.IPv6Address) and ip.ipv4_mapped is not None:
        return ip.ipv4_mapped
    return ip


def is_loopback_host(host: str) -> bool:
    """``localhost``, 127.0.0.0/8 or ::1 (a bind address or a client address)."""
    if host.lower() == "localhost":
        return True
    ip = _ip(host)
    return ip is not None and ip.is_loopback


def is_loopback_client(client: Any) -> bool:
    """The ASGI ``scope["client"]`` (host, port) is a loopback address (names do not count)."""
    if not client:
        return False
    ip = _ip(str(client[0]))
    return ip is not None and ip.is_loopback


def is_proxied(headers: Mapping[str, str]) -> bool:
    """The request carries a header a proxy adds (:data:`PROXY_HEADERS` or any ``X-Forwarded-*``)."""
    return any(name in PROXY_HEADERS or name.startswith("x-forwarded-") for name in headers)


def _host_name(host_header: str) -> str:
    """The name part of a Host header (``[::1]:8000`` -> ``::1``, ``localhost:8000`` -> ``localhost``)."""
    h = host_header.strip()
    if h.startswith("["):
        return h[1:h.find("]")] if "]" in h else h
    return h.rpartition(":")[0] if h.count(":") == 1 else h


def may_issue_cookie(client: Any, headers: Mapping[str, str], http_version: str | None = None) -> bool:
    """A request that is plainly from a browser on this machine: loopback peer, loopback name in
    Host, no proxy header, not HTTP/1.0. Only such a request gets the token cookie unasked."""
    if not is_loopback_client(client) or is_proxied(headers) or http_version == "1.0":
        return False
    host = headers.get("host")
    return host is not None and is_loopback_host(_host_name(host))


def forwarded_proto(headers: Mapping[str, str]) -> str | None:
    """The scheme the browser used, as a proxy reports it (``X-Forwarded-Proto`` or ``Forwarded:
    proto=``), lower case; None if not reported.

    Used only to tell which origin the browser is on (Origin check, default port, the cookie's
    Secure flag), never to decide who may connect: a browser cannot set this header on a
    cross-site request (it is not CORS-safelisted and this server answers no preflight).
    """
    xfp = headers.get("x-forwarded-proto")
    if xfp:
        return xfp.split(",")[0].strip().lower() or None
    fwd = headers.get("forwarded")
    if fwd:
        for pair in fwd.split(",")[0].split(";"):
            key, _, value = pair.strip().partition("=")
            if key.lower() == "proto" and value:
                return value.strip('"').lower()
    return None


def _bracket(host: str) -> str:
    return f"[{host}]" if ":" in host and not host.startswith("[") else host


def normalise_host(value: str, default_port: int = 80) -> str | None:
    """A Host header (or Origin netloc) as ``name:port``, lower case; None if malformed."""
    v = value.strip().lower()
    if not v or any(c in v for c in "/\\@ \t?#"):
        return None
    if v.startswith("["):
        end = v.find("]")
        if end < 0:
            return None
        name, rest = v[: end + 1], v[end + 1:]
        if rest and not rest.startswith(":"):
            return None
        port = rest[1:] if rest else ""
    else:
        if v.count(":") > 1:
            return None
        name, _, port = v.partition(":")
    if not name:
        return None
    if port:
        if not port.isdigit() or not 0 < int(port) < 65536:
            return None
        return f"{name}:{int(port)}"
    return f"{name}:{default_port}"


def _wildcard_names() -> set[str]:
    """This machine's names and addresses (what clients may use to reach a 0.0.0.0 bind)."""
    names: set[str] = set()
    try:
        for n in (socket.gethostname(), socket.getfqdn()):
            if n:
                names.add(n)
                try:
                    for info in socket.getaddrinfo(n, None):
                        names.add(str(info[4][0]))
                except OSError:
                    pass
    except OSError:
        pass
    for family, probe in ((socket.AF_INET, "10.255.255.255"), (socket.AF_INET6, "fd00::1")):
        try:  # the address of the default route (connect() on UDP sends nothing)
            with socket.socket(family, socket.SOCK_DGRAM) as s:
                s.connect((probe, 1))
                names.add(str(s.getsockname()[0]))
        except OSError:
            pass
    return names


def allowed_hosts_for(bind_host: str, port: int, extra: Iterable[str] = ()) -> frozenset[str]:
    """The Host header values a server bound to ``bind_host:port`` accepts (``name:port``).

    ``extra`` names (``--allowed-host``) get ``port`` unless they carry their own
    (``name:port``, IPv6 in brackets).
    """
    names = {"localhost", "127.0.0.1", "[::1]"}
    if bind_host in ("0.0.0.0", "::", ""):
        names |= _wildcard_names()
    else:
        names.add(bind_host)
    out = set()
    for n in names:
        h = normalise_host(f"{_bracket(n)}:{port}")
        if h:
            out.add(h)
    for e in extra:
        h = normalise_host(e if e.startswith("[") or e.count(":") == 1 else _bracket(e), port)
        if h is None:
            raise ValueError(f"--allowed-host {e!r} is not a host name (or name:port)")
        out.add(h)
    return frozenset(out)


def is_secure(scheme: str, headers: Mapping[str, str]) -> bool:
    """The browser is on HTTPS: the connection's scheme, or a TLS proxy's ``X-Forwarded-Proto``."""
    return scheme in ("https", "wss") or forwarded_proto(headers) in ("https", "wss")
