"""Calibration of the simulated user against the TPC row of the paper's Table I.

    python benchmarks/calibrate_user.py [--seeds 0-4] [--sweep-seeds 0-2] [--sens-seeds 0]
                                        [--parts calib,delay,profiles,mx,mxprofiles,sens]

Only the TPC phase (the user alone, the paper's 30 training circuits on the
maze) is run: the user is calibrated against the unassisted phase and facts
about people, never against an assisted one. Parts (each prints a Markdown
table):

* ``calib``: the ``default`` profile, one session per seed; per-circuit toggles
  and time (mean and stdev over the session's circuits, averaged over seeds)
  against Table I's TPC row (15.1 +- 3.85 toggles, 32.3 +- 8.13 s), with the
  ratio to the paper's (the target: within 25%);
* ``delay``: reaction_delay_s from 0.1 to 0.5 s (the crossover adaptation
  must keep this smooth and at most 2x from 0.15 to 0.45 s);
* ``profiles``: every named profile (no circuit may hit the time limit);
* ``mx``: wall contacts per TPC circuit under the ``ideal`` and ``mx`` arm
  profiles (scored on the true angles: within 0.5 per circuit of each other);
* ``mxprofiles``: every named profile on the ``mx`` arm (no circuit may hit the
  time limit there either);
* ``sens``: every parameter set to a lower and a higher value, one at a time.

Runs two processes at a time (``--workers``).
"""

from __future__ import annotations

import argparse
import statistics
import sys
from concurrent.futures import ProcessPoolExecutor
from dataclasses import fields
from pathlib import Path
from typing import Any

# The checkout this script lives in, not whichever ``app`` is installed.
sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

PAPER_TPC = {"toggles": 15.1, "toggles_sd": 3.85, "time": 32.3, "time_sd": 8.13}
DELAYS = (0.1, 0.15, 0.2, 0.25, 0.3, 0.35, 0.4, 0.45, 0.5)


def run_tpc(job: tuple[str, dict[str, float], int, str, int]) -> dict[str, Any]:
    """One TPC-only maze session: per-circuit toggles, times and contacts."""
    from app.experiment.runner import ExperimentConfig, run_experiment
    from app.inputs.user import apply_user_params, load_user_profile

    profile, params, seed, arm, circuits = job
    name, user = load_user_profile(profile)
    user = apply_user_params(user, params)
    res = run_experiment(ExperimentConfig(task="maze", train_circuits=circuits, dpcc_circuits=0, seed=seed,
                                          user=user, user_profile=name, arm_profile=arm))
    cs = res.circuits
    return {"toggles": [c.toggles for c in cs], "time": [c.time_s for c in cs],
            "contacts": [c.contacts for c in cs], "completed": res.completed}


def stats(runs: list[dict[str, Any]]) -> dict[str, float]:
    """Mean over sessions of each session's per-circuit mean and stdev."""
    def sd(x: list[float]) -> float:
        return statistics.stdev(x) if len(x) > 1 else 0.0

    return {
        "toggles": statistics.fmean(statistics.fmean(r["toggles"]) for r in runs),
        "toggles_sd": statistics.fmean(sd(r["toggles"]) for r in runs),
        "time": statistics.fmean(statistics.fmean(r["time"]) for r in runs),
        "time_sd": statistics.fmean(sd(r["time"]) for r in runs),
        "contacts": statistics.fmean(statistics.fmean(r["contacts"]) for r in runs),
        "min_toggles": min(min(r["toggles"]) for r in runs),
        "fastest": min(min(r["time"]) for r in runs),
        "slowest": max(max(r["time"]) for r in runs),
        "incomplete": sum(not r["completed"] for r in runs),
    }


def sensitivity_values(name: str, value: float, lo: float, hi: float) -> list[float]:
    """A lower and a higher setting of one parameter (x0.5 and x1.5, or for a zero
    default a quarter and a half of the way into its range), within its range."""
    if value == 0.0:
        return [lo + 0.1 * (hi - lo), lo + 0.25 * (hi - lo)]
    return sorted({min(hi, max(lo, value * 0.5)), min(hi, max(lo, value * 1.5))} - {value})


