"""The deployment of docs/deployment.md, for real: Debian's nginx with TLS in front of both ports.

``serve`` binds 127.0.0.1 with a token; nginx (the configuration the docs show,
written from :func:`nginx_config`) terminates TLS for the public name
``arm.test`` on two loopback ports and passes HTTP and WebSockets (viser's
``viser-v<version>`` subprotocol too) through. Every request comes to ``serve``
from loopback, which is exactly when the old rule gave every browser the token.
Checked through the proxy:

* no response to a request without the token carries the token (no cookie on ``/``);
* every mutating request and every WebSocket without the token (or with a wrong
  one) is refused (401 / close 1008) and the arm does not move;
* opening ``/?token=...`` once gives a Secure HttpOnly cookie, and with it the
  input page's API, its WebSockets and the dashboard work, and the arm moves;
* the failed attempts show in ``/api/metrics`` per client (the proxy's X-Forwarded-For).

Skipped only when nginx is not installed and neither ``DPCC_REQUIRE_PROXY`` nor
``DPCC_REQUIRE_BROWSER`` is set (CI sets both and installs nginx, see .ci/run).
"""

from __future__ import annotations

import http.client
import json
import os
import shutil
import signal
import socket
import ssl
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
from tests.waiting import wait_until

REPO = Path(__file__).resolve().parents[2]
TOKEN = "proxy-test-token-0123456789abcdef"
NAME = "arm.test"
NGINX = shutil.which("nginx") or next((p for p in ("/usr/sbin/nginx", "/usr/local/sbin/nginx")
                                       if os.access(p, os.X_OK)), None)
REQUIRED = bool(os.environ.get("DPCC_REQUIRE_PROXY") or os.environ.get("DPCC_REQUIRE_BROWSER"))

MUTATIONS: list[tuple[str, str, Any]] = [
    ("PATCH", "/api/settings", {"k": 0.5}),
    ("PATCH", "/api/settings", {"input_source": "api"}),
    ("POST", "/api/input", {"signal": 1.0, "source": "api"}),
    ("POST", "/api/task/start", None),
    ("POST", "/api/task/stop", None),
    ("POST", "/api/task/reset", None),
    ("PUT", "/api/task", {"name": "maze"}),
    ("POST", "/api/learner/reset", None),
    ("POST", "/api/learner/save", {"path": "stolen.npz"}),
    ("POST", "/api/learner/load", {"path": "latest.npz"}),
    ("POST", "/api/fault/inject", {"fault": "nan"}),
    ("POST", "/api/fault/reset", None),
    ("POST", "/api/fault/clear-injected", None),
    ("PUT", "/api/backend", {"backend": "sim"}),
    ("POST", "/api/emg/calibrate", {"phase": "rest", "seconds": 1.0}),
]


def nginx_config(*, prefix: Path, cert: Path, key: Path, public_api_port: int, api_port: int,
                 public_dashboard_port: int, dashboard_port: int, run_as_root: bool = False,
                 naive_port: int | None = None) -> str:
    """The configuration of docs/deployment.md with this test's ports and files (plus, on
    ``naive_port``, the one-line ``proxy_pass`` a hurried admin writes: not in the docs)."""
    def server(listen: int, upstream: int) -> str:
        return f"""
    server {{
        listen 127.0.0.1:{listen} ssl;
        server_name {NAME};
        ssl_certificate     {cert};
        ssl_certificate_key {key};
        location / {{
            proxy_pass http://127.0.0.1:{upstream};
            proxy_http_version 1.1;
            proxy_set_header Host $http_host;
            proxy_set_header X-Forwarded-For $proxy_add_x_forwarded_for;
            proxy_set_header X-Forwarded-Proto $scheme;
            proxy_set_header Upgrade $http_upgrade;
            proxy_set_header Connection $connection_upgrade;
            proxy_read_timeout 1h;
        }}
    }}"""
    naive = "" if naive_port is None else (
        f"    server {{ listen 127.0.0.1:{naive_port}; location / {{ proxy_pass http://127.0.0.1:{api_port}; }} }}")
    temp = "\n".join(f"    {kind}_temp_path {prefix / kind};" for kind in ("client_body", "proxy", "fastcgi",
                                                                              "uwsgi", "scgi"))
    return f"""{"user root;" if run_as_root else ""}
worker_processes 1;
daemon off;
pid {prefix / "nginx.pid"};
error_log {prefix / "error.log"} warn;
events {{ worker_connections 256; }}
http {{
    access_log {prefix / "access.log"};
{temp}
    map $http_upgrade $connection_upgrade {{ default upgrade; '' close; }}
{server(public_api_port, api_port)}
{server(public_dashboard_port, dashboard_port)}
{naive}
}}
"""


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def _wait_port(port: int, proc: subprocess.Popen[Any], what: str, timeout_s: float = 60.0) -> None:
    def listening() -> bool:  # a real process (serve or nginx) starting up on the real clock
        assert proc.poll() is None, f"{what} exited with {proc.returncode}"
        try:
            socket.create_connection(("127.0.0.1", port), timeout=0.5).close()
            return True
        except OSError:
            return False

    wait_until(listening, timeout_s, f"{what} did not listen on {port}", every_s=0.05)


