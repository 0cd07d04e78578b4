"""uPlot charts of the dashboard: the joint-space view (Fig. 3a) and the live
learning traces (Fig. 4).

What these charts are built on (measured with viser 1.1.1): the data is uPlot's
"aligned" mode, one sorted x array shared by every series; a NaN y value draws
no point but does NOT break a line (the line runs on to the next value), so
anything with gaps is drawn as points, and a line series holds only points in
drawing order. NaN breaks autoscaling, so every scale has a fixed range. An
explicit ``padding`` made viser's charts lose their axes: none is given.

The functions building the data are pure numpy, testable without a browser; the
classes own the uPlot handles and only assign their ``data``.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import viser
import viser.uplot as uplot

from app.learning.gvf import ideal_outcome

from ._geometry import corridor_walls, is_x_sorted, resample_polyline, within_tolerance

__all__ = [
    "legend_html", "pack_layers", "hindsight_ideal_outcome", "decimate_index", "nice_symmetric_range",
    "JointSpaceChart", "TraceCharts", "COLORS",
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


# -- the joint-space view (Fig. 3a) --------------------------------------------------------


def _points(color: str, size: float, *, fill: str | None = None, width: float = 1.5) -> uplot.Series_Points:
    return {"show": True, "size": size, "width": width, "stroke": color, "fill": fill or color}


def _line(label: str, color: str, width: float, *, dash: tuple[float, ...] | None = None) -> uplot.Series:
    series = uplot.Series(label=label, stroke=color, width=width, points={"show": False})
    if dash is not None:
        series["dash"] = dash
    return series


def _scatter(label: str, color: str, size: float, *, fill: str | None = None, width: float = 1.5) -> uplot.Series:
    return uplot.Series(label=label, stroke=color, width=0, points=_points(color, size, fill=fill, width=width))


@dataclass(frozen=True)
class _Frame:
    """Where the first two task joints sit in the chart."""

    lo: np.ndarray
    hi: np.ndarray
    x_range: tuple[float, float]
    y_range: tuple[float, float]
    px_per_rad: float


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


class JointSpaceChart:
    """The task in the joint space of its first two joints, live (paper Fig. 3a).

    Bounds box (green), waypoints (red, green within tolerance, the target ringed
    orange) or corridor walls and barriers, the recent path, the prediction
    (cyan), the current angles (black) and the strip along which the attended
    joint moves (purple).
    """

    #: Width of the plotting area assumed to size markers that show a tolerance.
    PLOT_PX = 300.0

    def __init__(self, gui: viser.GuiApi, layout: Mapping[str, Any], *, path_s: float = 10.0,
                 order: float | None = None) -> None:
        self.layout = dict(layout)
        self.path_s = float(path_s)
        self.kind = str(layout["kind"])
        joints = list(layout["joints"])
        self.joints = joints
        rng = layout["joint_range"]
        lo = np.array([rng[j][0] for j in joints[:2]], dtype=np.float64)
        hi = np.array([rng[j][1] for j in joints[:2]], dtype=np.float64)
        if len(joints) == 1:  # a one-joint task: a horizontal line at 0
            lo, hi = np.append(lo, -0.1), np.append(hi, 0.1)
        x_range, y_range, aspect = equal_axes(lo, hi)
        self.frame = _Frame(lo=lo, hi=hi, x_range=x_range, y_range=y_range,
                            px_per_rad=self.PLOT_PX / (x_range[1] - x_range[0]))
        self._static, static_series = self._static_layers()
        series = (uplot.Series(label=f"{joints[0]} (rad)"), *static_series, *self._dynamic_series())
        x_lab = f"{joints[0]} (rad)"
        y_lab = f"{joints[1]} (rad)" if len(joints) > 1 else ""
        self.handle = gui.add_uplot(
            data=self.data(lo, lo, 0, np.zeros((0, 2))),
            series=series,
            title="Circuit 0 · TPC",
            scales={"x": {"time": False, "range": self.frame.x_range}, "y": {"range": self.frame.y_range}},
            axes=({"label": x_lab, "size": 36}, {"label": y_lab, "size": 46}),
            legend={"show": False},  # an HTML legend below: some series are parts of one thing
            cursor={"show": False},
            aspect=aspect,
            order=order,
        )

    # -- static part ------------------------------------------------------------
    def _marker_px(self, tolerance_rad: float) -> float:
        return float(np.clip(2.0 * tolerance_rad * self.frame.px_per_rad, 9.0, 30.0))

    def _static_layers(self) -> tuple[list[tuple[np.ndarray, np.ndarray]], list[uplot.Series]]:
        lo, hi = self.frame.lo, self.frame.hi
        # The box as two x-sorted lines: left, top and right edges; then the bottom.
        layers = [
            (np.array([lo[0], lo[0], hi[0], hi[0]]), np.array([lo[1], hi[1], hi[1], lo[1]])),
            (np.array([lo[0], hi[0]]), np.array([lo[1], lo[1]])),
        ]
        series = [_line("joint bounds", COLORS["bounds"], 2), _line("joint bounds (bottom)", COLORS["bounds"], 2)]
        if self.kind == "waypoints":  # each waypoint's number beside it, as in the 3-D view
            r_rad = self._marker_px(float(self.layout["tolerance_rad"])) / 2 / self.frame.px_per_rad
            pitch = 3.0 / self.frame.px_per_rad
            xs, ys = [], []
            for name, c in self.layout["waypoints"].items():
                cy = float(c[1]) if len(c) > 1 else 0.0
                dx, dy = dot_text(name, float(c[0]) + r_rad + 2 * pitch, cy + r_rad * 0.3, pitch)
                xs.append(dx)
                ys.append(dy)
            layers.append((np.concatenate(xs), np.concatenate(ys)))
            series.append(_scatter("waypoint numbers", COLORS["waypoint"], 3.0, fill=COLORS["waypoint"], width=0))
        if self.kind == "maze":
            left, right = corridor_walls(np.asarray(self.layout["centerline"]), float(self.layout["half_width_rad"]))
            self.walls = (left, right)
            self._walls_dense = (resample_polyline(left, 0.005), resample_polyline(right, 0.005))
            for i, wall in enumerate((left, right)):
                layers.append((wall[:, 0], wall[:, 1]))
                label = ("left", "right")[i] + " wall"
                if is_x_sorted(wall):
                    series.append(_line(label, COLORS["wall"], 2.5))
                else:  # cannot be a line in a sorted-x chart: dotted
                    series.append(_scatter(label, COLORS["wall"], 3, width=0))
            b = self.layout["barriers"]
            size = self._marker_px(float(self.layout["barrier_tolerance_rad"]))
            layers += [(np.array([b["start"][0]]), np.array([b["start"][1]])),
                       (np.array([b["turn"][0]]), np.array([b["turn"][1]]))]
            series += [_scatter("start barrier", COLORS["barrier_start"], size, fill="rgba(47,158,68,0.25)", width=2.5),
                       _scatter("turn barrier", COLORS["barrier_turn"], size, fill="rgba(250,176,5,0.25)", width=2.5)]
        return layers, series

    def _dynamic_series(self) -> list[uplot.Series]:
        series: list[uplot.Series] = [_line("attended joint", COLORS["strip"], 7)]
        if self.kind == "waypoints":
            size = self._marker_px(float(self.layout["tolerance_rad"]))
            series += [
                _scatter("waypoints", COLORS["waypoint"], size, fill="rgba(224,49,49,0.12)", width=2.5),
                _scatter("within tolerance", COLORS["reached"], size, fill="rgba(43,211,91,0.55)", width=2.5),
                _scatter("target", COLORS["target"], size + 8, fill="rgba(0,0,0,0)", width=2),
            ]
        else:
            series.append(_line("wall contact", COLORS["contact"], 3.5))
        series += [
            _scatter("recent path", COLORS["path"], 4, width=0),
            _scatter("prediction", COLORS["prediction"], 13, fill=COLORS["prediction"], width=2),
            _scatter("current", COLORS["current"], 10, fill=COLORS["current"], width=1),
            # Fig. 3a: the current-angles marker turns bright green within a waypoint's tolerance.
            _scatter("current, within tolerance", "#0b7a2a", 11, fill=COLORS["reached"], width=1.5),
        ]
        return series

    def legend_html(self) -> str:
        """A compact legend for the chart (uPlot's would list the box's two halves)."""
        items = [(COLORS["current"], "current", "dot"), (COLORS["prediction"], "prediction", "dot"),
                 (COLORS["path"], f"last {self.path_s:.0f} s", "dot"), (COLORS["strip"], "attended joint moves", "bar"),
                 (COLORS["bounds"], "joint bounds", "bar")]
        if self.kind == "waypoints":
            items += [(COLORS["waypoint"], "waypoint", "ring"), (COLORS["reached"], "within tolerance", "dot"),
                      (COLORS["target"], "target", "ring")]
        else:
            items += [(COLORS["wall"], "walls", "bar"), (COLORS["contact"], "contact", "bar"),
                      (COLORS["barrier_start"], "start barrier", "ring"),
                      (COLORS["barrier_turn"], "turn barrier", "ring")]
        return legend_html(items)

    def title(self, task: Mapping[str, Any], mode: str) -> str:
        """The paper's header: circuit number and a state indicator."""
        n = int(task.get("circuit", 0)) + (1 if task.get("in_circuit") else 0)
        # (Not DPCC engagement: it flips many times a second and a new title rebuilds the chart.)
        state = "holding" if task.get("holding") else ""
        return " · ".join(x for x in (f"Circuit {n}", mode.upper(), state) if x)

    # -- live data ------------------------------------------------------------------
    def _xy(self, q: np.ndarray) -> np.ndarray:
        q = np.asarray(q, dtype=np.float64)
        return q[:2] if q.size >= 2 else np.array([q[0], 0.0])

    def data(self, angles_rad: np.ndarray, prediction_rad: np.ndarray, attended_index: int,
             path_rad: np.ndarray, *, touching: bool = False, target: str | None = None) -> tuple[np.ndarray, ...]:
        """The chart's data for the current angles, prediction, attended joint and path ``(T, >=2)``."""
        q, p = self._xy(angles_rad), self._xy(prediction_rad)
        lo, hi = self.frame.lo, self.frame.hi
        empty = (np.zeros(0), np.zeros(0))
        if attended_index == 0:
            strip = (np.array([lo[0], hi[0]]), np.array([q[1], q[1]]))
        elif attended_index == 1:
            strip = (np.array([q[0], q[0]]), np.array([lo[1], hi[1]]))
        else:
            strip = empty
        layers = [*self._static, strip]
        if self.kind == "waypoints":
            names = list(self.layout["waypoints"])
            centres = np.array([self.layout["waypoints"][n] for n in names], dtype=np.float64)
            inside = within_tolerance(np.asarray(angles_rad, dtype=np.float64)[: centres.shape[1]], centres,
                                      float(self.layout["tolerance_rad"]))
            c2 = centres[:, :2] if centres.shape[1] >= 2 else np.column_stack([centres[:, 0], np.zeros(len(centres))])
            layers += [(c2[~inside, 0], c2[~inside, 1]), (c2[inside, 0], c2[inside, 1])]
            if target in names:
                t = c2[names.index(target)]
                layers.append((t[:1], t[1:2]))
            else:
                layers.append(empty)
        else:
            if touching:
                # The wall nearer the arm is the one touched.
                dl, dr = (float(np.min(np.hypot(*(w - q).T))) for w in self._walls_dense)
                wall = self.walls[0] if dl <= dr else self.walls[1]
                layers.append((wall[:, 0], wall[:, 1]) if is_x_sorted(wall) else empty)
            else:
                layers.append(empty)
            inside = np.zeros(1, dtype=bool)
        path = np.asarray(path_rad, dtype=np.float64)
        if path.ndim == 2 and path.shape[0]:
            layers.append((path[:, 0], path[:, 1] if path.shape[1] > 1 else np.zeros(path.shape[0])))
        else:
            layers.append(empty)
        within = bool(inside.any())
        current = (q[:1], q[1:2])
        layers += [(p[:1], p[1:2]), empty if within else current, current if within else empty]
        return pack_layers(layers)

    def update(self, *args: Any, **kwargs: Any) -> None:
        self.handle.data = self.data(*args, **kwargs)

    def remove(self) -> None:
        self.handle.remove()


