"""Each assistance strategy's parameters as :class:`~app.core.fields.FieldSpec` tables.

The parameters are defined once, in each strategy's frozen dataclass
(``param(default, lo, hi, doc)``, listed by :func:`~app.control.assist.base.param_table`).
This module reads that table every time it is asked, never a copy, so a parameter
added to a strategy appears in the HTTP API's schema (``GET /api/settings/assists``),
the dashboard's sliders and ``serve``'s help without any other change.

Validation stays :func:`~app.control.assist.registry.select_assist`'s (the one path);
the field specs add what the boundaries need besides: the name of the field a refused
value belongs to, its range as text, and a slider's resolution.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

from app.control.assist.base import param_table
from app.control.assist.registry import ALIASES, ASSISTS, assist_names
from app.core.fields import FieldSpec, FieldTable

__all__ = ["assist_fields", "assist_catalogue", "culprit", "strategy_of", "widget_step"]


def strategy_of(name: str) -> str:
    """The strategy a name selects (an alias's target); ValueError for an unknown name."""
    if name in ALIASES:
        return ALIASES[name][0]
    if name in ASSISTS:
        return name
    raise ValueError(f"unknown assist {name!r}; choose one of {assist_names()}")


def widget_step(lo: float, hi: float, default: float) -> float:
    """A slider's resolution: a power of ten about a thousandth of the range, finer if the
    default needs it (``visit_scale`` in [0, 1e6] with default 30: step 1, not 1000)."""
    span = hi - lo
    if not span > 0:
        return 1.0
    step = 10.0 ** (math.floor(math.log10(span)) - 3)
    if default != 0:
        step = min(step, 10.0 ** (math.floor(math.log10(abs(default))) - 1))
    return float(f"{step:.0e}")


def _defaults(name: str) -> dict[str, float]:
    """The parameter values ``name`` starts from (an alias's overrides on the defaults)."""
    strategy = strategy_of(name)
    rows = param_table(ASSISTS[strategy].params_type)
    over = ALIASES[name][1] if name in ALIASES else {}
    return {r["name"]: float(over.get(r["name"], r["default"])) for r in rows}


def assist_fields(name: str) -> FieldTable:
    """The parameters of strategy (or alias) ``name`` as field specs (closed ranges, with
    the dataclass's doc and a slider step)."""
    strategy = strategy_of(name)
    defaults = _defaults(name)
    return FieldTable(tuple(
        FieldSpec(r["name"], float, lo=float(r["lo"]), hi=float(r["hi"]), doc=str(r["doc"]),
                  step=widget_step(float(r["lo"]), float(r["hi"]), defaults[r["name"]]))
        for r in param_table(ASSISTS[strategy].params_type)))


def assist_catalogue() -> dict[str, Any]:
    """Every name a user may choose, with its strategy, summary and parameters (range,
    default, doc): what ``GET /api/settings/assists`` returns and the dashboard offers."""
    out: dict[str, Any] = {}
    for name in assist_names():
        strategy = strategy_of(name)
        defaults = _defaults(name)
        summary = ASSISTS[strategy].summary
        if name in ALIASES:
            summary = f"alias of {strategy} (the best measured combination): {summary}"
        out[name] = {
            "strategy": strategy, "summary": summary,
            "params": {f.name: {"default": defaults[f.name], "lo": f.lo, "hi": f.hi, "range": f.range_text(),
                                "step": f.step, "doc": f.doc} for f in assist_fields(name)},
        }
    return out


def culprit(name: str, params: Mapping[str, Any]) -> str:
    """The field a refused selection is refused for: ``assist`` (the name),
    ``assist_params.<p>`` (the first unknown or out-of-range parameter), or
    ``assist_params`` when no single one can be named."""
    try:
        table = assist_fields(name)
    except ValueError:
        return "assist"
    for p in params:
        if p not in table:
            return f"assist_params.{p}"
    for p, v in params.items():
        if not table[p].contains(v):
            return f"assist_params.{p}"
    return "assist_params"
