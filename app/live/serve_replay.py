"""``serve --replay SESSION_DIR``: the dashboard and a read-only API playing a recording.

The same start-up, access rules and supervision as ``serve`` (:mod:`app.live.serve`;
both run the dashboard and the API through :func:`app.live.serve_http.serve_http`),
with a :class:`~app.live.replay_source.ReplaySource` where the control loop would be:
no arm backend is built or connected, nothing is recorded or checkpointed, and the
API (:mod:`app.live.replay_api`) refuses every change with 409. The dashboard shows
the replay controls (time slider, play/pause, speed) instead of the settings.
"""

from __future__ import annotations

import argparse
import socket

from app.live.serve_http import error, print_urls, security_for, serve_http
from app.live.supervisor import Supervisor

__all__ = ["run_replay"]


def run_replay(args: argparse.Namespace, api_sock: socket.socket, supervisor: Supervisor) -> int:
    """Serve the replay until a signal or a failure (called by ``serve`` after its checks)."""
    from app.live.replay_api import create_replay_app
    from app.live.replay_source import ReplaySource

    try:
        source = ReplaySource(args.replay)
    except ValueError as e:
        return error(f"--replay: {e}")
    security = security_for(args, api_sock)

    def started(viser_port: int | None) -> None:
        print_urls(args, api_sock, viser_port, security)
        print(f"replaying {source.recording.folder} ({source.n_steps} steps, {source.duration_s:.0f} s): "
              "read-only, no arm connected", flush=True)

    return serve_http(
        source, lambda viser_port: create_replay_app(source, viser_port=viser_port, security=security),
        args, api_sock, supervisor, security, on_started=started, stopping_message=lambda: "stopping the replay")
