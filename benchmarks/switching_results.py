"""Adaptive switching on the N-joint tasks (issue 10): the measurement behind docs/tasks.md.

For each task (default ``pick_and_place`` and ``corridor3``) and seed, the paper's protocol
(30 TPC training circuits, then 50 more) is run five times: ``--switching fixed --assist
none`` (plain TPC with the cyclic order throughout: the baseline), ``fixed`` with
``--assist recommended`` (assistance alone), ``--switching adaptive --assist none`` and
``--switching adaptive --assist recommended`` and ``--switching adaptive --assist settle``
(the assistance for one-joint legs, :mod:`app.control.assist.settle`). Printed per task and
configuration: the second phase's toggles, switching time and time per circuit (mean over
its circuits, then over seeds) and the change against the baseline of the same seed.

    python benchmarks/switching_results.py [--seeds 5] [--tasks pick_and_place,corridor3]
        [--configs adaptive/none,adaptive/recommended] [--reuse OLD.json]
        [--workers 2] [--train 30] [--assisted 50] [--json OUT.json]

It prints a markdown table ready to paste into docs/tasks.md ("Measured") and whether
each of issue 10's targets is met. After ``recommended`` changes, the assistance rows
alone can be re-run against the stored baseline:
``--configs fixed/recommended,adaptive/recommended --reuse docs/results/switching/runs.json``.

A results script, not a test: it takes minutes (about 2 CPU-minutes per run).
"""

from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import sys
from concurrent.futures import ProcessPoolExecutor, as_completed
from pathlib import Path
from typing import Any

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from app.experiment.runner import ExperimentConfig, run_experiment, summarize  # noqa: E402

CONFIGS = (("fixed", "none"), ("fixed", "recommended"), ("adaptive", "none"), ("adaptive", "recommended"),
           ("adaptive", "settle"))


def one(task: str, switching: str, assist: str, seed: int, train: int, assisted: int) -> dict[str, Any]:
    cfg = ExperimentConfig(task=task, train_circuits=train, dpcc_circuits=assisted, seed=seed,
                           switching=switching, assist=assist)
    s = summarize(run_experiment(cfg))
    p = s["phases"]["dpcc"]
    return {"task": task, "switching": switching, "assist": assist, "seed": seed, "completed": s["completed"],
            "circuits": p["circuits"], "toggles": p["toggles"]["mean"], "switch_time_s": p["switch_time_s"]["mean"],
            "time_s": p["time_s"]["mean"], "contacts": p["contacts"]["mean"], "grasps": p["grasps"]["total"],
            "phases": s["phases"]}


LABELS = {("fixed", "none"): "fixed, `--assist none`", ("fixed", "recommended"): "fixed, `recommended`",
          ("adaptive", "none"): "adaptive, `--assist none`", ("adaptive", "recommended"): "adaptive, `recommended`",
          ("adaptive", "settle"): "adaptive, `settle`"}
TARGETS = {("adaptive", "none"): (("toggles", -30.0), ("switch_time_s", -30.0)),
           ("adaptive", "recommended"): (("toggles", -50.0), ("time_s", -25.0)),
           ("adaptive", "settle"): (("toggles", -50.0), ("time_s", -25.0))}
"""Issue 10's targets: the change against fixed/none each configuration must reach (per cent)."""


def _changes(rows: list[dict[str, Any]], base: dict[int, dict[str, Any]], key: str) -> list[float]:
    return [100.0 * (r[key] / base[r["seed"]][key] - 1.0) for r in rows if base[r["seed"]][key]]


