"""The session recording format: one module that writers and readers share.

A recorded session is a folder holding

* ``session.mcap``: the log of record (MCAP, the container rosbag2 uses). Channel
  :data:`STEPS_TOPIC` carries one JSON message per control step (schema
  :data:`STEP_SCHEMA`), channel :data:`EVENTS_TOPIC` one per settings change, toggle,
  task event or fault (schema :data:`EVENT_SCHEMA`). A message's ``log_time`` and
  ``publish_time`` are wall-clock nanoseconds since the Unix epoch of the moment the
  step ran (what Foxglove shows on its timeline); ``t_s`` inside it is the session
  clock's time.
* ``steps.csv``: the same steps as CSV rows (:func:`step_header`, :func:`step_row`),
  with the column names the headless experiment writes too.
* ``events.jsonl``: the same events, one JSON object a line (:func:`event_line`).

The live recorder (:mod:`app.live.recorder`) writes these; replay and export
(:mod:`app.experiment.replay`) read them with :func:`read_mcap`, :func:`read_steps`
and :func:`mcap_columns`. Both readers tolerate a file cut short by a crash.
"""

from __future__ import annotations

import csv
import json
from pathlib import Path
from typing import Any

import numpy as np

from app.session.session import SessionEvent, StepRecord

__all__ = [
    "MCAP_FILE", "STEPS_FILE", "EVENTS_FILE", "STEPS_TOPIC", "EVENTS_TOPIC", "STEP_SCHEMA", "EVENT_SCHEMA",
    "STEP_SCALARS", "JOINT_SERIES", "step_header", "step_row", "step_doc", "event_doc", "event_line",
    "read_steps", "read_mcap", "mcap_columns",
]

MCAP_FILE = "session.mcap"
STEPS_FILE = "steps.csv"
EVENTS_FILE = "events.jsonl"
STEPS_TOPIC = "/steps"
EVENTS_TOPIC = "/events"

STEP_SCALARS: tuple[str, ...] = ("step", "t_s", "phase", "circuit", "attended", "signal", "toggle",
                                 "dpcc_engaged", "fault")
"""Per-step columns, in the order of ``steps.csv`` (``phase`` is the MCAP message's ``mode``)."""

JOINT_SERIES: dict[str, str] = {
    "angle_rad": "angle_rad", "prediction_rad": "prediction_rad", "command_rad_s": "command_rad_s",
    "requested_rad_s": "requested_rad_s", "td_error": "td_error",
}
"""Per-joint series: MCAP array key -> ``steps.csv`` column suffix (``<joint>_<suffix>``)."""

STEP_SCHEMA: dict[str, Any] = {
    "type": "object", "title": "dpcc.Step",
    "properties": {
        "step": {"type": "integer"}, "t_s": {"type": "number"}, "mode": {"type": "string"},
        "circuit": {"type": "integer"}, "attended": {"type": "string"}, "signal": {"type": "number"},
        "toggle": {"type": "boolean"}, "dpcc_engaged": {"type": "boolean"}, "fault": {"type": ["string", "null"]},
        "joints": {"type": "array", "items": {"type": "string"}},
        **{key: {"type": "array", "items": {"type": "number"}} for key in JOINT_SERIES},
    },
}
EVENT_SCHEMA: dict[str, Any] = {
    "type": "object", "title": "dpcc.Event",
    "properties": {"kind": {"type": "string"}, "t_s": {"type": "number"}, "step": {"type": "integer"},
                   "detail": {"type": "string"}, "data": {"type": "object"}},
}


def step_header(joints: tuple[str, ...]) -> list[str]:
    """The ``steps.csv`` header for a session over ``joints``."""
    cols = list(STEP_SCALARS)
    for j in joints:
        cols += [f"{j}_{suffix}" for suffix in JOINT_SERIES.values()]
    return cols


def step_row(r: StepRecord, joints: tuple[str, ...]) -> list[Any]:
    """One ``steps.csv`` row (fixed decimals: angles to the micro-radian)."""
    row: list[Any] = [r.step, f"{r.t_s:.4f}", r.mode, r.circuit, joints[r.attended], f"{r.signal:.4f}",
                      int(r.toggle), int(r.dpcc_engaged), r.fault or ""]
    for j in range(len(joints)):
        row += [f"{r.angles_rad[j]:.6f}", f"{r.prediction_rad[j]:.6f}", f"{r.command_rad_s[j]:.6f}",
                f"{r.requested_rad_s[j]:.6f}", f"{r.td_error[j]:.6g}"]
    return row


