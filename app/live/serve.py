"""``python -m app serve``: the control loop, the HTTP API and the viser dashboard in one process.

Start-up order: the ports and the host are validated (``validate_network_args``:
a bad one is one line on stderr and exit 2, before anything starts), both ports
are checked (a taken port is an error, never a silent move to another port),
then the loop starts, then the dashboard, then uvicorn in the main thread.

Every part is watched by :class:`app.live.supervisor.Supervisor`: the control
loop's thread, the arm backend's reader thread (real arms), the recorder, the
viser server and the dashboard's update thread, uvicorn. If one fails at
start-up or dies later, the whole service stops: one line on stderr naming the
part, the loop holds the arm, checkpoints and closes the recording, and the
process exits with status 1 within 2 s. SIGINT or SIGTERM stop it (status 0)
within 10 s whatever it is doing; a second signal stops it at once. Past those
deadlines the supervisor holds the arm itself and ends the process.

Access (see :mod:`app.live.security`): both servers bind 127.0.0.1 by default
and then need no token. Any other ``--host`` needs an access token
(``--token``, ``DPCC_TOKEN``, or the private ``--token-file``; generated,
stored with mode 0600 and printed once if there is none); every request except
``/api/health`` must then carry it (a browser gets it as a cookie, see there).
The Host header is checked against the bound host, the loopback names and
``--allowed-host``; the dashboard gets the same checks through
:func:`app.live.viser_guard.harden_viser`, which also disables viser's public
share tunnel. Behind a reverse proxy: docs/deployment.md.
"""

from __future__ import annotations

import argparse
import logging
import os
import signal
import socket
import sys

from app.live.serve_options import (
    add_serve_arguments,
    checkpoint_path,
    loop_config,
    validate_assist_args,
    validate_network_args,
    validate_output_paths,
)
from app.live.serve_http import error as _error
from app.live.serve_http import print_urls, security_for, serve_http
from app.live.supervisor import Supervisor, emergency_hold, watch_loop

__all__ = ["PortInUse", "add_serve_arguments", "run_serve", "validate_network_args"]

log = logging.getLogger(__name__)

# Imports here stay light: the CLI builds this parser even for `experiment`.


class PortInUse(RuntimeError):
    pass


def _bind(host: str, port: int) -> socket.socket:
    """A socket bound to (host, port) like uvicorn binds it; PortInUse if it is taken."""
    try:
        family, kind, proto, _, addr = socket.getaddrinfo(host, port, type=socket.SOCK_STREAM,
                                                          flags=socket.AI_PASSIVE)[0]
    except socket.gaierror as e:
        raise PortInUse(f"cannot resolve host {host!r}: {e}") from None
    sock = socket.socket(family, kind, proto)
    sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)  # as uvicorn does: TIME_WAIT is not "taken"
    try:
        sock.bind(addr)
    except OSError as e:
        sock.close()
        raise PortInUse(f"port {port} on {host} is not available ({e.strerror or e})") from None
    return sock


def run_serve(args: argparse.Namespace) -> int:
    """Run the service until a signal or a failure; the exit status (0 stopped, 1 failed, 2 refused).

    This is a process's entry point: after a failure it ends the process itself
    (``os._exit``) once the orderly stop is done; after a signal the supervisor's
    deadline (10 s) also covers the interpreter's exit after this returns.
    """
    problem = validate_network_args(args) or validate_output_paths(args) or validate_assist_args(args)
    if problem:
        return _error(problem)
    supervisor = Supervisor()

    def on_signal(sig: int, frame: object) -> None:
        # uvicorn's own handlers are kept out (see _Uvicorn): this one stays in place throughout.
        supervisor.request_stop(sig)

    old_handlers = {s: signal.signal(s, on_signal) for s in (signal.SIGINT, signal.SIGTERM)}
    supervisor.start()
    try:
        code = _serve(args, supervisor)
    except Exception as e:  # an unexpected error anywhere in start-up or shutdown: one line, status 1
        log.debug("serve failed", exc_info=True)
        print(f"error: serve failed: {type(e).__name__}: {e}", file=sys.stderr, flush=True)
        code = 1
    finally:
        supervisor.close(keep_deadline=True)
        for s, h in old_handlers.items():
            signal.signal(s, h)
    if supervisor.failure is not None:
        # A part failed and the orderly stop is done (arm held, checkpoint saved, recording
        # closed): end now. The interpreter's teardown of viser, FastAPI and numpy has nothing
        # left to save and takes up to a second on a loaded machine, during which the
        # supervisor's threads no longer run; the 2-s promise must not depend on it.
        for stream in (sys.stdout, sys.stderr):
            stream.flush()
        os._exit(code or 1)
    return code


