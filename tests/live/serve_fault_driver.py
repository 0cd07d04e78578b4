"""``python -m app serve`` with one part killed on purpose (driven by tests/live/test_serve_failures.py).

Usage: ``python tests/live/serve_fault_driver.py PART LOG -- SERVE-ARGS...`` (repository on PYTHONPATH).

PART names what dies, and how:

* ``loop``: the control loop's thread raises (its ``tick`` raises);
* ``viser``: viser's server thread dies (its asyncio loop is stopped under it);
* ``dashboard``: the dashboard's update thread dies (a BaseException its error handler does not catch);
* ``uvicorn``: uvicorn's main loop raises;
* ``backend``: the brachIOplexus reader thread raises (an emulator runs in this process;
  pass ``--backend brachioplexus`` and the ports in SERVE-ARGS, see the test);
* ``recorder``: the session recorder's writer thread raises;
* ``viser-start``: viser's server thread dies at start-up, before it is ready (the
  original bug: viser's start-up then waits forever);
* ``viser-start-hang``: viser's server thread never gets ready (nothing dies: a signal must stop it);
* ``loop+hang-stop``: as ``loop``, and the arm's ``disconnect`` never returns (the
  orderly stop hangs: the supervisor must end the process);
* ``hang-stop``: nothing dies, the arm's ``disconnect`` never returns (for signals);
* ``none``: nothing.

All but the ``*-start*`` parts are killed once ``/api/health`` answers and the loop has
made :data:`READY_STEPS` steps (the dashboard, if any, one update).
LOG gets one line per event, times from ``time.monotonic()`` (CLOCK_MONOTONIC: the
same clock in every process of the machine, so the test can time the exit):
``send <t> <max |command actually sent|>``, ``hold <t>``, ``kill <t>``.
Nothing in ``app`` knows about this driver: it patches from outside.
"""

from __future__ import annotations

import sys
import threading
import time
import urllib.request
from pathlib import Path
from typing import Any

import numpy as np


READY_STEPS = 9
"""Steps the loop makes before a part is killed (0.3 s at 30 Hz: commands sent, rows recorded)."""


class Killed(BaseException):
    """Escapes ``except Exception`` handlers, as a real thread death would."""


