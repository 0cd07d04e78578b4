"""The driver on a synchronous fake engine: slots, failures, interruption (no processes)."""

from __future__ import annotations

import io
from pathlib import Path
from typing import Any

import pytest

from app.experiment.runner import ExperimentConfig
from app.sweep._cell import CellStore
from app.sweep._grid import expand_cells, parse_grid
from app.sweep._runner import SweepInterrupted, run_cells


def _summary(cfg: ExperimentConfig) -> dict[str, Any]:
    ph = {"circuits": 1, "toggles": {"mean": 10.0 * cfg.k, "std": 0.0, "min": 1},  # type: ignore[operator]
          "time_s": {"mean": 30.0, "std": 0.0, "min": 30.0}, "contacts": {"mean": 0.0}}
    return {"task": cfg.task, "seed": cfg.seed, "steps": 100, "completed": True, "phases": {"tpc": ph, "dpcc": ph}}


class FakeEngine:
    """Runs a cell when waited on; raises for k == fail_k; KeyboardInterrupt after ``interrupt_after``."""

    name = "fake"

    def __init__(self, slots: int, fail_k: float | None = None, interrupt_after: int | None = None) -> None:
        self.slots = slots
        self.fail_k = fail_k
        self.interrupt_after = interrupt_after
        self.in_flight: dict[int, ExperimentConfig] = {}
        self.max_in_flight = 0
        self.done = 0
        self.cancelled = False
        self._n = 0

    def submit(self, cfg: ExperimentConfig) -> int:
        self._n += 1
        self.in_flight[self._n] = cfg
        self.max_in_flight = max(self.max_in_flight, len(self.in_flight))
        return self._n

    def wait(self, handles: list[Any], timeout_s: float) -> list[tuple[Any, Any]]:
        if self.interrupt_after is not None and self.done >= self.interrupt_after:
            raise KeyboardInterrupt
        h = min(handles)
        cfg = self.in_flight.pop(h)
        self.done += 1
        if cfg.k == self.fail_k:
            return [(h, (None, RuntimeError("boom")))]
        return [(h, ({"summary": _summary(cfg), "cell_time_s": 0.5}, None))]

    def cancel(self) -> None:
        self.cancelled = True

    def close(self) -> None:
        pass


def _cells() -> list[Any]:
    return expand_cells(["maze"], parse_grid(["k=0.05,0.1,0.2"]), [0, 1], ExperimentConfig())


def test_never_more_cells_in_flight_than_slots_and_each_result_stored(tmp_path: Path) -> None:
    eng = FakeEngine(slots=2)
    run = run_cells(_cells(), tmp_path, eng, progress=False, log=io.StringIO())
    assert eng.max_in_flight == 2 and run.ran == 6 and run.skipped == 0
    assert len(list((tmp_path / "cells").glob("*.json"))) == 6
    assert not list((tmp_path / "cells").glob(".tmp-*"))  # atomic writes leave no partial files
    pairs = zip(run.cells, run.docs, strict=True)
    assert all(d is not None and d["summary"]["seed"] == c.config.seed for c, d in pairs)


def test_a_cell_that_raises_is_a_failure_and_the_others_are_kept(tmp_path: Path) -> None:
    log = io.StringIO()
    run = run_cells(_cells(), tmp_path, FakeEngine(slots=2, fail_k=0.1), progress=False, log=log)
    assert run.ran == 4 and len(run.failures) == 2
    assert all(c.config.k == 0.1 and "boom" in msg for c, msg in run.failures)
    assert "FAILED RuntimeError: boom" in log.getvalue()
    # The failed cells are not stored, so a rerun tries them again.
    again = run_cells(_cells(), tmp_path, FakeEngine(slots=2), progress=False, log=io.StringIO())
    assert (again.skipped, again.ran) == (4, 2)


def test_an_interrupt_cancels_the_running_cells_and_keeps_the_finished(tmp_path: Path) -> None:
    eng = FakeEngine(slots=2, interrupt_after=3)
    with pytest.raises(SweepInterrupted) as e:
        run_cells(_cells(), tmp_path, eng, progress=False, log=io.StringIO())
    assert eng.cancelled and (e.value.done, e.value.total) == (3, 6)
    store = CellStore(tmp_path)
    assert sum(store.load(c) is not None for c in _cells()) == 3


def test_a_stored_cell_whose_config_differs_is_not_reused(tmp_path: Path) -> None:
    cells = _cells()
    run_cells(cells, tmp_path, FakeEngine(slots=1), progress=False, log=io.StringIO())
    p = CellStore(tmp_path).path(cells[0])
    p.write_text(p.read_text().replace('"lambda_": 0.95', '"lambda_": 0.5'))
    assert CellStore(tmp_path).load(cells[0]) is None
    p.write_text("{ truncated")
    assert CellStore(tmp_path).load(cells[0]) is None
