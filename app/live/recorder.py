"""Append-only, crash-tolerant session recording in a writer thread.

Per session folder:

* ``session.mcap``: the log of record. MCAP (what rosbag2 uses), written with
  chunking off and no compression, flushed every batch, so a process killed
  mid-write loses at most what was not yet flushed (measured with this writer,
  flushing after every message and killed by SIGKILL after 3,001 acknowledged
  rows: with its default 1 MiB compressed chunks 0 rows were recoverable, with
  4 KiB chunks 3,000, with chunking off all 3,001). Channel ``/steps`` carries
  one JSON message per control step; ``/events`` carries settings changes,
  toggles, task events and faults. It opens in Foxglove and the ``mcap`` CLI
  (``mcap doctor``, ``mcap recover``). Message times are wall-clock: the session
  clock's time is mapped through one (wall, clock) pair taken when the recorder
  starts, so every session of a process is stamped when it ran.
* ``steps.csv`` and ``events.jsonl``: the same, line-oriented, for downloads
  and spreadsheets. Lines are
written unbuffered-ish (flushed each batch) by a background thread fed through a
bounded queue, fsynced about once a second; a full queue drops rows and counts
them rather than stalling the control loop. After a crash every complete line
is readable; at most the last second of rows can be missing (a torn last line
is skipped by :func:`read_steps`).

The format itself (file names, columns, channels, schemas, readers) is
:mod:`app.session.recording`, shared with replay and export.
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

from app.core.clock import Clock
from app.session.recording import (
    EVENT_SCHEMA,
    EVENTS_FILE,
    EVENTS_TOPIC,
    MCAP_FILE,
    STEP_SCHEMA,
    STEPS_FILE,
    STEPS_TOPIC,
    event_line,
    read_mcap,
    read_steps,
    step_doc,
    step_header,
    step_row,
)
from app.session.session import SessionEvent, StepRecord

__all__ = ["Recorder", "step_header", "step_row", "read_steps", "read_mcap"]


class Recorder:
    """Writes step rows and events of one session to ``folder`` from a thread.

    ``clock`` is the clock the records' ``t_s`` come from (the session's). The MCAP
    ``log_time`` of a record is the wall time at which that clock read ``t_s``:
    ``wall_ns(now) + (t_s - clock.now()) * 1e9`` with both readings taken here, at
    construction. Without a clock, ``t_s`` counts from the recorder's start.
    """

    def __init__(self, folder: Path, joints: tuple[str, ...], *, clock: Clock | None = None,
                 max_queue: int = 4096, fsync_every_s: float = 1.0) -> None:
        self.folder = Path(folder)
        self.folder.mkdir(parents=True, exist_ok=True)
        self.joints = joints
        self.steps_path = self.folder / STEPS_FILE
        self.events_path = self.folder / EVENTS_FILE
        self._q: queue.Queue[tuple[str, Any] | None] = queue.Queue(maxsize=max_queue)
        self.dropped = 0
        self.written = 0
        self.fsync_every_s = fsync_every_s
        self.mcap_path = self.folder / MCAP_FILE
        self._steps = self.steps_path.open("a", newline="")
        self._events = self.events_path.open("a")
        self._mcap_file = self.mcap_path.open("wb")
        wall_ns, clock_s = time.time_ns(), (clock.now() if clock is not None else 0.0)
        self._mcap = _McapLog(self._mcap_file, wall_ns - int(round(clock_s * 1e9)))
        if self._steps.tell() == 0:
            csv.writer(self._steps).writerow(step_header(joints))
            self._steps.flush()
        self._thread = threading.Thread(target=self._run, name="recorder", daemon=True)
        self._thread.start()

    def step(self, rec: StepRecord) -> None:
        self._put(("s", rec))

    def event(self, ev: SessionEvent) -> None:
        self._put(("e", ev))

    def flush(self, timeout_s: float = 5.0) -> bool:
        """Wait until everything queued so far is written and flushed to the files
        (True), or ``timeout_s`` passed (False). For readers that need the rows now,
        e.g. a test or a download of a session that just ended."""
        if not self._thread.is_alive():
            return True
        done = threading.Event()
        try:
            self._q.put(("f", done), timeout=timeout_s)
        except queue.Full:
            return False
        return done.wait(timeout_s)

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
            flushed: list[threading.Event] = []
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
                    line = event_line(obj)
                    events.append(line)
                    self._mcap.event(obj.t_s, line)
                elif kind == "f":
                    flushed.append(obj)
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
            for done in flushed:
                done.set()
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


class _McapLog:
    """MCAP writer with chunking off and no compression (crash tolerant)."""

    def __init__(self, f: Any, epoch_ns: int) -> None:
        """``epoch_ns``: the wall time (ns since the Unix epoch) at which the session clock read 0."""
        from mcap.writer import CompressionType, Writer

        self.w = Writer(f, use_chunking=False, compression=CompressionType.NONE)
        self.w.start(profile="", library="dpcc-arm")
        s_step = self.w.register_schema("dpcc.Step", "jsonschema", json.dumps(STEP_SCHEMA).encode())
        s_ev = self.w.register_schema("dpcc.Event", "jsonschema", json.dumps(EVENT_SCHEMA).encode())
        self.ch_step = self.w.register_channel(STEPS_TOPIC, "json", s_step)
        self.ch_event = self.w.register_channel(EVENTS_TOPIC, "json", s_ev)
        self.seq = 0
        self._epoch_ns = epoch_ns

    def _ns(self, t_s: float) -> int:
        return self._epoch_ns + int(round(t_s * 1e9))

    def step(self, r: StepRecord, joints: tuple[str, ...]) -> None:
        doc = step_doc(r, joints)
        self.seq += 1
        ns = self._ns(r.t_s)
        self.w.add_message(self.ch_step, log_time=ns, data=json.dumps(doc).encode(), publish_time=ns, sequence=self.seq)

    def event(self, t_s: float, line: str) -> None:
        self.seq += 1
        ns = self._ns(t_s)
        self.w.add_message(self.ch_event, log_time=ns, data=line.encode(), publish_time=ns, sequence=self.seq)

    def finish(self) -> None:
        self.w.finish()