class Proxy:
    """HTTPS and WSS clients that reach nginx on 127.0.0.1 under the name ``arm.test`` (SNI, Host,
    certificate check against the test's own CA)."""

    def __init__(self, api_port: int, dashboard_port: int, cafile: Path) -> None:
        self.api_port, self.dashboard_port = api_port, dashboard_port
        self.ctx = ssl.create_default_context(cafile=str(cafile))
        self.responses: list[tuple[str, bytes]] = []
        """(what, raw headers + body) of every response to a request that did not carry the token."""

    def request(self, method: str, path: str, *, body: Any = None, headers: dict[str, str] | None = None,
                port: int | None = None) -> tuple[int, dict[str, str], bytes]:
        port = port or self.api_port
        sock = self.ctx.wrap_socket(socket.create_connection(("127.0.0.1", port), timeout=10), server_hostname=NAME)
        conn = http.client.HTTPSConnection(NAME, port, context=self.ctx, timeout=10)
        conn.sock = sock
        data = None if body is None else json.dumps(body).encode()
        h = dict(headers or {})
        if data is not None:
            h["Content-Type"] = "application/json"
        try:
            conn.request(method, path, body=data, headers=h)
            r = conn.getresponse()
            payload = r.read()
            out = (r.status, {k.lower(): v for k, v in r.getheaders()}, payload)
        finally:
            conn.close()
        if TOKEN not in path and not any(TOKEN in v for v in h.values()):
            self.responses.append((f"{method} {path}", json.dumps(out[1]).encode() + payload))
        return out

    def websocket(self, path: str, *, port: int | None = None, headers: dict[str, str] | None = None,
                  subprotocols: list[str] | None = None) -> Any:
        from websockets.sync.client import connect

        port = port or self.api_port
        sock = socket.create_connection(("127.0.0.1", port), timeout=10)
        return connect(f"wss://{NAME}:{port}{path}", sock=sock, ssl=self.ctx, server_hostname=NAME,
                       additional_headers=headers, subprotocols=subprotocols,  # type: ignore[arg-type]
                       origin=f"https://{NAME}:{port}", open_timeout=10, max_size=None)  # type: ignore[arg-type]


def _closed_with(ws: Any, timeout_s: float = 10.0) -> int | None:
    """The close code the server sends (None: it sent data instead)."""
    from websockets.exceptions import ConnectionClosed

    try:
        ws.recv(timeout=timeout_s)
        return None
    except ConnectionClosed as e:
        return e.rcvd.code if e.rcvd is not None else -1


