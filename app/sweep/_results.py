"""The sweep's tables: one row per cell, and per setting combination the spread over seeds.

``results.csv`` / ``results.parquet``: one row per (task, combination, seed) with a
column per swept setting (named as on the command line), ``task``, ``seed``, and the
experiment summary flattened as ``<phase>_<measure>_<stat>`` (``tpc_toggles_mean``,
``dpcc_time_s_std``, ``dpcc_contacts_mean``, ...), then the change of the DPCC phase
against the TPC phase of the same run, ``<measure>_change`` (DPCC - TPC, in the
measure's unit) and ``<measure>_change_rel`` (DPCC / TPC - 1; empty when TPC is 0, as
wall contacts often are), and the prediction NRMSE against the ideal outcome
(``nrmse_end_of_training``: mean over joints; ``nrmse_end_of_training_<joint>``).

``summary.csv`` / ``summary.json``: per task and combination, over its seeds, of each
figure in :data:`FIGURES`: n, mean, sample standard deviation and the 95% confidence
interval of the mean, ``mean -+ t(0.975, n-1) s / sqrt(n)`` (Student's t; none for one seed).
"""

from __future__ import annotations

import csv
import json
import math
import statistics
from pathlib import Path
from typing import Any

from app.sweep._grid import Cell

__all__ = ["FIGURES", "result_row", "rows_of", "summarize_rows", "write_tables", "print_summary", "t975"]

FIGURES: dict[str, str] = {
    "tpc_toggles_mean": "TPC toggles / circuit",
    "dpcc_toggles_mean": "DPCC toggles / circuit",
    "toggles_change_rel": "toggles, DPCC vs TPC",
    "tpc_time_s_mean": "TPC time / circuit (s)",
    "dpcc_time_s_mean": "DPCC time / circuit (s)",
    "time_s_change_rel": "time, DPCC vs TPC",
    "tpc_contacts_mean": "TPC wall contacts / circuit",
    "dpcc_contacts_mean": "DPCC wall contacts / circuit",
    "contacts_change": "wall contacts, DPCC - TPC",
    "nrmse_end_of_training": "prediction NRMSE, end of training",
}
"""The figures summarised over seeds, with their labels (tables and plots)."""

_MEASURES = ("toggles", "time_s", "contacts")
# Student's t, two-sided 95% (0.975 quantile), by degrees of freedom; beyond 30 interpolated in 1/df.
_T975 = {1: 12.706, 2: 4.303, 3: 3.182, 4: 2.776, 5: 2.571, 6: 2.447, 7: 2.365, 8: 2.306, 9: 2.262,
         10: 2.228, 11: 2.201, 12: 2.179, 13: 2.160, 14: 2.145, 15: 2.131, 16: 2.120, 17: 2.110,
         18: 2.101, 19: 2.093, 20: 2.086, 21: 2.080, 22: 2.074, 23: 2.069, 24: 2.064, 25: 2.060,
         26: 2.056, 27: 2.052, 28: 2.048, 29: 2.045, 30: 2.042, 40: 2.021, 60: 2.000, 120: 1.980}


def t975(df: int) -> float:
    """The 0.975 quantile of Student's t with ``df`` degrees of freedom (3 decimals)."""
    if df < 1:
        raise ValueError("df must be >= 1")
    if df in _T975:
        return _T975[df]
    # (1/df, t) pairs from the table's 30 down to 1/df = 0, where t is the normal 1.960.
    known = [(1.0 / d, _T975[d]) for d in sorted(_T975) if d >= 30] + [(0.0, 1.960)]
    x = 1.0 / df
    for (x_lo, t_lo), (x_hi, t_hi) in zip(known[:-1], known[1:], strict=True):
        if x_hi <= x <= x_lo:
            return t_hi + (x - x_hi) / (x_lo - x_hi) * (t_lo - t_hi)
    return 1.960


def result_row(cell: Cell, doc: dict[str, Any]) -> dict[str, Any]:
    """One results row from a stored cell document."""
    s = doc["summary"]
    row: dict[str, Any] = dict(cell.settings)
    row.update(task=cell.config.task, seed=cell.config.seed, steps=s["steps"], completed=s["completed"])
    for phase, ph in s["phases"].items():
        for measure, v in ph.items():
            if isinstance(v, dict):
                for stat, x in v.items():
                    row[f"{phase}_{measure}_{stat}"] = x
            else:
                row[f"{phase}_{measure}"] = v
    for m in _MEASURES:
        tpc, dpcc = row.get(f"tpc_{m}_mean"), row.get(f"dpcc_{m}_mean")
        if tpc is None or dpcc is None:
            row[f"{m}_change"] = row[f"{m}_change_rel"] = None
            continue
        row[f"{m}_change"] = dpcc - tpc
        row[f"{m}_change_rel"] = dpcc / tpc - 1.0 if tpc != 0 else None
    for label, acc in (s.get("prediction_nrmse") or {}).items():
        joints = {j: v for j, v in (acc or {}).items() if j != "circuit"}
        row[f"nrmse_{label}"] = statistics.fmean(joints.values()) if joints else None
        for j, v in joints.items():
            row[f"nrmse_{label}_{j}"] = v
    row["wall_time_s"] = s.get("wall_time_s")
    row["cell_time_s"] = doc.get("cell_time_s")
    row["cell"] = doc.get("key")
    return row


