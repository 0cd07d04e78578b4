"""Where the data folders are: ``arm_models/`` (URDFs, calibrations) and ``static/``
(the browser input page).

Both live at the top of the repository, where a lab edits them. They are the source
of the installed copy: building a wheel copies them into the package as
``app/_data/arm_models`` and ``app/_data/static`` (the ``build_py`` hook in
``setup.py``), so a wheel installed anywhere finds them next to its code. A source
checkout (an editable install, or ``python -m app`` run in the checkout) has no
``app/_data`` and reads the top-level folders themselves, so an edit there is seen at
once without reinstalling.

Every module that needs one of these folders asks here; nothing else computes a path
from ``__file__``. The environment variable ``DPCC_ARM_MODELS`` points the arm models
at another folder (a lab's own arms). pip installs packages as plain files (never
zipped), so the folders are ordinary paths that yourdfpy and Starlette can open.
"""

from __future__ import annotations

import os
from pathlib import Path

__all__ = ["DATA_FOLDERS", "arm_models_dir", "data_dir", "static_dir"]

#: The top-level folders shipped inside the package (the build hook copies these).
DATA_FOLDERS = ("arm_models", "static")

_PACKAGE_DIR = Path(__file__).resolve().parent


def data_dir(name: str) -> Path:
    """The folder ``name`` (one of :data:`DATA_FOLDERS`): the installed copy inside the
    package if there is one, else the source checkout's top-level folder."""
    if name not in DATA_FOLDERS:
        raise ValueError(f"unknown data folder {name!r}; known: {DATA_FOLDERS}")
    packaged = _PACKAGE_DIR / "_data" / name
    if packaged.is_dir():
        return packaged
    return _PACKAGE_DIR.parent / name


def arm_models_dir() -> Path:
    """The folder with one sub-folder per arm model (``DPCC_ARM_MODELS`` overrides it)."""
    override = os.environ.get("DPCC_ARM_MODELS")
    return Path(override).resolve() if override else data_dir("arm_models")


def static_dir() -> Path:
    """The browser input page (``index.html``, ``input.js``, ``style.css``)."""
    return data_dir("static")
