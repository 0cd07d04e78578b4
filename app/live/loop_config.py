"""How the live control loop is built: :class:`LoopConfig` (``serve``'s options)."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from app.control.assist import AssistSelection, select_assist

__all__ = ["LoopConfig"]


@dataclass(frozen=True)
class LoopConfig:
    """How :class:`ControlLoop` is built (``serve``'s options)."""

    arm: str = "bento_arm"
    backend: str = "sim"
    backend_options: dict[str, Any] = field(default_factory=dict)
    task: str = "waypoints"
    rate_hz: float = 30.0
    input_source: str = "sim"
    input_timeout_s: float = 0.2
    """External input older than this is signal 0 (deadman)."""
    auto_dpcc_after: int | None = 5
    """Switch from TPC to DPCC after this many circuits (None: never). The paper
    trained for ~30 circuits; a live demo shows DPCC sooner."""
    k: float | None = None
    """DPCC gain; None = the paper's value for the task kind."""
    record_dir: Path | None = None
    """Where session recordings go (None: not recorded)."""
    checkpoint_path: Path | None = None
    checkpoint_every_s: float = 60.0
    seed: int = 0
    switching: str = "fixed"
    """Which joint a toggle reaches (``app.control.switching``): ``fixed`` or ``adaptive``."""
    history_s: float = 60.0
    """How much per-step history the dashboard can read."""
    overrun_hold_ticks: int = 5
    """Consecutive ticks over a period late after which the loop commands hold."""
    emg_calibration: Path | None = None
    """EMG calibration (``python -m app.inputs.emg``); with it the ``emg`` input source
    reads an LSL EMG stream through the paper's decoding chain."""
    emg_stream: str | None = None
    """LSL stream name (None: the first stream of type EMG)."""
    emg_toggle: str = "site"
    """``site`` (a third EMG site toggles) or ``cocontraction`` (both sites at once)."""
    assist: AssistSelection = field(default_factory=select_assist)
    """The assistance strategy of the DPCC mode (validated: :func:`select_assist`); default
    ``paper``, the reproduction. Every session the loop builds (a task change, a clinician's
    plan) starts with it; ``PATCH /api/settings {"assist": ...}`` replaces it here and in
    the running session, so a change outlives the session it was made in."""
