"""Which assistance is best for a task: the paper's protocol, once per assistance.

For every seed: one TPC training phase (``train_circuits``), then a copy of the trained
state (session, learner, simulated arm and user, clock: ``copy.deepcopy``) for each
assistance, which runs ``assisted_circuits`` circuits from there. Every assistance so
starts from exactly the same learned predictions and the same user state; the training
phase learns the bank and confidence terms for all of them. Seeds run in parallel
processes.

Measures per circuit, averaged per seed and phase, then over seeds (mean, sample
stdev, 95% t-interval of the mean):

* ``toggles`` and ``time_s`` (the paper's Table I), ``contacts`` (wall contacts);
* ``toggle_share``: the share of circuit time spent toggling: the toggle step and the
  motionless steps right around it (|signal| <= deadband, at most ``1 s`` either side:
  the gesture, hearing the feedback and getting going again);
* ``path_ratio``: the joint-space path length over the ideal path (maze: the
  centreline there and back; waypoints: straight lines between consecutive
  waypoints): 1 is the shortest possible path, a staircase is longer.
"""

from __future__ import annotations

import copy
import math
import statistics
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any
from collections.abc import Mapping

import numpy as np

from app.control.assist import select_assist
from app.control.switching import check_switching
from app.experiment.runner import ExperimentConfig, Run, build_run, run_circuits
from app.learning.gvf import TrueOnlineTD
from app.tasks import MazeTask, Task, WaypointTask, load_task

__all__ = ["CompareConfig", "compare", "compare_seed", "METRICS", "write_compare", "PROTOCOL"]

METRICS: tuple[str, ...] = ("toggles", "time_s", "contacts", "toggle_share", "path_ratio")
PROTOCOL = {"maze": (30, 53), "waypoints": (29, 50)}
"""The paper's protocol per task kind: (training circuits, assisted circuits)."""
_TOGGLE_WINDOW_S = 1.0
_T975 = [12.706, 4.303, 3.182, 2.776, 2.571, 2.447, 2.365, 2.306, 2.262, 2.228, 2.201, 2.179, 2.160, 2.145,
         2.131, 2.120, 2.110, 2.101, 2.093, 2.086, 2.080, 2.074, 2.069, 2.064, 2.060, 2.056, 2.052, 2.048,
         2.045, 2.042]
"""Two-sided 95% quantiles of Student's t for 1..30 degrees of freedom (then 1.96)."""


@dataclass(frozen=True)
class CompareConfig:
    task: str = "maze"
    assists: tuple[str, ...] = ("paper", "recommended")
    assist_params: Mapping[str, Mapping[str, float]] = field(default_factory=dict)
    """Per assistance name, parameter overrides."""
    seeds: tuple[int, ...] = (0, 1, 2, 3, 4)
    train_circuits: int | None = None
    """None: the paper's (maze 30, waypoints 29)."""
    assisted_circuits: int | None = None
    """None: the paper's (maze 53, waypoints 50)."""
    workers: int = 2
    switching: str = "fixed"
    """Which joint a toggle reaches, in every arm of the comparison (app.control.switching)."""

    def __post_init__(self) -> None:
        check_switching(self.switching)
        if not self.assists:
            raise ValueError("name at least one assistance")
        if len(set(self.assists)) != len(self.assists):
            raise ValueError(f"assistances listed twice: {list(self.assists)}")
        for name in self.assists:
            select_assist(name, self.assist_params.get(name))
        unknown = sorted(set(self.assist_params) - set(self.assists))
        if unknown:
            raise ValueError(f"parameters given for assistances not compared: {unknown}")
        if not self.seeds:
            raise ValueError("give at least one seed")
        for n in (self.train_circuits, self.assisted_circuits):
            if n is not None and n < 1:
                raise ValueError("circuit counts must be >= 1")
        if self.workers < 1:
            raise ValueError("workers must be >= 1")
        load_task(self.task)

    def protocol(self) -> tuple[int, int]:
        kind = load_task(self.task).kind
        n_train, n_assist = PROTOCOL.get(kind, (30, 50))
        return (self.train_circuits or n_train, self.assisted_circuits or n_assist)


def ideal_path_rad(task: Task) -> float:
    """Length of the shortest path of one circuit in joint space (see module docstring)."""
    if isinstance(task, MazeTask):
        return 2.0 * float(task.centerline.length)
    if isinstance(task, WaypointTask):
        pts = [task.waypoints[task.start]] + [task.waypoints[leg.to] for leg in task.legs]
        return float(sum(np.hypot.reduce(b - a) for a, b in zip(pts[:-1], pts[1:], strict=True)))
    raise ValueError(f"no ideal path for task kind {task.kind!r}")


