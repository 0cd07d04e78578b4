"""Control settings: one validated, immutable record shared by every run.

Validation happens once, here, at the boundary (CLI, API, dashboard); the step
code trusts a :class:`ControlSettings`. Any change is a new object
(``settings.replace(k=0.05)``), so a running loop swaps settings atomically at a
step boundary.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, fields, replace
from typing import Any, Literal

__all__ = ["ControlSettings", "Mode", "MODES"]

Mode = Literal["tpc", "dpcc"]
MODES: tuple[str, ...] = ("tpc", "dpcc")


def _finite(name: str, value: Any) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ValueError(f"{name} must be a number, got {value!r}")
    v = float(value)
    if not math.isfinite(v):
        raise ValueError(f"{name} must be finite, got {value!r}")
    return v


@dataclass(frozen=True)
class ControlSettings:
    """How user input and predictions become joint velocity commands."""

    mode: Mode = "tpc"
    """``tpc``: the user alone; ``dpcc``: unattended joints follow predictions (Eq. 1)."""
    k: float = 0.1
    """DPCC gain, 0 < k <= 1 (paper: 0.1 maze, 0.025 waypoints). k > 1 would
    overshoot the prediction within a single step, so it is refused."""
    rate_hz: float = 30.0
    """Update rate r of Eq. 1 and of the loop (paper: 30 Hz)."""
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
        if self.mode not in MODES:
            raise ValueError(f"mode must be one of {list(MODES)}, got {self.mode!r}")
        k = _finite("k", self.k)
        if not 0.0 < k <= 1.0:
            raise ValueError(f"k must be in (0, 1], got {self.k!r}")
        if not 1.0 <= _finite("rate_hz", self.rate_hz) <= 1000.0:
            raise ValueError(f"rate_hz must be in [1, 1000], got {self.rate_hz!r}")
        if not 0.0 < _finite("user_speed_rad_s", self.user_speed_rad_s) <= 5.0:
            raise ValueError(f"user_speed_rad_s must be in (0, 5], got {self.user_speed_rad_s!r}")
        if not 0.0 <= _finite("hold_after_toggle_s", self.hold_after_toggle_s) <= 10.0:
            raise ValueError(f"hold_after_toggle_s must be in [0, 10], got {self.hold_after_toggle_s!r}")
        if not 0.0 <= _finite("deadband", self.deadband) < 1.0:
            raise ValueError(f"deadband must be in [0, 1), got {self.deadband!r}")
        if not 0.0 < _finite("automation_speed_cap_rad_s", self.automation_speed_cap_rad_s) <= 10.0:
            raise ValueError(
                f"automation_speed_cap_rad_s must be in (0, 10], got {self.automation_speed_cap_rad_s!r}"
            )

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
