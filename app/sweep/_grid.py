"""Which experiment settings a sweep can vary, how ``--grid NAME=V1,V2`` is read, and the cells.

The sweepable names are derived from :class:`app.experiment.runner.ExperimentConfig`'s
fields and their type annotations, not listed here: a setting added to the config later
(e.g. a user-model profile) is sweepable without editing this module. A field is
sweepable when its type is ``bool``, ``int``, ``float``, ``str``, a ``Literal`` of those,
or an optional one of them (the value ``none`` stands for None, e.g. ``k=none`` = the
paper's gain); the fields of a nested dataclass field are sweepable under a dotted name
(``user.reaction_delay_s``). ``task`` and ``seed`` have their own options (``--task``,
``--seeds``) and no field named ``seed`` is sweepable (the runner derives the user's seed
from the run's). A Python-keyword field keeps its CLI spelling (``lambda_`` is ``lambda``).

Values are checked before anything runs: each cell's config is built, so the setting's
own validation (``ExperimentConfig.__post_init__`` and what it constructs) refuses a bad
value with its own message.
"""

from __future__ import annotations

import dataclasses
import itertools
import types
import typing
from dataclasses import dataclass
from typing import Any, Literal, Union
from collections.abc import Callable

from app.experiment.runner import ExperimentConfig

__all__ = ["Setting", "Cell", "GridError", "sweepable_settings", "parse_grid", "expand_cells"]

_OWN_OPTIONS = frozenset({"task", "seed"})
_TRUE = {"true", "1", "yes", "on"}
_FALSE = {"false", "0", "no", "off"}


class GridError(ValueError):
    """A grid the sweep refuses before running anything (one-line message)."""


@dataclass(frozen=True)
class Setting:
    """One sweepable setting: its CLI name, where it lives in the config, how to read a value."""

    name: str
    """As written on the command line and as the results column (``k``, ``lambda``, ``user.noise_std``)."""
    path: tuple[str, ...]
    """Field names from ExperimentConfig down to the setting (``("lambda_",)``, ``("user", "noise_std")``)."""
    parse: Callable[[str], Any]
    """Text -> value; raises ValueError with a message naming the expected type."""
    numeric: bool
    """Its values are numbers (a heatmap axis)."""


def _parser(tp: Any) -> tuple[Callable[[str], Any], bool] | None:
    """A parser for values of annotation ``tp`` and whether they are numeric; None if unsupported."""
    origin = typing.get_origin(tp)
    if origin in (Union, types.UnionType):
        args = [a for a in typing.get_args(tp) if a is not type(None)]
        inner = [_parser(a) for a in args]
        if any(p is None for p in inner) or not inner:
            return None
        parsers = [p[0] for p in inner if p is not None]
        optional = len(args) < len(typing.get_args(tp))

        def parse_union(text: str) -> Any:
            if optional and text.strip().lower() == "none":
                return None
            errors = []
            for p in parsers:
                try:
                    return p(text)
                except ValueError as e:
                    errors.append(str(e))
            raise ValueError(" or ".join(errors) + (" or none" if optional else ""))

        return parse_union, all(p[1] for p in inner if p is not None)
    if origin is Literal:
        choices = typing.get_args(tp)

        def parse_literal(text: str) -> Any:
            for c in choices:
                if str(c) == text.strip():
                    return c
            raise ValueError(f"expected one of {[str(c) for c in choices]}, got {text!r}")

        return parse_literal, all(isinstance(c, (int, float)) and not isinstance(c, bool) for c in choices)
    if tp is bool:
        def parse_bool(text: str) -> bool:
            t = text.strip().lower()
            if t in _TRUE:
                return True
            if t in _FALSE:
                return False
            raise ValueError(f"expected true or false, got {text!r}")

        return parse_bool, False
    if tp is int:
        def parse_int(text: str) -> int:
            try:
                return int(text.strip())
            except ValueError:
                raise ValueError(f"expected an integer, got {text!r}") from None

        return parse_int, True
    if tp is float:
        def parse_float(text: str) -> float:
            try:
                return float(text.strip())
            except ValueError:
                raise ValueError(f"expected a number, got {text!r}") from None

        return parse_float, True
    if tp is str:
        return (lambda text: text.strip()), False
    return None


def _settings_of(cls: type, prefix: tuple[str, ...]) -> dict[str, Setting]:
    out: dict[str, Setting] = {}
    hints = typing.get_type_hints(cls)
    for f in dataclasses.fields(cls):
        if f.name == "seed" or (not prefix and f.name in _OWN_OPTIONS):
            continue
        tp = hints.get(f.name, f.type)
        path = (*prefix, f.name)
        if isinstance(tp, type) and dataclasses.is_dataclass(tp):
            out.update(_settings_of(tp, path))
            continue
        p = _parser(tp)
        if p is None:
            continue
        name = ".".join(x.rstrip("_") for x in path)
        out[name] = Setting(name=name, path=path, parse=p[0], numeric=p[1])
    return out


