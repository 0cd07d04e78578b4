"""The kernels' loading without scipy.linalg (app/learning/_numba_startup.py)."""

from __future__ import annotations

import contextlib
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

from app.learning._numba_startup import without_scipy_linalg

_ROOT = Path(__file__).resolve().parents[2]


def _fresh_python(code: str) -> str:
    """Run ``code`` in a new interpreter (this process may have imported scipy.linalg or
    numba's CPU target already: what these tests are about must start from nothing)."""
    done = subprocess.run([sys.executable, "-c", textwrap.dedent(code)], cwd=_ROOT, capture_output=True,
                          text=True, timeout=120, check=False)
    assert done.returncode == 0, done.stderr
    return done.stdout.strip()


def test_refuses_scipy_linalg_to_this_thread_only_and_only_within_the_block() -> None:
    pytest.importorskip("scipy.linalg")  # the refusal is tested against a scipy that is there
    out = _fresh_python("""
        import importlib, sys, threading
        from app.learning._numba_startup import _Refuse, without_scipy_linalg
        assert "scipy.linalg" not in sys.modules
        n_finders = len(sys.meta_path)
        with without_scipy_linalg():
            try:
                importlib.import_module("scipy.linalg")
                raise SystemExit("scipy.linalg imported inside the block")
            except ModuleNotFoundError:
                pass
            finder = sys.meta_path[0]
            assert isinstance(finder, _Refuse)
            seen = []
            other = threading.Thread(target=lambda: seen.append(finder.find_spec("scipy.linalg", None)))
            other.start()
            other.join()
            assert seen == [None]  # another thread imports as usual
            assert finder.find_spec("numpy.linalg", None) is None  # nothing else refused
        assert len(sys.meta_path) == n_finders
        assert not any(isinstance(f, _Refuse) for f in sys.meta_path)
        importlib.import_module("scipy.linalg")  # after the block: imports as usual
        print("ok")
    """)
    assert out == "ok"


def test_a_failure_inside_the_block_still_removes_the_finder() -> None:
    n_finders = len(sys.meta_path)
    with pytest.raises(RuntimeError), without_scipy_linalg():
        raise RuntimeError("load failed")
    assert len(sys.meta_path) == n_finders


def test_loading_the_kernels_leaves_scipy_linalg_unimported() -> None:
    pytest.importorskip("numba")
    out = _fresh_python("""
        import sys
        from app.learning.gvf import numba_available
        assert numba_available()
        print("scipy.linalg" in sys.modules)
    """)
    assert out == "False"


class _StubCache:
    """numba's cache interface as light_cache_loads uses it, recording which path ran."""

    def __init__(self, inner_result: object = None, inner_fails: bool = False) -> None:
        self.calls: list[str] = []
        self.inner_result, self.inner_fails = inner_result, inner_fails

    def load_overload(self, sig: object, target_context: object) -> object:
        self.calls.append("full")
        return "from numba's own load"

    def _load_overload(self, sig: object, target_context: object) -> object:
        self.calls.append("inner")
        if self.inner_fails:
            raise RuntimeError("symbol not found")
        return self.inner_result

    def _guard_against_spurious_io_errors(self) -> contextlib.AbstractContextManager[None]:
        return contextlib.nullcontext()


def _stub_kernel(cache: _StubCache) -> object:
    numba = pytest.importorskip("numba")
    kernel = numba.njit(lambda x: x + 1)
    kernel._cache = cache
    return kernel


def test_light_load_skips_numbas_refresh_and_falls_back_to_it_on_any_failure() -> None:
    from app.learning._numba_startup import light_cache_loads

    ok, failing = _StubCache(inner_result="cached kernel"), _StubCache(inner_fails=True)
    k_ok, k_failing = _stub_kernel(ok), _stub_kernel(failing)
    light_cache_loads({"a": k_ok, "b": k_failing, "not_a_kernel": ok})
    ctx = k_ok.targetctx  # type: ignore[attr-defined]
    assert ok.load_overload(None, ctx) == "cached kernel"
    assert ok.calls == ["inner"]  # numba's own load (refresh, then load) not run
    assert failing.load_overload(None, ctx) == "from numba's own load"
    assert failing.calls == ["inner", "full"]


def test_the_kernels_load_without_numbas_whole_cpu_target() -> None:
    pytest.importorskip("numba")
    probe = """
        import sys
        from app.learning import _totd_numba
        from app.learning.gvf import numba_available
        assert "load_overload" in vars(_totd_numba.features_step._cache)
        assert numba_available()
        misses = sum(sum(k.stats.cache_misses.values()) for k in (_totd_numba.features, _totd_numba.features_step))
        print(misses, "numba.np.arraymath" in sys.modules)
    """
    _fresh_python(probe)  # a cold cache (a fresh clone) is filled here
    misses, cpu_target = _fresh_python(probe).split()
    if misses != "0":
        pytest.skip("numba's cache is not writable here: the kernels compile in every process")
    assert cpu_target == "False"  # numba's CPU target not loaded
