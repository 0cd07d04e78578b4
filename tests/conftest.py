"""Suite-wide test configuration: the browser requirement in CI, and running in parallel.

``python -m pytest`` runs the whole suite on two pytest-xdist workers: without ``-n``,
:func:`pytest_cmdline_main` sets ``-n 2 --dist loadgroup --no-loadscope-reorder`` (most
tests wait on real time, sockets and subprocesses, so two workers on two cores nearly
halve the wall time; the options are set here and not in ``addopts`` so that
``-p no:xdist`` still parses). Three rules keep that sound:

* **Groups.** Tests that share a fixture wider than one test (module, class or
  package scope: one browser, one Ray instance, one experiment run) are put in one
  ``xdist_group``, so the fixture is built once, on one worker. Every browser test is
  in the group ``browser``: one software-rendered Chromium at a time. (A test that
  names an ``xdist_group`` itself keeps it.)
* **Order.** On the workers, the browser group and the other grouped or ``slow``
  modules come first (the longest work starts at once; the many short tests fill in
  behind). Modules stay contiguous, so module fixtures are built once either way.
* **Exclusive tests.** A test marked ``exclusive`` (it asserts real-time behaviour
  of the whole machine, e.g. the loop's period under 50 clients, and loads the
  machine while it does) runs before everything else, alone: such tests are sorted
  first, run one at a time (``fcntl.flock``), and every other test waits until all
  of them are done (a file per finished one in the run's temporary folder). Waiting
  only for "no other test running" is not enough: the browser tests' loop and
  Chromium run between their tests too.

``-p no:xdist`` (or ``-n 0``) runs everything in one process as before, ``-n N`` on N
workers; a single test file or test id runs on its own either way.
"""

from __future__ import annotations

import fcntl
import hashlib
import os
import shutil
import tempfile
import time
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

import pytest

_WIDE_SCOPES = ("package", "module", "class")
XDIST_WORKERS = 2
_LOADGROUP_ENV = "DPCC_PYTEST_LOADGROUP"
"""Workers when ``-n`` is not given (the VM and CI have two cores)."""


@pytest.hookimpl(tryfirst=True)
def pytest_cmdline_main(config: pytest.Config) -> None:
    """The whole suite (no files or ids named) runs on :data:`XDIST_WORKERS` xdist workers
    unless ``-n`` was given, xdist is not loaded (``-p no:xdist``), this is a worker, or a
    debugger or a listing wants one process (``--pdb``, ``--collect-only``). Named files
    run in one process (starting workers costs seconds) unless ``-n`` says otherwise.
    With ``-n N`` (N > 0) the groups and order are the same as by default (``--dist
    loadgroup`` unless another ``--dist`` is given, never reordered by group size)."""
    if not config.pluginmanager.hasplugin("xdist"):
        return
    if hasattr(config, "workerinput"):
        # A worker builds its options from the command line, not from the controller's, so it
        # would not know --dist loadgroup was set here and would send no group names.
        if os.environ.get(_LOADGROUP_ENV) == "1":
            config.option.dist = "loadgroup"
            config.option.loadgroup = True
        return
    if config.getoption("usepdb", False) or config.getoption("collectonly", False):
        return
    workers = config.getoption("numprocesses", None)
    if workers is None:
        if config.args_source == pytest.Config.ArgsSource.ARGS or config.getoption("dist", "no") != "no":
            return
        config.option.numprocesses = XDIST_WORKERS
    elif workers == 0:
        return
    # With -n N as well: the groups, and the order the workers sort (exclusive tests first).
    # xdist's own default would reorder the queue by group size, which put the exclusive
    # load test behind tests that wait for it (each waited EXCLUSIVE_WAIT_S).
    if config.getoption("dist", "no") == "no":
        config.option.dist = "loadgroup"
    config.option.loadscopereorder = False
    if config.option.dist == "loadgroup":
        os.environ[_LOADGROUP_ENV] = "1"  # for the workers (they inherit the environment)


def pytest_configure(config: pytest.Config) -> None:
    config.addinivalue_line("markers", "exclusive: runs while no other xdist worker runs a test "
                                       "(real-time assertions about the whole machine)")


