"""What a headless experiment writes: per-step log, per-circuit CSV, summary.json.

``steps.csv`` has one row per control step with the values the controller used
for that step's command: time, phase, attended joint, the user's signal and
toggle, and per controlled joint the angle, the prediction, the command
actually sent (after the safety filter), the controller's request and the TD
error. ``circuits.csv`` has one row per completed circuit (the measures of the
paper's Table I).
"""

from __future__ import annotations

import csv
import json
from pathlib import Path
from typing import Any

import numpy as np

from app.experiment.runner import ExperimentResult
from app.learning.gvf import ideal_outcome, nrmse

__all__ = ["write_outputs", "step_columns", "prediction_accuracy"]


def step_columns(result: ExperimentResult) -> dict[str, np.ndarray]:
    """The per-step log as named columns (arrays of equal length)."""
    recs = result.records
    joints = result.task.joints
    cols: dict[str, np.ndarray] = {
        "step": np.fromiter((r.step for r in recs), dtype=np.int64, count=len(recs)),
        "t_s": np.fromiter((r.t_s for r in recs), dtype=np.float64, count=len(recs)),
        "phase": np.array([r.mode for r in recs]),
        "circuit": np.fromiter((r.circuit for r in recs), dtype=np.int64, count=len(recs)),
        "attended": np.array([joints[r.attended] for r in recs]),
        "signal": np.fromiter((r.signal for r in recs), dtype=np.float64, count=len(recs)),
        "toggle": np.fromiter((r.toggle for r in recs), dtype=np.int64, count=len(recs)),
        "dpcc_engaged": np.fromiter((r.dpcc_engaged for r in recs), dtype=np.int64, count=len(recs)),
    }
    ang = np.array([r.angles_rad for r in recs]).reshape(len(recs), len(joints))
    pred = np.array([r.prediction_rad for r in recs]).reshape(len(recs), len(joints))
    cmd = np.array([r.command_rad_s for r in recs]).reshape(len(recs), len(joints))
    req = np.array([r.requested_rad_s for r in recs]).reshape(len(recs), len(joints))
    td = np.array([r.td_error for r in recs]).reshape(len(recs), len(joints))
    for j, name in enumerate(joints):
        cols[f"{name}_angle_rad"] = ang[:, j]
        cols[f"{name}_prediction_rad"] = pred[:, j]
        cols[f"{name}_command_rad_s"] = cmd[:, j]
        cols[f"{name}_requested_rad_s"] = req[:, j]
        cols[f"{name}_td_error"] = td[:, j]
    return cols


def prediction_accuracy(result: ExperimentResult, cols: dict[str, np.ndarray] | None = None) -> dict[str, Any]:
    """Normalised RMSE of the predictions against the ideal outcome, per joint.

    Measured over the last training circuit ("end_of_training") and over the
    last circuit of the run ("last_circuit"); the normaliser is the range of the
    ideal outcome over that circuit.
    """
    cols = cols if cols is not None else step_columns(result)
    gamma = result.learner.gamma
    out: dict[str, Any] = {}
    tpc = [c for c in result.circuits if c.phase == "tpc"]
    picks = {"end_of_training": tpc[-1] if tpc else None,
             "last_circuit": result.circuits[-1] if result.circuits else None}
    t = cols["t_s"]
    for label, c in picks.items():
        if c is None:
            out[label] = None
            continue
        m = (t >= c.t_start_s) & (t <= c.t_end_s)
        out[label] = {"circuit": c.index}
        for j, name in enumerate(result.task.joints):
            ideal = ideal_outcome(cols[f"{name}_angle_rad"], gamma[j])
            out[label][name] = nrmse(cols[f"{name}_prediction_rad"][m], ideal[m])
    return out


def _fmt(v: Any) -> str:
    if isinstance(v, (float, np.floating)):
        return f"{float(v):.6g}"
    return str(v)


def _write_columns_csv(path: Path, cols: dict[str, np.ndarray]) -> None:
    """Equal-length columns as CSV (floats as ``%.6g``), one ``%`` format per row.

    The same bytes as :mod:`csv` with its default dialect (``\\r\\n`` line ends),
    which stays the fallback when a text value would need quoting.
    """
    names = list(cols)
    text = [n for n in names if cols[n].dtype.kind not in "fiub"]
    if any(any(ch in str(v) for ch in ',"\r\n') for n in text for v in np.unique(cols[n])):
        with path.open("w", newline="") as f:
            w = csv.writer(f)
            w.writerow(names)
            w.writerows(zip(*[[_fmt(v) for v in cols[n].tolist()] if cols[n].dtype.kind == "f"
                              else cols[n].tolist() for n in names], strict=True))
        return
    fmt = ",".join("%.6g" if cols[n].dtype.kind == "f" else "%s" for n in names) + "\r\n"
    with path.open("w", newline="") as f:
        f.write(",".join(names) + "\r\n")
        f.writelines([fmt % row for row in zip(*[cols[n].tolist() for n in names], strict=True)])


def write_outputs(result: ExperimentResult, out_dir: Path, summary: dict[str, Any], *,
                  figures: bool = True) -> dict[str, Path]:
    """Write the log, circuits, summary and figures into ``out_dir``; return the paths."""
    out_dir.mkdir(parents=True, exist_ok=True)
    cols = step_columns(result)
    paths: dict[str, Path] = {}

    p = out_dir / "steps.csv"
    _write_columns_csv(p, cols)
    paths["steps"] = p

    p = out_dir / "circuits.csv"
    with p.open("w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["index", "phase", "toggles", "time_s", "contacts", "t_start_s", "t_end_s"])
        for c in result.circuits:
            w.writerow([c.index, c.phase, c.toggles, f"{c.time_s:.4f}", c.contacts,
                        f"{c.t_start_s:.4f}", f"{c.t_end_s:.4f}"])
    paths["circuits"] = p

    p = out_dir / "summary.json"
    p.write_text(json.dumps(summary, indent=2) + "\n")
    paths["summary"] = p

    if figures and result.circuits:
        from app.experiment.figures import make_figures

        paths.update(make_figures(result, cols, out_dir))
    return paths
