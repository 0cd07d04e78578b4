"""Access control of the HTTP API and its WebSockets (``app.live.security``).

With a token set: no token or a wrong one -> 401 and nothing changed; the right
bearer token -> 200; the loopback cookie and the one-time ``?token=`` URL work;
a foreign Host -> 400; no CORS; cross-origin state changes and WebSockets are
refused even without a token; WebSockets without the token are closed with 1008.
"""

from __future__ import annotations

import json
import os
import signal
import socket
import subprocess
import sys
import urllib.error
import urllib.request
from pathlib import Path
from typing import Any, Callable

import pytest
from starlette.websockets import WebSocketDisconnect

from app.live.loop import ControlLoop
from app.live.security import SecurityConfig
from app.live.settings import read_settings
from tests.security.conftest import BASE_URL, COOKIE, LOOPBACK_CLIENT, REMOTE_CLIENT, TOKEN
from tests.waiting import wait_until

BEARER = {"Authorization": f"Bearer {TOKEN}"}
WS = BASE_URL.replace("http://", "ws://")  # TestClient WebSockets take the Host from the URL

MUTATIONS: list[tuple[str, str, Any]] = [
    ("PATCH", "/api/settings", {"k": 0.5, "deadband": 0.2}),
    ("PATCH", "/api/settings", {"input_source": "api"}),
    ("POST", "/api/input", {"signal": 1.0, "source": "api"}),
    ("POST", "/api/task/stop", None),
    ("POST", "/api/task/reset", None),
    ("PUT", "/api/task", {"name": "maze"}),
    ("POST", "/api/learner/reset", None),
    ("POST", "/api/learner/save", {"path": "stolen.npz"}),
    ("POST", "/api/fault/reset", None),
]


def _state(loop: ControlLoop, tmp_path: Path) -> dict[str, Any]:
    """Everything a refused request could have changed."""
    return {"settings": read_settings(loop), "running": loop.running, "task": loop.snapshot.task["name"],
            "input_source": loop.input_source, "saved": sorted(p.name for p in (tmp_path / "ckpt").glob("*")),
            "sessions": loop._session_count}


def _request(client: Any, method: str, path: str, body: Any, headers: dict[str, str] | None = None) -> Any:
    return client.request(method, path, json=body, headers=headers or {})


@pytest.mark.parametrize("credentials", [
    {},
    {"Authorization": "Bearer wrong-token-wrong-token-wrong"},
    {"Authorization": f"Bearer {TOKEN[:-1]}"},
    {"Authorization": f"Basic {TOKEN}"},
    {"Cookie": f"{COOKIE}=wrong-token-wrong-token"},
    {"Cookie": f"dpcc_token_9999={TOKEN}"},  # another server's cookie name
])
def test_mutations_without_the_right_token_are_401_and_change_nothing(
        make_client: Callable[..., Any], loop: ControlLoop, step: Any, tmp_path: Path,
        credentials: dict[str, str]) -> None:
    client = make_client()
    before = _state(loop, tmp_path)
    for method, path, body in MUTATIONS:
        r = _request(client, method, path, body, credentials)
        assert r.status_code == 401, (method, path, r.status_code, r.text)
        assert r.headers["www-authenticate"].startswith("Bearer")
    step(3)  # a few ticks: anything queued would have landed
    assert _state(loop, tmp_path) == before


def test_the_right_bearer_token_is_let_through(make_client: Callable[..., Any], loop: ControlLoop) -> None:
    client = make_client()
    r = client.patch("/api/settings", json={"k": 0.5, "input_source": "api"}, headers=BEARER)
    assert r.status_code == 200, r.text
    assert r.json()["k"] == 0.5 and loop.input_source == "api"
    assert client.post("/api/input", json={"signal": 0.5, "source": "api"}, headers=BEARER).status_code == 200
    assert client.post("/api/task/stop", headers=BEARER).json() == {"running": False}
    assert loop.running is False


def test_reads_need_the_token_too_except_health(make_client: Callable[..., Any]) -> None:
    client = make_client()
    for path in ("/api/state", "/api/settings", "/api/metrics", "/api/history", "/api/recording",
                 "/openapi.json", "/docs"):
        assert client.get(path).status_code == 401, path
        assert client.get(path, headers=BEARER).status_code == 200, path
    assert client.get("/api/health").status_code == 200
    # The page's own files hold no data and load without it (its API calls then need the cookie).
    assert client.get("/static/input.js").status_code == 200