def circuit_measures(run: Run, phase: str, *, from_record: int = 0) -> dict[str, float]:
    """Per-circuit means of :data:`METRICS` over the ``phase`` circuits of ``run``."""
    cs = [c for c in run.task.circuits if c.phase == phase]
    recs = run.records[from_record:]
    if not cs or not recs:
        return {m: math.nan for m in METRICS} | {"circuits": 0}
    t = np.fromiter((r.t_s for r in recs), dtype=np.float64, count=len(recs))
    q = np.array([r.angles_rad for r in recs])
    sig = np.abs(np.fromiter((r.signal for r in recs), dtype=np.float64, count=len(recs)))
    tog = np.fromiter((r.toggle for r in recs), dtype=bool, count=len(recs))
    rate = run.cfg.rate_hz
    still = sig <= run.session.control.deadband
    toggling = tog.copy()
    w = int(round(_TOGGLE_WINDOW_S * rate))
    n = len(recs)
    for i in np.flatnonzero(tog).tolist():
        j = i - 1
        while j >= max(0, i - w) and still[j] and not tog[j]:
            toggling[j] = True
            j -= 1
        j = i + 1
        while j < min(n, i + 1 + w) and still[j] and not tog[j]:
            toggling[j] = True
            j += 1
    step_len = np.r_[0.0, np.hypot.reduce(np.diff(q, axis=0), axis=1)]
    ideal = ideal_path_rad(run.task)
    share, ratio = [], []
    for c in cs:
        m = (t > c.t_start_s + 1e-9) & (t <= c.t_end_s + 1e-9)
        share.append(float(toggling[m].mean()) if m.any() else math.nan)
        ratio.append(float(step_len[m].sum()) / ideal)
    return {
        "circuits": len(cs),
        "toggles": statistics.fmean(c.toggles for c in cs),
        "time_s": statistics.fmean(c.time_s for c in cs),
        "contacts": statistics.fmean(c.contacts for c in cs),
        "toggle_share": statistics.fmean(share),
        "path_ratio": statistics.fmean(ratio),
    }


def _learners(run: Run) -> list[TrueOnlineTD]:
    s = run.session
    out = [s.td]
    if s.assist.learner is not None:
        out += [s.assist.learner.bank.td, s.assist.learner.variance.td]
    if s.switching.usage is not None:
        out.append(s.switching.usage.td)
    return out


def _clone_td(td: TrueOnlineTD) -> TrueOnlineTD:
    """A learner in the same state, through the public checkpoint interface.

    ``copy.deepcopy`` alone is not enough: it copies each array attribute on its own,
    so arrays that are views of one buffer inside the learner would stop sharing it.
    """
    state = td.state_dict()
    n_features, n_gvfs = state["w"].shape
    new = TrueOnlineTD(n_features, n_gvfs, float(state["alpha"]), float(state["lam"]), state["gamma"])
    new.load_state_dict(state)
    new.delta = np.array(td.delta, dtype=np.float64, copy=True)
    return new


def branch_run(run: Run) -> Run:
    """An independent copy of ``run`` (everything deep-copied, learners cloned)."""
    memo: dict[int, Any] = {id(td): _clone_td(td) for td in _learners(run)}
    return copy.deepcopy(run, memo)


def compare_seed(task: str, seed: int, assists: list[tuple[str, dict[str, float]]],
                 n_train: int, n_assist: int, labels: list[str] | None = None,
                 switching: str = "fixed") -> dict[str, Any]:
    """Train once for ``seed``, then run every assistance from a copy of that state.

    Results are keyed by ``labels`` (default: the assistance names), so that one
    strategy can be compared with itself under several parameters.
    """
    cfg = ExperimentConfig(task=task, train_circuits=n_train, dpcc_circuits=n_assist, seed=seed, switching=switching)
    run = build_run(cfg, learn_assist=True)
    ok = run_circuits(run, n_train)
    out: dict[str, Any] = {"seed": seed, "completed": {"tpc": ok}, "tpc": circuit_measures(run, "tpc"),
                           "assists": {}}
    records, run.records = run.records, []  # the copies need not carry the training log
    for label, (name, params) in zip(labels or [a for a, _ in assists], assists, strict=True):
        branch = branch_run(run)
        branch.cfg = replace(cfg, assist=name, assist_params=params)
        branch.session.set_assist(select_assist(name, params))
        done = ok and run_circuits(branch, n_train + n_assist)
        out["completed"][label] = done
        out["assists"][label] = circuit_measures(branch, "dpcc")
    run.records = records
    return out