@pytest.fixture
def deployment(tmp_path: Path) -> Iterator[tuple[Proxy, subprocess.Popen[Any], Path, int]]:
    if NGINX is None:
        if REQUIRED:
            pytest.fail("nginx is not installed but DPCC_REQUIRE_PROXY/DPCC_REQUIRE_BROWSER is set "
                        "(apt-get install nginx-light)")
        pytest.skip("nginx is not installed (apt-get install nginx-light)")
    openssl = shutil.which("openssl")
    if openssl is None:
        pytest.fail("openssl is needed for the test's certificate") if REQUIRED else pytest.skip("no openssl")
    cert, key = tmp_path / "cert.pem", tmp_path / "key.pem"
    subprocess.run([openssl, "req", "-x509", "-newkey", "rsa:2048", "-nodes", "-keyout", str(key), "-out", str(cert),
                    "-days", "1", "-subj", f"/CN={NAME}", "-addext", f"subjectAltName=DNS:{NAME}"],
                   check=True, capture_output=True, timeout=60)
    api, dash, public_api, public_dash, naive = (_free_port() for _ in range(5))
    conf = tmp_path / "nginx.conf"
    conf.write_text(nginx_config(prefix=tmp_path, cert=cert, key=key, public_api_port=public_api, api_port=api,
                                 public_dashboard_port=public_dash, dashboard_port=dash, naive_port=naive,
                                 run_as_root=hasattr(os, "geteuid") and os.geteuid() == 0))
    env = {**os.environ, "DPCC_TOKEN": TOKEN}
    serve_log = (tmp_path / "serve.log").open("w")
    serve = subprocess.Popen(
        [sys.executable, "-m", "app", "serve", "--api-port", str(api), "--viser-port", str(dash),
         "--allowed-host", f"{NAME}:{public_api}", "--allowed-host", f"{NAME}:{public_dash}",
         "--input-source", "api", "--train-circuits", "-1", "--record-dir", "none", "--checkpoint", "none",
         "--checkpoint-dir", str(tmp_path / "ckpt")],
        cwd=REPO, env=env, stdout=serve_log, stderr=subprocess.STDOUT)
    nginx = subprocess.Popen([NGINX, "-p", str(tmp_path), "-c", str(conf), "-e", str(tmp_path / "error.log")],
                             stdout=subprocess.DEVNULL, stderr=(tmp_path / "nginx.stderr").open("w"))
    try:
        _wait_port(public_api, nginx, "nginx")
        _wait_port(api, serve, "serve")
        _wait_port(dash, serve, "serve's dashboard")
        yield Proxy(public_api, public_dash, cert), serve, tmp_path, naive
    finally:
        for proc, sig in ((nginx, signal.SIGQUIT), (serve, signal.SIGINT)):
            if proc.poll() is None:
                proc.send_signal(sig)
        for proc in (nginx, serve):
            try:
                proc.wait(timeout=15)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait()
        serve_log.close()


def _angles(p: Proxy, cookie: dict[str, str]) -> list[float]:
    status, _, body = p.request("GET", "/api/state", headers=cookie)
    assert status == 200
    return list(json.loads(body)["angles_rad"])