def test_a_loopback_browser_gets_the_token_as_a_cookie(make_client: Callable[..., Any], loop: ControlLoop) -> None:
    client = make_client(client=LOOPBACK_CLIENT)
    assert client.get("/api/state").status_code == 401  # no cookie yet: a token is still needed
    r = client.get("/", follow_redirects=False)
    assert r.status_code in (302, 307)
    cookie = r.headers["set-cookie"]
    assert cookie.startswith(f"{COOKIE}={TOKEN};")
    assert "HttpOnly" in cookie and "SameSite=Strict" in cookie and "Path=/" in cookie
    # The browser sends it with every same-origin request: nothing for the page to do.
    assert client.get("/api/state").status_code == 200
    assert client.patch("/api/settings", json={"k": 0.4}).status_code == 200
    assert read_settings(loop)["k"] == 0.4
    with client.websocket_connect(WS + "/api/ws/input?source=api") as ws:
        assert ws.receive_json()["type"] == "status"
    # The input page itself also hands it out (a bookmark of /static/index.html works).
    fresh = make_client(client=LOOPBACK_CLIENT)
    assert "set-cookie" in fresh.get("/static/index.html").headers


def test_other_cookies_of_the_host_do_not_hide_ours(make_client: Callable[..., Any]) -> None:
    """Other local apps' cookies travel too (cookies ignore ports); odd ones must not break parsing."""
    client = make_client()
    jar = f'theme="dark; session={{"a":1,"b":[2]}}; {COOKIE}={TOKEN}; flag'
    assert client.get("/api/state", headers={"Cookie": jar}).status_code == 200


def test_a_remote_browser_gets_no_cookie_without_the_token_url(make_client: Callable[..., Any],
                                                               loop: ControlLoop) -> None:
    client = make_client(client=REMOTE_CLIENT)
    r = client.get("/", follow_redirects=False)
    assert "set-cookie" not in r.headers
    assert client.patch("/api/settings", json={"k": 0.4}).status_code == 401
    assert client.get("/?token=wrong-token-wrong-token", follow_redirects=False).status_code == 401
    # Opening the printed URL once sets the cookie and drops the token from the address bar.
    r = client.get(f"/?token={TOKEN}", follow_redirects=False)
    assert r.status_code == 303 and r.headers["location"] == "/"
    assert r.headers["set-cookie"].startswith(f"{COOKIE}={TOKEN};")
    assert client.patch("/api/settings", json={"k": 0.4}).status_code == 200
    # ?token= is for opening pages and WebSockets, not a way to authorise API calls.
    other = make_client(client=REMOTE_CLIENT)
    assert other.post(f"/api/task/stop?token={TOKEN}").status_code == 401


@pytest.mark.parametrize("host", ["evil.example:8000", "evil.example", "127.0.0.1:9999", "127.0.0.1",
                                  "localhost:8001", "127.0.0.1:8000, evil.example:8000", "", "[::1"])
def test_a_foreign_host_header_is_400(make_client: Callable[..., Any], loop: ControlLoop, tmp_path: Path,
                                      host: str) -> None:
    client = make_client(client=LOOPBACK_CLIENT)
    before = _state(loop, tmp_path)
    for method, path, body in [("GET", "/", None), ("GET", "/api/state", None), *MUTATIONS[:4]]:
        r = _request(client, method, path, body, {**BEARER, "Host": host})
        assert r.status_code == 400, (host, path, r.status_code)
        assert "set-cookie" not in r.headers  # a rebinding page never gets the cookie
    assert _state(loop, tmp_path) == before


@pytest.mark.parametrize("host", ["127.0.0.1:8000", "localhost:8000", "[::1]:8000", "LOCALHOST:8000"])
def test_loopback_host_names_with_the_port_are_accepted(make_client: Callable[..., Any], host: str) -> None:
    client = make_client()
    assert client.get("/api/health", headers={"Host": host}).status_code == 200


def test_an_extra_allowed_host_is_accepted(make_client: Callable[..., Any]) -> None:
    from app.live.security import allowed_hosts_for

    cfg = SecurityConfig(token=TOKEN, allowed_hosts=allowed_hosts_for("127.0.0.1", 8000, ["arm.lab"]),
                         cookie_name=COOKIE)
    client = make_client(security_config=cfg)
    assert client.get("/api/health", headers={"Host": "arm.lab:8000"}).status_code == 200
    assert client.get("/api/health", headers={"Host": "arm.lab:8001"}).status_code == 400