def _stats(xs: list[float]) -> dict[str, Any]:
    xs = [x for x in xs if not math.isnan(x)]
    if not xs:
        return {"mean": None, "std": None, "ci95": [None, None], "n": 0}
    mean = statistics.fmean(xs)
    sd = statistics.stdev(xs) if len(xs) > 1 else 0.0
    half = (_T975[len(xs) - 2] if len(xs) - 1 <= len(_T975) else 1.96) * sd / math.sqrt(len(xs)) if len(xs) > 1 else 0.0
    return {"mean": mean, "std": sd, "ci95": [mean - half, mean + half], "n": len(xs)}


def compare(cfg: CompareConfig) -> dict[str, Any]:
    """Run the comparison; the JSON-ready document (see :func:`write_compare`)."""
    n_train, n_assist = cfg.protocol()
    assists = [(a, dict(cfg.assist_params.get(a, {}))) for a in cfg.assists]
    args = [(cfg.task, s, assists, n_train, n_assist, None, cfg.switching) for s in cfg.seeds]
    if cfg.workers == 1 or len(cfg.seeds) == 1:
        per_seed = [compare_seed(*a) for a in args]
    else:
        with ProcessPoolExecutor(min(cfg.workers, len(cfg.seeds))) as ex:
            per_seed = list(ex.map(compare_seed, *zip(*args, strict=True)))
    rows: dict[str, Any] = {"tpc": {m: _stats([r["tpc"][m] for r in per_seed]) for m in METRICS}}
    for a, _ in assists:
        row = {m: _stats([r["assists"][a][m] for r in per_seed]) for m in METRICS}
        row["change_vs_tpc"] = {
            m: _stats([r["assists"][a][m] / r["tpc"][m] - 1.0 for r in per_seed if r["tpc"][m]])
            for m in ("toggles", "time_s")}
        rows[a] = row
    return {
        "task": load_task(cfg.task).name,
        **({"switching": cfg.switching} if cfg.switching != "fixed" else {}),
        "seeds": list(cfg.seeds),
        "protocol": {"train_circuits": n_train, "assisted_circuits": n_assist},
        "assists": {a: select_assist(a, p).to_dict() for a, p in assists},
        "metrics": list(METRICS),
        "rows": rows,
        "completed": all(all(r["completed"].values()) for r in per_seed),
        "per_seed": per_seed,
    }


def format_table(doc: dict[str, Any]) -> str:
    """The comparison as a text table: mean ± stdev [95% interval] per measure."""
    head = f"{'assist':<14}" + "".join(f"{m:>26}" for m in METRICS) + f"{'toggles vs TPC':>16}{'time vs TPC':>13}"
    lines = [f"task {doc['task']}  seeds {doc['seeds']}  protocol {doc['protocol']['train_circuits']} TPC + "
             f"{doc['protocol']['assisted_circuits']} assisted circuits", head]
    for name, row in doc["rows"].items():
        cells = []
        for m in METRICS:
            s = row[m]
            cells.append("-" if s["mean"] is None else
                         f"{s['mean']:.2f}±{s['std']:.2f} [{s['ci95'][0]:.2f},{s['ci95'][1]:.2f}]")
        ch = row.get("change_vs_tpc")
        tail = "" if ch is None else (f"{ch['toggles']['mean']:>+15.1%} {ch['time_s']['mean']:>+12.1%}"
                                      if ch["toggles"]["mean"] is not None else "")
        lines.append(f"{name:<14}" + "".join(f"{c:>26}" for c in cells) + tail)
    if not doc["completed"]:
        lines.append("WARNING: some runs stopped early (a circuit exceeded the time limit)")
    return "\n".join(lines)


def write_compare(doc: dict[str, Any], out_dir: Path) -> dict[str, Path]:
    """compare.json, compare.csv (one row per assistance and measure) and compare.png."""
    import csv
    import json

    out_dir.mkdir(parents=True, exist_ok=True)
    paths = {"json": out_dir / "compare.json", "csv": out_dir / "compare.csv", "png": out_dir / "compare.png"}
    paths["json"].write_text(json.dumps(doc, indent=2) + "\n")
    with paths["csv"].open("w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["assist", "metric", "mean", "std", "ci95_lo", "ci95_hi", "n"])
        for name, row in doc["rows"].items():
            for m in METRICS:
                s = row[m]
                w.writerow([name, m, s["mean"], s["std"], s["ci95"][0], s["ci95"][1], s["n"]])
    from app.experiment.figures_compare import bar_chart

    bar_chart(doc, paths["png"])
    return paths
