"""The kernels' loading without scipy.linalg (app/learning/_numba_startup.py)."""

from __future__ import annotations

import importlib
import sys
import threading

import pytest

from app.learning._numba_startup import _Refuse, without_scipy_linalg


def test_refuses_scipy_linalg_to_this_thread_only_and_only_within_the_block() -> None:
    if "scipy.linalg" in sys.modules:
        pytest.skip("scipy.linalg already imported in this process")
    n_finders = len(sys.meta_path)
    with without_scipy_linalg():
        with pytest.raises(ModuleNotFoundError):
            importlib.import_module("scipy.linalg")
        finder = sys.meta_path[0]
        assert isinstance(finder, _Refuse)
        seen: list[object] = []
        other = threading.Thread(target=lambda: seen.append(finder.find_spec("scipy.linalg", None)))
        other.start()
        other.join()
        assert seen == [None]  # another thread imports as usual
        assert finder.find_spec("numpy.linalg", None) is None  # nothing else refused
    assert len(sys.meta_path) == n_finders
    assert not any(isinstance(f, _Refuse) for f in sys.meta_path)


def test_a_failure_inside_the_block_still_removes_the_finder() -> None:
    n_finders = len(sys.meta_path)
    with pytest.raises(RuntimeError), without_scipy_linalg():
        raise RuntimeError("load failed")
    assert len(sys.meta_path) == n_finders


def test_loading_the_kernels_leaves_scipy_linalg_unimported() -> None:
    pytest.importorskip("numba")
    if "scipy.linalg" in sys.modules:
        pytest.skip("scipy.linalg already imported in this process")
    from app.learning.gvf import numba_available

    assert numba_available()
    assert "scipy.linalg" not in sys.modules