def step_doc(r: StepRecord, joints: tuple[str, ...]) -> dict[str, Any]:
    """One :data:`STEPS_TOPIC` message (follows :data:`STEP_SCHEMA`)."""
    return {"step": r.step, "t_s": r.t_s, "mode": r.mode, "circuit": r.circuit, "attended": joints[r.attended],
            "signal": r.signal, "toggle": bool(r.toggle), "dpcc_engaged": bool(r.dpcc_engaged), "fault": r.fault,
            "joints": list(joints), "angle_rad": r.angles_rad.tolist(), "prediction_rad": r.prediction_rad.tolist(),
            "command_rad_s": r.command_rad_s.tolist(), "requested_rad_s": r.requested_rad_s.tolist(),
            "td_error": np.asarray(r.td_error).tolist()}


def _jsonable(d: dict[str, Any]) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for k, v in d.items():
        if isinstance(v, np.ndarray):
            out[k] = v.tolist()
        elif isinstance(v, (np.floating, np.integer)):
            out[k] = v.item()
        else:
            out[k] = v
    return out


def event_doc(ev: SessionEvent) -> dict[str, Any]:
    """One :data:`EVENTS_TOPIC` message and ``events.jsonl`` line (follows :data:`EVENT_SCHEMA`)."""
    return {"kind": ev.kind, "t_s": round(ev.t_s, 4), "step": ev.step, "detail": ev.detail,
            "data": _jsonable(ev.data)}


def event_line(ev: SessionEvent) -> str:
    return json.dumps(event_doc(ev))


def read_steps(path: Path) -> tuple[list[str], list[list[str]]]:
    """Header and complete rows of a (possibly crash-truncated) steps.csv."""
    text = Path(path).read_text()
    lines = text.split("\n")
    if not text.endswith("\n"):
        lines = lines[:-1]  # a torn last line
    rows = list(csv.reader([ln for ln in lines if ln]))
    return rows[0], [r for r in rows[1:] if len(r) == len(rows[0])]


def read_mcap(path: Path, *, log_times: bool = False) -> Any:
    """Steps and events of a session log, also one cut short by a crash.

    Returns ``(steps, events)``, lists of message documents; with ``log_times=True``
    ``(steps, events, step_log_times_ns, event_log_times_ns)``.
    """
    from mcap.records import Channel, Message
    from mcap.stream_reader import StreamReader

    steps: list[dict[str, Any]] = []
    events: list[dict[str, Any]] = []
    t_steps: list[int] = []
    t_events: list[int] = []
    topics: dict[int, str] = {}
    with Path(path).open("rb") as f:
        try:
            for rec in StreamReader(f, skip_magic=False).records:
                if isinstance(rec, Channel):
                    topics[rec.id] = rec.topic
                elif isinstance(rec, Message):
                    doc = json.loads(rec.data)
                    is_step = topics.get(rec.channel_id) == STEPS_TOPIC
                    (steps if is_step else events).append(doc)
                    (t_steps if is_step else t_events).append(rec.log_time)
        except Exception:  # a torn record at the end of a crashed file: keep what came before
            pass
    if log_times:
        return steps, events, t_steps, t_events
    return steps, events


def mcap_columns(steps: list[dict[str, Any]]) -> tuple[list[str], dict[str, np.ndarray]]:
    """The joints and the ``steps.csv`` columns of a list of :data:`STEPS_TOPIC` messages."""
    joints: list[str] = steps[0]["joints"]
    cols: dict[str, np.ndarray] = {
        name: np.array([s["mode" if name == "phase" else name] for s in steps])
        for name in STEP_SCALARS if name != "fault"}
    for key, suffix in JOINT_SERIES.items():
        arr = np.array([s[key] for s in steps], dtype=np.float64)
        for j, name in enumerate(joints):
            cols[f"{name}_{suffix}"] = arr[:, j]
    return joints, cols
