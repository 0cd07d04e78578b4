"""Keep ``serve`` whole: if any part dies, or a stop is asked for, the service stops, on time.

``python -m app serve`` is one process with several parts that run on their own
threads: the control loop, the viser server and the dashboard's update thread,
uvicorn (in the main thread), the session recorder, and a real arm backend's
reader thread. Any of them can die on its own (an exception, a closed socket).
Left alone, the rest looks alive: it holds the arm's port, answers ``/api/health``
and may not even stop on SIGINT (viser's start-up waits forever for a server
thread that has died). :class:`Supervisor` closes that gap:

* **Watch.** Each part is registered with a liveness check
  (:meth:`Supervisor.watch`); a daemon thread polls every ``poll_s`` (50 ms). A
  part that is not alive, or any part's thread ending with an uncaught exception
  (caught through :data:`threading.excepthook`; during start-up *any* thread's),
  is a failure: :meth:`Supervisor.fail` records a one-line reason, prints it on
  stderr, and runs the stop callbacks (``serve`` registers one that tells uvicorn
  to exit at once). The main thread then stops everything in order (the loop
  holds the arm, checkpoints, closes the recording) and exits with status 1.
* **Signals.** SIGINT/SIGTERM call :meth:`Supervisor.request_stop` (no
  exception is raised into whatever the main thread is doing); a second signal
  means "now".
* **Deadline.** Once stopping, the orderly shutdown gets ``failure_exit_s``
  (1.6 s after a failure) or ``stop_exit_s`` (8 s after a signal; 0.5 s after a
  second one). If the process is still there then, the watchdog runs the
  emergency action (``serve``: the backend's hold, the recorder closed, each
  bounded to 0.3 s) and ends the process with ``os._exit(1)``. So whatever state
  the process is in, a failure ends it within 2 s and a signal within 10 s.

Nothing here imports the web stack: the supervisor is plain threads.
"""

from __future__ import annotations

import logging
import os
import sys
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

__all__ = [
    "Part",
    "Supervisor",
    "backend_alive",
    "emergency_hold",
    "loop_alive",
    "thread_alive",
    "watch_dashboard",
    "watch_loop",
]

log = logging.getLogger(__name__)


def thread_alive(thread: threading.Thread | None, stopping: threading.Event | None = None) -> bool:
    """A part's thread is alive, or was never started, or was asked to stop (``stopping`` set).

    The last two are not failures: a backend swapped out by ``PUT /api/backend``
    sets its stop event and joins its thread; the liveness check must not read
    the short moment between the two as a death.
    """
    if thread is None or thread.ident is None or thread.is_alive():  # (ident None: not started yet)
        return True
    return stopping is not None and stopping.is_set()


@dataclass(frozen=True)
class Part:
    name: str
    """How the one-line reason names it ("control loop", "dashboard server", ...)."""
    alive: Callable[[], bool]
    """True while the part works; False once it has died (polled from the watchdog thread)."""
    thread: Callable[[], threading.Thread | None] = lambda: None
    """The part's thread, if it has one: an uncaught exception there names the cause."""


