"""One call for a whole sweep: run the cells on an engine, then write the tables and figures."""

from __future__ import annotations

import statistics
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Any, TextIO

from app.sweep._cell import CellStore
from app.sweep._engines import make_engine
from app.sweep._grid import Cell
from app.sweep._plots import plot_sweep
from app.sweep._results import rows_of, summarize_rows, write_tables
from app.sweep._runner import SweepRun, run_cells

__all__ = ["SweepOutcome", "sweep", "engine_overhead"]


@dataclass
class SweepOutcome:
    run: SweepRun
    rows: list[dict[str, Any]]
    """One per finished cell (the results table)."""
    summary: list[dict[str, Any]]
    """Per task and combination: stats over seeds (see :func:`app.sweep._results.summarize_rows`)."""
    meta: dict[str, Any]
    """summary.json without the combinations."""
    paths: dict[str, Path]


class _Idle:
    """The engine of a sweep whose cells are all stored: never asked to run anything."""

    name = "idle"
    slots = 1

    def submit(self, cfg: Any) -> Any:
        raise AssertionError("an idle engine runs nothing")

    def wait(self, handles: list[Any], timeout_s: float) -> list[Any]:
        return []

    def cancel(self) -> None:
        pass

    def close(self) -> None:
        pass


def engine_overhead(run: SweepRun) -> dict[str, float] | None:
    """Median per-cell overhead of the engine among the cells run now: the driver's round trip
    (submit to stored result) minus the time the cell spent in its worker; with the median cell
    time and CPU time (a CPU time well below the cell time: the workers waited for a core)."""
    docs = [d for d in (run.docs[i] for i in run.ran_now) if d is not None]
    if not docs:
        return None
    over = statistics.median(d["roundtrip_s"] - d["cell_time_s"] for d in docs)
    cell = statistics.median(d["cell_time_s"] for d in docs)
    cpu = statistics.median(d.get("cell_cpu_s", float("nan")) for d in docs)
    return {"overhead_s": over, "cell_time_s": cell, "cell_cpu_s": cpu,
            "fraction": over / cell if cell > 0 else float("nan")}


def sweep(cells: list[Cell], out_dir: Path, *, grid: dict[str, list[Any]], engine: str = "local",
          workers: int | None = None, address: str | None = None, figures: bool = True,
          progress: bool | None = None, log: TextIO | None = None,
          meta: dict[str, Any] | None = None) -> SweepOutcome:
    """Run ``cells`` (skipping those stored under ``out_dir``) and write results, summary and plots.

    ``grid`` names the swept settings (the setting columns and the plots' axes). Raises
    :class:`app.sweep._engines.EngineError` if the engine cannot start and
    :class:`app.sweep._runner.SweepInterrupted` on Ctrl-C (finished cells stay stored).
    """
    log = log if log is not None else sys.stderr
    store = CellStore(out_dir)
    if all(store.load(c) is not None for c in cells):  # nothing to run: start no engine (no Ray)
        run = run_cells(cells, out_dir, _Idle(), progress=progress, log=log)
        slots = 0
    else:
        eng = make_engine(engine, workers=workers, address=address)
        try:
            run = run_cells(cells, out_dir, eng, progress=progress, log=log)
            slots = eng.slots
        finally:
            eng.close()
    rows = rows_of(cells, run.docs)
    names = list(grid)
    summary = summarize_rows(rows, names)
    info: dict[str, Any] = {
        **(meta or {}),
        "grid": grid,
        "engine": engine,
        "workers": slots,
        "cells": len(cells),
        "skipped": run.skipped,
        "ran": run.ran,
        "failed": [{"cell": dict(c.settings) | {"task": c.config.task, "seed": c.config.seed}, "error": e}
                   for c, e in run.failures],
        "wall_time_s": round(run.wall_s, 3),
    }
    over = engine_overhead(run)
    if over is not None:
        info["engine_overhead"] = {k: round(v, 4) for k, v in over.items()}
    paths = write_tables(out_dir, rows, summary, info)
    if figures:
        for p in plot_sweep(summary, grid, out_dir):
            paths[p.stem] = p
    return SweepOutcome(run=run, rows=rows, summary=summary, meta=info, paths=paths)
