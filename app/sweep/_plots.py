"""The sweep's figures (PNG, matplotlib Agg): a heatmap per task when the grid has exactly two
numeric axes, bars with 95% intervals otherwise.

Each figure has one panel per measure in :data:`PANELS`: the DPCC phase's toggles, time and
wall contacts per circuit, the first two also as change against the TPC phase of the same
run, and the prediction error at the end of training (which the DPCC gain cannot change but
gamma can). A heatmap cell shows the mean over seeds and, below it, the half width of the
95% interval; the change panels are blue where DPCC beats TPC and red where it is worse.
"""

from __future__ import annotations

import re
from pathlib import Path
from typing import Any

from app.sweep._results import FIGURES

__all__ = ["PANELS", "plot_sweep"]

PANELS = ("dpcc_toggles_mean", "toggles_change_rel", "dpcc_contacts_mean",
          "dpcc_time_s_mean", "time_s_change_rel", "nrmse_end_of_training")
_PERCENT = {"toggles_change_rel", "time_s_change_rel"}


def _slug(text: str) -> str:
    return re.sub(r"[^A-Za-z0-9_.-]+", "_", Path(str(text)).stem) or "task"


def _value(st: dict[str, Any], key: str, fig: str) -> float | None:
    v = st[key]
    return None if v is None else v * (100.0 if fig in _PERCENT else 1.0)


def _label(fig: str) -> str:
    return FIGURES[fig] + (" (%)" if fig in _PERCENT else "")


def _is_heatmap(grid: dict[str, list[Any]]) -> bool:
    return len(grid) == 2 and all(
        all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in vals) for vals in grid.values())


def plot_sweep(summary: list[dict[str, Any]], grid: dict[str, list[Any]], out_dir: Path) -> list[Path]:
    """Write the sweep's PNGs into ``out_dir``; return their paths."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    if not summary:
        return []
    paths: list[Path] = []
    if _is_heatmap(grid):
        tasks = list(dict.fromkeys(g["task"] for g in summary))
        for task in tasks:
            fig = _heatmap(plt, [g for g in summary if g["task"] == task], grid, str(task))
            p = out_dir / f"heatmap_{_slug(task)}.png"
            fig.savefig(p, dpi=110)
            plt.close(fig)
            paths.append(p)
    else:
        fig = _bars(plt, summary, list(grid))
        p = out_dir / "bars.png"
        fig.savefig(p, dpi=110)
        plt.close(fig)
        paths.append(p)
    return paths


def _heatmap(plt: Any, groups: list[dict[str, Any]], grid: dict[str, list[Any]], task: str) -> Any:
    import numpy as np
    from matplotlib.colors import TwoSlopeNorm

    (xn, xs), (yn, ys) = ((n, sorted(v)) for n, v in grid.items())
    fig, axes = plt.subplots(2, 3, figsize=(14, 8.2), constrained_layout=True)
    for ax, figname in zip(axes.flat, PANELS, strict=True):
        mean = np.full((len(ys), len(xs)), np.nan)
        half = np.full((len(ys), len(xs)), np.nan)
        for g in groups:
            st = g["figures"][figname]
            i, j = ys.index(g["settings"][yn]), xs.index(g["settings"][xn])
            m, hi = _value(st, "mean", figname), _value(st, "ci95_high", figname)
            if m is not None:
                mean[i, j] = m
                half[i, j] = np.nan if hi is None else hi - m
        cmap = "RdBu_r" if figname in _PERCENT else "viridis"
        finite = mean[np.isfinite(mean)]
        kw: dict[str, Any] = {}
        if figname in _PERCENT and finite.size:
            # Blue = better than TPC, red = worse, each side on its own scale: one +300% cell
            # must not wash out the -40% ones.
            kw = {"norm": TwoSlopeNorm(vcenter=0.0, vmin=min(float(finite.min()), -1.0),
                                       vmax=max(float(finite.max()), 1.0))}
        im = ax.imshow(mean, origin="lower", aspect="auto", cmap=cmap, **kw)
        fig.colorbar(im, ax=ax, shrink=0.85)
        ax.set_xticks(range(len(xs)), [f"{v:g}" for v in xs])
        ax.set_yticks(range(len(ys)), [f"{v:g}" for v in ys])
        ax.set_xlabel(xn)
        ax.set_ylabel(yn)
        ax.set_title(_label(figname), fontsize=10)
        nd = 3 if figname.startswith("nrmse") else (0 if figname in _PERCENT else 1)
        for i in range(len(ys)):
            for j in range(len(xs)):
                if np.isfinite(mean[i, j]):
                    text = f"{mean[i, j]:.{nd}f}" + ("" if np.isnan(half[i, j]) else f"\n±{half[i, j]:.{nd}f}")
                    ax.text(j, i, text, ha="center", va="center", fontsize=7, color="k",
                            bbox={"boxstyle": "round,pad=0.15", "fc": "white", "ec": "none", "alpha": 0.6})
    n = max(len(g["seeds"]) for g in groups)
    fig.suptitle(f"{task}: mean over {n} seeds, ± half width of the 95% interval", fontsize=11)
    return fig


def _bars(plt: Any, summary: list[dict[str, Any]], names: list[str]) -> Any:
    tasks = list(dict.fromkeys(g["task"] for g in summary))
    combos = list(dict.fromkeys(tuple(g["settings"][n] for n in names) for g in summary))
    labels = [", ".join(f"{n}={v}" for n, v in zip(names, c, strict=True)) or "(no grid)" for c in combos]
    width = 0.8 / len(tasks)
    fig, axes = plt.subplots(2, 3, figsize=(max(12.0, 1.1 * len(combos) * len(tasks) + 4), 8),
                             constrained_layout=True)
    for ax, figname in zip(axes.flat, PANELS, strict=True):
        for ti, task in enumerate(tasks):
            xs, ms, errs = [], [], []
            for ci, c in enumerate(combos):
                g = next((g for g in summary if g["task"] == task
                          and tuple(g["settings"][n] for n in names) == c), None)
                if g is None:
                    continue
                st = g["figures"][figname]
                m = _value(st, "mean", figname)
                if m is None:
                    continue
                hi = _value(st, "ci95_high", figname)
                xs.append(ci + (ti - (len(tasks) - 1) / 2) * width)
                ms.append(m)
                errs.append(0.0 if hi is None else hi - m)
            ax.bar(xs, ms, width=width, yerr=errs, capsize=3, label=str(task))
        ax.set_xticks(range(len(combos)), labels, rotation=30 if len(combos) > 3 else 0, ha="right"
                      if len(combos) > 3 else "center", fontsize=8)
        ax.set_title(_label(figname), fontsize=10)
        if figname in _PERCENT:
            ax.axhline(0.0, color="k", lw=0.8)
    axes.flat[0].legend(fontsize=8)
    fig.suptitle("mean over seeds, bars = 95% interval", fontsize=11)
    return fig
