"""Table I of the paper from a list of circuits: per phase, toggles and time (mean,
sample standard deviation, best) and wall contacts (mean).

Shared by the headless summary (``summary.json``) and the live API (``/api/circuits``,
``/api/metrics``), so both report the same numbers the same way.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from app.tasks.base import CircuitResult

__all__ = ["phase_stats", "phase_summary", "switching_stats", "PHASES"]

PHASES: tuple[str, ...] = ("tpc", "dpcc")
"""The protocol's phases in order: TPC training, then DPCC."""


def phase_stats(cs: Sequence[CircuitResult]) -> dict[str, Any]:
    """Table I for one set of circuits (a phase): count; toggles mean/std/min; time mean/std/min;
    contacts mean. Standard deviations are sample ones (ddof 1; 0 for a single circuit);
    every statistic is None when there are no circuits."""
    if not cs:
        return {"circuits": 0, "toggles": {"mean": None, "std": None, "min": None},
                "time_s": {"mean": None, "std": None, "min": None}, "contacts": {"mean": None}}
    tog = np.array([c.toggles for c in cs], dtype=np.float64)
    tim = np.array([c.time_s for c in cs], dtype=np.float64)
    con = np.array([c.contacts for c in cs], dtype=np.float64)

    def std(x: np.ndarray) -> float:
        return float(x.std(ddof=1)) if x.size > 1 else 0.0

    return {
        "circuits": len(cs),
        "toggles": {"mean": float(tog.mean()), "std": std(tog), "min": int(tog.min())},
        "time_s": {"mean": float(tim.mean()), "std": std(tim), "min": float(tim.min())},
        "contacts": {"mean": float(con.mean())},
    }


def phase_summary(circuits: Sequence[CircuitResult]) -> dict[str, Any]:
    """:func:`phase_stats` for each phase (``{"tpc": ..., "dpcc": ...}``)."""
    return {phase: phase_stats([c for c in circuits if c.phase == phase]) for phase in PHASES}


def switching_stats(cs: Sequence[CircuitResult]) -> dict[str, Any]:
    """The measures of the N-joint tasks for one phase: time spent switching per circuit
    (mean, sample std, min; from the first toggle of each switch to the first movement
    of the joint reached) and grasps completed (mean per circuit and total). None (and
    total 0) when there are no circuits."""
    if not cs:
        return {"switch_time_s": {"mean": None, "std": None, "min": None}, "grasps": {"mean": None, "total": 0}}
    sw = np.array([c.switch_time_s for c in cs], dtype=np.float64)
    gr = np.array([c.grasps for c in cs], dtype=np.float64)
    return {
        "switch_time_s": {"mean": float(sw.mean()), "std": float(sw.std(ddof=1)) if sw.size > 1 else 0.0,
                          "min": float(sw.min())},
        "grasps": {"mean": float(gr.mean()), "total": int(gr.sum())},
    }
