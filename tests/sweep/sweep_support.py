"""Helpers of the sweep tests: the tiny grid, running the CLI in-process, reading results."""

from __future__ import annotations

import contextlib
import csv
import io
from pathlib import Path
from typing import Any

from app.cli import main

TINY = ["--task", "maze", "--grid", "k=0.05,0.1", "--grid", "gamma=0.9,0.95", "--seeds", "2",
        "--train-circuits", "1", "--dpcc-circuits", "1"]
"""A 2 x 2 grid, 2 seeds, one circuit per phase: 8 cells of about a second each."""

TIMING = {"wall_time_s", "cell_time_s"}
"""Columns that are measured, not computed: they differ between identical runs."""


def run_cli(argv: list[str]) -> tuple[int, str, str]:
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        code = main(argv)
    return code, out.getvalue(), err.getvalue()


def read_rows(path: Path) -> list[dict[str, Any]]:
    with path.open() as f:
        return list(csv.DictReader(f))


def without_timing(rows: list[dict[str, Any]]) -> list[dict[str, Any]]:
    return [{k: v for k, v in r.items() if k not in TIMING} for r in rows]
