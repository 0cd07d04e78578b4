"""Output paths checked before any work starts.

A command that writes (``experiment --out``, ``report --out``, ``replay --out``,
``export --out``, ``serve --record-dir`` / ``--checkpoint``) calls one of these
first. Each returns ``None`` when the path can be written, or one line saying why
not (the caller prints it and exits 2), so a run of minutes never ends in a raw
``NotADirectoryError`` after the work is done.

The check is empirical, not ``os.access`` (which says yes to root on a read-only
file system): the folder is created (as the command would create it anyway) and a
probe file is written in it and removed. Folders created only for a check that then
fails are removed again.
"""

from __future__ import annotations

import os
import tempfile
from pathlib import Path

__all__ = ["check_output_dir", "check_output_file"]


def _created_dirs(path: Path) -> list[Path]:
    """The missing folders ``mkdir(parents=True)`` would create for ``path``, deepest first."""
    missing: list[Path] = []
    p = path
    while not p.exists() and p != p.parent:
        missing.append(p)
        p = p.parent
    return missing


def _reason(e: OSError) -> str:
    return e.strerror or type(e).__name__


def check_output_dir(path: Path | str, option: str = "--out") -> str | None:
    """Why folder ``path`` cannot be created and written (None: it can; it then exists)."""
    path = Path(path)
    if path.exists() and not path.is_dir():
        return f"{option} {path}: {path} is not a folder"
    missing = _created_dirs(path)
    base = missing[-1].parent if missing else path
    if not base.is_dir():
        return f"{option} {path}: {base} is not a folder"
    try:
        path.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        _remove(missing)
        return f"{option} {path}: cannot create the folder ({_reason(e)})"
    try:
        fd, probe = tempfile.mkstemp(prefix=".write-check-", dir=path)
        os.close(fd)
        os.unlink(probe)
    except OSError as e:
        _remove(missing)
        return f"{option} {path}: the folder is not writable ({_reason(e)})"
    return None


def check_output_file(path: Path | str, option: str = "--out") -> str | None:
    """Why file ``path`` cannot be written (None: it can; its folder then exists).

    An existing file is not touched (it is replaced by the command, not here).
    """
    path = Path(path)
    if path.is_dir():
        return f"{option} {path}: is a folder, not a file"
    problem = check_output_dir(path.parent, option)
    if problem is not None:
        return problem.replace(f"{option} {path.parent}:", f"{option} {path}:", 1)
    if path.exists() and not os.access(path, os.W_OK):
        return f"{option} {path}: the file is not writable"
    return None


def _remove(created: list[Path]) -> None:
    for p in created:  # deepest first
        try:
            p.rmdir()
        except OSError:
            pass
