"""uPlot charts of the dashboard: the joint-space view (Fig. 3a) and the live
learning traces (Fig. 4).

The parts, one module each: :mod:`._chart_data` (colours, the pure data builders
and series styles, testable without a browser), :mod:`._joint_space`
(:class:`JointSpaceChart`) and :mod:`._traces` (:class:`TraceCharts`); the charts
own the uPlot handles and only assign their ``data``. Every name is re-exported here.
"""

from __future__ import annotations

from ._chart_data import (
    COLORS,
    JOINT_COLORS,
    decimate_index,
    dot_text,
    equal_axes,
    hindsight_ideal_outcome,
    legend_html,
    nice_symmetric_range,
    pack_layers,
)
from ._joint_space import JointSpaceChart
from ._traces import TraceCharts

__all__ = [
    "legend_html", "pack_layers", "hindsight_ideal_outcome", "decimate_index", "nice_symmetric_range",
    "JointSpaceChart", "TraceCharts", "COLORS", "JOINT_COLORS", "dot_text", "equal_axes",
]
