"""The commands that read a recorded session: ``replay``, ``export`` and ``report``.

``python -m app replay SESSION`` re-runs a recording's angles through the learner
offline and plots it (:mod:`app.experiment.replay`); ``export`` writes its per-step
log as CSV or Parquet; ``report`` writes the HTML report (:mod:`app.experiment.report`).
:mod:`app.cli` registers these parsers and calls these functions, as it does for
``sweep`` (:mod:`app.sweep.cli`) and ``serve`` (:mod:`app.live.serve`).

Exit status: 0 done; 2 refused before any work (one line on stderr: a missing
session, a setting out of range, an output path that cannot be written).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from app.core.paths import check_output_file

__all__ = ["add_replay_parsers", "add_report_parser", "run_replay", "run_export", "run_report", "refuse"]


def refuse(message: str) -> int:
    """Print ``error: message`` on stderr; exit status 2."""
    print(f"error: {message}", file=sys.stderr)
    return 2


def add_replay_parsers(sub: argparse._SubParsersAction) -> None:
    """``replay`` and ``export``."""
    p = sub.add_parser("replay", help="re-run a recorded session's angles through the learner offline and plot it")
    p.add_argument("session", type=Path, help="a session folder (runs/sessions/...) or its session.mcap / steps.csv")
    p.add_argument("--task", default=None, help="the session's task layout: reproduce the live feature range exactly")
    from app.learning.settings import LEARNER_FIELDS

    p.add_argument("--gamma", default=0.95, **LEARNER_FIELDS["gamma"].cli())
    p.add_argument("--lambda", dest="lambda_", default=0.95, **LEARNER_FIELDS["lambda_"].cli())
    p.add_argument("--alpha", default=0.3, **LEARNER_FIELDS["alpha"].cli())
    p.add_argument("--out", type=Path, default=None, help="PNG path (default: <session>/replay.png)")
    q = sub.add_parser("export", help="export a recorded session's per-step log as CSV or Parquet")
    q.add_argument("session", type=Path)
    q.add_argument("--format", choices=("csv", "parquet"), default="csv")
    q.add_argument("--out", type=Path, required=True)


def add_report_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("report", help="Table I, the figures and the settings of a recorded live session, as HTML",
                       description="Reads a recorded session folder (runs/sessions/<session>/) and writes "
                       "index.html (Table I per phase, per circuit with its k and mode, the settings timeline, "
                       "the figures) and summary.json.")
    p.add_argument("session", type=Path, help="a session folder (runs/sessions/...)")
    p.add_argument("--out", type=Path, default=None, help="output folder (default: <session>/report)")


def run_report(args: argparse.Namespace) -> int:
    from app.experiment.report import write_report

    try:  # write_report checks the session folder, then the output folder, before any work
        index = write_report(args.session, args.out)
    except ValueError as e:
        return refuse(str(e))
    print(f"wrote {index} and {index.parent / 'summary.json'}")
    return 0


def run_replay(args: argparse.Namespace) -> int:
    from app.experiment.replay import plot_replay, replay
    from app.learning.settings import LearnerSettings

    try:
        LearnerSettings(gamma=(args.gamma,), lambda_=args.lambda_, alpha=args.alpha)
    except ValueError as e:
        return refuse(str(e))
    if not args.session.exists():
        return refuse(f"no such session log: {args.session}")
    base = args.session if args.session.is_dir() else args.session.parent
    out_png = args.out or base / "replay.png"
    problem = check_output_file(out_png)
    if problem:
        return refuse(problem)
    try:
        lo = hi = None
        if args.task:
            from app.tasks import load_task

            t = load_task(args.task)
            lo, hi = t.lo_rad, t.hi_rad
        res = replay(args.session, lo_rad=lo, hi_rad=hi, gamma=args.gamma, lambda_=args.lambda_, alpha=args.alpha)
    except ValueError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    out = plot_replay(res, out_png)
    print(f"replayed {len(res['t_s'])} steps of {res['source']}")
    for j in res["joints"]:
        print(f"  {j}: NRMSE vs ideal outcome: live {res['nrmse_live'][j]:.3f}, replayed {res['nrmse_replayed'][j]:.3f}")
    print(f"wrote {out}")
    return 0


def run_export(args: argparse.Namespace) -> int:
    from app.experiment.replay import export

    if not args.session.exists():
        return refuse(f"no such session log: {args.session}")
    problem = check_output_file(args.out)
    if problem:
        return refuse(problem)
    try:
        out = export(args.session, args.out, args.format)
    except ValueError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    print(f"wrote {out}")
    return 0
