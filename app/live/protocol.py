"""A clinician's session: who, which task, and the protocol (training, then assisted).

The paper's protocol is a block of TPC training circuits (the learner learns while
the person drives one joint at a time) followed by a block of DPCC ("assisted")
circuits, learning on throughout. :class:`SessionPlan` is that protocol as data plus
its state; the control loop owns it (:meth:`app.live.loop.ControlLoop.start_plan`)
and advances it when a circuit ends: after ``train_circuits`` it switches to DPCC,
after ``train_circuits + assisted_circuits`` it stops the task (the arm holds) and
the plan is ``done``. The dashboard and ``/api/session`` show and steer the same
object, so an API-only user gets the same session as a clinician in the browser.

The recording of a plan goes to ``<record_dir>/<participant>/<session>-<time>/``,
so names are checked: letters, digits, ``-``, ``_`` and ``.``, 1-64 characters, not
starting with a dot (no path can be formed from them).
"""

from __future__ import annotations

import re
from dataclasses import asdict, dataclass, replace
from typing import Any, Literal

__all__ = ["Protocol", "PRESETS", "SessionPlan", "PlanState", "check_name", "protocol_progress"]

PlanState = Literal["ready", "running", "paused", "done", "stopped"]

_NAME = re.compile(r"^[A-Za-z0-9_-][A-Za-z0-9_.-]{0,63}$")
MAX_CIRCUITS = 500
"""Per block: far above the paper's 30 + 53, low enough that a typo is caught."""


def check_name(what: str, value: str) -> str:
    """``value`` if it is a safe folder name, else ValueError naming ``what``."""
    if not isinstance(value, str) or not _NAME.match(value):
        raise ValueError(f"{what} must be 1-64 letters, digits, '-', '_' or '.' (not starting with '.'), "
                         f"got {value!r}")
    return value


@dataclass(frozen=True)
class Protocol:
    """Circuits of TPC training, then circuits of DPCC assistance."""

    train_circuits: int
    assisted_circuits: int

    def __post_init__(self) -> None:
        for name in ("train_circuits", "assisted_circuits"):
            v = getattr(self, name)
            if not isinstance(v, int) or isinstance(v, bool) or not 0 <= v <= MAX_CIRCUITS:
                raise ValueError(f"{name} must be an integer in [0, {MAX_CIRCUITS}], got {v!r}")
        if self.train_circuits + self.assisted_circuits == 0:
            raise ValueError("a protocol needs at least one circuit")

    @property
    def total(self) -> int:
        return self.train_circuits + self.assisted_circuits


PRESETS: dict[str, Protocol] = {
    "paper (30 training + 53 assisted)": Protocol(30, 53),
    "short (5 training + 5 assisted)": Protocol(5, 5),
    "demo (1 training + 1 assisted)": Protocol(1, 1),
}
"""The protocols the dashboard offers (the paper's maze: 30 TPC + 53 DPCC circuits)."""


@dataclass(frozen=True)
class SessionPlan:
    """One clinician's session (immutable: the loop replaces it as it advances)."""

    participant: str
    session: str
    task: str
    protocol: Protocol
    state: PlanState = "ready"
    circuits_done: int = 0
    folder: str | None = None
    """The recording folder (set when the plan starts and a recording is made)."""

    def __post_init__(self) -> None:
        check_name("participant", self.participant)
        check_name("session", self.session)

    def with_(self, **changes: Any) -> SessionPlan:
        return replace(self, **changes)

    def phase(self) -> str:
        """``training``, ``assisted`` or ``finished`` from the circuits done so far."""
        if self.circuits_done >= self.protocol.total:
            return "finished"
        return "training" if self.circuits_done < self.protocol.train_circuits else "assisted"

    def to_dict(self) -> dict[str, Any]:
        d = asdict(self)
        d["phase"] = self.phase()
        d["progress"] = protocol_progress(self)
        return d


def protocol_progress(plan: SessionPlan) -> str:
    """"training: circuit 12 of 30", "assisted: circuit 3 of 53" or "finished: 83 circuits".

    The circuit named is the one under way (circuits done + 1)."""
    p, done = plan.protocol, plan.circuits_done
    if done >= p.total:
        return f"finished: {p.total} circuits ({p.train_circuits} training + {p.assisted_circuits} assisted)"
    if done < p.train_circuits:
        return f"training: circuit {done + 1} of {p.train_circuits}"
    return f"assisted: circuit {done - p.train_circuits + 1} of {p.assisted_circuits}"
