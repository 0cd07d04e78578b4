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
import threading
import time
from typing import Any

from app.live.serve_options import (
    add_serve_arguments,
    checkpoint_path,
    loop_config,
    validate_assist_args,
    validate_network_args,
    validate_output_paths,
)
from app.live.supervisor import Supervisor, emergency_hold, watch_dashboard, watch_loop

__all__ = ["PortInUse", "add_serve_arguments", "run_serve", "validate_network_args"]

log = logging.getLogger(__name__)

DASHBOARD_START_TIMEOUT_S = 30.0
"""viser's start-up waits for its server thread without a timeout; serve waits this long at most."""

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


def _error(message: str) -> int:
    print(f"error: {message}", file=sys.stderr, flush=True)
    return 2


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
    import asyncio

    from app.live.api import create_app
    from app.live.loop import ControlLoop
    from app.live.security import SecurityConfig, allowed_hosts_for, cookie_name_for
    from app.session.checkpoint import CheckpointError, load_checkpoint

    token: str | None = args.resolved_token
    api_port = int(api_sock.getsockname()[1])
    security = SecurityConfig(token=token, allowed_hosts=allowed_hosts_for(args.host, api_port, args.allowed_host),
                              cookie_name=cookie_name_for(api_port))
    try:
        loop = ControlLoop(loop_config(args))
    except Exception as e:  # a bad option or an arm that cannot be reached: one line, no traceback
        log.debug("the control loop could not be built", exc_info=True)
        return _error(str(e) if isinstance(e, (ValueError, KeyError, OSError)) else f"{type(e).__name__}: {e}")
    supervisor.emergency = lambda: emergency_hold(loop)
    dashboard = None
    dashboard_ready = True
    refused: list[bool] = []
    try:
        ckpt = checkpoint_path(args)
        if args.resume:
            if ckpt is None or not ckpt.is_file():
                refused.append(True)
                return _error(f"--resume: no checkpoint at {ckpt}")
            try:
                meta = load_checkpoint(loop.session, ckpt)
            except CheckpointError as e:
                refused.append(True)  # stop() must not overwrite the file it refused
                return _error(f"{e} (move it away or choose another --checkpoint)")
            print(f"resumed the learner from {ckpt} (step {meta.get('step')})", flush=True)
        if supervisor.stopping.is_set():
            return supervisor.exit_code
        loop.start()
        watch_loop(supervisor, loop)
        dashboard, dashboard_ready, message = _start_dashboard(loop, args, supervisor)
        if message:
            return _error(message)
        if supervisor.stopping.is_set():
            return supervisor.exit_code
        viser_port = None if dashboard is None else dashboard.port
        if dashboard is not None:  # the dashboard links to the report the API serves
            shown = "127.0.0.1" if args.host in ("0.0.0.0", "::") else args.host
            dashboard.api_url = f"http://{shown if ':' not in shown else f'[{shown}]'}:{api_port}"
        if dashboard is not None:
            message = _guard_dashboard(dashboard, args, security)
            if message:
                return _error(message)
            watch_dashboard(supervisor, dashboard)
        app = create_app(loop, viser_port=viser_port, checkpoint_dir=args.checkpoint_dir, security=security)
        server = _uvicorn_server(app, args)
        _tune_runtime()

        def stop_uvicorn() -> None:
            server.should_exit = True
            if supervisor.failure is not None or len(supervisor.signals) > 1:
                server.force_exit = True  # a failure or a second signal: do not wait for open connections

        supervisor.on_stop(stop_uvicorn)
        if supervisor.stopping.is_set():
            return supervisor.exit_code
        supervisor.starting = False
        try:
            ok = asyncio.run(_serve_api(server, api_sock, lambda: _print_urls(args, api_sock, viser_port, security)))
        except Exception as e:
            log.debug("uvicorn died", exc_info=True)
            supervisor.fail(f"the HTTP API server (uvicorn) died ({type(e).__name__}: {e})")
            ok = False
        if not supervisor.stopping.is_set():  # uvicorn ended by itself (or never started)
            supervisor.fail("the HTTP API server (uvicorn) " + ("stopped" if ok else "did not start"))
        ckpt = checkpoint_path(args)
        print("stopping: the arm holds" + (f", learner saved to {ckpt}" if ckpt and not refused else ""), flush=True)
        return supervisor.exit_code
    finally:
        loop.stop(checkpoint=not refused)  # first: the arm holds, the recording is closed
        if dashboard is not None and dashboard_ready:
            try:
                dashboard.stop()
            except Exception as e:  # a viser whose thread died cannot be stopped cleanly: it dies with us
                log.debug("dashboard stop failed: %s", e)


def _uvicorn_server(app: Any, args: argparse.Namespace) -> Any:
    import uvicorn

    from app.live.api import MAX_BODY_BYTES

    class _Uvicorn(uvicorn.Server):
        """uvicorn without its own signal handlers: serve's stay in place, so a signal also
        reaches the supervisor (and its deadline) while uvicorn runs."""

        def capture_signals(self) -> Any:
            import contextlib

            return contextlib.nullcontext()

    # proxy_headers=False: the client address (loopback or not) is the socket's peer, never a header.
    # lifespan="off": the app has no start-up or shutdown hooks (the loop is started and stopped
    # here), and a forced exit would otherwise cancel the lifespan task with a logged traceback.
    config = uvicorn.Config(app, host=args.host, port=args.api_port, ws="websockets-sansio",
                            log_level="warning", timeout_graceful_shutdown=3, lifespan="off",
                            ws_max_size=MAX_BODY_BYTES, proxy_headers=False, server_header=False)
    return _Uvicorn(config)


