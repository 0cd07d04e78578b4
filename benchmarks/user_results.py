"""DPCC vs TPC (the paper's protocol) for a user profile or a population, per arm profile.

    python benchmarks/user_results.py [--seeds 0-4 | --users 20] [--arm-profiles ideal,mx]
                                      [--tasks maze,maze_descent,waypoints,waypoints_wide] [--user default]

For every (task, arm profile): the paper's protocol (maze layouts: k = 0.1, 30
TPC + 53 DPCC circuits; waypoint layouts: k = 0.025, 29 + 50) once per seed with
the profile's user, or, with ``--users N``, once per user of a population of N
drawn around the profile (user i: seed ``--seed + i``). Prints a Markdown table:
the mean over sessions of each phase's per-circuit means, the mean change, its
spread over sessions (sd) and in how many sessions DPCC did better. Two
processes at a time (``--workers``).
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
from concurrent.futures import ProcessPoolExecutor
from dataclasses import replace
from pathlib import Path
from typing import Any

# The checkout this script lives in, not whichever ``app`` is installed.
sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

PROTOCOL = {"maze": (30, 53), "waypoints": (29, 50)}


def run_one(job: tuple[str, str, str, int, int]) -> dict[str, Any]:
    from app.experiment.runner import ExperimentConfig, run_experiment, summarize
    from app.inputs.user import draw_population, load_user_profile
    from app.tasks import load_task

    task, arm, profile, seed, n_users = job
    name, user = load_user_profile(profile)
    if n_users:  # seed is the user's index in the population drawn from seed 0
        user = draw_population(user, n_users, 0)[seed]
    n_train, n_dpcc = PROTOCOL[load_task(task).kind]
    res = run_experiment(ExperimentConfig(task=task, train_circuits=n_train, dpcc_circuits=n_dpcc,
                                          seed=user.seed if n_users else seed, user=replace(user),
                                          user_profile=name, arm_profile=arm))
    s = summarize(res)
    s["wall_time_s"] = res.wall_time_s
    return s


def _mean(rs: list[dict[str, Any]], ph: str, k: str) -> float:
    return statistics.fmean(r["phases"][ph][k]["mean"] for r in rs)


def _change(rs: list[dict[str, Any]], k: str) -> tuple[float, float, int]:
    """Mean and sd over sessions of the relative DPCC-vs-TPC change, and how many improved."""
    rel = [r["phases"]["dpcc"][k]["mean"] / r["phases"]["tpc"][k]["mean"] - 1 for r in rs]
    return statistics.fmean(rel), statistics.stdev(rel) if len(rel) > 1 else 0.0, sum(x < 0 for x in rel)


def main() -> None:
    from app.experiment.seeds import parse_seeds

    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--seeds", default="0-4", help="the seeds (A-B, a comma-separated list such as 1,3,5, or one seed N)")
    ap.add_argument("--users", type=int, default=0, help="a population of N users instead of seeds")
    ap.add_argument("--user", default="default")
    ap.add_argument("--tasks", default="maze,maze_descent,waypoints,waypoints_wide")
    ap.add_argument("--arm-profiles", default="ideal,mx")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--json", help="also write all summaries to this file")
    args = ap.parse_args()
    idx = list(range(args.users)) if args.users else list(parse_seeds(args.seeds, bare="seed"))
    jobs = [(t, a, args.user, i, args.users) for a in args.arm_profiles.split(",") for t in args.tasks.split(",")
            for i in idx]
    with ProcessPoolExecutor(args.workers) as ex:
        results = list(ex.map(run_one, jobs))
    by: dict[tuple[str, str], list[dict[str, Any]]] = {}
    for (t, a, _, _, _), r in zip(jobs, results, strict=True):
        by.setdefault((a, t), []).append(r)
    who = f"{args.users} users around {args.user!r}" if args.users else f"profile {args.user!r}, seeds {idx}"
    print(f"{who}; mean over sessions of the per-circuit means; change: mean (sd) over sessions\n")
    print("| arm | layout | TPC toggles | DPCC toggles | change | TPC time s | DPCC time s | change | "
          "TPC contacts | DPCC contacts | improved (toggles/time) | runs stopped |")
    print("|---" * 12 + "|")
    for (a, t), rs in by.items():
        done = [r for r in rs if r["phases"]["tpc"]["circuits"] and r["phases"]["dpcc"]["circuits"]]

        ct, st, nt = _change(done, "toggles")
        cm, sm, nm = _change(done, "time_s")
        print(f"| {a} | {t} | {_mean(done, 'tpc', 'toggles'):.1f} | {_mean(done, 'dpcc', 'toggles'):.1f} | "
              f"{ct:+.0%} ({st:.0%}) | {_mean(done, 'tpc', 'time_s'):.1f} | {_mean(done, 'dpcc', 'time_s'):.1f} | "
              f"{cm:+.0%} ({sm:.0%}) | {_mean(done, 'tpc', 'contacts'):.2f} | {_mean(done, 'dpcc', 'contacts'):.2f} | "
              f"{nt}/{len(done)}, {nm}/{len(done)} | "
              f"{sum(not r['completed'] for r in rs)} |")
    walls = [r["wall_time_s"] for r in results]
    print(f"\nwall time per run: median {statistics.median(walls):.1f} s ({args.workers} runs in parallel)")
    if args.json:
        with open(args.json, "w") as f:
            json.dump({f"{a}:{t}:{i}": r for (t, a, _, i, _), r in zip(jobs, results, strict=True)}, f, indent=1)


if __name__ == "__main__":
    main()
