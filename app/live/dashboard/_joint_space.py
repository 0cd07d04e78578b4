"""The joint-space chart of the dashboard: the task in the plane of two of its joints,
live (the seed paper's Fig. 3a): bounds, waypoints or maze walls, the recent path, the
current angles and the prediction.

With more than two joints (issue 10) the chart shows one pair at a time, chosen in the
dashboard (:func:`joint_pairs`; the first two by default): every point is projected on
that plane (the other joints are dropped). A 3-D corridor's walls are then the outline
of the tube's projection (the projected centreline offset by the half width); a
waypoint's tolerance circle is the tolerance ball's projection, so "within tolerance"
is still decided in the full joint space, not in the plane."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np
import viser
import viser.uplot as uplot

from ._chart_data import COLORS, dot_text, equal_axes, legend_html, line_series, pack_layers, scatter_series
from ._geometry import corridor_walls, is_x_sorted, resample_polyline, within_tolerance

__all__ = ["JointSpaceChart", "joint_pairs", "pair_label"]


def joint_pairs(joints: list[str] | tuple[str, ...]) -> list[tuple[int, int]]:
    """The planes the chart can show: every pair ``(i, j)``, ``i < j``, in the task's
    joint order (one pair for two joints, none for one)."""
    n = len(joints)
    return [(i, j) for i in range(n) for j in range(i + 1, n)]


def pair_label(joints: list[str] | tuple[str, ...], pair: tuple[int, int]) -> str:
    """``"x joint / y joint"``, as the chooser lists it."""
    return f"{joints[pair[0]]} / {joints[pair[1]]}"


@dataclass(frozen=True)
class _Frame:
    """Where the chart's two task joints sit in it."""

    lo: np.ndarray
    hi: np.ndarray
    x_range: tuple[float, float]
    y_range: tuple[float, float]
    px_per_rad: float


