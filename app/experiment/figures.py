"""The paper's figures for a headless run (matplotlib, Agg backend).

* ``fig3b_ideal_outcomes.png``: the joint-space path of a training circuit with
  its ideal outcomes 20 steps (solid) and 120 steps (dashed) ahead (Fig. 3b);
* ``fig3c_dpcc_vs_training.png``: a DPCC circuit over a training circuit and
  its ideal outcome, the DPCC path dashed magenta while the user drove the first
  joint and solid black for the second (Fig. 3c / Fig. 5), with the task drawn;
* ``fig4_angles.png``: angles, ideal outcomes and predictions over time in the
  last DPCC circuit, shaded where the user drove the second joint, with an orange
  band along the bottom where DPCC was engaged (Fig. 4);
* ``circuits.png``: toggles and time per circuit across both phases, each phase's
  mean as a dashed line.

The task's joint bounds (dashed grey, apart from the ideal outcomes' green), the
waypoints and the maze walls are in the legends.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from app.experiment.runner import ExperimentResult
from app.learning.gvf import gamma_for_horizon, ideal_outcome
from app.tasks import CircuitResult, MazeTask, WaypointTask
from app.tasks.geometry import DistanceField

__all__ = ["make_figures"]


def _mask(t: np.ndarray, c: CircuitResult) -> np.ndarray:
    return (t >= c.t_start_s) & (t <= c.t_end_s)


_BOUNDS_COLOUR = "0.45"
"""The task's joint bounds: grey, apart from the ideal outcomes' green."""
_ENGAGED_COLOUR = "tab:orange"


def _draw_task(ax, result: ExperimentResult) -> None:
    """The task's joint bounds, waypoints or maze walls and barriers, each in the legend."""
    import matplotlib.patches as mp
    from matplotlib.lines import Line2D

    task = result.task
    lo, hi = task.lo_rad, task.hi_rad
    ax.add_patch(_rect(lo, hi))
    if isinstance(task, WaypointTask):
        for i, (name, c) in enumerate(task.waypoints.items()):
            ax.add_patch(mp.Circle((c[0], c[1]), task.tolerance_rad, color="red", alpha=0.5,
                                   label="waypoint (tolerance)" if i == 0 else None))
            ax.annotate(name, (c[0], c[1]), textcoords="offset points", xytext=(6, 6), color="red")
    elif isinstance(task, MazeTask) and task.centerline.points.shape[1] > 2:
        # A corridor in 3+ joints: its centreline projected on the first two joints.
        p = task.centerline.points
        ax.plot(p[:, 0], p[:, 1], color="0.3", lw=1.5, ls="--", label="corridor centreline (projection)")
        for name, colour in (("start", "green"), ("turn", "gold")):
            b = task.barriers[name]
            ax.plot([b[0]], [b[1]], "s", color=colour, markersize=9, label=f"{name} barrier")
    elif isinstance(task, MazeTask):
        field = DistanceField(task.centerline, lo - 0.05, hi + 0.05, resolution=0.002)
        gx = field.lo[0] + field.res * np.arange(field.shape[0])
        gy = field.lo[1] + field.res * np.arange(field.shape[1])
        ax.contour(gx, gy, field.dist.T, levels=[task.half_width_rad], colors="0.3", linewidths=1.5)
        # A contour set has no legend entry of its own: a proxy line stands in for the walls.
        ax.add_line(Line2D([], [], color="0.3", lw=1.5, label="maze walls"))
        for name, colour in (("start", "green"), ("turn", "gold")):
            b = task.barriers[name]
            ax.plot([b[0]], [b[1]], "s", color=colour, markersize=9, label=f"{name} barrier")


def _rect(lo: np.ndarray, hi: np.ndarray):
    import matplotlib.patches as mp

    return mp.Rectangle((lo[0], lo[1]), hi[0] - lo[0], hi[1] - lo[1], fill=False, edgecolor=_BOUNDS_COLOUR,
                        lw=1, ls="--", label="joint bounds (task range)")


