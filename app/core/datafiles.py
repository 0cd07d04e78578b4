"""Data files chosen by name or by path: task layouts, user profiles.

A name (``maze``) is a built-in file ``<folder>/<name>.json``; anything ending in
``.json`` or naming an existing path is a file of the user's. One function reads
both, so every kind of data file is found, refused and reported the same way.
"""

from __future__ import annotations

import json
from pathlib import Path
from collections.abc import Callable
from typing import Any

__all__ = ["read_named_json"]


def read_named_json(name_or_path: str | Path, folder: Path, *, what: str,
                    unknown: Callable[[], str]) -> tuple[Path, Any]:
    """(path, parsed JSON) of a built-in name in ``folder`` or of a JSON path.

    ValueError with one line otherwise: ``no {what} file at P`` for a missing path,
    ``unknown()`` (the caller's message naming the built-ins, built only then) for an
    unknown name,
    ``{what} P is not valid JSON: ...`` for a file that does not parse.
    """
    p = Path(name_or_path)
    if p.suffix == ".json" or p.exists():
        if not p.is_file():
            raise ValueError(f"no {what} file at {p}")
    else:
        p = folder / f"{name_or_path}.json"
        if not p.is_file():
            raise ValueError(unknown())
    try:
        return p, json.loads(p.read_text())
    except json.JSONDecodeError as e:
        raise ValueError(f"{what} {p} is not valid JSON: {e}") from None
