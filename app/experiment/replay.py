"""Offline analysis of a recorded live session: replay through the learner, export.

``replay`` re-runs the recorded joint angles through a fresh learner (the same
features and True Online TD(lambda) the loop used, or other settings) and
compares its predictions with those recorded live and with the ideal outcome:
a researcher can ask "what would gamma = 0.98 have predicted here?" without
the arm. ``export`` writes the per-step log as CSV or Parquet (Parquet needs
``pyarrow``; it writes its footer last, so it is for finished sessions only).
"""

from __future__ import annotations

import csv
from pathlib import Path
from typing import Any

import numpy as np

from app.learning.features import FeatureVector
from app.learning.gvf import TrueOnlineTD, ideal_outcome, nrmse

__all__ = ["load_session", "replay", "export"]


def _find_log(path: Path) -> Path:
    path = Path(path)
    if path.is_dir():
        for name in ("session.mcap", "steps.csv"):
            if (path / name).is_file():
                return path / name
        raise ValueError(f"no session.mcap or steps.csv in {path}")
    if not path.is_file():
        raise ValueError(f"no such session log: {path}")
    return path


def load_session(path: Path) -> dict[str, Any]:
    """Columns of a recorded session (from session.mcap, or steps.csv as a fallback)."""
    log = _find_log(path)
    if log.suffix == ".mcap":
        from app.live.recorder import read_mcap

        steps, _ = read_mcap(log)
        if not steps:
            raise ValueError(f"{log} holds no steps")
        joints = steps[0]["joints"]
        cols: dict[str, Any] = {k: np.array([s[k] for s in steps]) for k in
                                ("step", "t_s", "mode", "circuit", "attended", "signal", "toggle", "dpcc_engaged")}
        for key in ("angle_rad", "prediction_rad", "command_rad_s", "requested_rad_s", "td_error"):
            arr = np.array([s[key] for s in steps], dtype=np.float64)
            for j, name in enumerate(joints):
                cols[f"{name}_{key}"] = arr[:, j]  # the steps.csv column names
        cols["phase"] = cols.pop("mode")
        return {"joints": joints, "columns": cols, "source": str(log)}
    from app.live.recorder import read_steps

    header, rows = read_steps(log)
    raw = {h: [r[i] for r in rows] for i, h in enumerate(header)}
    joints = [h[: -len("_angle_rad")] for h in header if h.endswith("_angle_rad")]
    cols = {}
    for h, v in raw.items():
        try:
            cols[h] = np.array(v, dtype=np.float64)
        except ValueError:
            cols[h] = np.array(v)
    return {"joints": joints, "columns": cols, "source": str(log)}


def replay(path: Path, *, lo_rad: np.ndarray | None = None, hi_rad: np.ndarray | None = None,
           gamma: float = 0.95, lambda_: float = 0.95, alpha: float = 0.3) -> dict[str, Any]:
    """Replay the recorded angles through a fresh learner; return predictions and errors.

    The feature normalisation range defaults to the recorded angles' range
    widened by 5%, unless the task's range is given (use the task's range to
    reproduce the live learner exactly).
    """
    sess = load_session(path)
    cols, joints = sess["columns"], sess["joints"]
    q = np.stack([cols[f"{j}_angle_rad"] for j in joints], axis=1)
    if lo_rad is None or hi_rad is None:
        span = np.maximum(q.max(0) - q.min(0), 1e-3)
        lo_rad, hi_rad = q.min(0) - 0.05 * span, q.max(0) + 0.05 * span
    fv = FeatureVector(np.asarray(lo_rad), np.asarray(hi_rad))
    n = len(joints)
    w0 = np.tile(np.asarray(lo_rad) / fv.n_active_nominal, (fv.n_features, 1))
    td = TrueOnlineTD(fv.n_features, n, alpha / fv.n_active_nominal, lambda_, gamma, w0)
    pred = np.empty_like(q)
    prev = None
    for t in range(q.shape[0]):
        a = fv(q[t])
        pred[t] = td.predict(a) if prev is None else td.update(prev, (1 - gamma) * q[t], a, assume_unique=True)
        prev = a
    ideal = np.stack([ideal_outcome(q[:, j], gamma) for j in range(n)], axis=1)
    live = np.stack([cols[f"{j}_prediction_rad"] for j in joints], axis=1)
    return {
        "joints": joints, "t_s": cols["t_s"], "angles_rad": q, "replayed_rad": pred, "live_rad": live,
        "ideal_rad": ideal,
        "nrmse_replayed": {j: nrmse(pred[:, i], ideal[:, i]) for i, j in enumerate(joints)},
        "nrmse_live": {j: nrmse(live[:, i], ideal[:, i]) for i, j in enumerate(joints)},
        "source": sess["source"],
    }


def plot_replay(result: dict[str, Any], out: Path) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    n = len(result["joints"])
    fig, axes = plt.subplots(n, 1, figsize=(10, 2.6 * n), sharex=True, squeeze=False)
    t = result["t_s"] - result["t_s"][0]
    for i, j in enumerate(result["joints"]):
        ax = axes[i, 0]
        ax.plot(t, result["angles_rad"][:, i], color="tab:blue", lw=1.4, label="angle")
        ax.plot(t, result["ideal_rad"][:, i], color="red", lw=1.0, label="ideal outcome")
        ax.plot(t, result["live_rad"][:, i], color="green", lw=0.9, label="live prediction")
        ax.plot(t, result["replayed_rad"][:, i], color="purple", lw=0.9, ls="--", label="replayed prediction")
        ax.set_ylabel(f"{j} (rad)")
        ax.legend(fontsize=7, ncol=4, loc="upper right")
    axes[-1, 0].set_xlabel("time (s)")
    fig.suptitle(f"Replay of {Path(result['source']).parent.name}")
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=100, bbox_inches="tight")
    plt.close(fig)
    return out


def export(path: Path, out: Path, fmt: str = "csv") -> Path:
    """Write the session's per-step columns as CSV or Parquet."""
    sess = load_session(path)
    cols = sess["columns"]
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    if fmt == "csv":
        names = list(cols)
        with out.open("w", newline="") as f:
            w = csv.writer(f)
            w.writerow(names)
            w.writerows(zip(*[cols[n].tolist() for n in names], strict=True))
        return out
    if fmt == "parquet":
        try:
            import pyarrow as pa
            import pyarrow.parquet as pq
        except ImportError:
            raise ValueError("Parquet export needs pyarrow: pip install pyarrow") from None
        pq.write_table(pa.table({k: v for k, v in cols.items()}), out)
        return out
    raise ValueError(f"format must be csv or parquet, got {fmt!r}")