class Supervisor:
    """Watches the parts of ``serve`` and enforces the stop deadlines (see the module docstring)."""

    def __init__(self, *, poll_s: float = 0.05, failure_exit_s: float = 1.6, stop_exit_s: float = 8.0,
                 forced_stop_exit_s: float = 0.5, emergency: Callable[[], None] | None = None,
                 exit_process: Callable[[int], None] = os._exit, clock: Callable[[], float] = time.monotonic,
                 stderr: Any = None) -> None:
        self.poll_s = poll_s
        self.failure_exit_s = failure_exit_s
        self.stop_exit_s = stop_exit_s
        self.forced_stop_exit_s = forced_stop_exit_s
        self.emergency = emergency
        self._exit_process = exit_process
        self._clock = clock
        self._stderr = stderr
        self._lock = threading.RLock()  # re-entrant: the signal handler may run while the main thread holds it
        self._parts: dict[str, Part] = {}
        self._thread_errors: dict[int, str] = {}
        """id(thread) -> "ExcType: message" of the threads that died with an uncaught exception."""
        self._on_stop: list[Callable[[], None]] = []
        self.stopping = threading.Event()
        """Set once a stop is under way (failure or signal)."""
        self.failure: str | None = None
        """The first failure's one-line reason (None: no part failed)."""
        self.signals: list[int] = []
        self.deadline_s: float | None = None
        """Clock time at which the watchdog ends the process (None: not stopping)."""
        self.starting = True
        """During start-up any thread's uncaught exception is a failure (its part may not be registered yet)."""
        self.phase = "start-up"
        """What is starting (named in the reason when an unregistered thread dies meanwhile)."""
        self._done = threading.Event()
        self._keep_deadline = False
        self._watchdog: threading.Thread | None = None
        self._previous_hook: Callable[[threading.ExceptHookArgs], Any] | None = None

    # -- parts --------------------------------------------------------------------------
    def watch(self, name: str, alive: Callable[[], bool],
              thread: Callable[[], threading.Thread | None] = lambda: None) -> None:
        """Register (or replace) a part; from now on it must stay alive until the stop."""
        with self._lock:
            self._parts[name] = Part(name, alive, thread)

    def unwatch(self, name: str) -> None:
        with self._lock:
            self._parts.pop(name, None)

    @property
    def parts(self) -> tuple[str, ...]:
        with self._lock:
            return tuple(self._parts)

    def check(self) -> str | None:
        """Poll every part once; the failure reason of the first dead one (also recorded), else None."""
        if self.stopping.is_set():
            return None
        with self._lock:
            parts = list(self._parts.values())
        for part in parts:
            try:
                ok = bool(part.alive())
            except Exception as e:  # a liveness check that fails is a dead part, not a dead watchdog
                ok, why = False, f"{type(e).__name__}: {e}"
            else:
                why = ""
            if not ok:
                thread = part.thread()
                cause = self._thread_errors.get(id(thread)) if thread is not None else None
                reason = f"{part.name} died" + (f" ({cause or why})" if cause or why else " (its thread ended)")
                self.fail(reason)
                return reason
        return None

    # -- stopping -----------------------------------------------------------------------
    def on_stop(self, callback: Callable[[], None]) -> None:
        """Run ``callback`` (from whichever thread starts the stop) once a stop begins;
        at once if it has begun."""
        with self._lock:
            self._on_stop.append(callback)
            begun = self.stopping.is_set()
        if begun:
            self._run_callback(callback)

    def fail(self, reason: str) -> None:
        """A part failed: print one line, begin the stop, end the process within ``failure_exit_s``."""
        with self._lock:
            if self.failure is not None:
                return
            self.failure = reason
            first = not self.stopping.is_set()
            deadline = self._clock() + self.failure_exit_s
            self.deadline_s = deadline if self.deadline_s is None else min(self.deadline_s, deadline)
        self._print(f"error: {reason}; stopping the service (the arm holds)")
        if first:
            self._begin_stop()

    def request_stop(self, sig: int) -> None:
        """SIGINT/SIGTERM (the signal handler calls this). A second request shortens the deadline."""
        with self._lock:
            self.signals.append(sig)
            first = not self.stopping.is_set()
            window = self.stop_exit_s if len(self.signals) == 1 else self.forced_stop_exit_s
            deadline = self._clock() + window
            self.deadline_s = deadline if self.deadline_s is None else min(self.deadline_s, deadline)
        if first:
            self._begin_stop()
        else:
            self._run_callbacks()  # e.g. uvicorn's force_exit on the second signal

    def _begin_stop(self) -> None:
        self.stopping.set()
        self._run_callbacks()

    def _run_callbacks(self) -> None:
        with self._lock:
            callbacks = list(self._on_stop)
        for cb in callbacks:
            self._run_callback(cb)

    @staticmethod
    def _run_callback(cb: Callable[[], None]) -> None:
        try:
            cb()
        except Exception:
            log.exception("stop callback failed")

    @property
    def exit_code(self) -> int:
        """1 after a failure, else 0."""
        return 1 if self.failure is not None else 0

    # -- the watchdog ---------------------------------------------------------------------
    def start(self) -> None:
        """Start the watchdog thread and route uncaught thread exceptions here."""
        if self._watchdog is not None:
            return
        self._previous_hook = threading.excepthook
        threading.excepthook = self._excepthook
        self._watchdog = threading.Thread(target=self._watch, name="serve-supervisor", daemon=True)
        self._watchdog.start()

    def close(self, *, keep_deadline: bool = False) -> None:
        """The main thread has finished its shutdown: the excepthook is restored and the watchdog ends,
        unless ``keep_deadline`` and a stop has begun: then it stays until the deadline, which so
        also covers the interpreter's exit (it waits for non-daemon threads, such as AnyIO's
        workers stuck in a request), and ends the process if it is still there."""
        self._keep_deadline = keep_deadline
        self._done.set()
        if self._previous_hook is not None and threading.excepthook == self._excepthook:
            threading.excepthook = self._previous_hook

    def _excepthook(self, args: threading.ExceptHookArgs) -> None:
        thread = args.thread
        cause = f"{args.exc_type.__name__}: {args.exc_value}"
        log.debug("thread %s died", getattr(thread, "name", "?"),
                  exc_info=(args.exc_type, args.exc_value, args.exc_traceback))  # type: ignore[arg-type]
        with self._lock:
            if thread is not None:
                self._thread_errors[id(thread)] = cause
            parts = list(self._parts.values())
        name = next((p.name for p in parts if thread is not None and p.thread() is thread), None)
        if name is not None:
            self.fail(f"{name} died ({cause})")
        elif self.starting and thread is not None:
            self.fail(f"{self.phase} failed: thread {thread.name!r} died ({cause})")
        elif self._previous_hook is not None:
            self._previous_hook(args)

    def _watch(self) -> None:
        while True:
            if self._done.is_set() and (self.deadline_s is None or not self._keep_deadline):
                return
            self.check()
            deadline = self.deadline_s
            if deadline is not None and self._clock() >= deadline:
                self._force_exit()
                return
            time.sleep(self.poll_s)

    def _force_exit(self) -> None:
        what = "a failure" if self.failure is not None else "the stop signal"
        self._print(f"error: the service did not stop in time after {what}; forcing exit (the arm holds)")
        if self.emergency is not None:
            t = threading.Thread(target=self._run_callback, args=(self.emergency,), name="serve-emergency",
                                 daemon=True)
            t.start()
            t.join(timeout=0.3)
        for stream in (sys.stdout, sys.stderr):
            try:
                stream.flush()
            except Exception:
                pass
        self._exit_process(1)

    def _print(self, line: str) -> None:
        stream = self._stderr if self._stderr is not None else sys.stderr
        try:
            print(line, file=stream, flush=True)
        except Exception:
            pass


