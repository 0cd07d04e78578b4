"""Settings defined once: a field table from which every boundary derives its checks.

Each setting is one :class:`FieldSpec` (name, type, range or choices, doc) in a
:class:`FieldTable` owned by the layer the setting belongs to
(:data:`app.control.settings.CONTROL_FIELDS`, :data:`app.learning.settings.LEARNER_FIELDS`,
:data:`app.live.input_arbiter.INPUT_FIELDS`). From it come

* the validation of the frozen settings dataclasses (:meth:`FieldSpec.check`, with
  messages such as ``k must be in (0, 1], got 0``);
* the pydantic constraints of the HTTP API's schema (:meth:`FieldSpec.pydantic`);
* the CLI's ``choices`` and help text (:meth:`FieldSpec.cli`);
* the dashboard's slider and number ranges (:meth:`FieldSpec.widget_range`).

``tests/test_settings_fields.py`` walks every field and checks that the four agree.
"""

from __future__ import annotations

import math
from collections.abc import Iterator
from dataclasses import dataclass
from typing import Any

__all__ = ["FieldSpec", "FieldTable", "fmt_number"]


def fmt_number(x: float) -> str:
    """A bound as people write it: ``0``, ``0.5``, ``1e-6`` (not ``0.0`` or ``1e-06``)."""
    s = f"{x:g}"
    if "e" in s:
        mantissa, exp = s.split("e")
        s = f"{mantissa}e{int(exp)}"
    return s


@dataclass(frozen=True)
class FieldSpec:
    """One setting: its type and the values it may take."""

    name: str
    """Attribute name in the settings dataclass (and the API field, unless ``label`` says otherwise)."""
    type: type
    """``float``, ``int``, ``bool`` or ``str``."""
    lo: float | None = None
    """Lower bound (numbers)."""
    hi: float | None = None
    """Upper bound (numbers)."""
    lo_open: bool = False
    """True: the lower bound itself is refused, ``(lo, ...``."""
    hi_open: bool = False
    """True: the upper bound itself is refused, ``..., hi)``."""
    choices: tuple[str, ...] | None = None
    """The allowed values (strings)."""
    doc: str = ""
    """What it does (the API's description and the CLI's help)."""
    label: str | None = None
    """The name users see in messages, the API and the CLI (``lambda`` for ``lambda_``)."""
    step: float | None = None
    """Resolution of the dashboard widget (numbers shown on a slider or number box)."""
    per_joint: bool = False
    """One value or one per controlled joint (the bounds hold for each value)."""

    @property
    def public_name(self) -> str:
        return self.label or self.name

    def range_text(self) -> str:
        """``(0, 1]``, ``[1, 200]`` or ``one of ['tpc', 'dpcc']``."""
        if self.choices is not None:
            return f"one of {list(self.choices)}"
        if self.type is bool:
            return "true or false"
        lo = "-inf" if self.lo is None else fmt_number(self.lo)
        hi = "inf" if self.hi is None else fmt_number(self.hi)
        return f"{'(' if self.lo_open else '['}{lo}, {hi}{')' if self.hi_open else ']'}"

    def contains(self, value: Any) -> bool:
        """Whether ``value`` is allowed (without raising)."""
        try:
            self.check(value)
        except ValueError:
            return False
        return True

    def check(self, value: Any) -> Any:
        """``value`` if it is allowed (ints as floats for float fields), else ValueError."""
        name = self.public_name
        if self.choices is not None:
            if not isinstance(value, str) or value not in self.choices:
                raise ValueError(f"{name} must be one of {list(self.choices)}, got {value!r}")
            return value
        if self.type is bool:
            if not isinstance(value, bool):
                raise ValueError(f"{name} must be true or false, got {value!r}")
            return value
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ValueError(f"{name} must be a number, got {value!r}")
        v = float(value)
        if not math.isfinite(v):
            raise ValueError(f"{name} must be finite, got {value!r}")
        lo_ok = self.lo is None or (v > self.lo if self.lo_open else v >= self.lo)
        hi_ok = self.hi is None or (v < self.hi if self.hi_open else v <= self.hi)
        if not (lo_ok and hi_ok):
            raise ValueError(f"{name} must be in {self.range_text()}, got {value!r}")
        return int(value) if self.type is int else v

    def pydantic(self) -> dict[str, Any]:
        """Keyword arguments for ``pydantic.Field``: bounds and description (choices are the
        field's ``Literal`` type; per-joint fields check their bounds in a validator)."""
        kw: dict[str, Any] = {"description": f"{self.doc} ({self.range_text()})"}
        if self.per_joint:
            return kw
        if self.lo is not None:
            kw["gt" if self.lo_open else "ge"] = self.lo
        if self.hi is not None:
            kw["lt" if self.hi_open else "le"] = self.hi
        return kw

    def cli(self, default: str | None = None) -> dict[str, Any]:
        """Keyword arguments for ``argparse.add_argument``: type, choices and help with the
        range (and ``default``, a note on the default, at the end of the help).

        The value is checked where the CLI builds its settings (the dataclass, through
        :meth:`check`), so the message is the same everywhere."""
        note = "" if default is None else f" (default: {default})"
        if self.choices is not None:
            return {"choices": list(self.choices), "help": self.doc + note}
        return {"type": self.type, "help": f"{self.doc}, in {self.range_text()}{note}"}

    def widget_range(self) -> tuple[float, float, float]:
        """``(min, max, step)`` for a dashboard slider or number box: the bounds, an open
        bound moved in by one step so that every value the widget offers is allowed."""
        if self.lo is None or self.hi is None or self.step is None:
            raise ValueError(f"{self.name} has no widget range (needs lo, hi and step)")
        lo = self.lo + self.step if self.lo_open else self.lo
        hi = self.hi - self.step if self.hi_open else self.hi
        return float(round(lo, 12)), float(round(hi, 12)), self.step


class FieldTable:
    """An ordered set of :class:`FieldSpec` looked up by name."""

    def __init__(self, specs: tuple[FieldSpec, ...]) -> None:
        self._specs = {s.name: s for s in specs}
        if len(self._specs) != len(specs):
            raise ValueError("duplicate field names")

    def __getitem__(self, name: str) -> FieldSpec:
        return self._specs[name]

    def __contains__(self, name: object) -> bool:
        return name in self._specs

    def __iter__(self) -> Iterator[FieldSpec]:
        return iter(self._specs.values())

    def __len__(self) -> int:
        return len(self._specs)

    @property
    def names(self) -> tuple[str, ...]:
        return tuple(self._specs)

    def check(self, name: str, value: Any) -> Any:
        """:meth:`FieldSpec.check` of field ``name``."""
        return self._specs[name].check(value)
