"""``Supervisor`` on its own: dead parts, thread exceptions, stop requests, the forced exit.

The process exit is replaced by a recorder, so nothing here ends the test run.
"""

from __future__ import annotations

import io
import threading
from collections.abc import Callable

from app.live.supervisor import Supervisor, thread_alive
from tests.waiting import poll_until


def _until(predicate: Callable[[], bool], timeout_s: float = 5.0) -> bool:
    return poll_until(predicate, timeout_s)


def _supervisor(**kw: object) -> tuple[Supervisor, list[int], io.StringIO]:
    exits: list[int] = []
    err = io.StringIO()
    sup = Supervisor(exit_process=exits.append, stderr=err, poll_s=0.01, **kw)  # type: ignore[arg-type]
    return sup, exits, err


def test_thread_alive() -> None:
    stop = threading.Event()
    t = threading.Thread(target=lambda: None)
    assert thread_alive(None) and thread_alive(t)  # never started: not a death
    t.start()
    t.join()
    assert not thread_alive(t) and not thread_alive(t, stop)
    stop.set()
    assert thread_alive(t, stop)  # asked to stop: ending is expected


def test_a_dead_part_is_a_failure_named_once_and_stops_everything() -> None:
    sup, exits, err = _supervisor()
    alive = {"loop": True}
    stopped: list[str] = []
    sup.on_stop(lambda: stopped.append("uvicorn"))
    sup.watch("control loop", lambda: alive["loop"])
    sup.watch("dashboard", lambda: True)
    assert sup.check() is None and not sup.stopping.is_set()
    alive["loop"] = False
    assert sup.check() == "control loop died (its thread ended)"
    assert sup.stopping.is_set() and sup.exit_code == 1 and stopped == ["uvicorn"]
    assert sup.check() is None  # once stopping, nothing more is reported
    assert err.getvalue().count("\n") == 1 and err.getvalue().startswith("error: control loop died")
    assert exits == []  # the watchdog is not running: nobody forces the exit


def test_a_part_threads_exception_names_the_cause() -> None:
    sup, exits, err = _supervisor()
    sup.start()
    try:
        def boom() -> None:
            raise RuntimeError("reader socket gone")

        t = threading.Thread(target=boom, name="brachioplexus-rx")
        sup.watch("arm backend reader", lambda: thread_alive(t), lambda: t)
        sup.starting = False
        t.start()
        t.join()
        assert _until(lambda: sup.failure is not None)
        assert sup.failure == "arm backend reader died (RuntimeError: reader socket gone)"
    finally:
        sup.close()
    assert threading.excepthook is not sup._excepthook  # restored


def test_after_start_up_a_stray_threads_exception_is_not_fatal() -> None:
    seen: list[str] = []
    previous = threading.excepthook
    threading.excepthook = lambda args: seen.append(str(args.exc_value))
    try:
        sup, exits, err = _supervisor()
        sup.start()
        sup.starting = False
        t = threading.Thread(target=lambda: 1 / 0, name="some-worker")
        t.start()
        t.join()
        assert sup.failure is None and seen == ["division by zero"]  # handed to the previous hook
        sup.close()
    finally:
        threading.excepthook = previous


def test_during_start_up_any_threads_exception_is_fatal() -> None:
    previous = threading.excepthook
    try:
        sup, exits, err = _supervisor()
        sup.start()
        sup.phase = "the dashboard's start-up (viser)"
        t = threading.Thread(target=lambda: 1 / 0, name="viser-server")
        t.start()
        t.join()
        assert sup.failure == ("the dashboard's start-up (viser) failed: thread 'viser-server' died "
                               "(ZeroDivisionError: division by zero)")
        sup.close()
    finally:
        threading.excepthook = previous


def test_a_stop_that_hangs_is_forced_after_the_deadline_with_the_emergency_hold() -> None:
    held: list[bool] = []
    sup, exits, err = _supervisor(failure_exit_s=0.1, emergency=lambda: held.append(True))
    sup.start()
    try:
        sup.fail("control loop died")
        assert _until(lambda: exits == [1])
        assert held == [True]
        assert "did not stop in time after a failure" in err.getvalue()
    finally:
        sup.close()


def test_a_second_signal_shortens_the_deadline_and_repeats_the_callbacks() -> None:
    clock = [100.0]
    sup, exits, err = _supervisor(stop_exit_s=8.0, forced_stop_exit_s=0.5, clock=lambda: clock[0])
    calls: list[int] = []
    sup.on_stop(lambda: calls.append(len(sup.signals)))
    sup.request_stop(2)
    assert sup.deadline_s == 108.0 and sup.exit_code == 0 and calls == [1]
    clock[0] = 101.0
    sup.request_stop(15)
    assert sup.deadline_s == 101.5 and calls == [1, 2]


def test_a_closed_supervisor_never_forces_an_exit() -> None:
    sup, exits, err = _supervisor(stop_exit_s=0.05)
    sup.start()
    sup.request_stop(15)
    sup.close()  # the main thread finished its shutdown in time
    assert sup._watchdog is not None
    sup._watchdog.join(timeout=5.0)
    assert not sup._watchdog.is_alive() and exits == []  # the watchdog went quietly


def test_a_kept_deadline_also_covers_what_happens_after_close() -> None:
    """run_serve returns and the interpreter's exit then hangs (a non-daemon thread): still ended."""
    sup, exits, err = _supervisor(stop_exit_s=0.05)
    sup.start()
    sup.request_stop(15)
    sup.close(keep_deadline=True)
    assert _until(lambda: exits == [1])
    assert "did not stop in time after the stop signal" in err.getvalue()
