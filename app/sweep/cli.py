"""``python -m app sweep``: the command line of a parameter sweep.

Exit status: 0 when every cell finished (incomplete runs, where a circuit hit the time
limit, are data: counted and warned about); 1 when a cell raised; 2 for a grid, task or
engine refused before anything ran (one line on stderr); 130 when interrupted (Ctrl-C or
SIGTERM: the finished cells are stored, the same command resumes).
"""

from __future__ import annotations

import argparse
import json
import signal
import sys
from pathlib import Path
from types import FrameType
from typing import Any

__all__ = ["add_sweep_arguments", "run_sweep_command"]

DEFAULT_TRAIN, DEFAULT_DPCC = 30, 53
"""The experiment command's defaults (the paper's maze protocol)."""


def add_sweep_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--task", required=True, help="T[,T2...]: built-in layout names or layout JSON paths")
    p.add_argument("--grid", action="append", default=[], metavar="NAME=V1,V2,...",
                   help="a setting of the experiment and its values (repeat for more axes; "
                        "NAME: k, gamma, lambda, alpha, rate_hz, ... any field of the experiment's config)")
    p.add_argument("--seeds", type=int, required=True, help="seeds per combination: 0 .. N-1")
    p.add_argument("--train-circuits", type=int, default=None, help=f"TPC circuits per run (default {DEFAULT_TRAIN})")
    p.add_argument("--dpcc-circuits", type=int, default=None, help=f"DPCC circuits per run (default {DEFAULT_DPCC})")
    p.add_argument("--out", type=Path, required=True, help="sweep folder (rerun with the same folder to resume)")
    p.add_argument("--engine", choices=("local", "ray"), default="local",
                   help="local: a process pool on this machine; ray: Ray (pip install -e '.[sweep]')")
    p.add_argument("--address", default=None, help="Ray cluster address to join (default: start a local Ray)")
    p.add_argument("--workers", type=int, default=None, help="cells at once (default: the CPUs available)")
    p.add_argument("--no-figures", action="store_true", help="skip the PNG plots")
    p.add_argument("--json", action="store_true", help="print exactly the summary.json document on stdout")


def _refuse(msg: str) -> int:
    print(f"error: {msg}", file=sys.stderr)
    return 2


def _cells(args: argparse.Namespace) -> tuple[list[Any], dict[str, list[Any]], dict[str, Any]]:
    """Parse and validate everything; raises GridError with a one-line message."""
    from app.experiment.runner import ExperimentConfig
    from app.sweep._grid import GridError, expand_cells, parse_grid

    tasks = [t.strip() for t in args.task.split(",")]
    if any(not t for t in tasks):
        raise GridError(f"--task {args.task!r}: empty task name")
    if len(set(tasks)) != len(tasks):
        raise GridError(f"--task {args.task!r}: a task listed twice")
    if args.seeds < 1:
        raise GridError(f"--seeds must be at least 1, got {args.seeds}")
    if args.workers is not None and args.workers < 1:
        raise GridError(f"--workers must be at least 1, got {args.workers}")
    grid = parse_grid(args.grid)
    for name, opt in (("train_circuits", args.train_circuits), ("dpcc_circuits", args.dpcc_circuits)):
        if name in grid and opt is not None:
            raise GridError(f"{name} is both on the grid and given as --{name.replace('_', '-')}")
    train = DEFAULT_TRAIN if args.train_circuits is None else args.train_circuits
    dpcc = DEFAULT_DPCC if args.dpcc_circuits is None else args.dpcc_circuits
    try:
        base = ExperimentConfig(task=tasks[0], train_circuits=train, dpcc_circuits=dpcc)
    except ValueError as e:
        raise GridError(str(e)) from None
    cells = expand_cells(tasks, grid, list(range(args.seeds)), base)
    meta = {"tasks": tasks, "seeds": list(range(args.seeds)), "train_circuits": train, "dpcc_circuits": dpcc}
    return cells, grid, meta


def _sigterm(signum: int, frame: FrameType | None) -> None:
    raise KeyboardInterrupt


def run_sweep_command(args: argparse.Namespace) -> int:
    """Validate, run, write, print; the exit status (module docstring)."""
    from app.sweep._api import sweep
    from app.sweep._engines import EngineError
    from app.sweep._grid import GridError
    from app.sweep._results import print_summary
    from app.sweep._runner import SweepInterrupted

    try:
        cells, grid, meta = _cells(args)
    except GridError as e:
        return _refuse(str(e))
    if args.address is not None and args.engine != "ray":
        return _refuse("--address is for --engine ray")
    previous = signal.signal(signal.SIGTERM, _sigterm)
    try:
        outcome = sweep(cells, args.out, grid=grid, engine=args.engine, workers=args.workers,
                        address=args.address, figures=not args.no_figures, meta=meta)
    except EngineError as e:
        return _refuse(str(e))
    except SweepInterrupted as e:
        print(str(e), file=sys.stderr)
        return 130
    finally:
        signal.signal(signal.SIGTERM, previous)
    run = outcome.run
    if args.json:
        sys.stdout.write(outcome.paths["summary_json"].read_text())
    else:
        print_summary(outcome.summary, list(grid))
        over = outcome.meta.get("engine_overhead")
        print(f"{len(cells)} cells: {run.ran} run now, {run.skipped} already done, {len(run.failures)} failed; "
              f"{run.wall_s:.1f} s" + (f" on {outcome.meta['workers']} {args.engine} workers" if run.ran else ""))
        if over:
            print(f"engine overhead per cell: median {over['overhead_s'] * 1000:.0f} ms "
                  f"({over['fraction']:.1%} of the median cell, {over['cell_time_s']:.2f} s)")
        shown = [p.name for k, p in outcome.paths.items()]
        print(f"wrote {args.out}/: {' '.join(shown)}")
        if "results_parquet" not in outcome.paths:
            print("(results.parquet not written: pyarrow is not installed; pip install -e '.[sweep]')")
    incomplete = sum(not r["completed"] for r in outcome.rows)
    if incomplete:
        print(f"WARNING: {incomplete} runs stopped early (a circuit exceeded the time limit)", file=sys.stderr)
    for cell, err in run.failures:
        print(f"FAILED {json.dumps(dict(cell.settings))} {cell.config.task} seed {cell.config.seed}: {err}",
              file=sys.stderr)
    return 1 if run.failures else 0
