"""The token cookie is handed out unasked only to a plainly local browser.

A reverse proxy on this machine connects from loopback: before this rule every
browser behind it got the token with ``GET /``. Now any proxy header, a Host that
is not a loopback name, or HTTP/1.0 (nginx's default upstream protocol) means no
cookie; such a browser opens the printed ``?token=`` URL once. Behind a TLS proxy
(``X-Forwarded-Proto: https``) the browser's https Origin is its own, and the
cookie is Secure.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import pytest

from app.live.security import (
    SecurityConfig,
    allowed_hosts_for,
    check_connection,
    is_proxied,
    may_issue_cookie,
)
from tests.security.conftest import API_PORT, COOKIE, LOOPBACK_CLIENT, TOKEN

PROXY_HEADERS = [
    {"Forwarded": "for=203.0.113.9;proto=https"},
    {"X-Forwarded-For": "203.0.113.9"},
    {"X-Forwarded-Host": "arm.clinic.example"},
    {"X-Forwarded-Proto": "https"},
    {"X-Forwarded-Port": "443"},
    {"X-Real-IP": "203.0.113.9"},
    {"Via": "1.1 proxy"},
    {"True-Client-IP": "203.0.113.9"},
    {"CF-Connecting-IP": "203.0.113.9"},
]


@pytest.mark.parametrize("headers", PROXY_HEADERS, ids=[next(iter(h)) for h in PROXY_HEADERS])
@pytest.mark.parametrize("path", ["/", "/static/index.html", "/docs"])
def test_no_cookie_for_a_loopback_request_with_a_proxy_header(make_client: Callable[..., Any],
                                                              headers: dict[str, str], path: str) -> None:
    client = make_client(client=LOOPBACK_CLIENT)
    r = client.get(path, headers=headers, follow_redirects=False)
    assert "set-cookie" not in r.headers, (path, headers)
    assert TOKEN not in r.text and all(TOKEN not in v for v in r.headers.values())
    assert client.get("/api/state", headers=headers).status_code == 401  # and still nothing without the token


def test_no_cookie_when_the_host_is_not_a_loopback_name(loop: Any, make_client: Callable[..., Any]) -> None:
    public = SecurityConfig(token=TOKEN, cookie_name=COOKIE,
                            allowed_hosts=allowed_hosts_for("127.0.0.1", API_PORT, ["arm.clinic.example:443"]))
    client = make_client(client=LOOPBACK_CLIENT, security_config=public)
    r = client.get("/", headers={"Host": "arm.clinic.example:443"}, follow_redirects=False)
    assert r.status_code in (302, 307) and "set-cookie" not in r.headers
    # The same proxy-relayed browser opens the printed URL once: then it has the cookie.
    r = client.get(f"/?token={TOKEN}", headers={"Host": "arm.clinic.example:443"}, follow_redirects=False)
    assert r.status_code == 303 and r.headers["set-cookie"].startswith(f"{COOKIE}={TOKEN};")


@pytest.mark.parametrize("host", ["localhost:8000", "127.0.0.1:8000", "[::1]:8000"])
def test_a_plain_local_browser_still_gets_the_cookie(make_client: Callable[..., Any], host: str) -> None:
    client = make_client(client=LOOPBACK_CLIENT)
    r = client.get("/", headers={"Host": host}, follow_redirects=False)
    assert r.headers["set-cookie"].startswith(f"{COOKIE}={TOKEN};")
    assert "Secure" not in r.headers["set-cookie"]  # plain http: a Secure cookie would never come back


def test_the_rule_itself() -> None:
    local = ("127.0.0.1", 5000)
    assert may_issue_cookie(local, {"host": "127.0.0.1:8000"}, "1.1")
    assert may_issue_cookie(("::1", 5000), {"host": "[::1]:8000"}, "2")
    assert not may_issue_cookie(local, {"host": "127.0.0.1:8000"}, "1.0")  # nginx's default proxy_http_version
    assert not may_issue_cookie(local, {}, "1.1")  # no Host at all
    assert not may_issue_cookie(local, {"host": "arm.example:8000"}, "1.1")
    assert not may_issue_cookie(("192.0.2.7", 5000), {"host": "127.0.0.1:8000"}, "1.1")
    assert not may_issue_cookie(local, {"host": "127.0.0.1:8000", "x-forwarded-anything": "1"}, "1.1")
    assert not is_proxied({"host": "x", "cookie": "a=b", "user-agent": "curl"})


def test_through_a_tls_proxy_the_https_origin_is_the_servers_own(loop: Any) -> None:
    cfg = SecurityConfig(token=TOKEN, cookie_name=COOKIE,
                         allowed_hosts=allowed_hosts_for("127.0.0.1", API_PORT, ["arm.clinic.example:443"]))
    tls = {"host": "arm.clinic.example", "origin": "https://arm.clinic.example", "x-forwarded-proto": "https",
           "authorization": f"Bearer {TOKEN}"}
    ok = check_connection(cfg, method="POST", path="/api/task/stop", query="", headers=tls,
                          client=("127.0.0.1", 5000), websocket=False)
    assert ok.ok, ok.reason
    # Without the proxy's word, an https Origin on a plain-http connection is foreign.
    plain = {k: v for k, v in tls.items() if k != "x-forwarded-proto"} | {"host": "arm.clinic.example:443"}
    v = check_connection(cfg, method="POST", path="/api/task/stop", query="", headers=plain,
                         client=("127.0.0.1", 5000), websocket=False)
    assert v.status == 403
    # Another site is refused whatever the proxy says.
    evil = tls | {"origin": "https://evil.example"}
    assert check_connection(cfg, method="POST", path="/api/task/stop", query="", headers=evil,
                            client=("127.0.0.1", 5000), websocket=False).status == 403


def test_the_token_url_through_a_tls_proxy_sets_a_secure_cookie(loop: Any, make_client: Callable[..., Any]) -> None:
    cfg = SecurityConfig(token=TOKEN, cookie_name=COOKIE,
                         allowed_hosts=allowed_hosts_for("127.0.0.1", API_PORT, ["arm.clinic.example:443"]))
    client = make_client(client=LOOPBACK_CLIENT, security_config=cfg)
    r = client.get(f"/?token={TOKEN}", follow_redirects=False,
                   headers={"Host": "arm.clinic.example", "X-Forwarded-Proto": "https",
                            "X-Forwarded-For": "203.0.113.9"})
    assert r.status_code == 303 and r.headers["location"] == "/"
    assert "; Secure" in r.headers["set-cookie"] and "HttpOnly" in r.headers["set-cookie"]
