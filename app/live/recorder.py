"""Append-only, crash-tolerant session recording in a writer thread.

Per session folder:

* ``session.mcap``: the log of record. MCAP (what rosbag2 uses), written with
  chunking off and no compression, flushed every batch, so a process killed
  mid-write loses at most what was not yet flushed (measured with this writer,
  flushing after every message and killed by SIGKILL after 3,001 acknowledged
  rows: with its default 1 MiB compressed chunks 0 rows were recoverable, with
  4 KiB chunks 3,000, with chunking off all 3,001). Channel
  ``/steps`` carries one JSON message per control step; ``/events`` carries
  settings changes, toggles, task events and faults. It opens in Foxglove and
  the ``mcap`` CLI (``mcap doctor``, ``mcap recover``).
* ``steps.csv`` and ``events.jsonl``: the same, line-oriented, for downloads
  and spreadsheets. Lines are
written unbuffered-ish (flushed each batch) by a background thread fed through a
bounded queue, fsynced about once a second; a full queue drops rows and counts
them rather than stalling the control loop. After a crash every complete line
is readable; at most the last second of rows can be missing (a torn last line
is skipped by :func:`read_steps`).
"""

from __future__ import annotations

import csv
import io
import json
import os
import queue
import threading
import time
from pathlib import Path
from typing import Any

import numpy as np

from app.session.session import SessionEvent, StepRecord

__all__ = ["Recorder", "step_header", "step_row", "read_steps", "read_mcap"]


def step_header(joints: tuple[str, ...]) -> list[str]:
    cols = ["step", "t_s", "phase", "circuit", "attended", "signal", "toggle", "dpcc_engaged", "fault"]
    for j in joints:
        cols += [f"{j}_angle_rad", f"{j}_prediction_rad", f"{j}_command_rad_s", f"{j}_requested_rad_s",
                 f"{j}_td_error"]
    return cols


def step_row(r: StepRecord, joints: tuple[str, ...]) -> list[Any]:
    row: list[Any] = [r.step, f"{r.t_s:.4f}", r.mode, r.circuit, joints[r.attended], f"{r.signal:.4f}",
                      int(r.toggle), int(r.dpcc_engaged), r.fault or ""]
    for j in range(len(joints)):
        row += [f"{r.angles_rad[j]:.6f}", f"{r.prediction_rad[j]:.6f}", f"{r.command_rad_s[j]:.6f}",
                f"{r.requested_rad_s[j]:.6f}", f"{r.td_error[j]:.6g}"]
    return row


class Recorder:
    """Writes step rows and events of one session to ``folder`` from a thread."""

    def __init__(self, folder: Path, joints: tuple[str, ...], *, max_queue: int = 4096,
                 fsync_every_s: float = 1.0) -> None:
        self.folder = Path(folder)
        self.folder.mkdir(parents=True, exist_ok=True)
        self.joints = joints
        self.steps_path = self.folder / "steps.csv"
        self.events_path = self.folder / "events.jsonl"
        self._q: queue.Queue[tuple[str, Any] | None] = queue.Queue(maxsize=max_queue)
        self.dropped = 0
        self.written = 0
        self.fsync_every_s = fsync_every_s
        self.mcap_path = self.folder / "session.mcap"
        self._steps = self.steps_path.open("a", newline="")
        self._events = self.events_path.open("a")
        self._mcap_file = self.mcap_path.open("wb")
        self._mcap = _McapLog(self._mcap_file)
        if self._steps.tell() == 0:
            csv.writer(self._steps).writerow(step_header(joints))
            self._steps.flush()
        self._thread = threading.Thread(target=self._run, name="recorder", daemon=True)
        self._thread.start()

    def step(self, rec: StepRecord) -> None:
        self._put(("s", rec))

    def event(self, ev: SessionEvent) -> None:
        self._put(("e", ev))

    def _put(self, item: tuple[str, Any]) -> None:
        try:
            self._q.put_nowait(item)
        except queue.Full:
            self.dropped += 1

    def _run(self) -> None:
        last_sync = time.monotonic()
        buf = io.StringIO()
        w = csv.writer(buf)
        stop = False
        while not stop:
            try:
                item = self._q.get(timeout=0.2)
            except queue.Empty:
                item = ("", None)
            batch = [item]
            while True:  # drain what is there: one write + flush per batch
                try:
                    batch.append(self._q.get_nowait())
                except queue.Empty:
                    break
            events: list[str] = []
            for it in batch:
                if it is None:
                    stop = True
                    continue
                kind, obj = it
                if kind == "s":
                    w.writerow(step_row(obj, self.joints))
                    self._mcap.step(obj, self.joints)
                    self.written += 1
                elif kind == "e":
                    line = json.dumps({"kind": obj.kind, "t_s": round(obj.t_s, 4), "step": obj.step,
                                       "detail": obj.detail, "data": _jsonable(obj.data)})
                    events.append(line)
                    self._mcap.event(obj.t_s, line)
            if buf.tell():
                self._steps.write(buf.getvalue())
                self._steps.flush()
                buf.seek(0)
                buf.truncate()
            if events:
                self._events.write("\n".join(events) + "\n")
                self._events.flush()
            self._mcap_file.flush()
            now = time.monotonic()
            if now - last_sync >= self.fsync_every_s or stop:
                for f in (self._steps, self._events, self._mcap_file):
                    os.fsync(f.fileno())
                last_sync = now
        self._mcap.finish()
        self._mcap_file.flush()
        os.fsync(self._mcap_file.fileno())

    def close(self) -> None:
        """Write what is queued, fsync and close (idempotent)."""
        if self._thread.is_alive():
            self._q.put(None)
            self._thread.join(timeout=5.0)
        if not self._steps.closed:
            self._steps.close()
            self._events.close()
            self._mcap_file.close()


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


