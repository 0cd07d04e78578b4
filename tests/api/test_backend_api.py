"""Backend and arm selection through the API: switch live, keep the learner, refuse bad ones."""

from __future__ import annotations

from typing import Any

import numpy as np

from app.arms.config import load_arm_config
from app.emulators.brachioplexus_emulator import BrachIOplexusEmulator, free_udp_port
from app.emulators.harness import start_ticks
from app.tasks import load_task
from tests.waiting import wait_until


def test_get_backend(client: Any) -> None:
    b = client.get("/api/backend").json()
    assert b["backend"] == "sim" and b["arm"] == "bento_arm"
    assert {"sim", "brachioplexus", "dynamixel"} <= set(b["known"])
    assert b["joints"][:2] == ["shoulder", "elbow"]


def _fresh_state(backend: Any, timeout_s: float = 2.0) -> None:
    """Wait (real time) for the emulator's next state packet: the emulator, not the loop,
    runs in real time, and each step must read a packet that arrived since the last."""
    n = backend.stats["rx_valid"]
    wait_until(lambda: backend.stats["rx_valid"] != n, timeout_s, "the emulator sent no state", every_s=0.002)


def test_switch_to_brachioplexus_and_back_keeps_the_learner(client: Any, loop: Any, step: Any) -> None:
    cfg = load_arm_config("bento_arm")
    port = free_udp_port()
    step(30)  # learn something on the simulated arm first
    w_before = loop.call(lambda: loop.session.td.w.copy())
    w_init = loop.call(lambda: np.tile(loop.session.task.lo_rad / 101, (2049, 1)))
    assert not np.allclose(w_before, w_init)
    with BrachIOplexusEmulator(cfg, command_port=0, state_port=port,
                               initial_ticks=start_ticks(cfg, load_task("waypoints"))) as emu:
        r = client.put("/api/backend", json={"backend": "brachioplexus",
                                             "options": {"command_port": emu.command_port, "state_port": port}})
        assert r.status_code == 200, r.text
        assert r.json()["backend"] == "brachioplexus"
        np.testing.assert_array_equal(loop.call(lambda: loop.session.td.w), w_before)  # kept as it was
        for _ in range(30):
            _fresh_state(loop.backend)
            step(1)
        st = client.get("/api/state").json()
        assert st["fault"] is None and st["step"] == 30
        # The API reports the emulated arm's angles.
        np.testing.assert_allclose(st["angles_all_rad"], emu.positions_rad(), atol=0.02)
        w_mid = loop.call(lambda: loop.session.td.w.copy())
        r = client.put("/api/backend", json={"backend": "sim"})
        assert r.status_code == 200 and r.json()["backend"] == "sim"
    # Learning continued from where it was (not reset to the initial weights).
    assert not np.array_equal(w_mid, w_before)
    assert np.abs(w_mid - w_before).max() < np.abs(w_before).max() + 1.0
    np.testing.assert_array_equal(loop.call(lambda: loop.session.td.w), w_mid)


def test_bad_backend_requests_change_nothing(client: Any, step: Any) -> None:
    cases = [
        ({"backend": "teleporter"}, 422),
        ({"backend": "brachioplexus", "options": {"command_host": "192.0.2.1"}}, 422),
        ({"backend": "sim", "arm": "no_such_arm"}, 422),
        ({"backend": "sim", "options": {"bogus_option": 1}}, 422),
        ({"backend": "dynamixel", "options": {"port": "/dev/does-not-exist"}}, 409),
        ({"backend": "sim", "extra": 1}, 422),
    ]
    for body, code in cases:
        r = client.put("/api/backend", json=body)
        assert r.status_code == code, (body, r.status_code, r.text)
        b = client.get("/api/backend").json()
        assert b["backend"] == "sim", body
    # Still running on the simulated arm.
    s0 = client.get("/api/state").json()["step"]
    step(3)
    st = client.get("/api/state").json()
    assert st["step"] == s0 + 3 and st["fault"] is None
