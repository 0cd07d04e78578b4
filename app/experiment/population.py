"""A comparison over people: the protocol run for each user of a population.

``run_population(cfg, n)`` draws ``n`` users around ``cfg.user``
(:func:`app.inputs.user.draw_population`; user ``i`` has seed ``cfg.seed + i``
and the experiment seed ``cfg.seed + i``) and runs the protocol once per user.
:func:`summarize_population` reports each phase's per-user means and, over
users, their mean and spread (sample sd), and the per-user DPCC-vs-TPC change:
a mean and a spread over people, not over the noise of one person.
"""

from __future__ import annotations

import statistics
from dataclasses import replace
from typing import Any
from collections.abc import Callable

from app.experiment.runner import ExperimentConfig, ExperimentResult, run_experiment, summarize
from app.inputs.user import draw_population

__all__ = ["population_configs", "run_population", "summarize_population"]


def population_configs(cfg: ExperimentConfig, n_users: int) -> list[ExperimentConfig]:
    """One experiment config per drawn user."""
    users = draw_population(cfg.user, n_users, cfg.seed)
    return [replace(cfg, user=u, seed=u.seed) for u in users]


def run_population(cfg: ExperimentConfig, n_users: int, *,
                   progress: Callable[[int, ExperimentResult], None] | None = None) -> list[dict[str, Any]]:
    """Run the protocol for every user; the per-user summaries (``progress(i, result)`` after each)."""
    out = []
    for i, c in enumerate(population_configs(cfg, n_users)):
        res = run_experiment(c)
        s = summarize(res)
        s["wall_time_s"] = round(res.wall_time_s, 3)
        out.append(s)
        if progress is not None:
            progress(i, res)
    return out


def _spread(xs: list[float]) -> dict[str, float | None]:
    if not xs:
        return {"mean": None, "sd": None, "min": None, "max": None}
    return {"mean": statistics.fmean(xs), "sd": statistics.stdev(xs) if len(xs) > 1 else 0.0,
            "min": min(xs), "max": max(xs)}


def summarize_population(summaries: list[dict[str, Any]]) -> dict[str, Any]:
    """Mean and spread over users of each phase's per-user means (module docstring)."""
    phases: dict[str, Any] = {}
    for ph in ("tpc", "dpcc"):
        rows = [s["phases"][ph] for s in summaries if s["phases"][ph]["circuits"]]
        phases[ph] = {
            "users": len(rows),
            "toggles": _spread([r["toggles"]["mean"] for r in rows]),
            "time_s": _spread([r["time_s"]["mean"] for r in rows]),
            "contacts": _spread([r["contacts"]["mean"] for r in rows]),
        }
    change: dict[str, Any] = {}
    both = [s for s in summaries if s["phases"]["tpc"]["circuits"] and s["phases"]["dpcc"]["circuits"]]
    for m in ("toggles", "time_s"):
        rel = [s["phases"]["dpcc"][m]["mean"] / s["phases"]["tpc"][m]["mean"] - 1.0 for s in both
               if s["phases"]["tpc"][m]["mean"]]
        change[m] = {**_spread(rel), "improved": sum(r < 0 for r in rel), "users": len(rel)}
    return {
        "users": len(summaries),
        "completed": sum(bool(s["completed"]) for s in summaries),
        "phases": phases,
        "dpcc_vs_tpc": change,
        "per_user": [{"seed": s["seed"], "completed": s["completed"], "user": s["user"]["params"],
                      "phases": {ph: {k: s["phases"][ph][k] for k in ("circuits", "toggles", "time_s", "contacts")}
                                 for ph in ("tpc", "dpcc")}} for s in summaries],
    }
