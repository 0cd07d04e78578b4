"""What the dashboard's uPlot charts are built from: colours, pure data builders, series styles.

What these charts are built on (measured with viser 1.1.1): the data is uPlot's
"aligned" mode, one sorted x array shared by every series; a NaN y value draws
no point but does NOT break a line (the line runs on to the next value), so
anything with gaps is drawn as points, and a line series holds only points in
drawing order. NaN breaks autoscaling, so every scale has a fixed range. An
explicit ``padding`` made viser's charts lose their axes: none is given.

Everything here is pure (numpy and dicts), testable without a browser; the charts
that own uPlot handles are :mod:`._joint_space` and :mod:`._traces`.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
import viser.uplot as uplot

from app.learning.gvf import ideal_outcome

__all__ = [
    "COLORS", "JOINT_COLORS", "pack_layers", "hindsight_ideal_outcome", "decimate_index", "nice_symmetric_range",
    "legend_html", "dot_text", "equal_axes", "points_style", "line_series", "scatter_series",
]

COLORS: dict[str, str] = {
    # The paper's Fig. 3a: green bounds, black current angles, the prediction (the paper's yellow is
    # cyan here, the ghost arm's colour, which no part of the arm has),
    # red waypoints turning green within tolerance, a purple strip for the joint
    # the user can move.
    "bounds": "#2f9e44",
    "current": "#111111",
    "prediction": "#15aabf",  # cyan: the ghost arm's colour, unlike any part of the arm
    "waypoint": "#e03131",
    "reached": "#2bd35b",
    "target": "#f08c00",
    "strip": "rgba(132, 94, 247, 0.45)",
    "path": "rgba(34, 139, 230, 0.55)",
    "wall": "#495057",
    "contact": "#e03131",
    "barrier_start": "#2f9e44",
    "barrier_turn": "#fab005",
    "engaged": "#f08c00",
    "toggle": "#e03131",
    "signal": "#868e96",
}

#: Per task joint: (angle, ideal outcome, prediction) colours, as in Fig. 4.
JOINT_COLORS: tuple[tuple[str, str, str], ...] = (
    ("#1c4fd8", "#e03131", "#2f9e44"),  # shoulder: blue, red, green
    ("#15aabf", "#f5b700", "#9c36b5"),  # elbow: cyan, yellow, purple
    ("#495057", "#f76707", "#0ca678"),
    ("#862e9c", "#d6336c", "#5c940d"),
)


# -- pure data builders --------------------------------------------------------------


def pack_layers(layers: Sequence[tuple[np.ndarray, np.ndarray]]) -> tuple[np.ndarray, ...]:
    """uPlot aligned data from independent point sets ``[(x, y), ...]``.

    Returns ``(x, y_0, y_1, ...)``: ``x`` holds every layer's x values sorted;
    ``y_i`` holds layer ``i``'s y values at its own points and NaN elsewhere.
    The sort is stable, so a layer whose x never decreases keeps its drawing
    order (points with equal x, e.g. a vertical edge, stay in order).
    """
    xs = np.concatenate([np.asarray(x, dtype=np.float64).ravel() for x, _ in layers])
    ys = np.concatenate([np.asarray(y, dtype=np.float64).ravel() for _, y in layers])
    owner = np.concatenate([np.full(np.size(x), i) for i, (x, _) in enumerate(layers)])
    order = np.argsort(xs, kind="stable")
    own = owner[order]
    yv = ys[order]
    out = [xs[order]]
    for i in range(len(layers)):
        col = np.full(xs.size, np.nan)
        mine = own == i
        col[mine] = yv[mine]
        out.append(col)
    return tuple(out)


def hindsight_ideal_outcome(angle_rad: np.ndarray, gamma: float, *, horizons: float = 3.0) -> np.ndarray:
    """The ideal outcome of a recorded angle, shown only where it is known.

    ``G_t = sum_{i>=1} gamma^{i-1} (1 - gamma) theta_{t+i}`` needs the future:
    over the last ``horizons / (1 - gamma)`` steps of the recording too much of
    it is missing (``gamma^(3 / (1 - gamma)) ~ e^-3``), so those are NaN.
    """
    g = ideal_outcome(np.asarray(angle_rad, dtype=np.float64), gamma)
    n_hide = min(g.size, int(math.ceil(horizons / (1.0 - gamma))))
    if n_hide:
        g[g.size - n_hide:] = np.nan
    return g


def decimate_index(n: int, max_points: int) -> tuple[np.ndarray, int]:
    """Indices of every k-th of ``n`` samples, the last one always included; and k."""
    if n <= 0:
        return np.zeros(0, dtype=np.int64), 1
    k = max(1, int(math.ceil(n / max_points)))
    return np.arange(n - 1, -1, -k)[::-1], k


def nice_symmetric_range(peak: float, previous: float | None = None) -> float:
    """A half-range of the 1-2-5 series above ``peak`` (at least 1e-4), kept from
    ``previous`` unless the data outgrew it or shrank below a quarter of it: the
    axis changes rarely and the user's zoom survives."""
    peak = abs(float(peak)) if math.isfinite(peak) else 0.0
    want = max(peak * 1.15, 1e-4)
    e = math.floor(math.log10(want))
    for m in (1.0, 2.0, 5.0, 10.0):
        if m * 10**e >= want:
            nice = m * 10**e
            break
    if previous is not None and previous >= want and previous <= 4 * nice:
        return previous
    return nice


