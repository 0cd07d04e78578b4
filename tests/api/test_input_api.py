"""External input: POST /api/input and the /api/ws/input stream drive the simulated
arm only from the selected source; the deadman and a disconnect make it hold."""

from __future__ import annotations

from typing import Any

import pytest
from starlette.websockets import WebSocketDisconnect



def _select(client: Any, source: str, **extra: Any) -> None:
    r = client.patch("/api/settings", json={"input_source": source, **extra})
    assert r.status_code == 200, r.text


def _attended_angle(client: Any) -> tuple[str, float]:
    s = client.get("/api/state").json()
    return s["attended"], s["angles_rad"][s["attended_index"]]


def _angle_of(client: Any, joint: str) -> float:
    s = client.get("/api/state").json()
    return s["angles_rad"][s["task_joints"].index(joint)]


def _direction_with_room(client: Any, joint: str, angle: float) -> float:
    """+1 unless the joint is close to the top of its range (the sim user moved it first)."""
    lo, hi = client.get("/api/task").json()["layout"]["joint_range"][joint]
    return 1.0 if hi - angle >= angle - lo else -1.0


def _stream(ws: Any, step: Any, signal: float, ticks: int) -> None:
    """One input message per loop tick, as a client streaming at the loop rate would.
    A ping after each message waits for the server to have handled it (in order)."""
    for _ in range(ticks):
        ws.send_json({"signal": signal, "toggle": False})
        ws.send_json({"type": "ping"})
        assert ws.receive_json()["type"] == "pong"
        step(1)


def _holds(client: Any, step: Any, joint: str, seconds: float = 0.3) -> bool:
    a1 = _angle_of(client, joint)
    step.seconds(seconds)
    return abs(_angle_of(client, joint) - a1) < 1e-9


def test_post_input_from_the_selected_source_is_used(client: Any, step: Any) -> None:
    _select(client, "api")
    r = client.post("/api/input", json={"signal": 0.5})
    assert r.status_code == 200 and r.json() == {"accepted": True, "input_source": "api"}
    step(1)
    st = client.get("/api/state").json()
    assert st["signal"] == 0.5 and st["input_age_s"] == 0.0
    # The deadman zeroes it once it is older than input_timeout_s (0.2 s: 6 ticks at 30 Hz).
    step(6)
    st = client.get("/api/state").json()
    assert st["signal"] == 0.5 and st["input_age_s"] <= 0.2
    step(1)
    assert client.get("/api/state").json()["signal"] == 0.0


@pytest.mark.parametrize("selected,source", [("sim", "api"), ("api", "browser"), ("browser", "api")])
def test_input_from_another_source_is_a_conflict(client: Any, selected: str, source: str) -> None:
    _select(client, selected)
    r = client.post("/api/input", json={"signal": 0.5, "source": source})
    assert r.status_code == 409
    assert selected in r.json()["detail"] and source in r.json()["detail"]


@pytest.mark.parametrize("text,field", [
    ('{"signal": 1.5}', "signal"), ('{"signal": -1.01}', "signal"), ('{"signal": NaN}', "signal"),
    ('{"signal": Infinity}', "signal"), ('{"signal": true}', "signal"), ('{"signal": "1"}', "signal"),
    ('{}', "signal"), ('{"signal": 0.1, "toggle": "yes"}', "toggle"), ('{"signal": 0.1, "source": "sim"}', "source"),
    ('{"signal": 0.1, "extra": 1}', "extra"),
])
def test_invalid_input_is_refused(client: Any, text: str, field: str) -> None:
    _select(client, "api")
    r = client.post("/api/input", content=text, headers={"content-type": "application/json"})
    assert r.status_code == 422, r.text
    assert any(d["loc"] == ["body", field] for d in r.json()["detail"]), r.text


def test_websocket_input_moves_the_arm_and_the_deadman_holds_it(client: Any, step: Any) -> None:
    _select(client, "browser")
    with client.websocket_connect("/api/ws/input") as ws:
        hello = ws.receive_json()
        assert hello["type"] == "status" and hello["accepted"] is True and hello["input_source"] == "browser"
        joint, a0 = _attended_angle(client)
        sign = _direction_with_room(client, joint, a0)
        _stream(ws, step, sign, 30)
        a1 = _angle_of(client, joint)
        # 0.2 rad/s at full signal for one second.
        assert sign * (a1 - a0) > 0.15, (a0, a1)
        # Stop sending but stay connected: after the 200 ms deadman the arm holds.
        step.seconds(0.25)
        assert client.get("/api/state").json()["signal"] == 0.0
        assert _holds(client, step, joint)


def test_websocket_disconnect_releases_the_input_at_once(client: Any, loop: Any, step: Any) -> None:
    _select(client, "browser", input_timeout_s=3.0)  # so only the release can stop the arm this soon
    with client.websocket_connect("/api/ws/input") as ws:
        ws.receive_json()
        joint, a0 = _attended_angle(client)
        sign = _direction_with_room(client, joint, a0)
        _stream(ws, step, sign, 12)
    # Closing the client waits for the server's handler to end, which releases the input:
    # no time has passed on the loop's clock, and the very next tick holds.
    assert sign * (_angle_of(client, joint) - a0) > 0.02
    step(1)
    assert client.get("/api/state").json()["signal"] == 0.0
    assert _holds(client, step, joint)


def test_websocket_answers_bad_messages_and_pings_without_closing(client: Any) -> None:
    _select(client, "browser")
    with client.websocket_connect("/api/ws/input?source=browser") as ws:
        ws.receive_json()
        for bad in ["not json", '{"signal": 2}', '{"signal": "x"}', '{"signal": NaN}', "[1, 2]",
                    '{"signal": 0.1, "toggle": 1}', "x" * 5000]:
            ws.send_text(bad)
            msg = ws.receive_json()
            assert msg["type"] == "error" and msg["detail"], bad
        ws.send_bytes(b"\x00\x01")
        assert ws.receive_json()["type"] == "error"
        ws.send_json({"type": "ping"})
        pong = ws.receive_json()
        assert pong["type"] == "pong" and pong["accepted"] is True
        ws.send_json({"signal": 0.3})  # still usable: no reply needed while accepted
        ws.send_json({"type": "ping"})
        assert ws.receive_json()["type"] == "pong"


def test_websocket_from_an_unselected_source_is_told_so(client: Any) -> None:
    _select(client, "browser")
    with client.websocket_connect("/api/ws/input?source=api") as ws:
        hello = ws.receive_json()
        assert hello["accepted"] is False and "browser" in hello["detail"]
        ws.send_json({"signal": 1.0})
        ws.send_json({"type": "ping"})
        assert ws.receive_json()["accepted"] is False


def test_websocket_input_refuses_an_unknown_source(client: Any) -> None:
    with pytest.raises(WebSocketDisconnect):
        with client.websocket_connect("/api/ws/input?source=sim") as ws:
            ws.receive_json()
