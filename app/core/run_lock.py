"""One run at a time per output folder.

``python -m app experiment`` and ``compare`` write a fixed set of files into ``--out``
(default ``runs/experiment``, ``runs/compare``); with ``--json`` the printed document is
read back from there. Two runs started at once on the same folder would overwrite each
other's files and could print each other's summary.

Decision: the default folder stays fixed (people and scripts look for
``runs/experiment``), and a run holds an exclusive lock on its output folder from the
moment its options are checked until its last file is written. A second run on the same
folder is refused at once, before any simulation (exit 2, one line: give it its own
``--out``), never half-way. The lock is ``flock`` on the folder itself, so it leaves no
file behind, and the kernel drops it when the process ends however it ends (no stale
lock after a crash or kill). Where ``fcntl`` does not exist (Windows) there is no lock.
"""

from __future__ import annotations

import os
from pathlib import Path
from types import TracebackType

try:
    import fcntl
except ImportError:  # pragma: no cover - not on POSIX
    fcntl = None  # type: ignore[assignment]

__all__ = ["OutputFolderLock", "lock_output_dir"]


class OutputFolderLock:
    """The held lock on one output folder; :meth:`release` (or leaving the ``with``) frees it."""

    def __init__(self, path: Path, fd: int | None) -> None:
        self.path = path
        self._fd = fd

    def release(self) -> None:
        if self._fd is not None:
            os.close(self._fd)  # closing the descriptor drops the flock
            self._fd = None

    def __enter__(self) -> OutputFolderLock:
        return self

    def __exit__(self, et: type[BaseException] | None, e: BaseException | None, tb: TracebackType | None) -> None:
        self.release()


def lock_output_dir(path: Path | str, option: str = "--out") -> OutputFolderLock:
    """Lock the existing folder ``path`` for this run (check it with
    :func:`app.core.paths.check_output_dir` first). Raises :class:`ValueError` with the
    message to print when another run holds it."""
    path = Path(path)
    if fcntl is None:  # pragma: no cover - not on POSIX
        return OutputFolderLock(path, None)
    fd = os.open(path, os.O_RDONLY)
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        os.close(fd)
        raise ValueError(f"{option} {path}: another run is writing to this folder right now; wait for it "
                         f"to finish or give this run its own {option}") from None
    except OSError:
        os.close(fd)
        raise
    return OutputFolderLock(path, fd)