def _tune_runtime() -> None:
    """Keep the control-loop thread on time beside the API and the dashboard in one process.

    ``gc.freeze()`` after start-up moves the start-up heap (viser, trimesh, FastAPI,
    numpy: ~130k objects with the dashboard) to the permanent generation, so a full
    garbage collection, which stops every thread and so the loop, scans only what
    was allocated since: 0.005 ms instead of 26 ms (API only) to 84 ms (with the
    dashboard), measured on the 2-core VM.
    """
    import gc

    gc.collect()
    gc.freeze()


def _guard_dashboard(dashboard: Any, args: argparse.Namespace, security: Any) -> str | None:
    """Apply :func:`app.live.viser_guard.harden_viser` with the API's token and cookie; an error
    message if viser cannot be guarded (then nothing is served)."""
    server = getattr(dashboard, "server", None)
    if server is None:  # not a viser dashboard (tests stand one in)
        return None
    from app.live.security import allowed_hosts_for
    from app.live.viser_guard import harden_viser

    try:
        harden_viser(server, token=security.token, cookie_name=security.cookie_name, stats=security.stats,
                     allowed_hosts=allowed_hosts_for(args.host, int(dashboard.port), args.allowed_host))
    except RuntimeError as e:
        return str(e)
    return None


def _start_dashboard(loop: Any, args: argparse.Namespace,
                     supervisor: Supervisor) -> tuple[Any, bool, str | None]:
    """(dashboard or None, whether its start returned, error message or None).

    ``Dashboard.start`` runs in a helper thread while this one waits: viser's
    start-up waits without a timeout for its server thread, which may have died
    (the supervisor sees that through the thread's exception), and a signal must
    still stop the service meanwhile.
    """
    if getattr(args, "no_dashboard", False):
        return None, True, None
    try:
        from app.live.dashboard import Dashboard
    except ImportError as e:
        print(f"warning: no dashboard ({e}); serving the API only", file=sys.stderr, flush=True)
        return None, True, None
    dashboard = Dashboard(loop, host=args.host, port=args.viser_port)
    errors: list[BaseException] = []

    def start() -> None:
        try:
            dashboard.start()
        except BaseException as e:
            errors.append(e)

    supervisor.phase = "the dashboard's start-up (viser)"
    starter = threading.Thread(target=start, name="dashboard-start", daemon=True)
    starter.start()
    deadline = time.monotonic() + DASHBOARD_START_TIMEOUT_S
    while starter.is_alive() and not supervisor.stopping.is_set() and time.monotonic() < deadline:
        starter.join(timeout=0.05)
    supervisor.phase = "start-up"
    if starter.is_alive():
        if not supervisor.stopping.is_set():
            supervisor.fail(f"the dashboard did not start within {DASHBOARD_START_TIMEOUT_S:.0f} s")
        return None, False, None
    if errors:
        err = errors[0]
        return dashboard, True, f"the dashboard could not start: {type(err).__name__}: {err}"
    if args.viser_port != 0 and dashboard.port != args.viser_port:
        # viser moves to the next free port when its port is taken: refuse instead.
        return dashboard, True, f"dashboard port {args.viser_port} was taken (viser moved to {dashboard.port})"
    return dashboard, True, None


async def _serve_api(server: Any, sock: socket.socket, on_started: Any) -> bool:
    import asyncio

    task = asyncio.create_task(server.serve(sockets=[sock]))
    while not server.started and not task.done():
        await asyncio.sleep(0.02)
    if server.started:
        on_started()
    await task
    return bool(server.started)


def _print_urls(args: argparse.Namespace, api_sock: socket.socket, viser_port: int | None,
                security: Any = None) -> None:
    shown = args.host
    if shown in ("0.0.0.0", "::"):
        import socket as _socket

        shown = _socket.gethostname() or "localhost"
    host = shown if ":" not in shown else f"[{shown}]"
    port = api_sock.getsockname()[1]
    base = f"http://{host}:{port}"
    token = getattr(security, "token", None)
    source = getattr(args, "token_source", "none")
    page = f"{base}/"
    if token is not None and source == "generated":
        page = f"{base}/?token={token}"  # printed once, here: it is also in the token file
    lines = ["DPCC live system running", f"  API          {base}/api", f"  API docs     {base}/docs",
             f"  dashboard    http://{host}:{viser_port}/" if viser_port is not None else "  dashboard    (none)",
             f"  input page   {page}"]
    if token is not None:
        where = {"generated": f"generated, saved to {args.token_file} (mode 0600)",
                 "file": f"read from {args.token_file}", "env": "from DPCC_TOKEN",
                 "option": "from --token"}.get(source, source)
        lines += [f"  access token {where}: every request except /api/health needs it",
                  "               (Authorization: Bearer <token>; a browser on this machine gets it as a cookie "
                  "from the input page,",
                  "               any other browser by opening the input page once with ?token=<token>)"]
        allowed = sorted(getattr(security, "allowed_hosts", None) or ())
        if args.host not in ("127.0.0.1", "localhost", "::1"):
            lines.append(f"  Host names accepted (more with --allowed-host): {', '.join(allowed)}")
    else:
        lines.append("  no access token: loopback only (anyone on this machine may connect)")
    lines.append("Ctrl-C stops (the arm holds; the recording is closed).")
    print("\n".join(lines), flush=True)