def rows_of(cells: list[Cell], docs: list[dict[str, Any] | None]) -> list[dict[str, Any]]:
    """The results rows of every finished cell, each with every column (missing = None)."""
    rows = [result_row(c, d) for c, d in zip(cells, docs, strict=True) if d is not None]
    columns: dict[str, None] = {}
    for r in rows:
        columns.update(dict.fromkeys(r))
    return [{c: r.get(c) for c in columns} for r in rows]


def _stats(values: list[float]) -> dict[str, Any]:
    n = len(values)
    if n == 0:
        return {"n": 0, "mean": None, "std": None, "ci95_low": None, "ci95_high": None}
    mean = statistics.fmean(values)
    if n == 1:
        return {"n": 1, "mean": mean, "std": None, "ci95_low": None, "ci95_high": None}
    std = statistics.stdev(values)
    half = t975(n - 1) * std / math.sqrt(n)
    return {"n": n, "mean": mean, "std": std, "ci95_low": mean - half, "ci95_high": mean + half}


def summarize_rows(rows: list[dict[str, Any]], names: list[str]) -> list[dict[str, Any]]:
    """Per (task, combination), in first-seen order: seeds, incomplete runs, stats of each figure."""
    groups: dict[tuple[Any, ...], list[dict[str, Any]]] = {}
    for r in rows:
        groups.setdefault((r["task"], *(r[n] for n in names)), []).append(r)
    out = []
    for key, rs in groups.items():
        figures = {f: _stats([r[f] for r in rs if r.get(f) is not None]) for f in FIGURES}
        out.append({"task": key[0], "settings": dict(zip(names, key[1:], strict=True)),
                    "seeds": [r["seed"] for r in rs], "incomplete": sum(not r["completed"] for r in rs),
                    "figures": figures})
    return out


def _write_csv(path: Path, rows: list[dict[str, Any]]) -> None:
    with path.open("w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(rows[0]) if rows else [])
        w.writeheader()
        w.writerows(rows)


def _write_parquet(path: Path, rows: list[dict[str, Any]]) -> bool:
    """Write ``rows`` as Parquet; False (nothing written) when pyarrow is not installed."""
    try:
        import pyarrow as pa
        import pyarrow.parquet as pq
    except ImportError:
        return False
    cols = list(rows[0]) if rows else []
    table = pa.table({c: pa.array([r[c] for r in rows]) for c in cols})
    pq.write_table(table, path)
    return True


def write_tables(out_dir: Path, rows: list[dict[str, Any]], summary: list[dict[str, Any]],
                 meta: dict[str, Any]) -> dict[str, Path]:
    """results.csv, results.parquet (when pyarrow is installed), summary.csv and summary.json."""
    out_dir.mkdir(parents=True, exist_ok=True)
    paths = {"results_csv": out_dir / "results.csv"}
    _write_csv(paths["results_csv"], rows)
    if _write_parquet(out_dir / "results.parquet", rows):
        paths["results_parquet"] = out_dir / "results.parquet"
    names = list(meta.get("grid", {}))
    long = [{"task": g["task"], **g["settings"], "figure": f, **st}
            for g in summary for f, st in g["figures"].items()]
    paths["summary_csv"] = out_dir / "summary.csv"
    with paths["summary_csv"].open("w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=["task", *names, "figure", "n", "mean", "std", "ci95_low", "ci95_high"])
        w.writeheader()
        w.writerows(long)
    paths["summary_json"] = out_dir / "summary.json"
    paths["summary_json"].write_text(json.dumps({**meta, "combinations": summary}, indent=1, default=str) + "\n")
    return paths


def _pm(st: dict[str, Any], scale: float = 1.0, nd: int = 1, pct: bool = False) -> str:
    if st["mean"] is None:
        return "-"
    m = st["mean"] * scale
    text = f"{m:+.{nd}f}%" if pct else f"{m:.{nd}f}"
    if st["ci95_high"] is not None:
        text += f" ±{(st['ci95_high'] - st['mean']) * scale:.{nd}f}"
    return text


def print_summary(summary: list[dict[str, Any]], names: list[str]) -> None:
    """The per-combination table: means over seeds, ± the half width of the 95% interval."""
    head = ["task", *names, "seeds", "TPC toggles", "DPCC toggles", "change", "TPC time s", "DPCC time s",
            "change", "DPCC contacts", "vs TPC"]
    lines = []
    for g in summary:
        f = g["figures"]
        seeds = f"{len(g['seeds'])}" + (f" ({g['incomplete']} incomplete)" if g["incomplete"] else "")
        lines.append([str(g["task"]), *(str(g["settings"][n]) for n in names), seeds,
                      _pm(f["tpc_toggles_mean"]), _pm(f["dpcc_toggles_mean"]),
                      _pm(f["toggles_change_rel"], 100, 0, pct=True),
                      _pm(f["tpc_time_s_mean"]), _pm(f["dpcc_time_s_mean"]),
                      _pm(f["time_s_change_rel"], 100, 0, pct=True),
                      _pm(f["dpcc_contacts_mean"]), _pm(f["contacts_change"], nd=1)])
    widths = [max(len(h), *(len(r[i]) for r in lines)) if lines else len(h) for i, h in enumerate(head)]
    print("  ".join(h.rjust(w) for h, w in zip(head, widths, strict=True)))
    for r in lines:
        print("  ".join(x.rjust(w) for x, w in zip(r, widths, strict=True)))
    print("means over seeds of the per-circuit means; ± = half width of the 95% interval (Student's t); "
          "change = DPCC vs TPC of the same run")
