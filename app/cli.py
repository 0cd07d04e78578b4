"""Command line: ``python -m app experiment ...`` and ``python -m app serve ...``."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import TYPE_CHECKING, Sequence

if TYPE_CHECKING:
    from app.experiment.runner import ExperimentConfig

__all__ = ["main"]

ARM_PROFILE_NAMES = ("ideal", "mx")
"""The keys of :data:`app.experiment.runner.ARM_PROFILES` (kept here so building the
parser imports nothing heavy; a test checks they agree)."""


def _experiment_parser(sub: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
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
    p.add_argument("--out", type=Path, default=Path("runs/experiment"), help="output folder")
    p.add_argument("--json", action="store_true", help="print exactly the summary.json document on stdout")
    p.add_argument("--k", type=float, default=None, help="DPCC gain (default: the paper's, 0.1 maze / 0.025 waypoints)")
    p.add_argument("--gamma", type=float, default=0.95, help="GVF discount (default 0.95 = 20 steps ahead)")
    p.add_argument("--rate-hz", type=float, default=30.0)
    p.add_argument("--no-figures", action="store_true", help="skip the PNG figures")
    p.add_argument("--arm-profile", choices=sorted(ARM_PROFILE_NAMES), default="ideal",
                   help="simulated arm: ideal (exact readings, no latency) or mx (one-tick reading noise, "
                   "40 ms latency, as MX servos); scoring is on the true angles either way")
    from app.inputs.user.options import add_user_arguments

    add_user_arguments(p)


def _serve_parser(sub: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    from app.live.serve import add_serve_arguments

    p = sub.add_parser("serve", help="the live system: control loop, HTTP API and viser dashboard",
                       description="Starts the control loop, the HTTP API and the viser dashboard in one process.")
    add_serve_arguments(p)


def _replay_parser(sub: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    p = sub.add_parser("replay", help="re-run a recorded session's angles through the learner offline and plot it")
    p.add_argument("session", type=Path, help="a session folder (runs/sessions/...) or its session.mcap / steps.csv")
    p.add_argument("--task", default=None, help="the session's task layout: reproduce the live feature range exactly")
    p.add_argument("--gamma", type=float, default=0.95)
    p.add_argument("--lambda", dest="lambda_", type=float, default=0.95)
    p.add_argument("--alpha", type=float, default=0.3)
    p.add_argument("--out", type=Path, default=None, help="PNG path (default: <session>/replay.png)")
    q = sub.add_parser("export", help="export a recorded session's per-step log as CSV or Parquet")
    q.add_argument("session", type=Path)
    q.add_argument("--format", choices=("csv", "parquet"), default="csv")
    q.add_argument("--out", type=Path, required=True)


def _run_replay(args: argparse.Namespace) -> int:
    from app.experiment.replay import plot_replay, replay
    from app.learning.settings import LearnerSettings

    try:
        LearnerSettings(gamma=(args.gamma,), lambda_=args.lambda_, alpha=args.alpha)
        lo = hi = None
        if args.task:
            from app.tasks import load_task

            t = load_task(args.task)
            lo, hi = t.lo_rad, t.hi_rad
        res = replay(args.session, lo_rad=lo, hi_rad=hi, gamma=args.gamma, lambda_=args.lambda_, alpha=args.alpha)
    except ValueError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    base = args.session if args.session.is_dir() else args.session.parent
    out = plot_replay(res, args.out or base / "replay.png")
    print(f"replayed {len(res['t_s'])} steps of {res['source']}")
    for j in res["joints"]:
        print(f"  {j}: NRMSE vs ideal outcome: live {res['nrmse_live'][j]:.3f}, replayed {res['nrmse_replayed'][j]:.3f}")
    print(f"wrote {out}")
    return 0


def _run_export(args: argparse.Namespace) -> int:
    from app.experiment.replay import export

    try:
        out = export(args.session, args.out, args.format)
    except ValueError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    print(f"wrote {out}")
    return 0


def _print_table(summary: dict) -> None:  # type: ignore[type-arg]
    def f(x: float | None, nd: int = 2) -> str:
        return "-" if x is None else f"{x:.{nd}f}"

    print(f"task {summary['task']}  seed {summary['seed']}  k {summary['k']}  steps {summary['steps']}"
          f"  ({summary['steps'] / summary['rate_hz']:.0f} s simulated)  user {summary['user']['profile']}"
          f"  arm {summary['arm_profile']}")
    print(f"{'phase':<8}{'circuits':>9} | {'toggles avg':>11}{'stdev':>7}{'min':>5} | "
          f"{'time avg':>9}{'stdev':>7}{'fastest':>9} | {'contacts':>8}")
    for name, ph in summary["phases"].items():
        tg, tm = ph["toggles"], ph["time_s"]
        print(f"{name.upper():<8}{ph['circuits']:>9} | {f(tg['mean']):>11}{f(tg['std']):>7}"
              f"{'-' if tg['min'] is None else tg['min']:>5} | {f(tm['mean'], 1):>9}{f(tm['std'], 1):>7}"
              f"{f(tm['min'], 1):>9} | {f(ph['contacts']['mean']):>8}")
    acc = summary.get("prediction_nrmse", {}).get("end_of_training")
    if acc:
        parts = ", ".join(f"{k} {v:.3f}" for k, v in acc.items() if k != "circuit")
        print(f"prediction NRMSE vs ideal outcome, last training circuit: {parts}")
    if not summary.get("completed", True):
        print("WARNING: the run stopped early: a circuit exceeded the time limit")


def _run_experiment(args: argparse.Namespace) -> int:
    from app.experiment.outputs import prediction_accuracy, step_columns, write_outputs
    from app.experiment.runner import ExperimentConfig, run_experiment, summarize

    from app.inputs.user.options import user_spec_from_args

    try:
        spec = user_spec_from_args(args)
        cfg = ExperimentConfig(
            task=args.task, train_circuits=args.train_circuits, dpcc_circuits=args.dpcc_circuits,
            seed=args.seed, k=args.k, gamma=args.gamma, rate_hz=args.rate_hz,
            user=spec.config, user_profile=spec.profile, arm_profile=args.arm_profile,
        )
        from app.control.settings import ControlSettings
        from app.learning.settings import LearnerSettings
        from app.tasks import load_task

        load_task(cfg.task)
        # Validate once, as the runner will build them (k=None: the paper's k, always valid).
        ControlSettings(rate_hz=cfg.rate_hz, **({} if cfg.k is None else {"k": cfg.k}))
        LearnerSettings(gamma=(cfg.gamma,))
    except ValueError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2

    if spec.users > 1:
        return _run_population(args, cfg, spec.users)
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


def _print_population(pop: dict) -> None:  # type: ignore[type-arg]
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
    _experiment_parser(sub)
    _replay_parser(sub)
    try:
        _serve_parser(sub)
    except ImportError:  # the live system is optional for headless use
        pass
    args = parser.parse_args(argv)
    if args.command == "experiment":
        return _run_experiment(args)
    if args.command == "replay":
        return _run_replay(args)
    if args.command == "export":
        return _run_export(args)
    if args.command == "serve":
        from app.live.serve import run_serve

        return run_serve(args)
    parser.error(f"unknown command {args.command}")
    return 2


if __name__ == "__main__":
    raise SystemExit(main())
