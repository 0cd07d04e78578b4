"""Command line: ``python -m app experiment|compare|sweep|report|replay|export|serve ...``."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from collections.abc import Sequence
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from app.experiment.runner import ExperimentConfig

from app.core.paths import check_output_dir
from app.core.run_lock import lock_output_dir
from app.control.switching_names import SWITCHINGS
from app.experiment.session_commands import (
    add_replay_parsers,
    add_report_parser,
    refuse as _refuse,
    run_export,
    run_replay,
    run_report,
)

__all__ = ["main"]

ARM_PROFILE_NAMES = ("ideal", "mx")
"""The keys of :data:`app.experiment.runner.ARM_PROFILES` (kept here so building the
parser imports nothing heavy; a test checks they agree)."""

# Each option that sets a setting takes its type, choices and the range in its help from
# the setting's field table (app.core.fields); the value is then checked by the settings
# dataclass, which uses the same table, so the message is the one the API gives too.


def _experiment_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "experiment",
        help="run the paper's protocol headless (TPC training, then DPCC) on a simulated arm and user",
        description="TPC training circuits followed by DPCC circuits, learning on throughout, on a "
        "simulated clock. Prints a Table-I-style summary and writes steps.csv, circuits.csv, "
        "summary.json and the paper's figures to --out.",
    )
    p.add_argument("--task", default="maze", help="waypoints | maze | a built-in layout name | PATH to a layout JSON")
    p.add_argument("--train-circuits", type=int, default=30, help="TPC training circuits (paper: 30 maze, 29 waypoints)")
    p.add_argument("--dpcc-circuits", type=int, default=53, help="DPCC circuits (paper: 53 maze, 50 waypoints)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--out", type=Path, default=Path("runs/experiment"),
                   help="output folder (default runs/experiment); a run locks it, so a second run started on the "
                        "same folder while one is writing is refused at once (exit 2): give each its own --out")
    p.add_argument("--json", action="store_true", help="print exactly the summary.json document on stdout")
    from app.control.settings import CONTROL_FIELDS
    from app.learning.settings import LEARNER_FIELDS

    p.add_argument("--k", default=None, **CONTROL_FIELDS["k"].cli("the paper's, 0.1 maze / 0.025 waypoints"))
    p.add_argument("--gamma", default=0.95, **LEARNER_FIELDS["gamma"].cli("0.95 = 20 steps ahead"))
    p.add_argument("--rate-hz", default=30.0, **CONTROL_FIELDS["rate_hz"].cli("30"))
    p.add_argument("--no-figures", action="store_true", help="skip the PNG figures")
    p.add_argument("--assist", default="paper", metavar="NAME",
                   help="assistance of the second phase (default: paper, the paper's DPCC; see --list-assists)")
    p.add_argument("--assist-param", action="append", default=[], metavar="NAME=VALUE",
                   help="a parameter of the assistance (repeatable; ranges in --list-assists)")
    p.add_argument("--list-assists", action="store_true", help="list the assistance strategies and exit")
    p.add_argument("--switching", default="fixed", metavar="NAME",
                   help="which joint a toggle reaches: " + "; ".join(f"{k}: {v}" for k, v in SWITCHINGS.items()))
    p.add_argument("--arm-profile", choices=sorted(ARM_PROFILE_NAMES), default="ideal",
                   help="simulated arm: ideal (exact readings, no latency) or mx (one-tick reading noise, "
                   "40 ms latency, as MX servos); scoring is on the true angles either way")
    from app.inputs.user.options import add_user_arguments

    add_user_arguments(p)


def _compare_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "compare", help="which assistance is best for a task: the paper's protocol once per assistance, over seeds",
        description="Per seed: one TPC training phase, then each assistance from a copy of the trained state. "
        "Prints and writes a table (toggles, time, wall contacts, share of time toggling, path length over the "
        "ideal path: mean, stdev, 95%% interval over seeds) and a bar chart to --out.",
    )
    p.add_argument("--task", default="maze", help="a built-in layout name or PATH to a layout JSON")
    p.add_argument("--assists", default="paper,recommended",
                   help="comma-separated assistances (see experiment --list-assists)")
    p.add_argument("--seeds", default="5", help="N (seeds 0..N-1), A-B, or a comma-separated list")
    p.add_argument("--out", type=Path, default=Path("runs/compare"),
                   help="output folder (default runs/compare; locked while a run writes it, as for experiment)")
    p.add_argument("--json", action="store_true", help="print exactly the compare.json document on stdout")
    p.add_argument("--train-circuits", type=int, default=None, help="TPC training circuits (default: the paper's)")
    p.add_argument("--assisted-circuits", type=int, default=None, help="assisted circuits (default: the paper's)")
    p.add_argument("--assist-param", action="append", default=[], metavar="ASSIST:NAME=VALUE",
                   help="a parameter of one of the compared assistances (repeatable)")
    p.add_argument("--workers", type=int, default=2, help="parallel processes (default 2)")
    p.add_argument("--switching", default="fixed", metavar="NAME", help=f"which joint a toggle reaches: {sorted(SWITCHINGS)}")


def _run_compare(args: argparse.Namespace) -> int:
    from app.control.assist import parse_assignments
    from app.experiment.compare import CompareConfig, compare, format_table, write_compare
    from app.experiment.seeds import parse_seeds

    try:
        assists = tuple(a.strip() for a in args.assists.split(",") if a.strip())
        params: dict[str, dict[str, float]] = {}
        for item in args.assist_param:
            name, sep, rest = item.partition(":")
            if not sep:
                raise ValueError(f"--assist-param needs ASSIST:NAME=VALUE, got {item!r}")
            params.setdefault(name.strip(), {}).update(parse_assignments([rest]))
        cfg = CompareConfig(task=args.task, assists=assists, assist_params=params, seeds=parse_seeds(args.seeds, bare="count"),
                            train_circuits=args.train_circuits, assisted_circuits=args.assisted_circuits,
                            workers=args.workers, switching=args.switching)
    except ValueError as e:
        return _refuse(str(e))
    problem = check_output_dir(args.out)  # before the training, not after it
    if problem:
        return _refuse(problem)
    try:
        lock = lock_output_dir(args.out)  # one run per folder (app/core/run_lock.py)
    except ValueError as e:
        return _refuse(str(e))
    with lock:
        doc = compare(cfg)
        paths = write_compare(doc, args.out)
        if args.json:  # read back while the folder is still this run's
            sys.stdout.write(paths["json"].read_text())
    if not args.json:
        print(format_table(doc))
        print(f"wrote {args.out}/: compare.json compare.csv compare.png")
    return 0 if doc["completed"] else 1


def _serve_parser(sub: argparse._SubParsersAction, full: bool = True) -> None:
    p = sub.add_parser("serve", help="the live system: control loop, HTTP API and viser dashboard",
                       description="Starts the control loop, the HTTP API and the viser dashboard in one process.")
    if full:  # (its options import the live system: only when it is the command)
        from app.live.serve import add_serve_arguments

        add_serve_arguments(p)


def _sweep_parser(sub: argparse._SubParsersAction, full: bool = True) -> None:
    p = sub.add_parser(
        "sweep", help="many headless experiments over a grid of settings (local pool or Ray), resumable",
        description="Every cell is one headless experiment; results.csv/.parquet, summary.csv/.json and plots "
        "go to --out. See docs/sweeps.md.")
    if full:  # (its options import the sweep package: only when it is the command)
        from app.sweep.cli import add_sweep_arguments

        add_sweep_arguments(p)


def _print_table(summary: dict) -> None:
    def f(x: float | None, nd: int = 2) -> str:
        return "-" if x is None else f"{x:.{nd}f}"

    print(f"task {summary['task']}  seed {summary['seed']}  k {summary['k']}  assist {summary['assist']['name']}"
          f"  steps {summary['steps']}  ({summary['steps'] / summary['rate_hz']:.0f} s simulated)"
          f"  user {summary['user']['profile']}  arm {summary['arm_profile']}")
    print(f"{'phase':<8}{'circuits':>9} | {'toggles avg':>11}{'stdev':>7}{'min':>5} | "
          f"{'time avg':>9}{'stdev':>7}{'fastest':>9} | {'contacts':>8}")
    for name, ph in summary["phases"].items():
        tg, tm = ph["toggles"], ph["time_s"]
        print(f"{name.upper():<8}{ph['circuits']:>9} | {f(tg['mean']):>11}{f(tg['std']):>7}"
              f"{'-' if tg['min'] is None else tg['min']:>5} | {f(tm['mean'], 1):>9}{f(tm['std'], 1):>7}"
              f"{f(tm['min'], 1):>9} | {f(ph['contacts']['mean']):>8}")
    if "switching" in summary:  # the N-joint measures (app.experiment.runner.extended_summary)
        for name, ph in summary["phases"].items():
            print(f"{name.upper():<8} switching {summary['switching']}: {f(ph['switch_time_s']['mean'], 1)} s "
                  f"switching per circuit, {ph['grasps']['total']} grasps")
    acc = summary.get("prediction_nrmse", {}).get("end_of_training")
    if acc:
        parts = ", ".join(f"{k} {v:.3f}" for k, v in acc.items() if k != "circuit")
        print(f"prediction NRMSE vs ideal outcome, last training circuit: {parts}")
    if not summary.get("completed", True):
        print("WARNING: the run stopped early: a circuit exceeded the time limit")


def _run_experiment(args: argparse.Namespace) -> int:
    from app.control.assist import describe_assists, parse_assignments
    from app.experiment.runner import ExperimentConfig

    if args.list_assists:
        print("\n".join(describe_assists()))
        return 0
    from app.inputs.user.options import user_spec_from_args

    try:
        spec = user_spec_from_args(args)
        cfg = ExperimentConfig(
            task=args.task, train_circuits=args.train_circuits, dpcc_circuits=args.dpcc_circuits,
            seed=args.seed, k=args.k, gamma=args.gamma, rate_hz=args.rate_hz,
            assist=args.assist, assist_params=parse_assignments(args.assist_param),
            user=spec.config, user_profile=spec.profile, arm_profile=args.arm_profile,
            switching=args.switching,
        )
        from app.control.settings import ControlSettings
        from app.learning.settings import LearnerSettings
        from app.tasks import load_task

        from app.arms.config import load_arm_config

        task = load_task(cfg.task)
        arm_cfg = load_arm_config(cfg.arm)
        for j in task.joints:  # a layout naming a joint this arm has not: its message, exit 2
            arm_cfg.index(j)
        # Validate once, as the runner will build them (k=None: the paper's k, always valid).
        ControlSettings(rate_hz=cfg.rate_hz) if cfg.k is None else ControlSettings(rate_hz=cfg.rate_hz, k=cfg.k)
        LearnerSettings(gamma=(cfg.gamma,))
    except ValueError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    problem = check_output_dir(args.out)
    if problem:  # before minutes of simulation, not after
        return _refuse(problem)
    try:
        lock = lock_output_dir(args.out)  # one run per folder (app/core/run_lock.py)
    except ValueError as e:
        return _refuse(str(e))
    with lock:
        if spec.users > 1:
            return _run_population(args, cfg, spec.users)
        return _run_single(args, cfg)


def _run_single(args: argparse.Namespace, cfg: ExperimentConfig) -> int:
    """One session of the protocol, its outputs written to ``--out`` (locked by the caller)."""
    from app.experiment.outputs import prediction_accuracy, step_columns, write_outputs
    from app.experiment.runner import run_experiment, summarize

    total = cfg.train_circuits + cfg.dpcc_circuits
    bar = None
    if sys.stderr.isatty():
        from tqdm import tqdm

        bar = tqdm(total=total, unit="circuit", file=sys.stderr, desc=f"{Path(str(cfg.task)).stem}")
    state = {"n": 0}

    def progress(n: int) -> None:
        if bar is not None:
            bar.update(n - state["n"])
            state["n"] = n

    result = run_experiment(cfg, progress=progress)
    if bar is not None:
        bar.close()
    summary = summarize(result)
    cols = step_columns(result)
    summary["prediction_nrmse"] = prediction_accuracy(result, cols)
    summary["wall_time_s"] = round(result.wall_time_s, 3)
    write_outputs(result, args.out, summary, figures=not args.no_figures)
    if args.json:
        sys.stdout.write((args.out / "summary.json").read_text())
    else:
        _print_table(summary)
        print(f"wrote {args.out}/: steps.csv circuits.csv summary.json"
              + ("" if args.no_figures else " fig3b_ideal_outcomes.png fig3c_dpcc_vs_training.png fig4_angles.png circuits.png"))
    return 0 if result.completed else 1


def _run_population(args: argparse.Namespace, cfg: ExperimentConfig, n_users: int) -> int:
    """``--users N``: the protocol once per drawn user; mean and spread over users."""
    from app.experiment.population import run_population, summarize_population

    def progress(i: int, res: object) -> None:
        if sys.stderr.isatty():
            print(f"user {i + 1}/{n_users} done", file=sys.stderr)

    pop = summarize_population(run_population(cfg, n_users, progress=progress))
    pop.update({"task": str(cfg.task), "seed": cfg.seed, "user_profile": cfg.user_profile,
                "arm_profile": cfg.arm_profile})
    args.out.mkdir(parents=True, exist_ok=True)
    text = json.dumps(pop, indent=1)
    (args.out / "population.json").write_text(text)
    if args.json:
        sys.stdout.write(text)
    else:
        _print_population(pop)
        print(f"wrote {args.out}/population.json")
    return 0 if pop["completed"] == pop["users"] else 1


def _print_population(pop: dict) -> None:
    def f(x: float | None, nd: int = 2) -> str:
        return "-" if x is None else f"{x:.{nd}f}"

    print(f"task {pop['task']}  {pop['users']} users around profile {pop['user_profile']!r}  "
          f"arm {pop['arm_profile']}  seeds {pop['seed']}..{pop['seed'] + pop['users'] - 1}")
    print("per-user means per circuit, then over users: mean +- sd [min, max]")
    for name, ph in pop["phases"].items():
        if not ph["users"]:
            continue
        parts = []
        for m, nd in (("toggles", 2), ("time_s", 1), ("contacts", 2)):
            d = ph[m]
            parts.append(f"{m} {f(d['mean'], nd)} +- {f(d['sd'], nd)} [{f(d['min'], nd)}, {f(d['max'], nd)}]")
        print(f"{name.upper():<5} " + " | ".join(parts))
    ch = pop["dpcc_vs_tpc"]
    if ch["toggles"]["users"]:
        print("DPCC vs TPC per user: " + ", ".join(
            f"{m} {ch[m]['mean']:+.1%} +- {ch[m]['sd']:.1%} (improved {ch[m]['improved']}/{ch[m]['users']})"
            for m in ("toggles", "time_s")))
    if pop["completed"] != pop["users"]:
        print(f"WARNING: {pop['users'] - pop['completed']} users' runs stopped early: "
              "a circuit exceeded the time limit")


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m app", description="Direct Predictive Collaborative Control of a prosthetic arm")
    sub = parser.add_subparsers(dest="command", required=True)
    # The sweep's and the live system's options are built only when one of them is the
    # command (or none is given yet): an experiment does not import either (~0.1 s).
    words = [a for a in (sys.argv[1:] if argv is None else argv) if not a.startswith("-")]
    command = words[0] if words else None
    _experiment_parser(sub)
    _compare_parser(sub)
    add_replay_parsers(sub)
    _sweep_parser(sub, full=command in (None, "sweep"))
    add_report_parser(sub)
    try:
        _serve_parser(sub, full=command in (None, "serve"))
    except ImportError:  # the live system is optional for headless use
        pass
    args = parser.parse_args(argv)
    if args.command == "experiment":
        return _run_experiment(args)
    if args.command == "compare":
        return _run_compare(args)
    if args.command == "replay":
        return run_replay(args)
    if args.command == "export":
        return run_export(args)
    if args.command == "sweep":
        from app.sweep.cli import run_sweep_command

        return run_sweep_command(args)
    if args.command == "report":
        return run_report(args)
    if args.command == "serve":
        from app.live.serve import run_serve

        return run_serve(args)
    parser.error(f"unknown command {args.command}")
    return 2


if __name__ == "__main__":
    raise SystemExit(main())