def sweepable_settings() -> dict[str, Setting]:
    """Every setting a grid may name, by CLI name (derived from ExperimentConfig's fields)."""
    return _settings_of(ExperimentConfig, ())


def parse_grid(specs: list[str]) -> dict[str, list[Any]]:
    """``["k=0.05,0.1", "gamma=0.9,0.95"]`` -> ``{"k": [0.05, 0.1], "gamma": [0.9, 0.95]}``.

    Refuses (GridError) a missing ``=``, an unknown name, a name given twice, an empty
    list or value, a value of the wrong type, and a value listed twice. Values the type
    admits but the setting refuses are caught by :func:`expand_cells`.
    """
    known = sweepable_settings()
    grid: dict[str, list[Any]] = {}
    for spec in specs:
        name, eq, text = spec.partition("=")
        name = name.strip()
        if not eq or not name:
            raise GridError(f"grid {spec!r}: expected NAME=V1,V2,...")
        if name not in known:
            raise GridError(f"grid: unknown setting {name!r}; sweepable: {', '.join(sorted(known))}")
        if name in grid:
            raise GridError(f"grid: {name} given twice")
        if not text.strip():
            raise GridError(f"grid {name}: empty list of values")
        values: list[Any] = []
        for raw in text.split(","):
            if not raw.strip():
                raise GridError(f"grid {name}: empty value in {text!r}")
            try:
                v = known[name].parse(raw)
            except ValueError as e:
                raise GridError(f"grid {name}: {e}") from None
            if v in values:
                raise GridError(f"grid {name}: {raw.strip()} listed twice")
            values.append(v)
        grid[name] = values
    return grid


@dataclass(frozen=True)
class Cell:
    """One headless experiment of a sweep: a task, a seed and one value per swept setting."""

    config: ExperimentConfig
    """The complete experiment, as ``python -m app experiment`` would build it."""
    settings: tuple[tuple[str, Any], ...]
    """The swept values, in grid order (the results' setting columns)."""


def with_settings(base: ExperimentConfig, values: dict[str, Any]) -> ExperimentConfig:
    """``base`` with each named setting replaced (nested dataclasses rebuilt), validated."""
    known = sweepable_settings()
    nested: dict[tuple[str, ...], dict[str, Any]] = {}
    for name, v in values.items():
        path = known[name].path
        nested.setdefault(path[:-1], {})[path[-1]] = v

    def rebuild(obj: Any, prefix: tuple[str, ...]) -> Any:
        changes = dict(nested.get(prefix, {}))
        for sub in {p[len(prefix)] for p in nested if len(p) > len(prefix) and p[:len(prefix)] == prefix}:
            changes[sub] = rebuild(getattr(obj, sub), (*prefix, sub))
        return dataclasses.replace(obj, **changes) if changes else obj

    result: ExperimentConfig = rebuild(base, ())
    return result


def expand_cells(tasks: list[str], grid: dict[str, list[Any]], seeds: list[int],
                 base: ExperimentConfig) -> list[Cell]:
    """Every (task, combination, seed) cell, each config built and so validated.

    A value the setting refuses raises GridError with the setting's own message;
    an unknown task too (loaded once per task).
    """
    from app.tasks import load_task

    if not tasks:
        raise GridError("no task given")
    if not seeds:
        raise GridError("--seeds must be at least 1")
    for t in tasks:
        try:
            load_task(t)
        except (ValueError, OSError) as e:
            raise GridError(f"task {t!r}: {e}") from None
    for name, vals in grid.items():  # one at a time first: the message names only that setting
        for v in vals:
            try:
                with_settings(base, {name: v})
            except (ValueError, TypeError) as e:
                raise GridError(f"grid {name}={v}: {e}") from None
    names = list(grid)
    cells: list[Cell] = []
    for combo in itertools.product(*(grid[n] for n in names)):
        values = dict(zip(names, combo, strict=True))
        try:
            cfg = with_settings(base, values)
        except (ValueError, TypeError) as e:
            shown = " ".join(f"{n}={v}" for n, v in values.items())
            raise GridError(f"grid {shown}: {e}") from None
        for t in tasks:
            for s in seeds:
                cells.append(Cell(config=dataclasses.replace(cfg, task=t, seed=s),
                                  settings=tuple(values.items())))
    return cells
