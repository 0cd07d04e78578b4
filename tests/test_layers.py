"""Imports run only downward: no module of a lower layer imports a higher one.

Layers, lowest first (README "How it is built"):

0. ``core``: clocks, the settings field-table format, shared types, output-path checks;
   ``resources``: where the data folders are; both import nothing of the project;
1. ``learning``, ``control``, ``tasks``, ``arms``: the domain; each imports only ``core``;
2. ``inputs``, ``emulators``: users and devices, built on the domain;
3. ``session``: the one step, checkpoints, the recording format;
4. ``experiment``: headless runs, replay and export;
5. ``sweep``: many experiments over a grid of settings, beside ``live`` (neither imports the other);
5. ``live``: the real-time loop, API, dashboard, serve;
6. ``cli`` and ``__main__``.

``import app`` (the empty package root, e.g. for its folder) is allowed everywhere.

Every import counts, also ones inside functions (a lazy import is still a dependency)
and ones under ``if TYPE_CHECKING``.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

APP = Path(__file__).resolve().parent.parent / "app"

LAYER = {
    "core": 0, "resources": 0,
    "learning": 1, "control": 1, "tasks": 1, "arms": 1,
    "inputs": 2, "emulators": 2,
    "session": 3,
    "experiment": 4,
    "sweep": 5,
    "live": 5,
    "cli": 6, "__main__": 6,
    "__init__": 0,  # the package root (app/__init__.py): empty, imported for its location
}


def _package(path: Path) -> str:
    rel = path.relative_to(APP).parts
    return rel[0] if len(rel) > 1 else rel[0].removesuffix(".py")


def _imports(path: Path) -> list[tuple[int, str]]:
    """(line, imported app package) for every import of ``app.<package>`` in ``path``."""
    out = []
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        names: list[str] = []
        if isinstance(node, ast.Import):
            names = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:  # relative: resolve against the module's package
                base = list(path.relative_to(APP).parts[:-1])
                base = base[: len(base) - (node.level - 1)] if node.level > 1 else base
                names = [".".join(["app", *base, *(node.module.split(".") if node.module else [])])]
            elif node.module:
                names = [node.module]
        for name in names:
            parts = name.split(".")
            if parts[0] == "app" and len(parts) > 1:
                out.append((node.lineno, parts[1]))
            elif name == "app":
                out.append((node.lineno, "__init__"))
    return out


MODULES = sorted(APP.rglob("*.py"))


def test_every_package_has_a_layer() -> None:
    assert {_package(p) for p in MODULES} <= set(LAYER)


@pytest.mark.parametrize("path", MODULES, ids=lambda p: str(p.relative_to(APP)))
def test_imports_only_go_down(path: Path) -> None:
    src = _package(path)
    bad = [f"line {line}: imports app.{dst} (layer {LAYER[dst]}) from app.{src} (layer {LAYER[src]})"
           for line, dst in _imports(path) if dst != src and LAYER.get(dst, 99) > LAYER[src]]
    assert not bad, f"{path.relative_to(APP)}: " + "; ".join(bad)


@pytest.mark.parametrize("path", [p for p in MODULES if LAYER[_package(p)] <= 1],
                         ids=lambda p: str(p.relative_to(APP)))
def test_the_domain_packages_are_independent(path: Path) -> None:
    """learning, control, tasks and arms import nothing of each other: only the base layer."""
    src = _package(path)
    bad = [dst for _, dst in _imports(path) if dst not in (src, "core", "resources")]
    assert not bad, f"{path.relative_to(APP)} imports {bad}"


def test_the_checker_sees_a_violation(tmp_path: Path) -> None:
    """The walk finds absolute, lazy and relative imports (else the tests above prove nothing)."""
    mod = APP / "control" / "settings.py"
    found = {dst for _, dst in _imports(mod)}
    assert "core" in found
    live_loop = {dst for _, dst in _imports(APP / "live" / "loop.py")}
    assert {"session", "arms", "control", "live"} <= live_loop
    dash = {dst for _, dst in _imports(APP / "live" / "dashboard" / "_dashboard.py")}
    assert "live" in dash  # from ._controls import ... resolves to app.live.dashboard


@pytest.mark.parametrize(("a", "b"), [("sweep", "live"), ("live", "sweep")])
def test_sweep_and_live_import_nothing_of_each_other(a: str, b: str) -> None:
    bad = [f"{p.relative_to(APP)} line {line}" for p in MODULES if _package(p) == a
           for line, dst in _imports(p) if dst == b]
    assert not bad, f"app.{a} imports app.{b}: {bad}"
