"""Sweep engines side by side: 1 vs 2 local workers, and Ray (local instance) vs the local pool.

    python benchmarks/bench_sweep.py [--repeats 2] [--train-circuits 10 --dpcc-circuits 10]

The same 40-cell sweep (maze, k x gamma = 4 x 2, 5 seeds, short runs) on each engine in
turn, ``--repeats`` rounds interleaved (local-1, local-2, ray-2, local-1, ...) so a
machine whose speed drifts is compared within a round. Each run starts in an empty
folder. Prints per run: wall time of the cells (engine start excluded) and with it, the
median cell time in the worker, and the engine's median overhead per cell (the driver's
round trip from submit to stored result, minus the cell's time in the worker); then the
speed-ups and Ray's overhead as a fraction of a cell, medians over rounds. A cell's CPU time
well below its wall time means the workers waited for a core (a shared machine): then the
speed-ups measure the machine's load, the overhead per cell still measures the engine.
"""

from __future__ import annotations

import argparse
import io
import statistics
import tempfile
import time
from pathlib import Path

from app.experiment.runner import ExperimentConfig
from app.sweep import expand_cells, parse_grid, sweep
from app.sweep._api import engine_overhead

RUNS = (("local", 1), ("local", 2), ("ray", 2))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--repeats", type=int, default=2)
    ap.add_argument("--train-circuits", type=int, default=10)
    ap.add_argument("--dpcc-circuits", type=int, default=10)
    args = ap.parse_args()
    grid = parse_grid(["k=0.025,0.05,0.1,0.2", "gamma=0.9,0.95"])
    cells = expand_cells(["maze"], grid, list(range(5)),
                         ExperimentConfig(train_circuits=args.train_circuits, dpcc_circuits=args.dpcc_circuits))
    print(f"{len(cells)} cells: maze, {args.train_circuits} TPC + {args.dpcc_circuits} DPCC circuits each")
    results: dict[tuple[str, int], list[dict[str, float]]] = {r: [] for r in RUNS}
    for rnd in range(args.repeats):
        for engine, workers in RUNS:
            with tempfile.TemporaryDirectory() as tmp:
                t0 = time.perf_counter()
                out = sweep(cells, Path(tmp), grid=grid, engine=engine, workers=workers, figures=False,
                            progress=False, log=io.StringIO())
                total_s = time.perf_counter() - t0
            over = engine_overhead(out.run) or {}
            r = {"total_s": total_s, "cells_s": out.run.wall_s, "cell_s": over.get("cell_time_s", float("nan")),
                 "cpu_s": over.get("cell_cpu_s", float("nan")), "overhead_s": over.get("overhead_s", float("nan"))}
            results[(engine, workers)].append(r)
            print(f"round {rnd + 1} {engine:>5} x{workers}: cells {r['cells_s']:7.1f} s (with engine start "
                  f"{r['total_s']:7.1f} s), median cell {r['cell_s']:.2f} s (CPU {r['cpu_s']:.2f} s), overhead/cell "
                  f"{r['overhead_s'] * 1000:6.0f} ms", flush=True)

    def med(key: tuple[str, int], field: str) -> float:
        return statistics.median(r[field] for r in results[key])

    l1, l2, ray2 = RUNS
    print(f"speed-up of 2 local workers over 1: {med(l1, 'cells_s') / med(l2, 'cells_s'):.2f}x "
          f"({med(l1, 'cells_s'):.1f} s -> {med(l2, 'cells_s'):.1f} s)")
    print(f"Ray (local, 2 CPUs) vs the local pool with 2 workers: cells {med(ray2, 'cells_s'):.1f} s vs "
          f"{med(l2, 'cells_s'):.1f} s ({med(ray2, 'cells_s') / med(l2, 'cells_s'):.2f}x the time); "
          f"with engine start {med(ray2, 'total_s'):.1f} s vs {med(l2, 'total_s'):.1f} s")
    for key in (l2, ray2):
        print(f"{key[0]} x{key[1]}: overhead per cell {med(key, 'overhead_s') * 1000:.0f} ms = "
              f"{med(key, 'overhead_s') / med(key, 'cell_s'):.1%} of the median cell ({med(key, 'cell_s'):.2f} s)")
    extra = (med(ray2, "cells_s") - med(l2, "cells_s")) / (len(cells) / 2)
    print(f"Ray's extra wall time per cell slot against the pool: {extra * 1000:.0f} ms = "
          f"{extra / med(ray2, 'cell_s'):.1%} of a cell")


if __name__ == "__main__":
    main()
