"""``serve --replay SESSION_DIR``: the dashboard and a read-only API playing a recording.

The same start-up, access rules and supervision as ``serve`` (:mod:`app.live.serve`),
with a :class:`~app.live.replay_source.ReplaySource` where the control loop would be:
no arm backend is built or connected, nothing is recorded or checkpointed, and the
API (:mod:`app.live.replay_api`) refuses every change with 409. The dashboard shows
the replay controls (time slider, play/pause, speed) instead of the settings.
"""

from __future__ import annotations

import argparse
import asyncio
import logging
import socket
from typing import Any

from app.live.supervisor import Supervisor, watch_dashboard

__all__ = ["run_replay"]

log = logging.getLogger(__name__)


def run_replay(args: argparse.Namespace, api_sock: socket.socket, supervisor: Supervisor) -> int:
    """Serve the replay until a signal or a failure (called by ``serve`` after its checks)."""
    from app.live import serve
    from app.live.replay_api import create_replay_app
    from app.live.replay_source import ReplaySource
    from app.live.security import SecurityConfig, allowed_hosts_for, cookie_name_for

    try:
        source = ReplaySource(args.replay)
    except ValueError as e:
        return serve._error(f"--replay: {e}")
    api_port = int(api_sock.getsockname()[1])
    security = SecurityConfig(token=args.resolved_token,
                              allowed_hosts=allowed_hosts_for(args.host, api_port, args.allowed_host),
                              cookie_name=cookie_name_for(api_port))
    dashboard: Any = None
    dashboard_ready = True
    try:
        dashboard, dashboard_ready, message = serve._start_dashboard(source, args, supervisor)
        if message:
            return serve._error(message)
        if supervisor.stopping.is_set():
            return supervisor.exit_code
        viser_port = None if dashboard is None else dashboard.port
        if dashboard is not None:
            message = serve._guard_dashboard(dashboard, args, security)
            if message:
                return serve._error(message)
            watch_dashboard(supervisor, dashboard)
        server = serve._uvicorn_server(create_replay_app(source, viser_port=viser_port, security=security), args)

        def stop_uvicorn() -> None:
            server.should_exit = True
            if supervisor.failure is not None or len(supervisor.signals) > 1:
                server.force_exit = True

        supervisor.on_stop(stop_uvicorn)
        if supervisor.stopping.is_set():
            return supervisor.exit_code
        supervisor.starting = False

        def started() -> None:
            serve._print_urls(args, api_sock, viser_port, security)
            print(f"replaying {source.recording.folder} ({source.n_steps} steps, {source.duration_s:.0f} s): "
                  "read-only, no arm connected", flush=True)

        try:
            ok = asyncio.run(serve._serve_api(server, api_sock, started))
        except Exception as e:
            log.debug("uvicorn died", exc_info=True)
            supervisor.fail(f"the HTTP API server (uvicorn) died ({type(e).__name__}: {e})")
            ok = False
        if not supervisor.stopping.is_set():
            supervisor.fail("the HTTP API server (uvicorn) " + ("stopped" if ok else "did not start"))
        print("stopping the replay", flush=True)
        return supervisor.exit_code
    finally:
        if dashboard is not None and dashboard_ready:
            try:
                dashboard.stop()
            except Exception as e:
                log.debug("dashboard stop failed: %s", e)
