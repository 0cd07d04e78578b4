"""One cell of a sweep: run it (in a worker), name it, and keep its result on disk.

:func:`run_cell` computes exactly the summary ``python -m app experiment`` writes to
``summary.json`` (the same functions, in the same order), so a cell and an experiment
with the same config and seed give the same document (tested), except
``wall_time_s``, which is measured.

Each finished cell is written by the driver as ``<out>/cells/<key>.json``, atomically
(a temporary file renamed over the final name), so a killed sweep leaves only complete
cell files and loses only the cells that were running. The key is a hash of the whole
config (every field, defaults included): a rerun skips a cell only if it would run
exactly the same experiment.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import os
import tempfile
import time
from pathlib import Path
from typing import Any

from app.experiment.runner import ExperimentConfig
from app.sweep._grid import Cell

__all__ = ["run_cell", "cell_key", "CellStore"]


def run_cell(cfg: ExperimentConfig) -> dict[str, Any]:
    """Run one headless experiment; return ``{"summary": ..., "cell_time_s": ..., "cell_cpu_s": ...}``.

    The summary is the experiment CLI's (``summarize`` + ``prediction_nrmse`` +
    ``wall_time_s``); ``cell_time_s`` is the whole call in the worker (run, summary,
    accuracy), the part of a cell's time that is not the engine's overhead; ``cell_cpu_s`` the
    CPU time of that call (below ``cell_time_s`` when the worker waited for a core).
    """
    t0, cpu0 = time.perf_counter(), time.process_time()
    from app.experiment.outputs import prediction_accuracy, step_columns
    from app.experiment.runner import run_experiment, summarize

    result = run_experiment(cfg)
    summary = summarize(result)
    summary["prediction_nrmse"] = prediction_accuracy(result, step_columns(result))
    summary["wall_time_s"] = round(result.wall_time_s, 3)
    return {"summary": summary, "cell_time_s": time.perf_counter() - t0, "cell_cpu_s": time.process_time() - cpu0}


def config_dict(cfg: ExperimentConfig) -> dict[str, Any]:
    """The config as JSON-ready data (nested dataclasses as objects)."""
    return json.loads(json.dumps(dataclasses.asdict(cfg), default=str))


def cell_key(cfg: ExperimentConfig) -> str:
    """A stable name for the experiment ``cfg`` describes (hash of every field)."""
    text = json.dumps(config_dict(cfg), sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(text.encode()).hexdigest()[:20]


class CellStore:
    """The ``cells/`` folder of a sweep: one JSON document per finished cell."""

    def __init__(self, out_dir: Path) -> None:
        self.dir = out_dir / "cells"

    def path(self, cell: Cell) -> Path:
        return self.dir / f"{cell_key(cell.config)}.json"

    def load(self, cell: Cell) -> dict[str, Any] | None:
        """The stored result of ``cell``, or None if it has not finished (or the file is unreadable)."""
        p = self.path(cell)
        try:
            doc = json.loads(p.read_text())
        except (OSError, ValueError):
            return None
        if doc.get("config") != config_dict(cell.config) or "summary" not in doc:
            return None
        result: dict[str, Any] = doc
        return result

    def save(self, cell: Cell, outcome: dict[str, Any], roundtrip_s: float) -> dict[str, Any]:
        """Write ``cell``'s result atomically and return the stored document."""
        self.dir.mkdir(parents=True, exist_ok=True)
        doc = {
            "key": cell_key(cell.config),
            "settings": dict(cell.settings),
            "config": config_dict(cell.config),
            "summary": outcome["summary"],
            "cell_time_s": round(float(outcome["cell_time_s"]), 4),
            "cell_cpu_s": round(float(outcome.get("cell_cpu_s", float("nan"))), 4),
            "roundtrip_s": round(roundtrip_s, 4),
            "finished_utc": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
        }
        fd, tmp = tempfile.mkstemp(dir=self.dir, prefix=".tmp-", suffix=".json")
        try:
            with os.fdopen(fd, "w") as f:
                json.dump(doc, f, indent=1, default=str)
                f.flush()
                os.fsync(f.fileno())
            os.replace(tmp, self.path(cell))
        except BaseException:
            Path(tmp).unlink(missing_ok=True)
            raise
        return doc
