"""``python -m app serve``: the control loop, the HTTP API and the viser dashboard in one process.

Start-up order: both ports are checked first (a taken port is an error, never a
silent move to another port), then the loop starts, then the dashboard, then
uvicorn in the main thread. Ctrl-C or SIGTERM stops uvicorn, then the
dashboard, then the loop (which holds the arm, checkpoints and closes the
recording).

Access (see :mod:`app.live.security`): both servers bind 127.0.0.1 by default
and then need no token. Any other ``--host`` needs an access token
(``--token``, ``DPCC_TOKEN``, or the private ``--token-file``; generated,
stored with mode 0600 and printed once if there is none); every request except
``/api/health`` must then carry it (a browser gets it as a cookie, see there).
The Host header is checked against the bound host, the loopback names and
``--allowed-host``; the dashboard gets the same checks through
:func:`app.live.viser_guard.harden_viser`, which also disables viser's public
share tunnel.
"""

from __future__ import annotations

import argparse
import signal
import socket
import sys
from pathlib import Path
from typing import Any

__all__ = ["add_serve_arguments", "run_serve", "PortInUse"]

# Imports here stay light: the CLI builds this parser even for `experiment`.


def add_serve_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--host", default="127.0.0.1",
                        help="interface for the API and the dashboard (default 127.0.0.1). Any other address "
                             "requires an access token (--token, DPCC_TOKEN or --token-file; generated if none)")
    parser.add_argument("--token", default=None,
                        help="access token (at least 16 characters) required by every request except "
                             "/api/health; default: $DPCC_TOKEN; on loopback without it no token is required. "
                             "Prefer DPCC_TOKEN: a command line is visible to other users in ps")
    parser.add_argument("--token-file", type=Path, default=Path("runs/token"),
                        help="off loopback without --token/DPCC_TOKEN: the token is read from this file if it "
                             "is private (mode 0600), else generated and written there (default runs/token)")
    parser.add_argument("--allowed-host", action="append", default=[], metavar="NAME[:PORT]",
                        help="also accept this Host header (a name clients use to reach the server; repeatable). "
                             "Always accepted: the bound host, localhost, 127.0.0.1, [::1]")
    parser.add_argument("--api-port", type=int, default=8000, help="HTTP API and input page port (default 8000)")
    parser.add_argument("--viser-port", type=int, default=8080, help="viser dashboard port (default 8080)")
    parser.add_argument("--backend", default="sim", help="arm backend: sim (default), brachioplexus, dynamixel")
    parser.add_argument("--backend-option", action="append", default=[], metavar="KEY=VALUE",
                        help="backend option, repeatable (e.g. port=/dev/ttyUSB0, state_port=30007; see docs/hardware.md)")
    parser.add_argument("--arm", default="bento_arm", help="arm model under arm_models/ (default bento_arm)")
    parser.add_argument("--task", default="waypoints", help="built-in layout name or PATH to a layout JSON")
    from app.control.settings import CONTROL_FIELDS  # ranges and choices: the settings' field tables
    from app.live.input_arbiter import INPUT_FIELDS

    parser.add_argument("--rate-hz", default=30.0, **CONTROL_FIELDS["rate_hz"].cli("30"))
    parser.add_argument("--input-source", default="sim", choices=INPUT_FIELDS["input_source"].choices,
                        help="who drives the arm at start (default sim: the simulated user)")
    parser.add_argument("--emg-calibration", type=Path, default=None,
                        help="EMG calibration file (python -m app.inputs.emg); enables the emg input source")
    parser.add_argument("--emg-stream", default=None, help="LSL stream name (default: the first stream of type EMG)")
    parser.add_argument("--emg-toggle", choices=["site", "cocontraction"], default="site",
                        help="toggle by a third EMG site (default) or by co-contraction of the two sites")
    parser.add_argument("--train-circuits", type=int, default=5,
                        help="switch from TPC to DPCC after this many circuits (0: start in DPCC; -1: never)")
    parser.add_argument("--record-dir", default="runs/sessions",
                        help='session recordings go here (default runs/sessions; "none" disables recording)')
    parser.add_argument("--checkpoint", type=Path, default=Path("runs/checkpoints/latest.npz"),
                        help="learner checkpoint, saved atomically every minute and at exit ('none': never)")
    parser.add_argument("--resume", action="store_true",
                        help="start from --checkpoint (a corrupt or incompatible one is refused and left in place)")
    parser.add_argument("--checkpoint-every-s", type=float, default=60.0,
                        help="save the learner to --checkpoint this often (default 60 s)")
    parser.add_argument("--checkpoint-dir", type=Path, default=Path("runs/checkpoints"),
                        help="folder the API may save learner checkpoints to and load them from")
    parser.add_argument("--no-dashboard", action="store_true", help="serve the API only (no viser dashboard)")
    parser.add_argument("--seed", type=int, default=0)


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


def _backend_options(items: list[str]) -> dict[str, Any]:
    """``KEY=VALUE`` strings to backend options (ints, floats and true/false converted)."""
    out: dict[str, Any] = {}
    for item in items:
        key, sep, raw = item.partition("=")
        if not sep or not key:
            raise ValueError(f"--backend-option wants KEY=VALUE, got {item!r}")
        value: Any = raw
        if raw.lower() in ("true", "false"):
            value = raw.lower() == "true"
        else:
            for conv in (int, float):
                try:
                    value = conv(raw)
                    break
                except ValueError:
                    pass
        out[key.replace("-", "_")] = value
    return out