def test_cors_is_closed(make_client: Callable[..., Any]) -> None:
    client = make_client(client=LOOPBACK_CLIENT)
    pre = client.options("/api/settings", headers={
        "Origin": "http://evil.example", "Access-Control-Request-Method": "PATCH",
        "Access-Control-Request-Headers": "content-type, authorization"})
    assert pre.status_code >= 400
    assert not any(h.lower().startswith("access-control-") for h in pre.headers)
    r = client.get("/api/health", headers={"Origin": "http://evil.example"})
    assert "access-control-allow-origin" not in r.headers


@pytest.mark.parametrize("origin", ["http://evil.example", "http://127.0.0.1:8001", "null",
                                    "https://127.0.0.1:8000", "http://127.0.0.1:8000.evil.example"])
def test_cross_origin_state_changes_are_refused_even_without_a_token(
        make_client: Callable[..., Any], loop: ControlLoop, tmp_path: Path, origin: str) -> None:
    """Cross-site request forgery: a web page POSTing to the loopback API with no token set."""
    client = make_client(client=LOOPBACK_CLIENT, security_config=None)  # create_app's default
    before = _state(loop, tmp_path)
    for method, path, body in MUTATIONS:
        r = _request(client, method, path, body, {"Origin": origin})
        assert r.status_code == 403, (origin, path, r.status_code)
    r = client.post("/api/task/stop", headers={"Sec-Fetch-Site": "cross-site"})
    assert r.status_code == 403
    assert _state(loop, tmp_path) == before
    # The page's own origin is fine.
    assert client.post("/api/task/stop", headers={"Origin": BASE_URL}).status_code == 200


def _closed_with(client: Any, url: str, code: int = 1008, **kw: Any) -> str:
    with pytest.raises(WebSocketDisconnect) as e:
        with client.websocket_connect(url, **kw) as ws:
            ws.send_json({"signal": 1.0})
            ws.receive_json()
    assert e.value.code == code
    return str(e.value.reason)


def test_websockets_need_the_token(make_client: Callable[..., Any], loop: ControlLoop) -> None:
    client = make_client()
    assert client.patch("/api/settings", json={"input_source": "api"}, headers=BEARER).status_code == 200
    reason = _closed_with(client, WS + "/api/ws/input?source=api")
    assert "token" in reason
    _closed_with(client, WS + "/api/ws/input?source=api&token=wrong-token-wrong-token")
    _closed_with(client, WS + "/api/ws/input?source=api", subprotocols=["dpcc-token.wrong-token-wrong"])
    _closed_with(client, WS + "/api/ws/state")
    assert loop.snapshot.input_age_s is None  # the refused stream never moved the arm

    # Each way of giving it: query, subprotocol (echoed back), bearer header.
    with client.websocket_connect(f"{WS}/api/ws/input?source=api&token={TOKEN}") as ws:
        assert ws.receive_json()["accepted"] is True
    proto = f"dpcc-token.{TOKEN}"
    with client.websocket_connect(WS + "/api/ws/input?source=api", subprotocols=["dpcc", proto]) as ws:
        assert ws.accepted_subprotocol == proto
        assert ws.receive_json()["accepted"] is True
    with client.websocket_connect(WS + "/api/ws/state", headers=BEARER) as ws:
        assert "step" in ws.receive_json()


def test_cross_origin_websockets_are_refused_even_with_the_token(make_client: Callable[..., Any]) -> None:
    """Cross-site WebSocket hijacking: browsers send cookies with WebSockets, and CORS does not apply."""
    client = make_client(client=LOOPBACK_CLIENT)
    client.get("/")  # the cookie, as a browser on this machine would have it
    assert "token" not in _closed_with(client, WS + "/api/ws/input?source=browser",
                                       headers={"Origin": "http://evil.example"})
    with client.websocket_connect(WS + "/api/ws/input?source=browser", headers={"Origin": BASE_URL}) as ws:
        assert ws.receive_json()["type"] == "status"
    open_client = make_client(client=LOOPBACK_CLIENT, security_config=None)
    _closed_with(open_client, WS + "/api/ws/input?source=browser", headers={"Origin": "http://evil.example"})


