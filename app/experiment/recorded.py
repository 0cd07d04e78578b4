"""A recorded live session read back for a report: steps, circuits and the settings timeline.

A session folder (``runs/sessions/<session>/``, format :mod:`app.session.recording`)
holds the steps and the events. From the events come

* the circuits: each ``task`` event ``circuit_done`` carries the circuit's Table-I
  measures (:class:`app.tasks.CircuitResult`);
* the settings timeline: the ``settings`` event ``start`` (written by the live loop
  when a recording begins: the task and every control and learner setting), then
  each change (``update`` from the API or dashboard, ``auto: mode=dpcc`` when the
  loop switches after the training circuits). Other settings events (a protocol's
  start or end, an EMG calibration) are kept in the timeline but set nothing.
  :func:`settings_at` gives the settings in force at any time.

Recordings made before the ``start`` event existed name no task: :func:`read_recorded`
then refuses them with a clear message rather than guess the geometry.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from app.session.recording import EVENTS_FILE, MCAP_FILE, STEPS_FILE, mcap_columns, read_mcap, read_steps
from app.tasks import CircuitResult

__all__ = ["RecordedSession", "SettingsChange", "circuit_settings", "read_recorded", "settings_at"]

_NOT_SETTINGS = {"after_circuits"}
"""Keys of settings events that describe the change, not a setting."""


@dataclass(frozen=True)
class SettingsChange:
    """One entry of the settings timeline."""

    t_s: float
    step: int
    detail: str
    """``start``, ``update`` or ``auto: mode=dpcc``."""
    changes: dict[str, Any]
    """The settings this event set (all of them for ``start``)."""
    state: dict[str, Any]
    """Every known setting after this event."""
    sets: bool = True
    """False for a settings event that sets nothing (a protocol's start or end, an EMG
    calibration): ``changes`` is then its data, shown, not applied."""


@dataclass
class RecordedSession:
    """What :func:`read_recorded` returns."""

    folder: Path
    source: Path
    """The file the steps came from: steps.csv (with events.jsonl) when present, else session.mcap."""
    joints: tuple[str, ...]
    columns: dict[str, np.ndarray]
    """The per-step log with the ``steps.csv`` column names."""
    events: list[dict[str, Any]]
    circuits: list[CircuitResult]
    timeline: list[SettingsChange]
    task: str | None
    """The task's name from the ``start`` event (None: not recorded)."""
    rate_hz: float
    notes: list[str] = field(default_factory=list)


def _read_events_jsonl(path: Path) -> list[dict[str, Any]]:
    out: list[dict[str, Any]] = []
    if not path.is_file():
        return out
    for line in path.read_text().splitlines():
        try:
            out.append(json.loads(line))
        except json.JSONDecodeError:  # a torn last line after a crash
            continue
    return out


def _csv_columns(path: Path) -> tuple[tuple[str, ...], dict[str, np.ndarray]]:
    header, rows = read_steps(path)
    joints = tuple(h[: -len("_angle_rad")] for h in header if h.endswith("_angle_rad"))
    cols: dict[str, np.ndarray] = {}
    columns = list(zip(*rows, strict=True)) if rows else [() for _ in header]
    for h, v in zip(header, columns, strict=True):
        try:
            cols[h] = np.array(list(map(float, v)), dtype=np.float64)
        except ValueError:  # a text column (phase, attended, fault)
            cols[h] = np.array(v, dtype=str)
    return joints, cols


def _sets_settings(detail: str) -> bool:
    """Settings events that change settings (others, e.g. a protocol's start and end or an
    EMG calibration, are shown in the timeline but set nothing)."""
    return detail in ("start", "update") or detail.startswith("auto:")


def _timeline(events: list[dict[str, Any]]) -> list[SettingsChange]:
    state: dict[str, Any] = {}
    out: list[SettingsChange] = []
    for ev in events:
        if ev.get("kind") != "settings":
            continue
        detail = str(ev.get("detail", ""))
        data = ev.get("data") or {}
        sets = _sets_settings(detail)
        changes = {k: v for k, v in data.items() if k not in _NOT_SETTINGS} if sets else dict(data)
        if detail == "start":
            state = {}
        if sets:
            state = {**state, **changes}
        out.append(SettingsChange(float(ev["t_s"]), int(ev.get("step", 0)), detail, changes, dict(state), sets))
    return out


def settings_at(timeline: list[SettingsChange], t_s: float) -> dict[str, Any]:
    """The settings in force at session time ``t_s`` (empty before the first event)."""
    state: dict[str, Any] = {}
    for ch in timeline:
        if ch.t_s > t_s:
            break
        state = ch.state
    return state


def circuit_settings(rec: RecordedSession) -> list[tuple[dict[str, Any], list[str]]]:
    """Per recorded circuit: the settings it ran with and the names of those changed during it.

    A circuit's settings are those in force at its first step. A circuit starts in the tick
    that ends the one before, so a change made right after that tick (the automatic switch
    to DPCC, a change between circuits) counts for the new circuit.
    """
    settle_s = 1.0 / rec.rate_hz + 1e-6
    out = []
    for c in rec.circuits:
        first_s = c.t_start_s + settle_s
        during = sorted({k for ch in rec.timeline if ch.sets and first_s < ch.t_s <= c.t_end_s for k in ch.changes})
        out.append((settings_at(rec.timeline, first_s), during))
    return out


def read_recorded(folder: Path) -> RecordedSession:
    """Read a session folder; ValueError (one clear line) if it is not one or names no task."""
    folder = Path(folder)
    if not folder.is_dir():
        raise ValueError(f"no such session folder: {folder}")
    mcap, csv_path, events_path = folder / MCAP_FILE, folder / STEPS_FILE, folder / EVENTS_FILE
    if csv_path.is_file() and events_path.is_file():
        # The same rows as the MCAP (written in the same batches), parsed ~5x faster than its
        # JSON messages; angles and predictions to 1 micro-radian.
        joints, cols = _csv_columns(csv_path)
        events, source = _read_events_jsonl(events_path), csv_path
    elif mcap.is_file():
        steps, events = read_mcap(mcap)
        joints_list, mcols = mcap_columns(steps) if steps else ([], {})
        joints, cols, source = tuple(joints_list), dict(mcols), mcap
    else:
        raise ValueError(f"{folder} is not a recorded session (no {STEPS_FILE} and {EVENTS_FILE}, "
                         f"or {MCAP_FILE})")
    if not len(cols.get("t_s", ())):
        raise ValueError(f"{source} holds no steps")
    circuits = [CircuitResult(**{k: ev["data"][k] for k in CircuitResult.__dataclass_fields__ if k in ev["data"]})
                for ev in events
                if ev.get("kind") == "task" and ev.get("detail") == "circuit_done"]
    timeline = _timeline(events)
    start = next((ch.state for ch in timeline if ch.detail == "start"), {})
    task = start.get("task")
    if task is None:
        raise ValueError(f"{folder}: the recording names no task (recorded before sessions logged their "
                         "settings at the start); a report needs the task's geometry")
    t = cols["t_s"] = np.asarray(cols["t_s"], dtype=np.float64)
    rate = float(start.get("rate_hz") or (1.0 / float(np.median(np.diff(t))) if len(t) > 1 else 30.0))
    cols["dpcc_engaged"] = np.asarray(cols["dpcc_engaged"]).astype(bool) if "dpcc_engaged" in cols else \
        np.zeros(len(t), dtype=bool)
    return RecordedSession(folder=folder, source=source, joints=joints, columns=cols, events=events,
                           circuits=circuits, timeline=timeline, task=str(task), rate_hz=rate)