class JointSpaceChart:
    """The task in the plane of two of its joints, live (paper Fig. 3a).

    Bounds box (green), waypoints (red, green within tolerance, the target ringed
    orange) or corridor walls and barriers, the recent path, the prediction
    (cyan), the current angles (black) and the strip along which the attended
    joint moves (purple). ``pair``: the joints on the x and y axes (indices into the
    task's joints; default the first two).
    """

    #: Width of the plotting area assumed to size markers that show a tolerance.
    PLOT_PX = 300.0

    def __init__(self, gui: viser.GuiApi, layout: Mapping[str, Any], *, path_s: float = 10.0,
                 order: float | None = None, pair: tuple[int, int] = (0, 1)) -> None:
        self.layout = dict(layout)
        self.path_s = float(path_s)
        self.kind = str(layout["kind"])
        joints = list(layout["joints"])
        self.joints = joints
        if len(joints) >= 2 and pair not in joint_pairs(joints) and pair[::-1] not in joint_pairs(joints):
            raise ValueError(f"pair {pair} is not two of the task's {len(joints)} joints")
        self.pair = tuple(pair) if len(joints) >= 2 else (0,)
        self._cols = list(self.pair)
        rng = layout["joint_range"]
        lo_all = np.array([rng[j][0] for j in joints], dtype=np.float64)
        lo = np.array([rng[joints[i]][0] for i in self._cols], dtype=np.float64)
        hi = np.array([rng[joints[i]][1] for i in self._cols], dtype=np.float64)
        if len(joints) == 1:  # a one-joint task: a horizontal line at 0
            lo, hi = np.append(lo, -0.1), np.append(hi, 0.1)
        x_range, y_range, aspect = equal_axes(lo, hi)
        self.frame = _Frame(lo=lo, hi=hi, x_range=x_range, y_range=y_range,
                            px_per_rad=self.PLOT_PX / (x_range[1] - x_range[0]))
        self._static, static_series = self._static_layers()
        x_lab = f"{joints[self._cols[0]]} (rad)"
        y_lab = f"{joints[self._cols[1]]} (rad)" if len(joints) > 1 else ""
        series = (uplot.Series(label=x_lab), *static_series, *self._dynamic_series())
        self.handle = gui.add_uplot(
            data=self.data(lo_all, lo_all, 0, np.zeros((0, len(joints)))),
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
        series = [line_series("joint bounds", COLORS["bounds"], 2), line_series("joint bounds (bottom)", COLORS["bounds"], 2)]
        if self.kind == "waypoints":  # each waypoint's number beside it, as in the 3-D view
            r_rad = self._marker_px(float(self.layout["tolerance_rad"])) / 2 / self.frame.px_per_rad
            pitch = 3.0 / self.frame.px_per_rad
            xs, ys = [], []
            for name, c in self.layout["waypoints"].items():
                cx, cy = self._xy(np.asarray(c, dtype=np.float64))
                dx, dy = dot_text(name, float(cx) + r_rad + 2 * pitch, float(cy) + r_rad * 0.3, pitch)
                xs.append(dx)
                ys.append(dy)
            layers.append((np.concatenate(xs), np.concatenate(ys)))
            series.append(scatter_series("waypoint numbers", COLORS["waypoint"], 3.0, fill=COLORS["waypoint"], width=0))
        if self.kind == "maze":
            left, right = corridor_walls(self._plane_first(np.asarray(self.layout["centerline"], dtype=np.float64)),
                                         float(self.layout["half_width_rad"]))
            self.walls = (left, right)
            self._walls_dense = (resample_polyline(left, 0.005), resample_polyline(right, 0.005))
            for i, wall in enumerate((left, right)):
                layers.append((wall[:, 0], wall[:, 1]))
                label = ("left", "right")[i] + " wall"
                if is_x_sorted(wall):
                    series.append(line_series(label, COLORS["wall"], 2.5))
                else:  # cannot be a line in a sorted-x chart: dotted
                    series.append(scatter_series(label, COLORS["wall"], 3, width=0))
            b = self.layout["barriers"]
            size = self._marker_px(float(self.layout["barrier_tolerance_rad"]))
            start, turn = self._xy(np.asarray(b["start"], dtype=np.float64)), self._xy(np.asarray(b["turn"], dtype=np.float64))
            layers += [(start[:1], start[1:2]), (turn[:1], turn[1:2])]
            series += [scatter_series("start barrier", COLORS["barrier_start"], size, fill="rgba(47,158,68,0.25)", width=2.5),
                       scatter_series("turn barrier", COLORS["barrier_turn"], size, fill="rgba(250,176,5,0.25)", width=2.5)]
        return layers, series

    def _dynamic_series(self) -> list[uplot.Series]:
        series: list[uplot.Series] = [line_series("attended joint", COLORS["strip"], 7)]
        if self.kind == "waypoints":
            size = self._marker_px(float(self.layout["tolerance_rad"]))
            series += [
                scatter_series("waypoints", COLORS["waypoint"], size, fill="rgba(224,49,49,0.12)", width=2.5),
                scatter_series("within tolerance", COLORS["reached"], size, fill="rgba(43,211,91,0.55)", width=2.5),
                scatter_series("target", COLORS["target"], size + 8, fill="rgba(0,0,0,0)", width=2),
            ]
        else:
            series.append(line_series("wall contact", COLORS["contact"], 3.5))
        series += [
            scatter_series("recent path", COLORS["path"], 4, width=0),
            scatter_series("prediction", COLORS["prediction"], 13, fill=COLORS["prediction"], width=2),
            scatter_series("current", COLORS["current"], 10, fill=COLORS["current"], width=1),
            # Fig. 3a: the current-angles marker turns bright green within a waypoint's tolerance.
            scatter_series("current, within tolerance", "#0b7a2a", 11, fill=COLORS["reached"], width=1.5),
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
        """A joint vector's point in the chart's plane."""
        q = np.asarray(q, dtype=np.float64)
        return q[self._cols] if q.size >= 2 else np.array([q[0], 0.0])

    def _plane_first(self, points: np.ndarray) -> np.ndarray:
        """Points ``(T, n)`` with the chart's two joints as the first two columns (the walls
        are offset from the centreline's projection on them)."""
        if points.shape[1] < 2:
            return points
        rest = [j for j in range(points.shape[1]) if j not in self._cols]
        return points[:, [*self._cols, *rest]]

    def data(self, angles_rad: np.ndarray, prediction_rad: np.ndarray, attended_index: int,
             path_rad: np.ndarray, *, touching: bool = False, target: str | None = None) -> tuple[np.ndarray, ...]:
        """The chart's data for the current angles, prediction, attended joint and path ``(T, >=2)``."""
        q, p = self._xy(angles_rad), self._xy(prediction_rad)
        lo, hi = self.frame.lo, self.frame.hi
        empty = (np.zeros(0), np.zeros(0))
        if attended_index == self.pair[0]:
            strip = (np.array([lo[0], hi[0]]), np.array([q[1], q[1]]))
        elif len(self.pair) > 1 and attended_index == self.pair[1]:
            strip = (np.array([q[0], q[0]]), np.array([lo[1], hi[1]]))
        else:
            strip = empty
        layers = [*self._static, strip]
        if self.kind == "waypoints":
            names = list(self.layout["waypoints"])
            centres = np.array([self.layout["waypoints"][n] for n in names], dtype=np.float64)
            inside = within_tolerance(np.asarray(angles_rad, dtype=np.float64)[: centres.shape[1]], centres,
                                      float(self.layout["tolerance_rad"]))
            c2 = centres[:, self._cols] if centres.shape[1] >= 2 else np.column_stack([centres[:, 0], np.zeros(len(centres))])
            layers += [(c2[~inside, 0], c2[~inside, 1]), (c2[inside, 0], c2[inside, 1])]
            if target in names:
                t = c2[names.index(target)]
                layers.append((t[:1], t[1:2]))
            else:
                layers.append(empty)
        else:
            if touching:
                # The wall nearer the arm is the one touched.
                dl, dr = (float(np.min(np.hypot(*(w[:, :2] - q).T))) for w in self._walls_dense)
                wall = self.walls[0] if dl <= dr else self.walls[1]
                layers.append((wall[:, 0], wall[:, 1]) if is_x_sorted(wall) else empty)
            else:
                layers.append(empty)
            inside = np.zeros(1, dtype=bool)
        path = np.asarray(path_rad, dtype=np.float64)
        if path.ndim == 2 and path.shape[0]:
            xy = path[:, self._cols] if path.shape[1] > 1 else np.column_stack([path[:, 0], np.zeros(path.shape[0])])
            layers.append((xy[:, 0], xy[:, 1]))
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
