"""The ``serve`` command line: its options, and their validation before anything starts.

Kept apart from :mod:`app.live.serve` and free of heavy imports: the CLI builds
this parser even for ``experiment``, and a bad port or host must be refused (one
line, exit 2) before the web stack or the arm are touched.
"""

from __future__ import annotations

import argparse
import ipaddress
import re
import socket
from pathlib import Path
from typing import Any

from app.control.switching_names import SWITCHINGS

__all__ = ["add_serve_arguments", "assist_selection", "backend_options", "checkpoint_path", "loop_config",
           "validate_assist_args", "validate_network_args", "validate_output_paths"]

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
    from app.live.input_fields import INPUT_FIELDS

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
    parser.add_argument("--replay", type=Path, default=None, metavar="SESSION_DIR",
                        help="play a recorded session (runs/sessions/...) in the dashboard with a time slider, "
                             "play/pause and speed; no arm is connected and the API is read-only")
    parser.add_argument("--seed", type=int, default=0)
    # (The names are not listed here: that needs the strategies, and this parser is built
    # for every command without numpy; the one check is validate_assist_args.)
    parser.add_argument("--assist", default="paper", metavar="NAME",
                        help="assistance of the DPCC mode (default paper: the paper's Eq. 1, the reproduction); "
                             "the names and their parameters: `python -m app experiment --list-assists`; "
                             "changeable live (PATCH /api/settings, the dashboard)")
    parser.add_argument("--assist-param", action="append", default=[], metavar="NAME=VALUE",
                        help="a parameter of --assist (repeatable; names and ranges in --list-assists)")
    parser.add_argument("--switching", choices=sorted(SWITCHINGS), default="fixed",
                        help="which joint a toggle reaches: " + "; ".join(f"{k}: {v}" for k, v in SWITCHINGS.items()))


_HOST_LABEL = re.compile(r"^(?!-)[a-z0-9-]{1,63}(?<!-)$", re.IGNORECASE)


def _host_problem(host: str) -> str | None:
    """Why ``host`` cannot be a bind address (None: it is an IP address or a well-formed name)."""
    if not host:
        return "--host must not be empty (0.0.0.0 binds every interface)"
    if host.startswith("["):
        return f"--host {host!r}: give an IPv6 address without brackets"
    try:
        ipaddress.ip_address(host)
        return None
    except ValueError:
        pass
    name = host.removesuffix(".")
    if len(name) > 253 or not all(_HOST_LABEL.match(label) for label in name.split(".")) or name.replace(
            ".", "").isdigit():
        return f"--host {host!r} is neither an IP address nor a host name"
    return None


def validate_network_args(args: argparse.Namespace) -> str | None:
    """The first problem with the ports and the host, as one line (None: all fine).

    Ports must be 0..65535 (0: any free port). Without this, ``getaddrinfo`` takes
    the port modulo 65536 (``--api-port 99999`` served on 34463) and viser's thread
    dies with an ``OverflowError``. A host must be an IP address or a host name
    that resolves. Runs before anything starts and imports nothing heavy.
    """
    for option in ("api_port", "viser_port"):
        port = getattr(args, option)
        if not 0 <= port <= 65535:
            return f"--{option.replace('_', '-')} must be a port number in 0..65535, got {port}"
    if args.api_port == args.viser_port and args.api_port != 0:
        return f"--api-port and --viser-port are both {args.api_port}"
    problem = _host_problem(args.host)
    if problem:
        return problem
    try:
        socket.getaddrinfo(args.host, None, type=socket.SOCK_STREAM, flags=socket.AI_PASSIVE)
    except (socket.gaierror, UnicodeError) as e:
        return f"--host {args.host!r} does not resolve ({getattr(e, 'strerror', None) or e})"
    return None


def validate_output_paths(args: argparse.Namespace) -> str | None:
    """The first problem with where serve writes (``--record-dir``, ``--checkpoint``), as one
    line (None: both can be created and written). Runs before anything starts; a replay
    writes nothing, so it checks nothing."""
    from app.core.paths import check_output_dir, check_output_file

    if getattr(args, "replay", None) is not None:
        return None
    if str(args.record_dir).lower() != "none":
        problem = check_output_dir(Path(args.record_dir), "--record-dir")
        if problem:
            return problem
    ckpt = checkpoint_path(args)
    return None if ckpt is None else check_output_file(ckpt, "--checkpoint")


def assist_selection(args: argparse.Namespace) -> Any:
    """``--assist`` and ``--assist-param`` as a validated selection; ValueError naming the
    option and what is wrong (the messages of :func:`~app.control.assist.select_assist`)."""
    from app.control.assist import parse_assignments, select_assist

    params = parse_assignments(getattr(args, "assist_param", None))
    try:
        return select_assist(getattr(args, "assist", "paper"), params)
    except ValueError as e:
        raise ValueError(f"--assist: {e}") from None


def validate_assist_args(args: argparse.Namespace) -> str | None:
    """The problem with ``--assist``/``--assist-param`` as one line (None: a valid selection).
    Runs before anything starts, like the network and path checks."""
    try:
        assist_selection(args)
    except ValueError as e:
        return str(e)
    return None


def backend_options(items: list[str]) -> dict[str, Any]:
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


def checkpoint_path(args: argparse.Namespace) -> Path | None:
    return None if args.checkpoint is None or str(args.checkpoint).lower() == "none" else Path(args.checkpoint)


def loop_config(args: argparse.Namespace) -> Any:
    from app.live.loop import LoopConfig

    record = None if str(args.record_dir).lower() == "none" else Path(args.record_dir)
    n = args.train_circuits
    return LoopConfig(
        arm=args.arm, backend=args.backend, backend_options=backend_options(args.backend_option),
        emg_calibration=args.emg_calibration, emg_stream=args.emg_stream, emg_toggle=args.emg_toggle,
        task=args.task, rate_hz=args.rate_hz, input_source=args.input_source,
        auto_dpcc_after=None if n < 0 else n, record_dir=record, checkpoint_path=checkpoint_path(args),
        checkpoint_every_s=args.checkpoint_every_s, seed=args.seed, assist=assist_selection(args),
        switching=getattr(args, "switching", "fixed"),
    )