def main() -> int:
    part, log_path = sys.argv[1], Path(sys.argv[2])
    serve_args = sys.argv[sys.argv.index("--") + 1:]
    log_file = log_path.open("a", buffering=1)
    lock = threading.Lock()

    def log(*fields: object) -> None:
        with lock:
            log_file.write(" ".join(str(f) for f in fields) + "\n")

    from app.arms import base as arms_base
    from app.arms import brachioplexus, sim
    from app.live import loop as live_loop
    from app.live import recorder as live_recorder

    killed = threading.Event()

    # -- the arm: log every command actually sent, and every hold ----------------------------
    def logged_send(orig: Any) -> Any:
        def send(self: Any, v: np.ndarray) -> np.ndarray:
            out = orig(self, v)
            log("send", time.monotonic(), float(np.max(np.abs(out))) if len(out) else 0.0)
            return out
        return send

    def logged_hold(orig: Any) -> Any:
        def hold(self: Any) -> np.ndarray:
            out = orig(self)
            log("hold", time.monotonic())
            return out
        return hold

    sim.SimulatedArm.send = logged_send(sim.SimulatedArm.send)  # type: ignore[method-assign]
    brachioplexus.BrachIOplexusArm.send = logged_send(brachioplexus.BrachIOplexusArm.send)  # type: ignore[method-assign]
    arms_base.ArmBackend.hold = logged_hold(arms_base.ArmBackend.hold)  # type: ignore[method-assign]
    brachioplexus.BrachIOplexusArm.hold = logged_hold(brachioplexus.BrachIOplexusArm.hold)  # type: ignore[method-assign]
    if part.endswith("hang-stop"):
        def hang(self: Any) -> None:
            threading.Event().wait()
        sim.SimulatedArm.disconnect = hang  # type: ignore[method-assign]

    # -- capture the parts ------------------------------------------------------------------
    captured: dict[str, Any] = {}
    orig_loop_start = live_loop.ControlLoop.start

    def loop_start(self: Any) -> None:
        captured["loop"] = self
        orig_loop_start(self)

    live_loop.ControlLoop.start = loop_start  # type: ignore[method-assign]
    if "--no-dashboard" not in serve_args:
        # Only then: importing the dashboard (viser, trimesh) costs a serve without one ~1.5 s.
        from app.live.dashboard import Dashboard

        orig_dash_start = Dashboard.start

        def dash_start(self: Any) -> None:
            captured["dashboard"] = self
            orig_dash_start(self)

        Dashboard.start = dash_start  # type: ignore[method-assign]

    import uvicorn

    orig_on_tick = uvicorn.Server.on_tick

    async def on_tick(self: Any, counter: int) -> bool:
        if part == "uvicorn" and killed.is_set():
            raise RuntimeError("uvicorn killed by the test")
        return await orig_on_tick(self, counter)

    uvicorn.Server.on_tick = on_tick  # type: ignore[method-assign]

    orig_decode = brachioplexus.decode_state

    def decode_state(data: bytes, index: Any) -> Any:
        if part == "backend" and killed.is_set():
            raise RuntimeError("reader killed by the test")
        return orig_decode(data, index)

    brachioplexus.decode_state = decode_state

    orig_row = live_recorder.step_row

    def step_row(r: Any, joints: Any) -> Any:
        if part == "recorder" and killed.is_set():
            raise OSError(28, "No space left on device (the test)")
        return orig_row(r, joints)

    live_recorder.step_row = step_row

    if part.startswith("viser-start"):
        from viser.infra import _infra

        def worker(self: Any, ready: Any) -> None:
            log("kill", time.monotonic())
            if part == "viser-start-hang":
                threading.Event().wait()
            raise OverflowError("bind(): port must be 0-65535 (the test)")

        _infra.WebsockServer._background_worker = worker  # type: ignore[method-assign]

    # -- the brachIOplexus emulator -------------------------------------------------------------
    if "brachioplexus" in serve_args:
        from app.emulators.brachioplexus_emulator import BrachIOplexusEmulator

        opts = dict(a.split("=", 1) for a in serve_args[serve_args.index("--backend-option") + 1::2]
                    if "=" in a)
        BrachIOplexusEmulator(command_port=int(opts["command_port"]), state_port=int(opts["state_port"]),
                              state_rate_hz=100.0).start()

    # -- the killer -----------------------------------------------------------------------------
    def kill(name: str) -> None:
        loop = captured.get("loop")
        dash = captured.get("dashboard")
        if name.startswith("loop"):
            def tick(*a: Any, **k: Any) -> None:
                raise RuntimeError("control loop killed by the test")
            loop.tick = tick
        elif name == "viser":
            ws = dash.server._websock_server
            ws._background_event_loop.call_soon_threadsafe(ws._background_event_loop.stop)
        elif name == "dashboard":
            def dash_tick(*a: Any, **k: Any) -> None:
                raise Killed("dashboard update thread killed by the test")
            dash._tick = dash_tick

    api_port = serve_args[serve_args.index("--api-port") + 1]

    def killer() -> None:
        while True:
            try:
                with urllib.request.urlopen(f"http://127.0.0.1:{api_port}/api/health", timeout=1) as r:
                    if r.status == 200:
                        break
            except OSError:
                pass
            time.sleep(0.05)  # polling serve's health (a real process starting up)
        # Running, not only answering: the loop has made READY_STEPS steps (0.3 s at 30 Hz)
        # and the dashboard, when there is one, has updated once.
        deadline = time.monotonic() + 30.0
        while True:
            loop, dash = captured.get("loop"), captured.get("dashboard")
            if (loop is not None and loop.snapshot.step >= READY_STEPS
                    and (dash is None or dash.ticks > 0)):
                break
            if time.monotonic() >= deadline:  # say so: the test then reports the real cause
                log("not-ready", time.monotonic())
                return
            time.sleep(0.01)  # polling the loop's snapshot (serve's own real-time threads)
        log("ready", time.monotonic())
        if part in ("none", "hang-stop") or part.startswith("viser-start"):
            return
        log("kill", time.monotonic())
        killed.set()
        kill(part)

    threading.Thread(target=killer, name="test-killer", daemon=True).start()
    from app.cli import main as cli_main

    return cli_main(["serve", *serve_args])


if __name__ == "__main__":
    raise SystemExit(main())
