"""Loading the compiled kernels without importing ``scipy.linalg``.

The first compiled call of a process (loading a kernel from numba's on-disk cache
included) makes numba load its whole CPU target: the implementations of every
supported numpy function. One of those modules, ``numba.np.arraymath``, probes
for a BLAS at import by importing ``scipy.linalg.cython_blas``, which imports all
of ``scipy.linalg``: about 0.15 s of CPU here, a tenth of a paper-size headless
session, for something no kernel of this project uses (they are plain loops, no
``np.dot``). The probe's only effect is on ``np.correlate`` and ``np.convolve``
in compiled code (a plain loop instead of BLAS without it); every other BLAS or
LAPACK function numba compiles checks again when it is compiled, so it still
works later in the process and then imports ``scipy.linalg`` itself.

:func:`without_scipy_linalg` makes that import fail for the calling thread while
the kernels load, only when ``scipy.linalg`` is not imported yet (when it is, the
probe costs nothing). :func:`app.learning.gvf._numba_kernels` loads the kernels
again without it if loading fails for any reason, so the worst case is the time
saved, never the kernels.

:func:`light_cache_loads` is the other half of that start: numba refreshes its
whole CPU target (imports and registers the implementations of everything it can
compile, ~0.07 s of CPU) before it looks in the on-disk cache, though a cached
kernel needs only numba's runtime (NRT) to load. The kernels of this project load
with just that; a kernel not in the cache is compiled as before (numba's compiler
refreshes the target itself), and a load that fails for any reason is done again
numba's own way.
"""

from __future__ import annotations

import importlib.abc
import sys
import threading
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from importlib.machinery import ModuleSpec
from types import ModuleType
from typing import Any

__all__ = ["light_cache_loads", "without_scipy_linalg"]

_BLOCKED = "scipy.linalg"


class _Refuse(importlib.abc.MetaPathFinder):
    """Refuses ``scipy.linalg`` to one thread (the others import as usual)."""

    def __init__(self, thread_id: int) -> None:
        self.thread_id = thread_id

    def find_spec(self, fullname: str, path: Sequence[str] | None,
                  target: ModuleType | None = None) -> ModuleSpec | None:
        if fullname == _BLOCKED and threading.get_ident() == self.thread_id:
            raise ModuleNotFoundError(f"{_BLOCKED} not imported while the kernels load", name=fullname)
        return None


@contextmanager
def without_scipy_linalg() -> Iterator[None]:
    """Within the block, ``import scipy.linalg`` fails in this thread (if not imported yet)."""
    if _BLOCKED in sys.modules:
        yield
        return
    finder = _Refuse(threading.get_ident())
    sys.meta_path.insert(0, finder)
    try:
        yield
    finally:
        sys.meta_path.remove(finder)


def light_cache_loads(namespace: dict[str, Any]) -> None:
    """Make every compiled kernel (numba dispatcher) in ``namespace`` (a kernel
    module's ``globals()``) load from numba's cache after initialising only the
    runtime instead of the whole CPU target (see the module's docstring). Kernels
    without a cache, or a numba without these internals, are left as they are."""
    try:
        from numba.core.dispatcher import Dispatcher
        from numba.core.runtime import rtsys
    except ImportError:
        return
    for obj in list(namespace.values()):
        cache = getattr(obj, "_cache", None) if isinstance(obj, Dispatcher) else None
        full = getattr(cache, "load_overload", None)
        inner = getattr(cache, "_load_overload", None)
        guard = getattr(cache, "_guard_against_spurious_io_errors", None)
        if cache is None or full is None or inner is None or guard is None:
            continue

        def load_overload(sig: Any, target_context: Any, full: Any = full, inner: Any = inner,
                          guard: Any = guard) -> Any:
            # numba's Cache.load_overload without target_context.refresh(), of which a
            # cached kernel needs only the runtime (what refresh() initialises first).
            try:
                rtsys.initialize(target_context)
                with guard():
                    return inner(sig, target_context)
            except Exception:
                return full(sig, target_context)  # numba's own way (refresh, then load)

        cache.load_overload = load_overload