def legend_html(items: Sequence[tuple[str, str, str]]) -> str:
    """An HTML legend from ``(colour, label, "dot" | "ring" | "bar")`` items."""
    marks = {
        "dot": "display:inline-block;width:10px;height:10px;background:{c};border-radius:50%",
        "ring": "display:inline-block;width:9px;height:9px;border:2px solid {c};border-radius:50%",
        "bar": "display:inline-block;width:14px;height:4px;background:{c};border-radius:2px",
    }
    spans = "".join(
        '<span style="display:inline-flex;align-items:center;gap:4px;margin:0 10px 2px 0">'
        f'<span style="{marks[kind].format(c=color)}"></span>{label}</span>'
        for color, label, kind in items)
    return f'<div style="font-size:11.5px;line-height:1.6;color:#495057;padding:0 4px 6px 4px">{spans}</div>'


_DIGITS = {
    "0": ("111", "101", "101", "101", "111"), "1": ("010", "110", "010", "010", "111"),
    "2": ("111", "001", "111", "100", "111"), "3": ("111", "001", "111", "001", "111"),
    "4": ("101", "101", "111", "001", "001"), "5": ("111", "100", "111", "001", "111"),
    "6": ("111", "100", "111", "101", "111"), "7": ("111", "001", "010", "010", "010"),
    "8": ("111", "101", "111", "101", "111"), "9": ("111", "101", "111", "001", "111"),
}
"""A 3x5 dot-matrix font: uPlot draws no text in a chart, but it draws points anywhere."""


def dot_text(text: str, x: float, y: float, pitch: float) -> tuple[np.ndarray, np.ndarray]:
    """Points that spell ``text`` (digits; others skipped) with the lower-left corner at
    (x, y), one dot every ``pitch`` data units."""
    xs: list[float] = []
    ys: list[float] = []
    for k, ch in enumerate(str(text)):
        rows = _DIGITS.get(ch)
        if rows is None:
            continue
        for r, row in enumerate(rows):
            for c, bit in enumerate(row):
                if bit == "1":
                    xs.append(x + (4 * k + c) * pitch)
                    ys.append(y + (4 - r) * pitch)
    return np.array(xs), np.array(ys)


def equal_axes(lo: np.ndarray, hi: np.ndarray, *, pad_frac: float = 0.08,
               aspect_range: tuple[float, float] = (0.8, 1.3)) -> tuple[tuple[float, float], tuple[float, float], float]:
    """x and y ranges around the box ``lo..hi`` with one scale on both axes (a radian is
    as long across as up), and the chart's width/height ratio.

    The ratio follows the box but stays in ``aspect_range``, so a flat task (the maze:
    0.9 x 0.45 rad) is not drawn as a strip: the shorter axis gets more room instead."""
    span = np.maximum(hi - lo, 1e-6)
    pad = pad_frac * float(span.max())
    w, h = float(span[0]) + 2 * pad, float(span[1]) + 2 * pad
    aspect = float(np.clip(w / h, *aspect_range))
    if w / h > aspect:
        h = w / aspect
    else:
        w = h * aspect
    cx, cy = float(lo[0] + hi[0]) / 2, float(lo[1] + hi[1]) / 2
    return (cx - w / 2, cx + w / 2), (cy - h / 2, cy + h / 2), aspect


# -- series styles ----------------------------------------------------------------------


def points_style(color: str, size: float, *, fill: str | None = None, width: float = 1.5) -> uplot.Series_Points:
    return {"show": True, "size": size, "width": width, "stroke": color, "fill": fill or color}


def line_series(label: str, color: str, width: float, *, dash: tuple[float, ...] | None = None) -> uplot.Series:
    series = uplot.Series(label=label, stroke=color, width=width, points={"show": False})
    if dash is not None:
        series["dash"] = dash
    return series


def scatter_series(label: str, color: str, size: float, *, fill: str | None = None, width: float = 1.5) -> uplot.Series:
    return uplot.Series(label=label, stroke=color, width=0, points=points_style(color, size, fill=fill, width=width))
