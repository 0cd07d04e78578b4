"""Parameter sweeps: many headless experiments over a grid of settings, on a local process
pool or on Ray, resumable, with one results table and plots (``python -m app sweep``)."""

from app.sweep._api import SweepOutcome, engine_overhead, sweep
from app.sweep._cell import CellStore, cell_key, run_cell
from app.sweep._engines import EngineError, LocalEngine, RayEngine, make_engine
from app.sweep._grid import Cell, GridError, Setting, expand_cells, parse_grid, sweepable_settings
from app.sweep._results import FIGURES, rows_of, summarize_rows
from app.sweep._runner import SweepInterrupted, SweepRun, run_cells

__all__ = [
    "Cell", "CellStore", "EngineError", "FIGURES", "GridError", "LocalEngine", "RayEngine", "Setting",
    "SweepInterrupted", "SweepOutcome", "SweepRun", "cell_key", "engine_overhead", "expand_cells",
    "make_engine", "parse_grid", "rows_of", "run_cell", "run_cells", "summarize_rows", "sweep",
    "sweepable_settings",
]