# -- the parts of serve -----------------------------------------------------------------
def loop_alive(loop: Any) -> bool:
    """The control loop's thread runs (or was asked to stop). Uses ``loop.alive`` if the loop has it."""
    if hasattr(loop, "alive"):
        return bool(loop.alive)
    return thread_alive(getattr(loop, "_thread", None), getattr(loop, "_stop", None))


def backend_alive(loop: Any) -> bool:
    """The current arm backend's reader thread runs, if it has one (brachIOplexus does; the
    simulator and the Dynamixel bus read in the loop's thread). ``backend.alive`` if it has it."""
    backend = loop.backend
    if hasattr(backend, "alive"):
        return bool(backend.alive)
    thread = getattr(backend, "_thread", None)
    stop = getattr(backend, "_stop", None)
    return thread_alive(thread if isinstance(thread, threading.Thread) else None,
                        stop if isinstance(stop, threading.Event) else None)


def _recorder_thread(loop: Any) -> threading.Thread | None:
    thread = getattr(loop.recorder, "_thread", None)
    return thread if isinstance(thread, threading.Thread) else None


def watch_loop(supervisor: Supervisor, loop: Any) -> None:
    supervisor.watch("control loop", lambda: loop_alive(loop), lambda: loop.thread)
    supervisor.watch("arm backend reader", lambda: backend_alive(loop), lambda: getattr(loop.backend, "_thread", None))
    # The recorder's thread ends normally when its session ends: only an exception there counts.
    supervisor.watch("session recorder", lambda: True, lambda: _recorder_thread(loop))


def watch_dashboard(supervisor: Supervisor, dashboard: Any) -> None:
    server = getattr(dashboard, "server", None)
    ws = getattr(server, "_websock_server", None)
    viser_thread = getattr(ws, "_server_thread", None)
    if isinstance(viser_thread, threading.Thread):
        supervisor.watch("dashboard server (viser)", viser_thread.is_alive, lambda: viser_thread)
    updates = getattr(dashboard, "_thread", None)
    if isinstance(updates, threading.Thread):
        supervisor.watch("dashboard updates", lambda: thread_alive(updates, getattr(dashboard, "_stop", None)),
                         lambda: updates)


def emergency_hold(loop: Any) -> None:
    """The supervisor's last resort when the orderly stop hangs: stop ticking, hold, close the recording."""
    loop.request_stop()
    t = loop.thread
    if t is not None and t is not threading.current_thread():
        # A tick already under way finishes first (well under a period), so the hold
        # below is the last command the arm gets.
        t.join(timeout=0.15)
    try:
        loop.backend.hold()
    finally:
        if loop.recorder is not None:
            loop.recorder.close()
