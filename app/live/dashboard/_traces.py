"""The dashboard's live learning traces (the seed paper's Fig. 4): per task joint its angle,
the ideal outcome known in hindsight and the prediction; the TD errors; and the lanes of
attended joint, DPCC engagement, toggles and the user's signal."""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np
import viser
import viser.uplot as uplot

from ._chart_data import (
    COLORS,
    JOINT_COLORS,
    decimate_index,
    hindsight_ideal_outcome,
    legend_html,
    line_series,
    nice_symmetric_range,
    scatter_series,
)

__all__ = ["TraceCharts"]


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
                    line_series(f"{j} angle", c_angle, 2.2),
                    line_series("ideal outcome", c_ideal, 1.8, dash=(6.0, 4.0)),
                    line_series("prediction", c_pred, 1.8),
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
                    *(line_series(f"δ {j}", JOINT_COLORS[i % len(JOINT_COLORS)][0], 1.4) for i, j in enumerate(self.joints))),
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
                *(scatter_series(j, JOINT_COLORS[i % len(JOINT_COLORS)][0], 5, width=0) for i, j in enumerate(self.joints)),
                scatter_series("DPCC engaged", COLORS["engaged"], 5, width=0),
                scatter_series("toggle", COLORS["toggle"], 9, fill="#ffffff", width=2),
                line_series("signal", COLORS["signal"], 1.4),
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