# -- learning traces (Fig. 4) -----------------------------------------------------------


class TraceCharts:
    """Per task joint: angle, prediction and (hindsight) ideal outcome over the last
    ``window_s``; the TD errors; the attended joint, toggles, DPCC engagement and
    the user's signal."""

    MAX_POINTS = 300

    def __init__(self, gui: viser.GuiApi, joints: Sequence[str], joint_range: Mapping[str, Sequence[float]],
                 *, window_s: float = 20.0, order: float = 0.0) -> None:
        self.joints = tuple(joints)
        self.window_s = float(window_s)
        x_scale: uplot.Scale = {"time": False, "range": (-self.window_s, 0.0)}
        x_axis: uplot.Axis = {"label": "time (s)", "size": 34}
        self.joint_plots = []
        for i, j in enumerate(self.joints):
            lo, hi = (float(v) for v in joint_range[j])
            pad = 0.1 * (hi - lo)
            c_angle, c_ideal, c_pred = JOINT_COLORS[i % len(JOINT_COLORS)]
            self.joint_plots.append(gui.add_uplot(
                data=self._placeholder(3),
                series=(
                    uplot.Series(label="t"),
                    _line(f"{j} angle", c_angle, 2.2),
                    _line("ideal outcome", c_ideal, 1.8, dash=(6.0, 4.0)),
                    _line("prediction", c_pred, 1.8),
                ),
                title=f"{j}: angle, ideal outcome, prediction",
                scales={"x": x_scale, "y": {"range": (lo - pad, hi + pad)}},
                axes=(x_axis, {"label": "rad", "size": 46}),
                legend={"show": True, "live": False},
                aspect=2.1, order=order + i,
            ))
        self._td_range = 1e-3
        self.td_plot = gui.add_uplot(
            data=self._placeholder(len(self.joints)),
            series=(uplot.Series(label="t"),
                    *(_line(f"δ {j}", JOINT_COLORS[i % len(JOINT_COLORS)][0], 1.4) for i, j in enumerate(self.joints))),
            title="TD error δ",
            scales={"x": x_scale, "y": {"range": (-self._td_range, self._td_range)}},
            axes=(x_axis, {"label": "rad", "size": 52}),
            legend={"show": True, "live": False},
            aspect=2.6, order=order + len(self.joints),
        )
        n = len(self.joints)
        self._lane_top = float(n)
        self.lane_plot = gui.add_uplot(
            data=self._placeholder(n + 3),
            series=(
                uplot.Series(label="t"),
                *(_scatter(j, JOINT_COLORS[i % len(JOINT_COLORS)][0], 5, width=0) for i, j in enumerate(self.joints)),
                _scatter("DPCC engaged", COLORS["engaged"], 5, width=0),
                _scatter("toggle", COLORS["toggle"], 9, fill="#ffffff", width=2),
                _line("signal", COLORS["signal"], 1.4),
            ),
            title="Attended joint, toggles, DPCC, user signal",
            scales={"x": x_scale, "y": {"range": (-2.7, n + 0.6)}},
            # The y values are lane positions, not numbers: the axis keeps its room, invisibly.
            axes=(x_axis, {"size": 30, "stroke": "rgba(0,0,0,0)", "grid": {"show": False},
                           "ticks": {"show": False}}),
            legend={"show": False},  # scatter series have no legend marker: HTML below
            aspect=2.3, order=order + n + 1,
        )
        self.lane_legend = gui.add_html(legend_html(
            [(JOINT_COLORS[i % len(JOINT_COLORS)][0], f"{j} attended", "bar") for i, j in enumerate(self.joints)]
            + [(COLORS["engaged"], "DPCC engaged", "bar"), (COLORS["toggle"], "toggle", "ring"),
               (COLORS["signal"], "user signal (−1…1)", "bar")]), order=order + n + 2)

    def _placeholder(self, n_series: int) -> tuple[np.ndarray, ...]:
        """Data to start with: the window's two ends and no values yet."""
        return (np.array([-self.window_s, 0.0]), *(np.full(2, np.nan) for _ in range(n_series)))

    def update(self, history: Mapping[str, np.ndarray], gamma: Sequence[float]) -> None:
        """Refresh all traces from :meth:`ControlLoop.history` (the newest sample last)."""
        t_all = history["t_s"]
        if t_all.size == 0:
            return
        t_now = float(t_all[-1])
        keep = t_all >= t_now - self.window_s
        t = t_all[keep] - t_now
        idx, k = decimate_index(t.size, self.MAX_POINTS)
        x = t[idx]
        angles = history["angles_rad"]
        preds = history["prediction_rad"]
        for i, h in enumerate(self.joint_plots):
            g = float(gamma[i] if i < len(gamma) else gamma[0])
            # The ideal outcome over the whole history: the window's early steps see their future.
            ideal = hindsight_ideal_outcome(angles[:, i], g)[keep]
            h.data = (x, angles[keep, i][idx], ideal[idx], preds[keep, i][idx])
        td = history["td_error"][keep]
        tds = [td[:, i][idx] for i in range(td.shape[1])]
        peak = float(np.nanmax(np.abs(td))) if td.size and np.isfinite(td).any() else 0.0
        rng = nice_symmetric_range(peak, self._td_range)
        if rng != self._td_range:
            self._td_range = rng
            self.td_plot.scales = {"x": {"time": False, "range": (-self.window_s, 0.0)}, "y": {"range": (-rng, rng)}}
        self.td_plot.data = (x, *tds)
        self.lane_plot.data = (x, *self.lanes(history["attended"][keep], history["toggle"][keep],
                                              history["dpcc_engaged"][keep], history["signal"][keep], idx, k))

    def lanes(self, attended: np.ndarray, toggle: np.ndarray, engaged: np.ndarray, signal: np.ndarray,
              idx: np.ndarray, k: int) -> list[np.ndarray]:
        """The lane chart's y columns: joint lanes at y = index, DPCC at y = n, toggles
        (on the newly attended lane, kept through decimation) and the signal drawn in
        the band y in [-2.5, -0.5]."""
        n = len(self.joints)
        att = attended[idx]
        cols = [np.where(att == j, float(j), np.nan) for j in range(n)]
        cols.append(np.where(engaged[idx], float(n), np.nan))
        c = np.concatenate([[0], np.cumsum(toggle.astype(np.int64))])
        toggled = (c[idx + 1] - c[np.maximum(idx + 1 - k, 0)]) > 0
        cols.append(np.where(toggled, att.astype(np.float64), np.nan))
        cols.append(-1.5 + np.clip(signal[idx], -1.0, 1.0))
        return cols

    def remove(self) -> None:
        for h in (*self.joint_plots, self.td_plot, self.lane_plot, self.lane_legend):
            h.remove()
