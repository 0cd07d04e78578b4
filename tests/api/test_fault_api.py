"""Fault injection through the API: latched within two ticks, visible, cleared only by reset."""

from __future__ import annotations

from typing import Any


def test_injected_fault_latches_within_two_ticks_and_reset_clears_it(client: Any, step: Any) -> None:
    step(3)
    assert client.get("/api/state").json()["fault"] is None
    step0 = client.get("/api/state").json()["step"]
    r = client.post("/api/fault/inject", json={"fault": "nan"})
    assert r.status_code == 200 and r.json()["injected"] == ["nan"]
    step(2)
    st = client.get("/api/state").json()
    assert st["fault"] is not None and "non-finite" in st["fault"]
    assert all(v == 0.0 for v in st["command_rad_s"]) and st["step"] == step0 + 2
    # Still latched after the cause is gone ...
    assert client.post("/api/fault/clear-injected").json()["injected"] == []
    step(6)
    assert client.get("/api/state").json()["fault"] is not None
    # ... until an explicit reset.
    assert client.post("/api/fault/reset").json()["fault"] is None
    step(1)
    st = client.get("/api/state").json()
    assert st["fault"] is None and st["step"] == step0 + 9


def test_unknown_fault_is_refused(client: Any, step: Any) -> None:
    for bad in ({"fault": "gremlins"}, {"fault": "stuck:tail"}, {"fault": 3}, {"faults": "nan"}):
        r = client.post("/api/fault/inject", json=bad)
        assert r.status_code == 422, bad
    step(3)
    assert client.get("/api/state").json()["fault"] is None