def table(rows: list[dict[str, Any]]) -> str:
    """A markdown table (docs/tasks.md's): per task and configuration the second phase's
    means over seeds, and in brackets the change against fixed/none of the same seed,
    mean [min, max] over seeds; then whether each target is met."""
    out = ["| task | configuration | seeds | toggles | switching time | time | contacts | grasps |",
           "|---|---|---|---|---|---|---|---|"]
    verdicts = []
    for task in dict.fromkeys(r["task"] for r in rows):
        base = {r["seed"]: r for r in rows if r["task"] == task and (r["switching"], r["assist"]) == CONFIGS[0]}
        first = True
        for cfg in CONFIGS:
            rs = [r for r in rows if r["task"] == task and (r["switching"], r["assist"]) == cfg and r["seed"] in base]
            if not rs:
                continue

            def cell(key: str, fmt: str, unit: str = "", rs: list[dict[str, Any]] = rs, cfg: tuple[str, str] = cfg,
                     base: dict[int, dict[str, Any]] = base) -> str:
                v = format(statistics.mean(r[key] for r in rs), fmt) + unit
                c = _changes(rs, base, key)
                if cfg == CONFIGS[0] or not c:
                    return v
                return f"{v} ({statistics.mean(c):+.0f}% [{min(c):+.0f}, {max(c):+.0f}])"

            done = "" if all(r["completed"] for r in rs) else " (not all completed)"
            out.append(f"| {'`' + task + '`' if first else ''} | {LABELS[cfg]}{done} | {len(rs)} | "
                       f"{cell('toggles', '.1f')} | {cell('switch_time_s', '.2f', ' s')} | {cell('time_s', '.1f', ' s')} | "
                       f"{statistics.mean(r['contacts'] for r in rs):.2f} | {statistics.mean(r['grasps'] for r in rs):.0f} |")
            first = False
            for key, target in TARGETS.get(cfg, ()):
                c = _changes(rs, base, key)
                if c:
                    m = statistics.mean(c)
                    verdicts.append(f"- `{task}` {LABELS[cfg]}: {key} {m:+.1f}% (target {target:+.0f}%): "
                                    f"{'met' if m <= target else 'not met'}")
    return "\n".join(out + [""] + verdicts)


def load_rows(path: Path) -> list[dict[str, Any]]:
    """The rows of a ``--json`` output (or of the older ``runs.json`` format, whose runs
    carry the phases ``tpc`` and ``dpcc`` instead of the second phase's numbers)."""
    data = json.loads(path.read_text())
    runs = data["runs"] if isinstance(data, dict) else data
    rows = []
    for r in runs:
        if "toggles" not in r and "dpcc" in r:
            p = r["dpcc"]
            r = {"task": r["task"], "switching": r["switching"], "assist": r["assist"], "seed": r["seed"],
                 "completed": r["completed"], "circuits": p["circuits"], "toggles": p["toggles"]["mean"],
                 "switch_time_s": p["switch_time_s"]["mean"], "time_s": p["time_s"]["mean"],
                 "contacts": p["contacts"]["mean"], "grasps": p["grasps"]["total"],
                 "phases": {"tpc": r["tpc"], "dpcc": p}}
        rows.append(r)
    return rows


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=5)
    ap.add_argument("--tasks", default="pick_and_place,corridor3")
    ap.add_argument("--configs", default=",".join(f"{sw}/{a}" for sw, a in CONFIGS),
                    help="switching/assist pairs to run (default: all five)")
    ap.add_argument("--reuse", type=Path, default=None,
                    help="a previous --json: its rows of the configurations not run now join the table "
                         "(e.g. re-run only the adaptive ones after changing the learner)")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--train", type=int, default=30)
    ap.add_argument("--assisted", type=int, default=50)
    ap.add_argument("--json", type=Path, default=None)
    args = ap.parse_args()
    configs = [tuple(c.split("/")) for c in args.configs.split(",")]
    unknown = [c for c in configs if c not in CONFIGS]
    if unknown:
        ap.error(f"unknown configurations {unknown}; choose from {[f'{sw}/{a}' for sw, a in CONFIGS]}")
    tasks = args.tasks.split(",")
    # Seed by seed: a run stopped early still has whole seeds of every task and configuration.
    jobs = [(t, sw, a, s, args.train, args.assisted) for s in range(args.seeds) for t in tasks
            for sw, a in configs]
    reused = [] if args.reuse is None else [
        r for r in load_rows(args.reuse) if r["task"] in tasks and r["seed"] < args.seeds
        and (r["switching"], r["assist"]) not in configs]
    try:
        commit = subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True,
                                cwd=Path(__file__).parent, check=True).stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        commit = None
    rows: list[dict[str, Any]] = []
    with ProcessPoolExecutor(args.workers) as ex:
        for fut in as_completed([ex.submit(one, *job) for job in jobs]):
            rows.append(fut.result())
            if args.json is not None:  # after every run: what finished survives an interrupted run
                args.json.write_text(json.dumps({
                    "command": "python benchmarks/switching_results.py " + " ".join(sys.argv[1:]),
                    "commit": commit, "runs": rows + reused}, indent=1))
    print(table(rows + reused))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