def read_steps(path: Path) -> tuple[list[str], list[list[str]]]:
    """Header and complete rows of a (possibly crash-truncated) steps.csv."""
    text = Path(path).read_text()
    lines = text.split("\n")
    if not text.endswith("\n"):
        lines = lines[:-1]  # a torn last line
    rows = list(csv.reader([ln for ln in lines if ln]))
    return rows[0], [r for r in rows[1:] if len(r) == len(rows[0])]


_STEP_SCHEMA = {
    "type": "object", "title": "dpcc.Step",
    "properties": {
        "step": {"type": "integer"}, "t_s": {"type": "number"}, "mode": {"type": "string"},
        "circuit": {"type": "integer"}, "attended": {"type": "string"}, "signal": {"type": "number"},
        "toggle": {"type": "boolean"}, "dpcc_engaged": {"type": "boolean"}, "fault": {"type": ["string", "null"]},
        "joints": {"type": "array", "items": {"type": "string"}},
        "angle_rad": {"type": "array", "items": {"type": "number"}},
        "prediction_rad": {"type": "array", "items": {"type": "number"}},
        "command_rad_s": {"type": "array", "items": {"type": "number"}},
        "requested_rad_s": {"type": "array", "items": {"type": "number"}},
        "td_error": {"type": "array", "items": {"type": "number"}},
    },
}
_EVENT_SCHEMA = {"type": "object", "title": "dpcc.Event",
                 "properties": {"kind": {"type": "string"}, "t_s": {"type": "number"}, "step": {"type": "integer"},
                                "detail": {"type": "string"}, "data": {"type": "object"}}}


class _McapLog:
    """MCAP writer with chunking off and no compression (crash tolerant)."""

    def __init__(self, f: Any) -> None:
        from mcap.writer import CompressionType, Writer

        self.w = Writer(f, use_chunking=False, compression=CompressionType.NONE)
        self.w.start(profile="", library="dpcc-arm")
        s_step = self.w.register_schema("dpcc.Step", "jsonschema", json.dumps(_STEP_SCHEMA).encode())
        s_ev = self.w.register_schema("dpcc.Event", "jsonschema", json.dumps(_EVENT_SCHEMA).encode())
        self.ch_step = self.w.register_channel("/steps", "json", s_step)
        self.ch_event = self.w.register_channel("/events", "json", s_ev)
        self.seq = 0
        self._t0 = time.time_ns()

    def _ns(self, t_s: float) -> int:
        return self._t0 + int(t_s * 1e9)

    def step(self, r: StepRecord, joints: tuple[str, ...]) -> None:
        doc = {"step": r.step, "t_s": r.t_s, "mode": r.mode, "circuit": r.circuit, "attended": joints[r.attended],
               "signal": r.signal, "toggle": bool(r.toggle), "dpcc_engaged": bool(r.dpcc_engaged), "fault": r.fault,
               "joints": list(joints), "angle_rad": r.angles_rad.tolist(), "prediction_rad": r.prediction_rad.tolist(),
               "command_rad_s": r.command_rad_s.tolist(), "requested_rad_s": r.requested_rad_s.tolist(),
               "td_error": np.asarray(r.td_error).tolist()}
        self.seq += 1
        ns = self._ns(r.t_s)
        self.w.add_message(self.ch_step, log_time=ns, data=json.dumps(doc).encode(), publish_time=ns, sequence=self.seq)

    def event(self, t_s: float, line: str) -> None:
        self.seq += 1
        ns = self._ns(t_s)
        self.w.add_message(self.ch_event, log_time=ns, data=line.encode(), publish_time=ns, sequence=self.seq)

    def finish(self) -> None:
        self.w.finish()


def read_mcap(path: Path) -> tuple[list[dict[str, Any]], list[dict[str, Any]]]:
    """Steps and events of a session log, also one cut short by a crash."""
    from mcap.stream_reader import StreamReader
    from mcap.records import Channel, Message

    steps: list[dict[str, Any]] = []
    events: list[dict[str, Any]] = []
    topics: dict[int, str] = {}
    with Path(path).open("rb") as f:
        try:
            for rec in StreamReader(f, skip_magic=False).records:
                if isinstance(rec, Channel):
                    topics[rec.id] = rec.topic
                elif isinstance(rec, Message):
                    doc = json.loads(rec.data)
                    (steps if topics.get(rec.channel_id) == "/steps" else events).append(doc)
        except Exception:  # a torn record at the end of a crashed file: keep what came before
            pass
    return steps, events