def _checkpoint_path(args: argparse.Namespace) -> Path | None:
    return None if args.checkpoint is None or str(args.checkpoint).lower() == "none" else Path(args.checkpoint)


def _loop_config(args: argparse.Namespace) -> Any:
    from app.live.loop import LoopConfig

    record = None if str(args.record_dir).lower() == "none" else Path(args.record_dir)
    n = args.train_circuits
    return LoopConfig(
        arm=args.arm, backend=args.backend, backend_options=_backend_options(args.backend_option),
        emg_calibration=args.emg_calibration, emg_stream=args.emg_stream, emg_toggle=args.emg_toggle,
        task=args.task, rate_hz=args.rate_hz, input_source=args.input_source,
        auto_dpcc_after=None if n < 0 else n, record_dir=record, checkpoint_path=_checkpoint_path(args),
        checkpoint_every_s=args.checkpoint_every_s, seed=args.seed,
    )


def run_serve(args: argparse.Namespace) -> int:
    stop_requested: list[int] = []

    def on_signal(sig: int, frame: object) -> None:
        # Before and after uvicorn runs (uvicorn has its own handlers meanwhile, and
        # re-raises the signal it caught once it has shut down).
        stop_requested.append(sig)

    old_handlers = {s: signal.signal(s, on_signal) for s in (signal.SIGINT, signal.SIGTERM)}
    try:
        return _serve(args, stop_requested)
    finally:
        for s, h in old_handlers.items():
            signal.signal(s, h)


def _serve(args: argparse.Namespace, stop_requested: list[int]) -> int:
    from app.live.security import allowed_hosts_for, resolve_token

    if args.api_port == args.viser_port and args.api_port != 0:
        return _error(f"--api-port and --viser-port are both {args.api_port}")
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
        return _run(args, api_sock, stop_requested)
    finally:
        api_sock.close()


def _run(args: argparse.Namespace, api_sock: socket.socket, stop_requested: list[int]) -> int:
    import asyncio

    import uvicorn

    from app.live.api import MAX_BODY_BYTES, create_app
    from app.live.loop import ControlLoop
    from app.live.security import SecurityConfig, allowed_hosts_for, cookie_name_for
    from app.session.checkpoint import CheckpointError, load_checkpoint

    token: str | None = args.resolved_token
    api_port = int(api_sock.getsockname()[1])
    security = SecurityConfig(token=token, allowed_hosts=allowed_hosts_for(args.host, api_port, args.allowed_host),
                              cookie_name=cookie_name_for(api_port))
    try:
        loop = ControlLoop(_loop_config(args))
    except (ValueError, KeyError, OSError, TypeError) as e:
        return _error(str(e))
    dashboard = None
    refused: list[bool] = []
    try:
        ckpt = _checkpoint_path(args)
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
        loop.start()
        dashboard, message = _start_dashboard(loop, args)
        if message:
            return _error(message)
        viser_port = None if dashboard is None else dashboard.port
        if dashboard is not None:
            message = _guard_dashboard(dashboard, args, security)
            if message:
                return _error(message)
        app = create_app(loop, viser_port=viser_port, checkpoint_dir=args.checkpoint_dir, security=security)
        # proxy_headers=False: the client address (loopback or not) is the socket's peer, never a header.
        config = uvicorn.Config(app, host=args.host, port=args.api_port, ws="websockets-sansio",
                                log_level="warning", timeout_graceful_shutdown=3,
                                ws_max_size=MAX_BODY_BYTES, proxy_headers=False, server_header=False)
        server = uvicorn.Server(config)
        _tune_runtime()
        if stop_requested:
            return 0
        ok = asyncio.run(_serve_api(server, api_sock, lambda: _print_urls(args, api_sock, viser_port, security)))
        ckpt = _checkpoint_path(args)
        print("stopping: the arm holds" + (f", learner saved to {ckpt}" if ckpt else ""), flush=True)
        return 0 if ok else 1
    finally:
        if dashboard is not None:
            dashboard.stop()
        loop.stop(checkpoint=not refused)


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
        harden_viser(server, token=security.token, cookie_name=security.cookie_name,
                     allowed_hosts=allowed_hosts_for(args.host, int(dashboard.port), args.allowed_host))
    except RuntimeError as e:
        return str(e)
    return None


def _start_dashboard(loop: Any, args: argparse.Namespace) -> tuple[Any, str | None]:
    """(dashboard or None, error message or None)."""
    if getattr(args, "no_dashboard", False):
        return None, None
    try:
        from app.live.dashboard import Dashboard
    except ImportError as e:
        print(f"warning: no dashboard ({e}); serving the API only", file=sys.stderr, flush=True)
        return None, None
    dashboard = Dashboard(loop, host=args.host, port=args.viser_port)
    dashboard.start()
    if args.viser_port != 0 and dashboard.port != args.viser_port:
        # viser moves to the next free port when its port is taken: refuse instead.
        return dashboard, f"dashboard port {args.viser_port} was taken (viser moved to {dashboard.port})"
    return dashboard, None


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
