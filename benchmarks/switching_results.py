"""Adaptive switching on the N-joint tasks (issue 10): the measurement behind docs/tasks.md.

For each task (default ``pick_and_place`` and ``corridor3``) and seed, the paper's protocol
(30 TPC training circuits, then 50 more) is run four times: ``--switching fixed --assist
none`` (plain TPC with the cyclic order throughout: the baseline), ``fixed`` with
``--assist recommended`` (assistance alone), ``--switching adaptive --assist none`` and
``--switching adaptive --assist recommended``. Printed per task and
configuration: the second phase's toggles, switching time and time per circuit (mean over
its circuits, then over seeds) and the change against the baseline of the same seed.

    python benchmarks/switching_results.py [--seeds 5] [--tasks pick_and_place,corridor3]
        [--workers 2] [--train 30] [--assisted 50] [--json OUT.json]

A results script, not a test: it takes minutes (about 2 CPU-minutes per run).
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
from typing import Any

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from app.experiment.runner import ExperimentConfig, run_experiment, summarize  # noqa: E402

CONFIGS = (("fixed", "none"), ("fixed", "recommended"), ("adaptive", "none"), ("adaptive", "recommended"))


def one(task: str, switching: str, assist: str, seed: int, train: int, assisted: int) -> dict[str, Any]:
    cfg = ExperimentConfig(task=task, train_circuits=train, dpcc_circuits=assisted, seed=seed,
                           switching=switching, assist=assist)
    s = summarize(run_experiment(cfg))
    p = s["phases"]["dpcc"]
    return {"task": task, "switching": switching, "assist": assist, "seed": seed, "completed": s["completed"],
            "circuits": p["circuits"], "toggles": p["toggles"]["mean"], "switch_time_s": p["switch_time_s"]["mean"],
            "time_s": p["time_s"]["mean"], "contacts": p["contacts"]["mean"], "grasps": p["grasps"]["total"]}


def table(rows: list[dict[str, Any]]) -> str:
    out = []
    for task in dict.fromkeys(r["task"] for r in rows):
        base = {r["seed"]: r for r in rows if r["task"] == task and (r["switching"], r["assist"]) == CONFIGS[0]}
        out.append(f"{task}: second phase (circuits after training), mean over seeds; change vs fixed/none per seed")
        for sw, a in CONFIGS:
            rs = [r for r in rows if r["task"] == task and r["switching"] == sw and r["assist"] == a
                  and r["seed"] in base]
            if not rs:
                continue

            def m(k: str, rs: list[dict[str, Any]] = rs) -> float:
                return statistics.mean(r[k] for r in rs)

            def ch(k: str, rs: list[dict[str, Any]] = rs, base: dict[int, dict[str, Any]] = base) -> str:
                c = [100.0 * (r[k] / base[r["seed"]][k] - 1.0) for r in rs if base[r["seed"]][k]]
                return f"{statistics.mean(c):+.1f}% [{min(c):+.0f}, {max(c):+.0f}]" if c else "-"

            out.append(f"  {sw + '/' + a:<22} seeds {len(rs)} completed {all(r['completed'] for r in rs)}: "
                       f"toggles {m('toggles'):6.2f} ({ch('toggles')})  switching {m('switch_time_s'):5.2f} s "
                       f"({ch('switch_time_s')})  time {m('time_s'):5.1f} s ({ch('time_s')})  "
                       f"contacts {m('contacts'):.2f}  grasps {m('grasps'):.0f}")
    return "\n".join(out)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=5)
    ap.add_argument("--tasks", default="pick_and_place,corridor3")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--train", type=int, default=30)
    ap.add_argument("--assisted", type=int, default=50)
    ap.add_argument("--json", type=Path, default=None)
    args = ap.parse_args()
    jobs = [(t, sw, a, s, args.train, args.assisted) for t in args.tasks.split(",") for s in range(args.seeds)
            for sw, a in CONFIGS]
    with ProcessPoolExecutor(args.workers) as ex:
        rows = list(ex.map(one, *zip(*jobs, strict=True)))
    print(table(rows))
    if args.json is not None:
        args.json.write_text(json.dumps(rows, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
