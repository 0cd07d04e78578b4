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
"""

from __future__ import annotations

import importlib.abc
import sys
import threading
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from importlib.machinery import ModuleSpec
from types import ModuleType

__all__ = ["without_scipy_linalg"]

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