@pytest.mark.slow
def test_nginx_with_tls_in_front_of_both_ports(deployment: tuple[Proxy, subprocess.Popen[Any], Path, int]) -> None:
    import viser

    p, serve, tmp_path, naive_port = deployment
    viser_proto = [f"viser-v{viser.__version__}"]
    bearer = {"Authorization": f"Bearer {TOKEN}"}

    # 1. A browser behind the proxy gets no token without the URL.
    for path in ("/", "/static/index.html", "/docs", "/redoc", "/api/health"):
        status, headers, body = p.request("GET", path)
        assert "set-cookie" not in headers, path
        assert status in (200, 307, 401), (path, status)
    assert p.request("GET", "/api/state")[0] == 401
    status, _, page = p.request("GET", "/", port=p.dashboard_port)  # the dashboard's page itself loads ...
    assert status == 200 and b"<html" in page.lower()
    angles_before = _angles(p, bearer)

    # 2. Without the token (or with a wrong one) nothing changes anything, over HTTP or WebSocket.
    wrong = {"Authorization": "Bearer wrong-wrong-wrong-wrong-wrong"}
    for method, path, body in MUTATIONS:
        status, headers, _ = p.request(method, path, body=body)
        assert status == 401, (method, path, status)
        assert headers["www-authenticate"].startswith("Bearer")
    for method, path, body in MUTATIONS[:3]:  # wrong tokens are slowed (0.5 s each): a few suffice
        assert p.request(method, path, body=body, headers=wrong)[0] == 401
    for path in ("/api/ws/input?source=api", "/api/ws/state"):
        with p.websocket(path) as ws:
            assert _closed_with(ws) == 1008, path
    with p.websocket("/api/ws/input?source=api&token=wrong-wrong-wrong-wrong") as ws:
        assert _closed_with(ws) == 1008
    with p.websocket("/", port=p.dashboard_port, subprotocols=viser_proto) as ws:  # ... its WebSocket needs the token
        assert _closed_with(ws) == 1008
    with p.websocket("/", port=p.dashboard_port, subprotocols=viser_proto,
                     headers={"Cookie": f"dpcc_token_{_api_port(tmp_path)}=wrong-wrong-wrong-wrong"}) as ws:
        assert _closed_with(ws) == 1008
    assert _angles(p, bearer) == angles_before  # the arm did not move
    status, _, body = p.request("GET", "/api/settings", headers=bearer)
    settings = json.loads(body)
    assert settings["k"] != 0.5 and settings["input_source"] == "api"

    # Even nginx's bare `proxy_pass` (HTTP/1.0 upstream, Host rewritten to 127.0.0.1, no
    # forwarding header) gets no cookie: HTTP/1.0 is not a browser.
    conn = http.client.HTTPConnection("127.0.0.1", naive_port, timeout=10)
    conn.request("GET", "/", headers={"Host": f"{NAME}:{naive_port}"})
    r = conn.getresponse()
    naive_raw = json.dumps(r.getheaders()).encode() + r.read()
    conn.close()
    assert r.status == 307 and r.getheader("set-cookie") is None
    p.responses.append(("GET / through the bare proxy_pass", naive_raw))

    # 3. No response to a request without the token carried the token.
    leaks = [what for what, raw in p.responses if TOKEN.encode() in raw]
    assert not leaks, leaks

    # 4. The printed URL, opened once: a Secure HttpOnly cookie, and everything works with it.
    status, headers, _ = p.request("GET", f"/?token={TOKEN}")
    assert status == 303 and headers["location"] == "/"
    set_cookie = headers["set-cookie"]
    assert "HttpOnly" in set_cookie and "Secure" in set_cookie and "SameSite=Strict" in set_cookie
    cookie = {"Cookie": set_cookie.split(";")[0]}
    assert p.request("GET", "/static/index.html", headers=cookie)[0] == 200
    assert p.request("GET", "/api/state", headers=cookie)[0] == 200
    origin = {"Origin": f"https://{NAME}:{p.api_port}"}  # what the input page's fetch sends
    assert p.request("PATCH", "/api/settings", body={"k": 0.5}, headers={**cookie, **origin})[0] == 200
    with p.websocket("/api/ws/state", headers=cookie) as ws:
        assert "angles_rad" in json.loads(ws.recv(timeout=10))
    with p.websocket("/api/ws/input?source=api", headers=cookie) as ws:
        assert json.loads(ws.recv(timeout=10))["type"] == "status"
        deadline = time.monotonic() + 10.0
        moved = False
        while time.monotonic() < deadline and not moved:  # drive the attended joint through the proxy
            ws.send(json.dumps({"signal": 1.0}))
            time.sleep(0.03)  # the client's own send rate (~30 Hz), not a wait on the loop
            moved = _angles(p, cookie) != angles_before
        assert moved, "the arm did not move with the token"
    with p.websocket("/", port=p.dashboard_port, subprotocols=viser_proto, headers=cookie) as ws:
        assert ws.subprotocol == viser_proto[0]
        assert ws.recv(timeout=10)  # viser's scene and GUI state, through the proxy

    # 5. The failed attempts were counted, per client as the proxy saw it.
    status, _, body = p.request("GET", "/api/metrics", headers=cookie)
    access = json.loads(body)["access"]
    assert access["failed_token_attempts"] >= 5
    assert any(c["client"] == "127.0.0.1 via 127.0.0.1" for c in access["clients"])
    assert access["refused"]["401"] >= len(MUTATIONS) + 5
    assert serve.poll() is None


def _api_port(tmp_path: Path) -> int:
    """serve's own API port (the cookie's name carries it), from nginx's configuration."""
    conf = (tmp_path / "nginx.conf").read_text()
    return int(conf.split("proxy_pass http://127.0.0.1:")[1].split(";")[0])


def test_the_docs_show_this_configuration() -> None:
    """docs/deployment.md carries the same proxy directives as the tested configuration."""
    doc = (REPO / "docs" / "deployment.md").read_text()
    for directive in ("proxy_http_version 1.1;", "proxy_set_header Host $http_host;",
                      "proxy_set_header X-Forwarded-For $proxy_add_x_forwarded_for;",
                      "proxy_set_header X-Forwarded-Proto $scheme;", "proxy_set_header Upgrade $http_upgrade;",
                      "proxy_set_header Connection $connection_upgrade;",
                      "map $http_upgrade $connection_upgrade { default upgrade; '' close; }", "--allowed-host"):
        assert directive in doc, directive