# -- the wiring in `python -m app serve` ----------------------------------------------------------
REPO = Path(__file__).resolve().parents[2]


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _http(url: str, method: str = "GET", headers: dict[str, str] | None = None,
          body: bytes | None = None) -> tuple[int, dict[str, str], bytes]:
    req = urllib.request.Request(url, data=body, method=method, headers=headers or {})

    class NoRedirect(urllib.request.HTTPRedirectHandler):
        def redirect_request(self, *a: Any, **k: Any) -> None:
            return None

    opener = urllib.request.build_opener(NoRedirect)
    try:
        with opener.open(req, timeout=5) as r:
            return r.status, dict(r.headers), r.read()
    except urllib.error.HTTPError as e:
        return e.code, dict(e.headers), e.read()


@pytest.mark.slow
def test_serve_with_a_token_protects_api_and_dashboard(tmp_path: Path) -> None:
    import viser
    from websockets.exceptions import ConnectionClosed
    from websockets.sync.client import connect
    from websockets.typing import Subprotocol

    api, vport = _free_port(), _free_port()
    log = (tmp_path / "serve.log").open("w")
    env = {**os.environ, "DPCC_TOKEN": TOKEN}
    proc = subprocess.Popen([sys.executable, "-m", "app", "serve", "--api-port", str(api), "--viser-port", str(vport),
                             "--record-dir", "none", "--checkpoint", "none", "--checkpoint-dir", str(tmp_path)],
                            cwd=REPO, stdout=log, stderr=subprocess.STDOUT, env=env)
    base = f"http://127.0.0.1:{api}"
    try:
        def healthy() -> bool:  # a real serve process starting up on the real clock
            assert proc.poll() is None, (tmp_path / "serve.log").read_text()
            try:
                return _http(f"{base}/api/health")[0] == 200
            except OSError:
                return False

        wait_until(healthy, 30.0, "serve did not start", every_s=0.05)
        health = json.loads(_http(f"{base}/api/health")[2])
        patch = json.dumps({"k": 0.3}).encode()
        ctype = {"Content-Type": "application/json"}
        assert _http(f"{base}/api/settings", "PATCH", ctype, patch)[0] == 401
        assert _http(f"{base}/api/settings", "PATCH", {**ctype, "Authorization": "Bearer nope-nope-nope-nope"},
                     patch)[0] == 401
        assert _http(f"{base}/api/settings", "PATCH", {**ctype, **BEARER}, patch)[0] == 200
        assert _http(f"{base}/api/state", headers={"Host": f"evil.example:{api}"})[0] == 400
        status, headers, _ = _http(f"{base}/")  # a real loopback client: the cookie
        assert status == 307 and headers["set-cookie"].startswith(f"dpcc_token_{api}={TOKEN};")
        cookie = {"Cookie": f"dpcc_token_{api}={TOKEN}"}
        assert _http(f"{base}/api/state", headers=cookie)[0] == 200
        with connect(f"ws://127.0.0.1:{api}/api/ws/input?source=browser", open_timeout=5) as ws:
            with pytest.raises(ConnectionClosed) as e:
                ws.recv(timeout=5)
            assert e.value.rcvd is not None and e.value.rcvd.code == 1008
        with connect(f"ws://127.0.0.1:{api}/api/ws/input?source=browser", additional_headers=cookie,
                     open_timeout=5) as ws:
            assert json.loads(ws.recv(timeout=5))["type"] == "status"
        if health["viser_port"] is not None:  # the dashboard got the same token (cookies ignore ports)
            proto = [Subprotocol(f"viser-v{viser.__version__}")]
            with connect(f"ws://127.0.0.1:{vport}/", subprotocols=proto, open_timeout=10) as ws:
                with pytest.raises(ConnectionClosed) as e:
                    while True:
                        ws.recv(timeout=5)
                assert e.value.rcvd is not None and e.value.rcvd.code == 1008
            with connect(f"ws://127.0.0.1:{vport}/", subprotocols=proto, additional_headers=cookie,
                         open_timeout=10) as ws:
                assert ws.recv(timeout=5)  # viser's scene and GUI state
        proc.send_signal(signal.SIGINT)
        assert proc.wait(timeout=15) == 0
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
        log.close()
    assert TOKEN not in (tmp_path / "serve.log").read_text()  # a token from DPCC_TOKEN is not echoed
