"""The paper's direction, over seeds and layouts: DPCC vs TPC toggles and time.

    python benchmarks/paper_results.py [--seeds 0-4] [--tasks maze,maze_descent,waypoints,waypoints_wide]
                                       [--workers 2] [--engine local|ray] [--out runs/paper_results]

A sweep (:mod:`app.sweep`) over tasks and seeds with no grid: every (task, seed) is one
headless experiment with the paper's settings (maze: k = 0.1, 30 TPC + 53 DPCC circuits;
waypoints: k = 0.025, 29 + 50). Resumable like any sweep (``--out`` keeps a file per
finished run); ``--out`` also gets results.csv/.parquet, summary.csv/.json and bars.png.
Prints per task the mean over seeds of each phase's mean toggles, time and contacts per
circuit, the per-seed relative change, and the prediction NRMSE at the end of training.
``maze`` and ``waypoints`` are the layouts the simulated user was developed on;
``maze_descent`` and ``waypoints_wide`` were not used for any tuning.
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
from pathlib import Path
from typing import Any

# The checkout this script lives in, not whichever ``app`` is installed.
sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from app.experiment.runner import ExperimentConfig  # noqa: E402
from app.experiment.seeds import parse_seeds  # noqa: E402
from app.sweep import Cell, expand_cells, sweep  # noqa: E402
from app.tasks import load_task  # noqa: E402

PROTOCOL = {"maze": (30, 53), "waypoints": (29, 50)}


def paper_cells(tasks: list[str], seeds: list[int]) -> list[Cell]:
    """One cell per (task, seed) with the paper's protocol for the task's kind."""
    cells: list[Cell] = []
    for t in tasks:
        n_train, n_dpcc = PROTOCOL[load_task(t).kind]
        cells += expand_cells([t], {}, seeds, ExperimentConfig(task=t, train_circuits=n_train, dpcc_circuits=n_dpcc))
    return cells


def print_table(rows: list[dict[str, Any]], seeds: list[int], workers: int) -> None:
    print(f"seeds {seeds}; mean over seeds of the per-phase means (per circuit)")
    print(f"{'task':<16}{'phase':<6}{'toggles':>9}{'time s':>9}{'contacts':>10} | "
          f"{'toggle change':>14}{'time change':>13} | nrmse end of training")
    for t in dict.fromkeys(r["task"] for r in rows):
        rs = [r for r in rows if r["task"] == t]
        for ph in ("tpc", "dpcc"):
            tg, tm, ct = (statistics.mean(r[f"{ph}_{m}_mean"] for r in rs) for m in ("toggles", "time_s", "contacts"))
            if ph == "dpcc":
                dtg = [r["toggles_change_rel"] for r in rs]
                dtm = [r["time_s_change_rel"] for r in rs]
                extra = (f" | {statistics.mean(dtg):+13.1%} {statistics.mean(dtm):+12.1%} | "
                         f"toggles down in {sum(x < 0 for x in dtg)}/{len(rs)} seeds, time down in "
                         f"{sum(x < 0 for x in dtm)}/{len(rs)}")
            else:
                joints = [c.removeprefix("nrmse_end_of_training_") for c in rs[0]
                          if c.startswith("nrmse_end_of_training_") and rs[0][c] is not None]
                extra = " | " + " " * 28 + " | " + ", ".join(
                    f"{j} {statistics.mean(r[f'nrmse_end_of_training_{j}'] for r in rs):.3f}" for j in joints)
            print(f"{t:<16}{ph.upper():<6}{tg:>9.2f}{tm:>9.1f}{ct:>10.2f}{extra}")
        inc = [r for r in rs if not r["completed"]]
        if inc:
            print(f"  ({len(inc)} runs stopped early)")
    walls = [r["wall_time_s"] for r in rows]
    print(f"wall time per run: median {statistics.median(walls):.1f} s ({workers} runs in parallel)")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--seeds", default="0-4", help="the seeds (A-B, a comma-separated list such as 1,3,5, or one seed N)")
    ap.add_argument("--tasks", default="maze,maze_descent,waypoints,waypoints_wide")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--engine", choices=("local", "ray"), default="local")
    ap.add_argument("--out", type=Path, default=Path("runs/paper_results"))
    ap.add_argument("--json", help="also write all summaries to this file")
    args = ap.parse_args()
    seeds = list(parse_seeds(args.seeds, bare="seed"))
    outcome = sweep(paper_cells(args.tasks.split(","), seeds), args.out, grid={}, engine=args.engine,
                    workers=args.workers)
    print_table(outcome.rows, seeds, outcome.meta["workers"])
    if args.json:
        docs = zip(outcome.run.cells, outcome.run.docs, strict=True)
        with open(args.json, "w") as f:
            json.dump({f"{c.config.task}:{c.config.seed}": d["summary"] for c, d in docs if d is not None}, f, indent=1)


if __name__ == "__main__":
    main()
