"""The driver: skip finished cells, keep the engine's slots full, store each result as it lands.

At most ``engine.slots`` cells are in flight; a finished cell is written to
``cells/<key>.json`` before the next one is submitted, so an interrupted or killed
sweep loses only the cells that were running. On a terminal a progress bar shows cells
done / total, running, left and the estimated time to go; otherwise one line per
finished cell goes to stderr.
"""

from __future__ import annotations

import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, TextIO

from app.sweep._cell import CellStore
from app.sweep._engines import Engine
from app.sweep._grid import Cell

__all__ = ["SweepRun", "SweepInterrupted", "run_cells", "describe"]


@dataclass
class SweepRun:
    """What a sweep produced: one stored document per finished cell (None where it failed)."""

    cells: list[Cell]
    docs: list[dict[str, Any] | None]
    skipped: int
    """Cells found finished in ``cells/`` and not rerun."""
    ran: int
    """Cells run (and stored) by this call."""
    ran_now: list[int] = field(default_factory=list)
    """Indices of those cells."""
    failures: list[tuple[Cell, str]] = field(default_factory=list)
    wall_s: float = 0.0


class SweepInterrupted(Exception):
    """Ctrl-C or SIGTERM: running cells were stopped; finished ones are stored."""

    def __init__(self, done: int, total: int) -> None:
        super().__init__(f"interrupted: {done}/{total} cells stored; rerun the same command to resume")
        self.done = done
        self.total = total


def describe(cell: Cell) -> str:
    """``maze k=0.1 gamma=0.9 seed=0``: a cell in one line."""
    parts = [str(cell.config.task), *(f"{n}={v}" for n, v in cell.settings), f"seed={cell.config.seed}"]
    return " ".join(parts)


def run_cells(cells: list[Cell], out_dir: Path, engine: Engine, *, progress: bool | None = None,
              log: TextIO | None = None) -> SweepRun:
    """Run the cells not yet stored under ``out_dir`` on ``engine``; return every cell's document.

    ``progress``: a tqdm bar (default: when ``log`` is a terminal). Raises
    :class:`SweepInterrupted` on KeyboardInterrupt after stopping the running cells.
    """
    log = log if log is not None else sys.stderr
    store = CellStore(out_dir)
    docs: list[dict[str, Any] | None] = [store.load(c) for c in cells]
    todo = [i for i, d in enumerate(docs) if d is None]
    run = SweepRun(cells=cells, docs=docs, skipped=len(cells) - len(todo), ran=0)
    t_start = time.perf_counter()
    if progress is None:
        progress = log.isatty()
    bar = None
    if progress and todo:
        from tqdm import tqdm

        bar = tqdm(total=len(cells), initial=run.skipped, unit="cell", file=log, desc="sweep",
                   dynamic_ncols=True)
    elif run.skipped:
        print(f"sweep: {run.skipped} of {len(cells)} cells already done in {out_dir}/cells", file=log)

    in_flight: dict[Any, tuple[int, float]] = {}
    pending = list(reversed(todo))
    finished = run.skipped

    def show() -> None:
        if bar is not None:
            bar.set_postfix_str(f"running {len(in_flight)}, left {len(pending)}", refresh=True)

    try:
        while pending or in_flight:
            while pending and len(in_flight) < engine.slots:
                i = pending.pop()
                in_flight[engine.submit(cells[i].config)] = (i, time.perf_counter())
            show()
            for handle, (outcome, error) in engine.wait(list(in_flight), timeout_s=1.0):
                i, t0 = in_flight.pop(handle)
                finished += 1
                if error is not None or outcome is None:
                    msg = f"{type(error).__name__}: {error}"
                    run.failures.append((cells[i], msg))
                    note = f"FAILED {msg}"
                else:
                    docs[i] = store.save(cells[i], outcome, time.perf_counter() - t0)
                    run.ran += 1
                    run.ran_now.append(i)
                    note = f"{outcome['cell_time_s']:.1f} s"
                if bar is not None:
                    bar.update(1)
                    if error is not None:
                        bar.write(f"{describe(cells[i])}: {note}", file=log)
                else:
                    print(f"[{finished}/{len(cells)}] {describe(cells[i])}: {note}", file=log, flush=True)
    except KeyboardInterrupt:
        engine.cancel()
        if bar is not None:
            bar.close()
        raise SweepInterrupted(sum(d is not None for d in docs), len(cells)) from None
    if bar is not None:
        bar.close()
    run.wall_s = time.perf_counter() - t_start
    return run
