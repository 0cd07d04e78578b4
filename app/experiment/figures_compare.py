"""The bar chart of a comparison: one panel per measure, a bar per assistance (95% interval)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

__all__ = ["bar_chart"]

_LABELS = {"toggles": "toggles / circuit", "time_s": "time / circuit (s)", "contacts": "wall contacts / circuit",
           "toggle_share": "share of time toggling", "path_ratio": "path / ideal path"}


def bar_chart(doc: dict[str, Any], path: Path) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    names = list(doc["rows"])
    metrics = doc["metrics"]
    fig, axes = plt.subplots(1, len(metrics), figsize=(3.2 * len(metrics), 3.6))
    colors = [plt.get_cmap("tab10")(i) for i in range(10)]
    for ax, m in zip(axes, metrics, strict=True):
        means, errs = [], []
        for n in names:
            s = doc["rows"][n][m]
            means.append(s["mean"] if s["mean"] is not None else 0.0)
            errs.append(0.0 if s["mean"] is None else s["ci95"][1] - s["mean"])
        ax.bar(range(len(names)), means, yerr=errs, capsize=3, color=[colors[i % 10] for i in range(len(names))])
        ax.set_xticks(range(len(names)), [("TPC" if n == "tpc" else n) for n in names], rotation=35, ha="right")
        ax.set_title(_LABELS.get(m, m), fontsize=10)
    fig.suptitle(f"{doc['task']}: {len(doc['seeds'])} seeds, {doc['protocol']['train_circuits']} TPC + "
                 f"{doc['protocol']['assisted_circuits']} assisted circuits (95% intervals)", fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