def _phase_means(ax, circuits: list[CircuitResult], value: str, colours: dict[str, str], unit: str) -> None:
    """Each phase's mean as a dashed line over that phase's circuits, its value in the legend."""
    for phase, colour in colours.items():
        cs = [c for c in circuits if c.phase == phase]
        if not cs:
            continue
        mean = float(np.mean([getattr(c, value) for c in cs]))
        ax.hlines(mean, cs[0].index + 1, cs[-1].index + 1, colors=colour, linestyles="--", lw=1.3,
                  label=f"{phase.upper()} mean {mean:.1f}{unit}")


def make_figures(result: ExperimentResult, cols: dict[str, np.ndarray], out_dir: Path) -> dict[str, Path]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    joints = result.task.joints
    if len(joints) < 2:
        return {}
    j0, j1 = joints[0], joints[1]
    t = cols["t_s"]
    a0, a1 = cols[f"{j0}_angle_rad"], cols[f"{j1}_angle_rad"]
    g20, g120 = gamma_for_horizon(20), gamma_for_horizon(120)
    ideal20 = (ideal_outcome(a0, g20), ideal_outcome(a1, g20))
    paths: dict[str, Path] = {}
    tpc = [c for c in result.circuits if c.phase == "tpc"]
    dpcc = [c for c in result.circuits if c.phase == "dpcc"]
    train = tpc[-1] if tpc else None
    xlabel, ylabel = f"{j0} angle (rad)", f"{j1} angle (rad)"

    if train is not None:
        m = _mask(t, train)
        ideal120 = (ideal_outcome(a0, g120), ideal_outcome(a1, g120))
        fig, ax = plt.subplots(figsize=(6.5, 5.5))
        _draw_task(ax, result)
        ax.plot(a0[m], a1[m], color="tab:blue", lw=1.5, label=f"training circuit {train.index + 1}")
        ax.plot(ideal20[0][m], ideal20[1][m], color="green", lw=1.5, label="ideal outcome, 20 steps (0.67 s)")
        ax.plot(ideal120[0][m], ideal120[1][m], color="green", lw=1.2, ls="--", label="ideal outcome, 120 steps (4 s)")
        ax.set(xlabel=xlabel, ylabel=ylabel, title="Fig. 3b: a training circuit and its ideal outcomes")
        ax.legend(fontsize=8, loc="best")
        ax.set_aspect("equal", adjustable="datalim")
        p = out_dir / "fig3b_ideal_outcomes.png"
        fig.savefig(p, dpi=110, bbox_inches="tight")
        plt.close(fig)
        paths["fig3b"] = p

    if dpcc:
        last = dpcc[-1]
        md = _mask(t, last)
        fig, ax = plt.subplots(figsize=(6.5, 5.5))
        _draw_task(ax, result)
        if train is not None:
            m = _mask(t, train)
            ax.plot(a0[m], a1[m], color="tab:blue", lw=1.2, alpha=0.8, label=f"training circuit {train.index + 1}")
            ax.plot(ideal20[0][m], ideal20[1][m], color="green", lw=1.2, label="its ideal outcome (20 steps)")
        att = cols["attended"]
        idx = np.flatnonzero(md)
        first = True
        second = True
        # Split the DPCC path into runs of constant attended joint.
        starts = [idx[0]] + [i for i in idx[1:] if att[i] != att[i - 1]]
        ends = starts[1:] + [idx[-1] + 1]
        for s, e in zip(starts, ends, strict=True):
            seg = slice(s, min(e + 1, idx[-1] + 1))
            if att[s] == j0:
                ax.plot(a0[seg], a1[seg], color="magenta", ls="--", lw=1.8, label=f"DPCC, user drives {j0}" if first else None)
                first = False
            else:
                ax.plot(a0[seg], a1[seg], color="black", lw=1.8, label=f"DPCC, user drives {j1}" if second else None)
                second = False
        ax.set(xlabel=xlabel, ylabel=ylabel,
               title=f"Fig. 3c/5: DPCC circuit {last.index + 1} ({last.toggles} toggles, {last.time_s:.1f} s)")
        ax.legend(fontsize=8, loc="best")
        ax.set_aspect("equal", adjustable="datalim")
        p = out_dir / "fig3c_dpcc_vs_training.png"
        fig.savefig(p, dpi=110, bbox_inches="tight")
        plt.close(fig)
        paths["fig3c"] = p

    show = dpcc[-1] if dpcc else (tpc[-1] if tpc else None)
    if show is not None:
        m = _mask(t, show)
        tt = t[m] - t[m][0]
        p0, p1 = cols[f"{j0}_prediction_rad"], cols[f"{j1}_prediction_rad"]
        fig, ax = plt.subplots(figsize=(9, 4.5))
        att = cols["attended"][m]
        on = att == j1
        ax.fill_between(tt, 0, 1, where=on, transform=ax.get_xaxis_transform(), color="0.85",
                        label=f"user drives {j1}")
        # Where DPCC moved the joint the user was not driving: a band along the bottom.
        engaged = np.asarray(cols["dpcc_engaged"])[m].astype(bool)
        ax.fill_between(tt, 0, 0.05, where=engaged, transform=ax.get_xaxis_transform(), color=_ENGAGED_COLOUR,
                        alpha=0.85, lw=0, label="DPCC engaged")
        ax.plot(tt, a0[m], color="tab:blue", lw=1.6, label=f"{j0} angle")
        ax.plot(tt, ideal20[0][m], color="red", lw=1.0, label=f"{j0} ideal outcome")
        ax.plot(tt, p0[m], color="green", lw=1.0, label=f"{j0} prediction")
        ax.plot(tt, a1[m], color="cyan", lw=1.6, label=f"{j1} angle")
        ax.plot(tt, ideal20[1][m], color="gold", lw=1.0, label=f"{j1} ideal outcome")
        ax.plot(tt, p1[m], color="purple", lw=1.0, label=f"{j1} prediction")
        ax.set(xlabel="time in circuit (s)", ylabel="angle (rad)",
               title=f"Fig. 4: angles, ideal outcomes (20 steps) and predictions, {show.phase.upper()} circuit {show.index + 1}")
        ax.legend(fontsize=7, ncol=4, loc="upper center", bbox_to_anchor=(0.5, -0.15))
        p = out_dir / "fig4_angles.png"
        fig.savefig(p, dpi=110, bbox_inches="tight")
        plt.close(fig)
        paths["fig4"] = p

    fig, (ax1, ax2) = plt.subplots(2, 1, figsize=(8, 5), sharex=True)
    for phase, colour in (("tpc", "tab:blue"), ("dpcc", "tab:purple")):
        cs = [c for c in result.circuits if c.phase == phase]
        if cs:
            ax1.plot([c.index + 1 for c in cs], [c.toggles for c in cs], "o-", ms=3, color=colour, label=phase.upper())
            ax2.plot([c.index + 1 for c in cs], [c.time_s for c in cs], "o-", ms=3, color=colour)
    colours = {"tpc": "tab:blue", "dpcc": "tab:purple"}
    _phase_means(ax1, result.circuits, "toggles", colours, "")
    _phase_means(ax2, result.circuits, "time_s", colours, " s")
    ax1.set(ylabel="toggles", title="Per circuit: toggles and time (dashed: each phase's mean)")
    ax2.set(ylabel="time (s)", xlabel="circuit")
    ax1.legend(fontsize=8, ncol=2)
    ax2.legend(fontsize=8, ncol=2)
    p = out_dir / "circuits.png"
    fig.savefig(p, dpi=110, bbox_inches="tight")
    plt.close(fig)
    paths["circuits_plot"] = p
    return paths
