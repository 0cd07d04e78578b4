"""Control settings: one validated, immutable record shared by every run.

Validation happens once, here, at the boundary (CLI, API, dashboard); the step
code trusts a :class:`ControlSettings`. Any change is a new object
(``settings.replace(k=0.05)``), so a running loop swaps settings atomically at a
step boundary.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, fields, replace
from typing import Any, Literal, get_args

from app.core.fields import FieldSpec, FieldTable

__all__ = ["ControlSettings", "Mode", "MODES", "CONTROL_FIELDS", "PAPER_K", "paper_k"]

Mode = Literal["tpc", "dpcc"]
MODES: tuple[str, ...] = get_args(Mode)

PAPER_K: dict[str, float] = {"maze": 0.1, "waypoints": 0.025}
"""The paper's DPCC gain per task kind (maze: 0.1; waypoints: 0.5 / 20 = 0.025)."""


def paper_k(task_kind: str) -> float:
    """The paper's k for a task kind (0.1, the maze's, for a kind the paper did not run)."""
    return PAPER_K.get(task_kind, 0.1)


CONTROL_FIELDS = FieldTable((
    FieldSpec("mode", str, choices=MODES, doc="tpc: the user alone; dpcc: unattended joints follow predictions"),
    FieldSpec("k", float, lo=0.0, hi=1.0, lo_open=True, step=0.005,
              doc="DPCC gain (Eq. 1): the fraction of the way to the prediction per step"),
    FieldSpec("rate_hz", float, lo=1.0, hi=200.0, step=1.0, doc="loop and Eq. 1 update rate (Hz)"),
    FieldSpec("user_speed_rad_s", float, lo=0.0, hi=5.0, lo_open=True, step=0.01,
              doc="attended joint speed at full signal (rad/s)"),
    FieldSpec("hold_after_toggle_s", float, lo=0.0, hi=10.0, step=0.05,
              doc="unattended joints are held this long after a toggle (s)"),
    FieldSpec("deadband", float, lo=0.0, hi=1.0, hi_open=True, step=0.01,
              doc="|signal| at or below this is no movement"),
    FieldSpec("automation_speed_cap_rad_s", float, lo=0.0, hi=10.0, lo_open=True, step=0.05,
              doc="speed cap of joints moved by automation (rad/s)"),
))
"""Range and choices of every control setting: the one definition that the dataclass,
the API schema, the CLI and the dashboard derive theirs from (:mod:`app.core.fields`).
rate_hz stops at 200 Hz: the live loop cannot keep a faster grid in Python, and a
headless run at the paper's 30 Hz needs nothing faster."""


@dataclass(frozen=True)
class ControlSettings:
    """How user input and predictions become joint velocity commands (ranges: :data:`CONTROL_FIELDS`)."""

    mode: Mode = "tpc"
    """``tpc``: the user alone; ``dpcc``: unattended joints follow predictions (Eq. 1)."""
    k: float = 0.1
    """DPCC gain, 0 < k <= 1 (paper: 0.1 maze, 0.025 waypoints). k > 1 would
    overshoot the prediction within a single step, so it is refused."""
    rate_hz: float = 30.0
    """Update rate r of Eq. 1 and of the loop (paper: 30 Hz), in [1, 200]."""
    user_speed_rad_s: float = 0.2
    """Speed of the attended joint at full signal (paper: 0.2 rad/s)."""
    hold_after_toggle_s: float = 0.5
    """After a toggle, unattended joints are held this long (paper: 0.5 s)."""
    deadband: float = 0.05
    """|signal| at or below this is no movement: the attended joint and DPCC rest."""
    automation_speed_cap_rad_s: float = 1.0
    """Speed cap of joints moved by automation. The paper set none; a real arm
    attached to a person needs one. The arm's own cap still applies on top."""

    def __post_init__(self) -> None:
        for spec in CONTROL_FIELDS:
            spec.check(getattr(self, spec.name))  # ValueError naming the field and its range

    @property
    def dt_s(self) -> float:
        return 1.0 / self.rate_hz

    def replace(self, **changes: Any) -> ControlSettings:
        """A validated copy with ``changes``; unknown names raise ValueError."""
        known = {f.name for f in fields(self)}
        unknown = sorted(set(changes) - known)
        if unknown:
            raise ValueError(f"unknown control setting(s) {unknown}; known: {sorted(known)}")
        return replace(self, **changes)

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)
