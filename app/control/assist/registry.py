"""The strategies by name, the ``recommended`` alias, and a validated selection.

``ASSISTS`` maps a name to its :class:`~app.control.assist.base.Strategy` (a plain dict,
like the arm backends). ``ALIASES`` names a strategy with tuned parameters:
``recommended`` is the best combination measured (``docs/assistance.md``).
:func:`select_assist` is the one validation path for every boundary (CLI now; API and
dashboard later): an unknown name or parameter, or a value out of its range, is a
``ValueError`` naming it, and nothing is built.

A selection is the setting a running session swaps atomically (``Session.set_assist``),
like :class:`~app.control.settings.ControlSettings`.
"""

from __future__ import annotations

from dataclasses import dataclass, fields
from typing import Any
from collections.abc import Mapping

from app.control.assist.arbitrate import ARBITRATE
from app.control.assist.base import AssistParams, Strategy, param_table
from app.control.assist.blend import BLEND
from app.control.assist.confidence import CONFIDENCE
from app.control.assist.follow import FOLLOW
from app.control.assist.multiscale import MULTISCALE
from app.control.assist.none import NONE
from app.control.assist.paper import PAPER
from app.control.assist.settle import SETTLE

__all__ = ["ASSISTS", "ALIASES", "AssistSelection", "select_assist", "assist_names", "describe_assists",
           "parse_assignments"]

ASSISTS: dict[str, Strategy] = {s.name: s for s in (NONE, PAPER, CONFIDENCE, MULTISCALE, BLEND, FOLLOW,
                                                         ARBITRATE, SETTLE)}

ALIASES: dict[str, tuple[str, dict[str, float]]] = {
    # Eq. 1 at the paper's horizon, gated by the spread of the 120-step return (the long
    # horizon sees a corner coming before the 20-step prediction cuts it), plus the learned
    # rest term (head for where the arm will next rest, at the user's pace, and hold a joint
    # where it will rest): on the four tuning layouts, 5 seeds, fewer toggles and fewer
    # contacts than `paper` on each and never slower (docs/assistance.md, round 3). The gate alone (`confidence` with
    # sd_horizon_steps=120) has fewer maze contacts but is slower than `paper` on
    # maze_descent and does nothing on waypoint circuits.
    # Round 4: `arbitrate` (the two chosen per stretch by a learned arbiter) has fewer maze
    # contacts than `follow` on every maze and is the same on waypoint circuits, but is
    # slower than `paper` on maze_descent: not the alias (docs/assistance.md, round 4).
    "recommended": ("follow", {}),
}
"""Alias -> (strategy, parameter overrides on its defaults)."""


@dataclass(frozen=True)
class AssistSelection:
    """A strategy chosen by name (maybe an alias) with validated parameters."""

    name: str
    """As chosen: a strategy or an alias."""
    strategy_name: str
    params: AssistParams

    @property
    def strategy(self) -> Strategy:
        return ASSISTS[self.strategy_name]

    def to_dict(self) -> dict[str, Any]:
        return {"name": self.name, "strategy": self.strategy_name, "params": self.params.to_dict()}


def assist_names() -> list[str]:
    return list(ASSISTS) + list(ALIASES)


def select_assist(name: str = "paper", params: Mapping[str, Any] | None = None) -> AssistSelection:
    """Validate a strategy name and parameters; ValueError naming what is wrong."""
    if name in ALIASES:
        strategy_name, base = ALIASES[name]
    elif name in ASSISTS:
        strategy_name, base = name, {}
    else:
        raise ValueError(f"unknown assist {name!r}; choose one of {assist_names()}")
    ptype = ASSISTS[strategy_name].params_type
    known = [f.name for f in fields(ptype)]
    given = dict(params or {})
    unknown = sorted(set(given) - set(known))
    if unknown:
        raise ValueError(f"assist {name!r} has no parameter(s) {unknown}; "
                         f"its parameters: {known if known else 'none'}")
    try:
        p = ptype(**{**base, **given})
    except ValueError as e:
        raise ValueError(f"assist {name!r}: {e}") from None
    return AssistSelection(name, strategy_name, p)


def parse_assignments(items: list[str] | None) -> dict[str, float]:
    """``["NAME=VALUE", ...]`` -> ``{NAME: float(VALUE)}``; ValueError on a bad item."""
    out: dict[str, float] = {}
    for item in items or []:
        key, sep, value = item.partition("=")
        if not sep or not key.strip():
            raise ValueError(f"--assist-param needs NAME=VALUE, got {item!r}")
        try:
            out[key.strip()] = float(value)
        except ValueError:
            raise ValueError(f"--assist-param {key.strip()}: {value!r} is not a number") from None
    return out


def describe_assists() -> list[str]:
    """One line per strategy and alias, then its parameters (for ``--list-assists``)."""
    lines = []
    for s in ASSISTS.values():
        lines.append(f"{s.name:<12} {s.summary}")
        for row in param_table(s.params_type):
            lines.append(f"{'':<14}{row['name']}={row['default']:g} [{row['lo']:g}, {row['hi']:g}]: {row['doc']}")
    for alias, (target, over) in ALIASES.items():
        extra = ", ".join(f"{k}={v:g}" for k, v in over.items())
        lines.append(f"{alias:<12} alias of {target}" + (f" with {extra}" if extra else "") + " (the best measured)")
    return lines
