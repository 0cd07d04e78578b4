"""The switching strategies' names (no numpy: the command lines build their parsers from it).

What each does: :mod:`app.control.switching`.
"""

from __future__ import annotations

__all__ = ["SWITCHINGS", "check_switching"]

SWITCHINGS: dict[str, str] = {
    "fixed": "the task's joints in their cyclic order (the paper's toggle)",
    "adaptive": "joints offered in the order of a learned prediction of their upcoming use, the one just left last",
}
"""The strategies by name, with one line each (for the CLI help and error messages)."""


def check_switching(name: str) -> str:
    """``name`` if it is a switching strategy; ValueError with the choices otherwise."""
    if name not in SWITCHINGS:
        raise ValueError(f"unknown switching {name!r}; choose one of {sorted(SWITCHINGS)}")
    return name