def _serve(args: argparse.Namespace, supervisor: Supervisor) -> int:
    from app.live.security import allowed_hosts_for, resolve_token

    if not args.checkpoint_every_s > 0:
        return _error(f"--checkpoint-every-s must be positive, got {args.checkpoint_every_s}")
    try:
        allowed_hosts_for("127.0.0.1", 1, args.allowed_host)  # reject a malformed --allowed-host early
        token, source = resolve_token(args.host, args.token, args.token_file)
    except (ValueError, OSError) as e:
        return _error(str(e))
    args.resolved_token, args.token_source = token, source
    # Check both ports before starting anything. The API socket is kept and handed to
    # uvicorn (no race); viser binds its own, so its port is checked now and verified later.
    try:
        api_sock = _bind(args.host, args.api_port)
    except PortInUse as e:
        return _error(f"API {e}; choose another with --api-port")
    try:
        try:
            _bind(args.host, args.viser_port).close()
        except PortInUse as e:
            return _error(f"dashboard {e}; choose another with --viser-port")
        if getattr(args, "replay", None) is not None:
            from app.live.serve_replay import run_replay

            return run_replay(args, api_sock, supervisor)
        return _run(args, api_sock, supervisor)
    finally:
        api_sock.close()


def _run(args: argparse.Namespace, api_sock: socket.socket, supervisor: Supervisor) -> int:
    from app.live.api import create_app
    from app.live.loop import ControlLoop
    from app.session.checkpoint import CheckpointError

    security = security_for(args, api_sock)
    try:
        loop = ControlLoop(loop_config(args))
    except Exception as e:  # a bad option or an arm that cannot be reached: one line, no traceback
        log.debug("the control loop could not be built", exc_info=True)
        return _error(str(e) if isinstance(e, (ValueError, KeyError, OSError)) else f"{type(e).__name__}: {e}")
    supervisor.emergency = lambda: emergency_hold(loop)
    refused: list[bool] = []
    stopped: list[bool] = []

    def stop_loop() -> None:  # first when the service ends: the arm holds, the recording is closed
        if not stopped:
            stopped.append(True)
            loop.stop(checkpoint=not refused)  # a refused checkpoint on disk must stay as it is

    def stopping_message() -> str:
        ckpt = checkpoint_path(args)
        return "stopping: the arm holds" + (f", learner saved to {ckpt}" if ckpt and not refused else "")

    try:
        ckpt = checkpoint_path(args)
        if args.resume:
            if ckpt is None or not ckpt.is_file():
                refused.append(True)
                return _error(f"--resume: no checkpoint at {ckpt}")
            try:
                meta = loop.load_checkpoint(ckpt)
            except CheckpointError as e:
                refused.append(True)
                return _error(f"{e} (move it away or choose another --checkpoint)")
            print(f"resumed the learner from {ckpt} (step {meta.get('step')})", flush=True)
            if "switching_reset" in meta:
                print(f"note: {meta['switching_reset']}", flush=True)
        if supervisor.stopping.is_set():
            return supervisor.exit_code
        loop.start()
        watch_loop(supervisor, loop)
        return serve_http(
            loop, lambda viser_port: create_app(loop, viser_port=viser_port, checkpoint_dir=args.checkpoint_dir,
                                                security=security),
            args, api_sock, supervisor, security, link_dashboard=True, tune=True,
            on_started=lambda viser_port: print_urls(args, api_sock, viser_port, security),
            stopping_message=stopping_message, before_close=stop_loop)
    finally:
        stop_loop()
