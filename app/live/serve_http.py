"""How ``serve`` and ``serve --replay`` run the dashboard and the HTTP API around their source.

The source is the control loop (:mod:`app.live.serve`) or a replay
(:mod:`app.live.serve_replay`); once it is ready, :func:`serve_http` starts the viser
dashboard on it (in a helper thread, with a deadline: viser's start-up can hang),
guards the dashboard with the API's access rules (:func:`app.live.viser_guard.harden_viser`),
runs uvicorn on the already-bound API socket until the supervisor stops it, and stops
everything in order. :func:`security_for` builds the access rules of the bound port and
:func:`print_urls` the start-up banner.
"""

from __future__ import annotations

import argparse
import logging
import socket
import sys
import threading
import time
from collections.abc import Callable
from typing import Any

from app.live.supervisor import Supervisor, watch_dashboard

__all__ = ["DASHBOARD_START_TIMEOUT_S", "error", "print_urls", "security_for", "serve_http"]

log = logging.getLogger(__name__)

DASHBOARD_START_TIMEOUT_S = 30.0
"""viser's start-up waits for its server thread without a timeout; serve waits this long at most."""


def error(message: str) -> int:
    """One line on stderr; exit status 2 (refused before anything ran)."""
    print(f"error: {message}", file=sys.stderr, flush=True)
    return 2


def security_for(args: argparse.Namespace, api_sock: socket.socket) -> Any:
    """The API's access rules: the resolved token, the Host names of the bound port, its cookie."""
    from app.live.security import SecurityConfig, allowed_hosts_for, cookie_name_for

    api_port = int(api_sock.getsockname()[1])
    return SecurityConfig(token=args.resolved_token, allowed_hosts=allowed_hosts_for(args.host, api_port,
                                                                                     args.allowed_host),
                          cookie_name=cookie_name_for(api_port))


def serve_http(source: Any, make_app: Callable[[int | None], Any], args: argparse.Namespace,
               api_sock: socket.socket, supervisor: Supervisor, security: Any, *,
               on_started: Callable[[int | None], None], stopping_message: Callable[[], str],
               link_dashboard: bool = False, tune: bool = False,
               before_close: Callable[[], None] | None = None) -> int:
    """What ``serve`` and ``serve --replay`` share once their source (the control loop or a
    replay) is ready: the dashboard on ``source`` (started, guarded by the API's access
    rules, watched by the supervisor), the HTTP API (``make_app(viser_port)`` on uvicorn on
    ``api_sock``, stopped by the supervisor), and the end: ``stopping_message()`` printed,
    ``before_close()`` (the loop: the arm holds), then the dashboard stopped. Returns the
    exit status.

    ``on_started(viser_port)`` runs once uvicorn listens (the URLs are printed then);
    ``link_dashboard`` points the dashboard at the API (its report link); ``tune`` freezes
    the start-up heap (:func:`_tune_runtime`).
    """
    import asyncio

    dashboard = None
    dashboard_ready = True
    try:
        dashboard, dashboard_ready, message = _start_dashboard(source, args, supervisor)
        if message:
            return error(message)
        if supervisor.stopping.is_set():
            return supervisor.exit_code
        viser_port = None if dashboard is None else dashboard.port
        if dashboard is not None:
            if link_dashboard:  # the dashboard links to the report the API serves
                shown = "127.0.0.1" if args.host in ("0.0.0.0", "::") else args.host
                api_port = int(api_sock.getsockname()[1])
                dashboard.api_url = f"http://{shown if ':' not in shown else f'[{shown}]'}:{api_port}"
            message = _guard_dashboard(dashboard, args, security)
            if message:
                return error(message)
            watch_dashboard(supervisor, dashboard)
        server = _uvicorn_server(make_app(viser_port), args)
        if tune:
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
            ok = asyncio.run(_serve_api(server, api_sock, lambda: on_started(viser_port)))
        except Exception as e:
            log.debug("uvicorn died", exc_info=True)
            supervisor.fail(f"the HTTP API server (uvicorn) died ({type(e).__name__}: {e})")
            ok = False
        if not supervisor.stopping.is_set():  # uvicorn ended by itself (or never started)
            supervisor.fail("the HTTP API server (uvicorn) " + ("stopped" if ok else "did not start"))
        print(stopping_message(), flush=True)
        return supervisor.exit_code
    finally:
        if before_close is not None:
            before_close()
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


def print_urls(args: argparse.Namespace, api_sock: socket.socket, viser_port: int | None,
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
