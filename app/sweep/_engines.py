"""Where cells run: a process pool on this machine, or Ray (a local instance or a cluster).

Both engines have the same small interface: ``slots`` (how many cells run at once),
``submit(config) -> handle``, ``wait(handles, timeout_s)`` (the handles that finished,
each with its outcome or the exception it raised), ``cancel()`` (stop running cells at
once) and ``close()``. The driver (:mod:`app.sweep._runner`) submits at most ``slots``
cells at a time, so "running" is exact and an interrupted sweep has nothing queued.

- ``local``: a process pool in a ``forkserver`` context (``spawn`` where there is no
  forkserver): fresh interpreters, no state inherited from the driver; workers ignore
  Ctrl-C (the driver handles it and terminates them).
- ``ray``: each cell a Ray task (``num_cpus=1``). Without ``address`` a local Ray instance
  is started with ``num_cpus = workers`` (and stopped at the end); with ``address`` the
  sweep joins that cluster, whose nodes must have the same ``dpcc-arm`` installed. If Ray
  is already initialised in this process (e.g. by a test), that instance is used and left
  running.
"""

from __future__ import annotations

import logging
import multiprocessing
import os
import signal
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from pathlib import Path
from typing import Any, Protocol

from app.experiment.runner import ExperimentConfig
from app.sweep._cell import run_cell

__all__ = ["Engine", "LocalEngine", "RayEngine", "make_engine", "EngineError", "start_local_ray"]

Outcome = tuple[dict[str, Any] | None, BaseException | None]


class EngineError(RuntimeError):
    """The engine cannot start (missing Ray, bad address)."""


class Engine(Protocol):
    name: str
    slots: int

    def submit(self, cfg: ExperimentConfig) -> Any: ...
    def wait(self, handles: list[Any], timeout_s: float) -> list[tuple[Any, Outcome]]: ...
    def cancel(self) -> None: ...
    def close(self) -> None: ...


def _ignore_sigint() -> None:
    signal.signal(signal.SIGINT, signal.SIG_IGN)


class LocalEngine:
    """A pool of ``workers`` processes on this machine (:class:`~concurrent.futures.ProcessPoolExecutor`).

    A worker that dies (e.g. killed for memory) fails the cells in flight with
    ``BrokenProcessPool`` instead of hanging the sweep; they are reported and a rerun retries them.
    """

    name = "local"

    def __init__(self, workers: int | None = None) -> None:
        self.slots = max(1, workers or os.cpu_count() or 1)
        methods = multiprocessing.get_all_start_methods()
        ctx = multiprocessing.get_context("forkserver" if "forkserver" in methods else "spawn")
        self._pool = ProcessPoolExecutor(self.slots, mp_context=ctx, initializer=_ignore_sigint)

    def submit(self, cfg: ExperimentConfig) -> Future[dict[str, Any]]:
        return self._pool.submit(run_cell, cfg)

    def wait(self, handles: list[Any], timeout_s: float) -> list[tuple[Any, Outcome]]:
        done, _ = wait(handles, timeout=timeout_s, return_when=FIRST_COMPLETED)
        out: list[tuple[Any, Outcome]] = []
        for f in done:
            error = f.exception()
            out.append((f, (None, error) if error is not None else (f.result(), None)))
        return out

    def cancel(self) -> None:
        """Stop the running cells now (workers ignore SIGINT, so the driver ends them)."""
        terminate = getattr(self._pool, "terminate_workers", None)  # Python >= 3.14
        if terminate is not None:
            terminate()
            return
        for proc in list(getattr(self._pool, "_processes", {}).values()):
            proc.terminate()
        self._pool.shutdown(wait=True, cancel_futures=True)

    def close(self) -> None:
        self._pool.shutdown(wait=True, cancel_futures=True)


def start_local_ray(num_cpus: int) -> None:
    """Start a local Ray instance whose workers import this very checkout of ``app``.

    The workers inherit PYTHONPATH from this process, so the checkout's root goes first;
    the object store is kept small (a cell's result is a few kB).
    """
    import ray

    root = str(Path(__file__).resolve().parents[2])
    os.environ["PYTHONPATH"] = os.pathsep.join(p for p in (root, os.environ.get("PYTHONPATH")) if p)
    ray.init(num_cpus=num_cpus, include_dashboard=False, object_store_memory=128 * 1024 * 1024,
             logging_level=logging.WARNING)


class RayEngine:
    """Cells as Ray tasks on a local instance (started here) or a cluster (``address``)."""

    name = "ray"

    def __init__(self, workers: int | None = None, address: str | None = None) -> None:
        try:
            import ray
        except ImportError:
            raise EngineError("--engine ray needs Ray: pip install -e '.[sweep]'") from None
        self._ray = ray
        self._owned = False
        if not ray.is_initialized():
            if address is None:
                start_local_ray(workers or os.cpu_count() or 1)
            else:
                try:
                    ray.init(address=address, logging_level=logging.WARNING)
                except (ConnectionError, ValueError, RuntimeError) as e:
                    raise EngineError(f"cannot join the Ray cluster at {address!r}: {e}") from None
            self._owned = True
        cpus = int(ray.cluster_resources().get("CPU", 1))
        self.slots = max(1, min(workers, cpus) if workers else cpus)
        self._remote = ray.remote(num_cpus=1, max_retries=0)(run_cell)
        self._refs: dict[Any, Any] = {}

    def submit(self, cfg: ExperimentConfig) -> Any:
        ref = self._remote.remote(cfg)
        self._refs[ref] = ref
        return ref

    def wait(self, handles: list[Any], timeout_s: float) -> list[tuple[Any, Outcome]]:
        if not handles:
            return []
        ready, _ = self._ray.wait(handles, num_returns=1, timeout=timeout_s)
        if ready:
            ready, _ = self._ray.wait(handles, num_returns=len(handles), timeout=0)
        out: list[tuple[Any, Outcome]] = []
        for ref in ready:
            self._refs.pop(ref, None)
            try:
                out.append((ref, (self._ray.get(ref), None)))
            except Exception as e:  # the cell's own exception, wrapped by Ray
                cause = getattr(e, "cause", None)
                out.append((ref, (None, cause if isinstance(cause, BaseException) else e)))
        return out

    def cancel(self) -> None:
        for ref in list(self._refs):
            try:
                self._ray.cancel(ref, force=True)
            except Exception:  # already finished or gone: nothing to stop
                pass
        self._refs.clear()

    def close(self) -> None:
        if self._owned:
            self._ray.shutdown()


def make_engine(name: str, *, workers: int | None = None, address: str | None = None) -> Engine:
    """The engine called ``name`` (``local`` | ``ray``)."""
    if name == "local":
        if address is not None:
            raise EngineError("--address is for --engine ray")
        return LocalEngine(workers)
    if name == "ray":
        return RayEngine(workers, address)
    raise EngineError(f"unknown engine {name!r}; known: local, ray")