def main() -> None:
    from app.experiment.seeds import parse_seeds

    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--seeds", default="0-4", help="seeds of the calibration and mx parts (A-B, a comma-separated list such as 1,3,5, or one seed N)")
    ap.add_argument("--sweep-seeds", default="0-2", help="seeds of the delay and profile parts (A-B, a comma-separated list such as 1,3,5, or one seed N)")
    ap.add_argument("--sens-seeds", default="0", help="seeds of the sensitivity part (A-B, a comma-separated list such as 1,3,5, or one seed N)")
    ap.add_argument("--circuits", type=int, default=30, help="TPC circuits per session (the paper: 30)")
    ap.add_argument("--parts", default="calib,delay,profiles,mx,mxprofiles,sens")
    ap.add_argument("--workers", type=int, default=2)
    args = ap.parse_args()

    from app.inputs.user import UserModelConfig, available_profiles, param_ranges

    seeds = list(parse_seeds(args.seeds, bare="seed"))
    sweep = list(parse_seeds(args.sweep_seeds, bare="seed", option="--sweep-seeds"))
    sens_seeds = list(parse_seeds(args.sens_seeds, bare="seed", option="--sens-seeds"))
    parts = args.parts.split(",")
    n = args.circuits
    groups: dict[tuple[str, ...], list[tuple[str, dict[str, float], int, str, int]]] = {}
    if "calib" in parts or "mx" in parts:
        groups[("calib",)] = [("default", {}, s, "ideal", n) for s in seeds]
    if "delay" in parts:
        for d in DELAYS:
            groups[("delay", str(d))] = [("default", {"reaction_delay_s": d}, s, "ideal", n) for s in sweep]
    if "profiles" in parts:
        for p in available_profiles():
            groups[("profile", p)] = [(p, {}, s, "ideal", n) for s in sweep]
    if "mx" in parts:
        groups[("mx",)] = [("default", {}, s, "mx", n) for s in seeds]
    if "mxprofiles" in parts:
        for p in available_profiles():
            groups[("mxprofile", p)] = [(p, {}, s, "mx", n) for s in sweep]
    if "sens" in parts:
        base = UserModelConfig()
        for name, (lo, hi) in param_ranges().items():
            for v in sensitivity_values(name, getattr(base, name), lo, hi):
                groups[("sens", name, repr(v))] = [("default", {name: v}, s, "ideal", n) for s in sens_seeds]
    jobs = [(k, j) for k, js in groups.items() for j in js]
    with ProcessPoolExecutor(args.workers) as ex:
        results = list(ex.map(run_tpc, [j for _, j in jobs]))
    by: dict[tuple[str, ...], list[dict[str, Any]]] = {}
    for (k, _), r in zip(jobs, results, strict=True):
        by.setdefault(k, []).append(r)
    out = {k: stats(v) for k, v in by.items()}

    def row(s: dict[str, float]) -> str:
        return (f"{s['toggles']:.1f} | {s['toggles_sd']:.2f} | {s['time']:.1f} | {s['time_sd']:.2f} | "
                f"{s['contacts']:.2f} | {s['fastest']:.1f} | {s['slowest']:.1f} | {s['incomplete']}")

    head = "| toggles | toggles sd | time s | time sd | contacts | fastest s | slowest s | runs stopped |"
    print(f"TPC phase on maze, {n} circuits per session; mean over sessions of the per-circuit mean and stdev\n")
    if ("calib",) in out and "calib" in parts:
        s = out[("calib",)]
        print(f"## default profile, seeds {seeds}\n")
        print("| | " + head[2:])
        print("|---" * 9 + "|")
        print(f"| simulated | {row(s)} |")
        print(f"| paper (TPC) | {PAPER_TPC['toggles']} | {PAPER_TPC['toggles_sd']} | {PAPER_TPC['time']} | "
              f"{PAPER_TPC['time_sd']} | - | 21.9 | - | - |")
        print("| ratio | " + " | ".join(f"{s[k] / v:.2f}" for k, v in PAPER_TPC.items()) + " | | | | |\n")
    if "delay" in parts:
        print(f"## reaction_delay_s (seeds {sweep})\n")
        print("| reaction_delay_s " + head)
        print("|---" * 9 + "|")
        for d in DELAYS:
            print(f"| {d} | {row(out[('delay', str(d))])} |")
        lo_d, hi_d = out[("delay", "0.15")], out[("delay", "0.45")]
        print(f"\n0.15 -> 0.45 s: toggles x{hi_d['toggles'] / lo_d['toggles']:.2f}, "
              f"time x{hi_d['time'] / lo_d['time']:.2f}\n")
    if "profiles" in parts:
        print(f"## profiles (seeds {sweep})\n")
        print("| profile " + head)
        print("|---" * 9 + "|")
        for p in available_profiles():
            print(f"| {p} | {row(out[('profile', p)])} |")
        print()
    if "mx" in parts:
        a, b = out[("calib",)], out[("mx",)]
        print(f"## arm profile (seeds {seeds})\n")
        print("| arm " + head)
        print("|---" * 9 + "|")
        print(f"| ideal | {row(a)} |\n| mx | {row(b)} |")
        print(f"\nmx - ideal: {b['contacts'] - a['contacts']:+.2f} wall contacts per TPC circuit\n")
    if "mxprofiles" in parts:
        print(f"## profiles on the mx arm (seeds {sweep})\n")
        print("| profile " + head)
        print("|---" * 9 + "|")
        for p in available_profiles():
            print(f"| {p} | {row(out[('mxprofile', p)])} |")
        print()
    if "sens" in parts:
        base = UserModelConfig()
        print(f"## sensitivity, one parameter at a time (seeds {sens_seeds})\n")
        print("| parameter | default | value | toggles | time s | toggles sd | time sd | contacts |")
        print("|---" * 8 + "|")
        for f in fields(UserModelConfig):
            keys = [k for k in out if k[0] == "sens" and k[1] == f.name]
            for k in keys:
                s = out[k]
                print(f"| {f.name} | {getattr(base, f.name):g} | {float(k[2]):g} | {s['toggles']:.1f} | "
                      f"{s['time']:.1f} | {s['toggles_sd']:.2f} | {s['time_sd']:.2f} | {s['contacts']:.2f} |")


if __name__ == "__main__":
    main()
