"""A clinician's session: who, which task, and the protocol (training, then assisted).

The paper's protocol is a block of TPC training circuits (the learner learns while
the person drives one joint at a time) followed by a block of DPCC ("assisted")
circuits, learning on throughout. :class:`SessionPlan` is that protocol as data plus
its state; the control loop owns it (started by :func:`app.live.session_service.start_session`)
and advances it when a circuit ends: after ``train_circuits`` it switches to DPCC,
after ``train_circuits + assisted_circuits`` it stops the task (the arm holds) and
the plan is ``done``. The plan's own rules (which state follows which, the mode it
starts in, where it is recorded) are here as pure methods; the loop applies them. The dashboard and ``/api/session`` show and steer the same
object, so an API-only user gets the same session as a clinician in the browser.

The recording of a plan goes to ``<record_dir>/<participant>/<session>-<time>/``,
so names are checked: letters, digits, ``-``, ``_`` and ``.``, 1-64 characters, not
starting with a dot (no path can be formed from them).
"""

from __future__ import annotations

import re
from dataclasses import asdict, dataclass, replace
from functools import cached_property
from pathlib import Path
from typing import Any, Literal

from app.control.settings import Mode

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

    @property
    def start_mode(self) -> Mode:
        """TPC training first; DPCC from the start when there is no training block."""
        return "tpc" if self.train_circuits > 0 else "dpcc"

    @property
    def switch_after(self) -> int | None:
        """Circuits of TPC before the loop switches to DPCC (None: it starts in DPCC)."""
        return self.train_circuits if self.train_circuits > 0 else None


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

    @property
    def under_way(self) -> bool:
        """Running or paused: circuits still count, and no other plan may start."""
        return self.state in ("running", "paused")

    def started(self) -> SessionPlan:
        """The plan as it starts: running, no circuit done, no recording folder yet."""
        return self.with_(state="running", circuits_done=0, folder=None)

    def after_circuit(self, circuits_done: int) -> SessionPlan:
        """A circuit ended with ``circuits_done`` in all: counted, and ``done`` after the last
        one. A plan that is not under way is returned unchanged."""
        if not self.under_way:
            return self
        plan = self.with_(circuits_done=circuits_done)
        return plan.with_(state="done") if circuits_done >= self.protocol.total else plan

    def paused(self, paused: bool) -> SessionPlan:
        """Paused or running again (ValueError when no plan is under way)."""
        if not self.under_way:
            raise ValueError("no session is under way: start one first")
        return self.with_(state="paused" if paused else "running")

    def stopped(self) -> SessionPlan:
        """Ended early (a plan already done or stopped stays as it is)."""
        return self.with_(state="stopped") if self.state in ("running", "paused", "ready") else self

    def record_folder(self, record_dir: Path, stamp: str) -> Path:
        """Where this plan's session is recorded: ``<record_dir>/<participant>/<session>-<stamp>``."""
        return Path(record_dir) / self.participant / f"{self.session}-{stamp}"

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

    @cached_property
    def published(self) -> dict[str, Any]:
        """:meth:`to_dict`, built once per plan (the plan is immutable): what every snapshot
        carries. Shared by readers: do not modify it."""
        return self.to_dict()


def protocol_progress(plan: SessionPlan) -> str:
    """"training: circuit 12 of 30", "assisted: circuit 3 of 53" or "finished: 83 circuits".

    The circuit named is the one under way (circuits done + 1)."""
    p, done = plan.protocol, plan.circuits_done
    if done >= p.total:
        return f"finished: {p.total} circuits ({p.train_circuits} training + {p.assisted_circuits} assisted)"
    if done < p.train_circuits:
        return f"training: circuit {done + 1} of {p.train_circuits}"
    return f"assisted: circuit {done - p.train_circuits + 1} of {p.assisted_circuits}"