def _group(item: pytest.Item) -> str | None:
    """The xdist group of ``item``: the one it names (``xdist_group``), ``browser``, or the
    node that owns its widest shared fixture."""
    named = item.get_closest_marker("xdist_group")
    if named is not None:
        return str(named.args[0] if named.args else named.kwargs.get("name", "default"))
    if item.get_closest_marker("browser"):
        return "browser"
    info = getattr(item, "_fixtureinfo", None)
    if info is None:
        return None
    best: tuple[int, str] | None = None
    for defs in info.name2fixturedefs.values():
        if not defs:
            continue
        fixturedef = defs[-1]
        scope = fixturedef.scope
        if scope not in _WIDE_SCOPES:
            continue
        rank = _WIDE_SCOPES.index(scope)
        # A package fixture is shared by its package's modules; module and class ones by one module.
        owner = fixturedef.baseid if scope == "package" else item.nodeid.split("::", 1)[0]
        if best is None or rank < best[0]:
            best = (rank, f"{scope}:{owner}")
    return None if best is None else best[1]


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    """In CI (DPCC_REQUIRE_BROWSER=1) a missing chromium is an error, not a skip; the
    xdist groups and, on a worker, the order (see the module docstring)."""
    if os.environ.get("DPCC_REQUIRE_BROWSER") and shutil.which("chromium") is None:
        if any(item.get_closest_marker("browser") for item in items):
            raise pytest.UsageError("DPCC_REQUIRE_BROWSER is set but no chromium is on PATH")
    rank: dict[str, int] = {}
    for item in items:
        group = _group(item)
        if group is not None and item.get_closest_marker("xdist_group") is None:
            item.add_marker(pytest.mark.xdist_group(group))
        module = item.nodeid.split("::", 1)[0]
        r = (-1 if item.get_closest_marker("exclusive") else 0 if group == "browser"
             else 1 if group is not None or item.get_closest_marker("slow") else 2)
        rank[module] = min(rank.get(module, 2), r)
    if hasattr(config, "workerinput"):  # an xdist worker: every worker sorts the same way
        items.sort(key=lambda it: rank[it.nodeid.split("::", 1)[0]])


_EXCLUSIVE = pytest.StashKey[int]()
"""How many ``exclusive`` tests this run has (after selection)."""
EXCLUSIVE_WAIT_S = 900.0
"""At most this long a test waits for the exclusive ones (a crashed worker must not hang the run)."""


def pytest_collection_finish(session: pytest.Session) -> None:
    session.config.stash[_EXCLUSIVE] = sum(1 for it in session.items if it.get_closest_marker("exclusive"))


def _run_folder(config: pytest.Config, workerinput: dict[str, str]) -> Path:
    """The run's own temporary folder, shared by its workers (xdist gives each <run>/popen-gwN)."""
    basetemp = getattr(config.option, "basetemp", None)
    base = Path(basetemp).parent if basetemp else Path(tempfile.gettempdir())
    folder = base / f"dpcc-exclusive-{workerinput['testrunuid']}"
    folder.mkdir(parents=True, exist_ok=True)
    return folder


@contextmanager
def _flock(path: Path) -> Iterator[None]:
    with open(path, "a") as f:
        fcntl.flock(f, fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.flock(f, fcntl.LOCK_UN)


@pytest.hookimpl(hookwrapper=True)
def pytest_runtest_protocol(item: pytest.Item, nextitem: pytest.Item | None) -> Iterator[None]:
    """On xdist workers: ``exclusive`` tests one at a time, every other test after all of them."""
    workerinput = getattr(item.config, "workerinput", None)
    n_exclusive = item.config.stash.get(_EXCLUSIVE, 0)
    if workerinput is None or n_exclusive == 0:
        yield
        return
    folder = _run_folder(item.config, workerinput)
    if item.get_closest_marker("exclusive"):
        try:
            with _flock(folder / "lock"):
                yield
        finally:
            (folder / f"{hashlib.sha1(item.nodeid.encode()).hexdigest()}.done").touch()
        return
    deadline = time.monotonic() + EXCLUSIVE_WAIT_S
    while len(list(folder.glob("*.done"))) < n_exclusive and time.monotonic() < deadline:
        time.sleep(0.1)  # the harness waits for the exclusive tests, not a test for a loop
    yield
